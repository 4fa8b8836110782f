"""PPO training throughput (env steps/s) on the batched TT3000ILC-v0 SB3 env.

    PYTHONPATH=. python experiments/bench_ppo.py --timesteps 16384 --repeats 3

Each repeat trains a fresh PPO (hyperparameters from agents/hyperparams/ppo.yml) for
``--timesteps`` env steps = ILC trials, including its gradient updates; the script
prints every repeat and the median. A warm-up run compiles the kernels first.
"""

from __future__ import annotations

import argparse
import statistics
import time

from stable_baselines3 import PPO

from agents.rl import _build_kwargs, load_hyperparams
from agents.sb3_vec import make_sb3_vec_env


def train_once(timesteps: int, n_envs: int, seed: int) -> float:
    """Steps per second of one PPO training run of ``timesteps`` env steps."""
    hp = load_hyperparams("ppo")
    policy = hp.pop("policy")
    hp.pop("n_timesteps")
    hp.pop("n_envs", None)
    kw = _build_kwargs("ppo", hp, timesteps, n_envs)
    vec = make_sb3_vec_env(n_envs, seed=seed)
    model = PPO(policy, vec, seed=seed, device="cpu", **kw)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    dt = time.perf_counter() - t0
    vec.close()
    return model.num_timesteps / dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--timesteps", type=int, default=16384)
    p.add_argument("--n-envs", type=int, default=16)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    train_once(2 * args.n_envs * 2, args.n_envs, 0)  # warm-up: numba compile, torch init
    rates = []
    for r in range(args.repeats):
        rate = train_once(args.timesteps, args.n_envs, r)
        rates.append(rate)
        print(f"repeat {r}: {rate:.0f} env steps/s")
    print(f"PPO on the batched env, {args.n_envs} envs, {args.timesteps} steps: "
          f"median {statistics.median(rates):.0f} env steps/s")  # fmt: skip


if __name__ == "__main__":
    main()
