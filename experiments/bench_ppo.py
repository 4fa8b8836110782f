"""PPO training throughput (env steps/s) on a batched SB3 env, against the raw env rate.

    PYTHONPATH=. python experiments/bench_ppo.py --env-id TT3000DigitalILC-v0 \\
        --timesteps 8192 --repeats 3 --torch-threads 0 1 --out runs/bench_ppo.json

The digital task's two kernels side by side (``--kernels``, the env kwarg ``kernel``;
the committed table, also written as Markdown next to ``--out``)::

    PYTHONPATH=. python experiments/bench_ppo.py --n-envs 16 64 256 --kernels default simd \\
        --repeats 3 --out experiments/results/bench_ppo_kernels.json

Each repeat of a configuration (torch threads x n_envs x kernel) measures, in the same
process (the kernels one after the other within each repeat):

- *raw*: the batched vector env alone, ``timesteps`` env steps = ILC trials of
  uniform random actions through the SB3 adapter (:func:`agents.sb3_vec.make_sb3_vec_env`),
  the ceiling for any agent on it;
- *ppo*: a fresh PPO (hyperparameters of ``agents/hyperparams/ppo.yml`` for the env
  id, ``n_steps`` clamped as the tuner does) trained for ``timesteps`` env steps,
  its rollouts and gradient updates included.

The script prints every repeat and the medians, and writes them to ``--out`` (JSON)
if given. A warm-up run compiles the kernels first. ``--torch-threads 0`` means
torch's default (one thread per core).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np
import torch
from stable_baselines3 import PPO

from agents.sb3_vec import make_sb3_vec_env
from agents.tuners.protocol import EnvConfig
from agents.tuners.rl import _build_kwargs, load_hyperparams


def _vec(env_id: str, n_envs: int, seed: int, kernel: str | None = None):
    kw = {"env_id": env_id} if kernel is None else {"env_id": env_id, "kernel": kernel}
    cfg = EnvConfig.from_env_kwargs(kw)
    return make_sb3_vec_env(n_envs, seed=seed, env_id=cfg.env_id, **cfg.env_kwargs)


def raw_once(
    env_id: str, timesteps: int, n_envs: int, seed: int, kernel: str | None = None
) -> float:
    """Env steps per second of the batched env alone, random actions."""
    vec = _vec(env_id, n_envs, seed, kernel)
    rng = np.random.default_rng(seed)
    vec.reset()
    n = max(1, timesteps // n_envs)
    actions = rng.uniform(-1, 1, size=(n, n_envs, 4)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        vec.step(a)
    dt = time.perf_counter() - t0
    vec.close()
    return n * n_envs / dt


def ppo_once(
    env_id: str, timesteps: int, n_envs: int, seed: int, kernel: str | None = None
) -> float:
    """Env steps per second of one PPO training run of ``timesteps`` env steps."""
    hp = load_hyperparams("ppo", env_id)
    policy = hp.pop("policy")
    hp.pop("n_timesteps")
    hp.pop("n_envs", None)
    kw = _build_kwargs("ppo", hp, timesteps, n_envs)
    vec = _vec(env_id, n_envs, seed, kernel)
    model = PPO(policy, vec, seed=seed, device="cpu", **kw)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    dt = time.perf_counter() - t0
    vec.close()
    return model.num_timesteps / dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--env-id", default="TT3000DigitalILC-v0")
    p.add_argument("--timesteps", type=int, default=8192)
    p.add_argument("--n-envs", type=int, nargs="+", default=[16])
    p.add_argument("--torch-threads", type=int, nargs="+", default=[0],
                   help="torch intra-op threads to try (0: torch's default)")  # fmt: skip
    p.add_argument("--kernels", nargs="+", default=None, choices=("default", "simd"),
                   help="digital kernels (env kwarg kernel; default: the env's)")  # fmt: skip
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    # numba's OpenMP layer resets the OpenMP thread count (shared with torch) when its
    # pool starts: start it first, so the torch thread counts set below hold
    numba.get_num_threads()
    default_threads = torch.get_num_threads()
    rows = []
    kernels = args.kernels or [None]
    for threads in args.torch_threads:
        torch.set_num_threads(threads or default_threads)
        for n_envs in args.n_envs:
            raw = {k: [] for k in kernels}
            ppo = {k: [] for k in kernels}
            for k in kernels:
                ppo_once(args.env_id, 4 * n_envs, n_envs, 0, k)  # warm-up: numba, torch init
            for r in range(args.repeats):
                for k in kernels:
                    raw[k].append(raw_once(args.env_id, args.timesteps, n_envs, r, k))
                    ppo[k].append(ppo_once(args.env_id, args.timesteps, n_envs, r, k))
                    print(f"torch threads {torch.get_num_threads()}, {n_envs} envs, kernel "
                          f"{k or 'env default'}, repeat {r}: raw {raw[k][-1]:.0f}, "
                          f"PPO {ppo[k][-1]:.0f} env steps/s", flush=True)  # fmt: skip
            for k in kernels:
                row = {"torch_threads": torch.get_num_threads(), "n_envs": n_envs,
                       "kernel": k or "env default", "raw_median": statistics.median(raw[k]),
                       "ppo_median": statistics.median(ppo[k]), "raw": raw[k], "ppo": ppo[k],
                       "load_avg": os.getloadavg()}  # fmt: skip
                rows.append(row)
                print(f"-> {row['kernel']}: median raw {row['raw_median']:.0f}, PPO "
                      f"{row['ppo_median']:.0f} env steps/s "
                      f"({row['ppo_median'] / row['raw_median']:.0%} of raw)")  # fmt: skip
    result = {"env_id": args.env_id, "timesteps": args.timesteps, "repeats": args.repeats,
              "cpu_count": os.cpu_count(), "load_avg_at_end": os.getloadavg(),
              "numba_threads": os.environ.get("NUMBA_NUM_THREADS"), "rows": rows}  # fmt: skip
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))
        cmd = " ".join(["python experiments/bench_ppo.py", *sys.argv[1:]])
        args.out.with_suffix(".md").write_text(_table(result, cmd))


def _table(result: dict, cmd: str) -> str:
    """The medians as a Markdown table, with the command and the machine."""
    lines = ["| kernel | envs | torch threads | raw vector env [steps/s] | PPO [steps/s] "
             "| PPO / raw |", "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in result["rows"]:
        lines.append(f"| {r['kernel']} | {r['n_envs']} | {r['torch_threads']} "
                     f"| {r['raw_median']:,.0f} | {r['ppo_median']:,.0f} "
                     f"| {r['ppo_median'] / r['raw_median']:.0%} |")  # fmt: skip
    load = ", ".join(f"{x:.2f}" for x in result["load_avg_at_end"])
    return ("\n".join(lines) + f"\n\nMade by `{cmd}` ({result['timesteps']} env steps per "
            f"measurement, medians of {result['repeats']}; {result['cpu_count']} CPUs; "
            f"load average at the end {load}).\n")  # fmt: skip


if __name__ == "__main__":
    main()
