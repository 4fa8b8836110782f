"""PPO training throughput (env steps/s) on a batched SB3 env, against the raw env rate.

    PYTHONPATH=. python experiments/bench_ppo.py --env-id TT3000DigitalILC-v0 \\
        --timesteps 8192 --repeats 3 --torch-threads 0 1 --out runs/bench_ppo.json

Each repeat of a configuration (torch threads x n_envs) measures, in the same process:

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
import time
from pathlib import Path

import numba
import numpy as np
import torch
from stable_baselines3 import PPO

from agents.sb3_vec import make_sb3_vec_env
from agents.tuners.protocol import EnvConfig
from agents.tuners.rl import _build_kwargs, load_hyperparams


def _vec(env_id: str, n_envs: int, seed: int):
    cfg = EnvConfig.from_env_kwargs({"env_id": env_id})
    return make_sb3_vec_env(n_envs, seed=seed, env_id=cfg.env_id, **cfg.env_kwargs)


def raw_once(env_id: str, timesteps: int, n_envs: int, seed: int) -> float:
    """Env steps per second of the batched env alone, random actions."""
    vec = _vec(env_id, n_envs, seed)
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


def ppo_once(env_id: str, timesteps: int, n_envs: int, seed: int) -> float:
    """Env steps per second of one PPO training run of ``timesteps`` env steps."""
    hp = load_hyperparams("ppo", env_id)
    policy = hp.pop("policy")
    hp.pop("n_timesteps")
    hp.pop("n_envs", None)
    kw = _build_kwargs("ppo", hp, timesteps, n_envs)
    vec = _vec(env_id, n_envs, seed)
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
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    # numba's OpenMP layer resets the OpenMP thread count (shared with torch) when its
    # pool starts: start it first, so the torch thread counts set below hold
    numba.get_num_threads()
    default_threads = torch.get_num_threads()
    rows = []
    for threads in args.torch_threads:
        torch.set_num_threads(threads or default_threads)
        for n_envs in args.n_envs:
            ppo_once(args.env_id, 4 * n_envs, n_envs, 0)  # warm-up: numba, torch init
            raw, ppo = [], []
            for r in range(args.repeats):
                raw.append(raw_once(args.env_id, args.timesteps, n_envs, r))
                ppo.append(ppo_once(args.env_id, args.timesteps, n_envs, r))
                print(f"torch threads {torch.get_num_threads()}, {n_envs} envs, repeat {r}: "
                      f"raw {raw[-1]:.0f}, PPO {ppo[-1]:.0f} env steps/s", flush=True)  # fmt: skip
            row = {"torch_threads": torch.get_num_threads(), "n_envs": n_envs,
                   "raw_median": statistics.median(raw), "ppo_median": statistics.median(ppo),
                   "raw": raw, "ppo": ppo}  # fmt: skip
            rows.append(row)
            print(f"-> median raw {row['raw_median']:.0f}, PPO {row['ppo_median']:.0f} env "
                  f"steps/s ({row['ppo_median'] / row['raw_median']:.0%} of raw)")  # fmt: skip
    result = {"env_id": args.env_id, "timesteps": args.timesteps, "repeats": args.repeats,
              "cpu_count": os.cpu_count(), "load_avg_at_end": os.getloadavg(),
              "numba_threads": os.environ.get("NUMBA_NUM_THREADS"), "rows": rows}  # fmt: skip
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
