"""Throughput of the sampled-data task, side by side with the continuous kernel.

:func:`bench_digital` times, as medians over interleaved repeats, 40-trial learning
runs at gains on the digital task's ridge through:

- the digital kernel for one run (one core) and for ``batch`` runs (both cores), via
  :class:`ilc_gym.LearningRun`, as the envs and tuners run it (no trajectories
  recorded: ``record=False``), and recording them (``*_recorded``);
- ``TT3000DigitalILC-v0`` (unwrapped) and its batched vector env with ``num_envs``
  sub-envs, against the same kernel calls (the env-layer overhead, target <= 15 %);
- the continuous kernel (``ILCSimulator.run``) on the default 1001-point grid and on
  the digital task's sample grid, so that the cost per sample of the digital loop
  compares with the cost per RK4 grid step of the continuous one;
- optionally one trial of the scipy reference of the digital loop.

``ilc-gym bench --digital`` prints it (``--kernel simd``: the SIMD kernel's rows);
:mod:`ilc_gym.bench.kernels` sets the two kernels side by side.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from ilc_gym.bench.timing import interleaved_medians
from ilc_gym.envs.registration import DIGITAL_ENV_ID
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.learning_run import LearningRun
from ilc_gym.sim.simulator import DEFAULT_N_SAMPLES, ILCSimulator

__all__ = ["RIDGE_GAINS", "bench_digital"]

#: gains on the digital task's ridge of best returns (Kp = Lp, see TT3000DigitalILCEnv)
RIDGE_GAINS = (3000.0, 80.0, 3000.0, 40.0)


def bench_digital(
    repeats: int = 7,
    n_trials: int = 40,
    batch: int = 64,
    num_envs: int = 16,
    reference_trials: int = 0,
    kernel: str = "default",
) -> dict[str, float]:
    """Trials/s of the digital kernel, env and vector env, and of the continuous kernel.

    ``kernel`` picks the digital kernel ("default" or "simd", see
    :class:`~ilc_gym.sim.digital.DigitalSimulator`) of the kernel, env and vector-env rows.
    """
    sim = DigitalSimulator(kernel=kernel)
    gains = np.array([RIDGE_GAINS])
    one = LearningRun(sim, 1, record=False)
    one_rec = LearningRun(sim, 1)
    many = LearningRun(sim, batch, record=False)
    many_rec = LearningRun(sim, batch)
    many_gains = np.ascontiguousarray(np.repeat(gains, batch, axis=0))
    vec_run = LearningRun(sim, num_envs, record=False)
    vec_gains = np.ascontiguousarray(np.repeat(gains, num_envs, axis=0))
    env = gym.make(DIGITAL_ENV_ID, kernel=kernel).unwrapped
    action = env.core.space.to_action(RIDGE_GAINS)
    venv = gym.make_vec(DIGITAL_ENV_ID, num_envs=num_envs, kernel=kernel)
    vec_actions = np.repeat(action[None], num_envs, axis=0)
    cont = ILCSimulator(n_samples=DEFAULT_N_SAMPLES)
    cont_fine = ILCSimulator(n_samples=sim.n_samples)
    paper = (1.0, 8.0, 2.0, 8.0)

    def kernel_runs(run: LearningRun, g: np.ndarray) -> None:
        run.reset()
        for _ in range(n_trials):
            run.trial(g)

    def env_run() -> None:
        env.reset(seed=0)
        for _ in range(n_trials):
            env.step(action)

    def vec_env_run() -> None:
        venv.reset(seed=0)
        for _ in range(n_trials - 1):  # the last step would autoreset: not counted
            venv.step(vec_actions)

    def vec_kernel_run() -> None:
        vec_run.reset()
        for _ in range(n_trials - 1):
            vec_run.trial(vec_gains)

    fns = {
        "digital_one": lambda: kernel_runs(one, gains),
        "digital_batch": lambda: kernel_runs(many, many_gains),
        "digital_one_recorded": lambda: kernel_runs(one_rec, gains),
        "digital_batch_recorded": lambda: kernel_runs(many_rec, many_gains),
        "env": env_run,
        "vec_kernel": vec_kernel_run,
        "vec_env": vec_env_run,
        "continuous_1001": lambda: cont.run(paper, n_trials),
        "continuous_same_grid": lambda: cont_fine.run(paper, n_trials),
    }
    for fn in fns.values():  # compile everything before timing
        fn()
    t = interleaved_medians(fns, repeats)
    out = {
        "n_samples": float(sim.n_samples),
        "digital_one_trials_per_s": n_trials / t["digital_one"],
        "digital_batch_trials_per_s": batch * n_trials / t["digital_batch"],
        "digital_one_recorded_trials_per_s": n_trials / t["digital_one_recorded"],
        "digital_batch_recorded_trials_per_s": batch * n_trials / t["digital_batch_recorded"],
        "env_steps_per_s": n_trials / t["env"],
        "env_overhead": t["env"] / t["digital_one"] - 1.0,
        "vec_env_steps_per_s": num_envs * (n_trials - 1) / t["vec_env"],
        "vec_env_overhead": t["vec_env"] / t["vec_kernel"] - 1.0,
        "continuous_1001_trials_per_s": n_trials / t["continuous_1001"],
        "continuous_same_grid_trials_per_s": n_trials / t["continuous_same_grid"],
    }
    n = sim.n_samples
    out["digital_us_per_sample"] = 1e6 * t["digital_one"] / (n_trials * n)
    out["continuous_us_per_step"] = 1e6 * t["continuous_same_grid"] / (n_trials * (n - 1))
    out["digital_per_sample_over_continuous_per_step"] = (
        out["digital_us_per_sample"] / out["continuous_us_per_step"]
    )
    if reference_trials > 0:
        from ilc_gym.sim.digital_reference import reference_run_digital

        t0 = time.perf_counter()
        reference_run_digital(sim, RIDGE_GAINS, reference_trials)
        out["reference_trials_per_s"] = reference_trials / (time.perf_counter() - t0)
        out["kernel_over_reference"] = (
            out["digital_one_trials_per_s"] / out["reference_trials_per_s"]
        )
    venv.close()
    return out
