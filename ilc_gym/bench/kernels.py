"""The digital task's two kernels side by side: trials/s on one core and on all cores.

:func:`bench_kernels` times, for each kernel ("default": one run per thread, libm;
"simd": the runs side by side in SIMD lanes, :mod:`ilc_gym.sim.digital_simd`) and each
batch size, 40-trial learning runs at the ridge gains through

- :class:`ilc_gym.LearningRun` (no trajectories recorded), as the tuners and the
  referee run it: ``kernel_1core`` with one numba thread, ``kernel`` with all;
- the batched vector env ``gym.make_vec(TT3000DigitalILC-v0, num_envs=B, kernel=...)``
  with all threads: ``vec_env`` (its steps are trials).

All candidates are interleaved, one call of each per repeat, and reported as medians
(the machine's drift hits every one alike). ``ilc-gym bench --compare-kernels`` prints
it and ``--md`` writes its table.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import gymnasium as gym
import numba
import numpy as np

from ilc_gym.bench.digital import RIDGE_GAINS
from ilc_gym.bench.timing import interleaved_medians
from ilc_gym.envs.registration import DIGITAL_ENV_ID
from ilc_gym.sim.digital import KERNELS, DigitalSimulator
from ilc_gym.sim.learning_run import LearningRun

__all__ = ["DEFAULT_SIZES", "bench_kernels", "kernels_table"]

#: batch sizes (runs, or vector-env sub-envs) of the comparison
DEFAULT_SIZES = (16, 64, 256)


def _threads(n: int, fn: Callable[[], None]) -> Callable[[], None]:
    """``fn`` run with ``n`` numba threads (restored after)."""

    def run() -> None:
        old = numba.get_num_threads()
        numba.set_num_threads(n)
        try:
            fn()
        finally:
            numba.set_num_threads(old)

    return run


def bench_kernels(
    kernels: tuple[str, ...] = KERNELS,
    sizes: tuple[int, ...] = DEFAULT_SIZES,
    n_trials: int = 40,
    repeats: int = 5,
) -> dict[str, object]:
    """Trials/s of each kernel at each batch size, one core and all cores (medians)."""
    threads = numba.get_num_threads()
    fns: dict[str, Callable[[], None]] = {}
    work: dict[str, int] = {}
    envs = []
    for kernel in kernels:
        sim = DigitalSimulator(kernel=kernel)
        for nb in sizes:
            run = LearningRun(sim, nb, record=False)
            gains = np.ascontiguousarray(np.repeat(np.array([RIDGE_GAINS]), nb, axis=0))

            def runs(run: LearningRun = run, gains: np.ndarray = gains) -> None:
                run.reset()
                for _ in range(n_trials):
                    run.trial(gains)

            venv = gym.make_vec(DIGITAL_ENV_ID, num_envs=nb, kernel=kernel)
            envs.append(venv)
            action = venv.unwrapped.core.space.to_action(RIDGE_GAINS)
            actions = np.repeat(action[None], nb, axis=0)

            def steps(venv: gym.vector.VectorEnv = venv, actions: np.ndarray = actions) -> None:
                venv.reset(seed=0)
                for _ in range(n_trials - 1):  # the last step would autoreset: not counted
                    venv.step(actions)

            fns[f"{kernel}/{nb}/kernel_1core"] = _threads(1, runs)
            fns[f"{kernel}/{nb}/kernel"] = runs
            fns[f"{kernel}/{nb}/vec_env"] = steps
            work[f"{kernel}/{nb}/kernel_1core"] = work[f"{kernel}/{nb}/kernel"] = nb * n_trials
            work[f"{kernel}/{nb}/vec_env"] = nb * (n_trials - 1)
    for fn in fns.values():  # compile everything before timing
        fn()
    load_before = os.getloadavg()
    t = interleaved_medians(fns, repeats)
    for venv in envs:
        venv.close()
    rows = []
    for kernel in kernels:
        for nb in sizes:
            rate = {
                what: work[f"{kernel}/{nb}/{what}"] / t[f"{kernel}/{nb}/{what}"]
                for what in ("kernel_1core", "kernel", "vec_env")
            }
            rows.append({"kernel": kernel, "batch": nb, **{f"{k}_trials_per_s": v
                                                           for k, v in rate.items()}})  # fmt: skip
    for row in rows:  # the speed-up against the default kernel at the same batch size
        base = next((r for r in rows if r["kernel"] == "default" and r["batch"] == row["batch"]),
                    None)  # fmt: skip
        if base is not None:
            row["vec_env_over_default"] = row["vec_env_trials_per_s"] / base["vec_env_trials_per_s"]
    return {
        "n_trials": n_trials,
        "repeats": repeats,
        "threads": threads,
        "load_avg_before": list(load_before),
        "load_avg_after": list(os.getloadavg()),
        "rows": rows,
    }


def kernels_table(res: dict[str, object]) -> str:
    """The comparison as a Markdown table."""
    lines = [
        "| kernel | batch | kernel, 1 core [trials/s] | kernel, all cores [trials/s] "
        "| vector env, all cores [steps/s] | vector env vs default |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in res["rows"]:  # type: ignore[union-attr]
        ratio = r.get("vec_env_over_default")
        lines.append(
            f"| {r['kernel']} | {r['batch']} | {r['kernel_1core_trials_per_s']:,.0f} "
            f"| {r['kernel_trials_per_s']:,.0f} | {r['vec_env_trials_per_s']:,.0f} "
            f"| {'' if ratio is None else f'{ratio:.2f}x'} |"
        )
    return "\n".join(lines)
