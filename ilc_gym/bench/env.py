"""Throughput of the env layer against the raw kernel, measured in one run.

:func:`bench_env` times, as medians over interleaved repeats (so that machine drift
hits every variant alike), whole 40-trial learning runs from u_0 = 0 at the paper's
gains through:

- the raw kernel: ``kernel.trial`` in a loop with preallocated buffers, and
  ``ILCSimulator.trial`` (the call the env makes);
- ``TT3000ILCEnv`` (unwrapped, and as ``gym.make`` returns it, with its wrappers);
- ``kernel.trial_batch`` for N runs against ``TT3000ILCVectorEnv`` with N sub-envs.

The env-layer overhead is ``t_env / t_kernel - 1`` per trial (target: <= 15 %).
``ilc-gym bench`` and ``experiments/bench_env.py`` print it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

from ilc_gym.bench.timing import interleaved_medians
from ilc_gym.common.gains import PAPER_GAINS
from ilc_gym.envs.ilc_env import TT3000ILCEnv, gains_to_action
from ilc_gym.envs.vector_env import TT3000ILCVectorEnv
from ilc_gym.sim import kernel
from ilc_gym.sim.simulator import DEFAULT_N_SAMPLES, ILCSimulator

__all__ = ["bench_env"]


def bench_env(
    n_samples: int = DEFAULT_N_SAMPLES,
    repeats: int = 7,
    budget: int = 40,
    num_envs: Sequence[int] = (2, 8, 32),
) -> dict[str, float]:
    """Trials/s of the kernel, steps/s of the single and vector env, and the overhead.

    One step is one trial, so steps/s and trials/s compare directly. Vector rates
    count sub-env steps (N per ``step`` call).
    """
    sim = ILCSimulator(n_samples=n_samples)
    action = gains_to_action(PAPER_GAINS)
    g_env = TT3000ILCEnv(n_samples=n_samples).core.space.to_gains(action)  # the env's gains
    n = sim.n_samples
    q = np.empty((n, 4))
    u_next, w_next = np.empty((n, 2)), np.empty((n, 2))
    stats = np.zeros(kernel.N_STATS)
    no_noise = np.zeros((0, 4))

    def raw_kernel() -> None:
        u, u_nx = np.zeros((n, 2)), u_next
        w, w_nx = np.zeros((n, 2)), w_next
        for _ in range(budget):
            kernel.trial(
                sim.pt, sim.pe, sim.traj, sim.h, sim.x0, u, w, g_env, sim.current_operator,
                sim.divergence_bound, sim.ext, no_noise, q, u_nx, w_nx, stats,
            )  # fmt: skip
            u, u_nx = u_nx, u
            w, w_nx = w_nx, w

    def sim_trial() -> None:
        u = w = sim.zero_feedforward()
        for _ in range(budget):
            _, _, u, w = sim.trial(u, w, g_env)

    env = TT3000ILCEnv(budget=budget, n_samples=n_samples)
    made = gym.make("TT3000ILC-v0", budget=budget, max_episode_steps=budget, n_samples=n_samples)

    def episode(e: gym.Env) -> Callable[[], None]:
        def run() -> None:
            e.reset(seed=0)
            for _ in range(budget):
                _, _, term, trunc, _ = e.step(action)
                if term or trunc:  # only on a diverging grid: the timing is then meaningless
                    break

        return run

    fns: dict[str, Callable[[], object]] = {
        "kernel_trial": raw_kernel,
        "simulator_trial": sim_trial,
        "env": episode(env),
        "env_make": episode(made),
    }
    for nb in num_envs:
        fns.update(_batch_fns(sim, nb, budget, g_env, action, n_samples))
    for fn in fns.values():  # compile and warm up
        fn()
    t = interleaved_medians(fns, repeats)

    def rate(key: str, runs: int = 1) -> float:
        return runs * budget / t[key]

    out: dict[str, float] = {
        "kernel_trials_per_s": rate("kernel_trial"),
        "simulator_trials_per_s": rate("simulator_trial"),
        "env_steps_per_s": rate("env"),
        "env_make_steps_per_s": rate("env_make"),
        "env_overhead_pct": 100.0 * (t["env"] / t["kernel_trial"] - 1.0),
        "env_make_overhead_pct": 100.0 * (t["env_make"] / t["kernel_trial"] - 1.0),
    }
    for nb in num_envs:
        out[f"kernel_batch{nb}_trials_per_s"] = rate(f"kernel_batch{nb}", nb)
        out[f"vector{nb}_steps_per_s"] = rate(f"vector{nb}", nb)
        out[f"vector{nb}_overhead_pct"] = 100.0 * (t[f"vector{nb}"] / t[f"kernel_batch{nb}"] - 1)
    return out


def _batch_fns(
    sim: ILCSimulator, nb: int, budget: int, g: np.ndarray, action: np.ndarray, n_samples: int
) -> dict[str, Callable[[], object]]:
    n = sim.n_samples
    pt = np.ascontiguousarray(np.broadcast_to(sim.pt, (nb, sim.pt.size)))
    pe = np.ascontiguousarray(np.broadcast_to(sim.pe, (nb, sim.pe.size)))
    x0 = np.ascontiguousarray(np.broadcast_to(sim.x0, (nb, 4)))
    gb = np.ascontiguousarray(np.broadcast_to(g, (nb, 4)))
    q = np.empty((nb, n, 4))
    stats = np.zeros((nb, kernel.N_STATS))
    status = np.zeros(nb, dtype=np.int64)
    ext = np.ascontiguousarray(np.broadcast_to(sim.ext, (nb, sim.ext.size)))
    no_noise_b = np.zeros((nb, 0, 4))
    nxt = [np.empty((nb, n, 2)), np.empty((nb, n, 2))]

    def raw_batch() -> None:
        u, u_nx = np.zeros((nb, n, 2)), nxt[0]
        w, w_nx = np.zeros((nb, n, 2)), nxt[1]
        for _ in range(budget):
            kernel.trial_batch(
                pt, pe, sim.traj, sim.h, x0, u, w, gb, sim.current_operator,
                sim.divergence_bound, ext, no_noise_b, q, u_nx, w_nx, stats, status,
            )  # fmt: skip
            u, u_nx = u_nx, u
            w, w_nx = w_nx, w

    venv = TT3000ILCVectorEnv(num_envs=nb, budget=budget, n_samples=n_samples)
    actions = np.tile(action, (nb, 1))

    def vector() -> None:
        venv.reset(seed=0)
        for _ in range(budget):
            venv.step(actions)

    return {f"kernel_batch{nb}": raw_batch, f"vector{nb}": vector}
