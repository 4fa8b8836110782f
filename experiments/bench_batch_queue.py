"""The batched digital kernel's work queue against numba's fixed split of the batch.

``digital_kernel.trial_batch`` hands the runs to the worker threads one at a time from
an atomic counter (:func:`ilc_gym.sim.kernel_parts._fetch_add`). Before, a plain ``prange`` over
the runs gave each thread a fixed half of the batch, so a batch took as long as the
slower thread's half; on this shared VM one vCPU often runs 20-50 % slower than the
other for seconds at a time. This script measures the two side by side in one process,
on the same learning runs (ridge gains, 64 runs, 40-trial runs as in
``bench_two_cores.py``), in rounds of a rotating order:

- ``single``: one run through ``digital_kernel.trial`` on one core (the reference);
- ``fixed``: the batch through a ``prange`` over the runs (the kernel before the queue;
  built here, it calls the same compiled ``trial`` per run);
- ``queue``: the batch through ``digital_kernel.trial_batch``.

It prints trials/s per round, the medians and the medians of the rounds' ratios.

    PYTHONPATH=. python experiments/bench_batch_queue.py --rounds 12 --seconds 3 \
        --json experiments/results/bench_batch_queue.json
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from functools import partial
from pathlib import Path

import numpy as np
from numba import njit, prange

from agents.study.jobstore import write_json_atomic
from ilc_gym.bench.timing import median_ratio, rotating_rounds
from ilc_gym.sim import digital_kernel
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.learning_run import LearningRun

GAINS = (3000.0, 80.0, 3000.0, 40.0)  # ilc_gym.bench.digital.RIDGE_GAINS
N_TRIALS = 40
CASES = ("single", "fixed", "queue")


@njit(cache=True, parallel=True)
def _fixed_split(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
    status,
):  # fmt: skip
    """trial_batch as it was before the queue: numba's fixed split of the runs."""
    for b in prange(gains.shape[0]):
        status[b] = digital_kernel.trial(
            pt[b], pe[b], traj, ctl, x0[b], offset[b], u[b], gains[b], bound, ext[b],
            noise[b], y[b], q_out[b], tau[b], u_next[b], stats[b],
        )  # fmt: skip


def _rate(case: str, n_runs: int, seconds: float) -> float:
    """Trials/s of ``case`` over ``seconds`` of 40-trial learning runs (u_0 = 0)."""
    run = LearningRun(DigitalSimulator(), 1 if case == "single" else n_runs, record=False)
    sim = run.sim
    gains = np.ascontiguousarray(np.repeat(np.array([GAINS]), run.n_runs, axis=0))
    batch = _fixed_split if case == "fixed" else digital_kernel.trial_batch

    def trial() -> None:
        if case == "single":
            run.trial(gains)  # LearningRun's one-run path: digital_kernel.trial
            return
        batch(
            run.pt, run.pe, sim.traj, sim.ctl, run.x0, run.offset, run.u, gains,
            sim.divergence_bound, run.ext, run.noise, run.y, run.q, run.tau, run.u_next,
            run.stats, run.status,
        )  # fmt: skip
        run.u, run.u_next = run.u_next, run.u  # as LearningRun.trial does

    trial()  # compiled (or loaded from numba's cache) before the clock starts
    done = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        run.reset()
        for _ in range(N_TRIALS):
            trial()
        done += run.n_runs * N_TRIALS
    return done / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``--rounds`` rounds of single / fixed / queue, medians and ratios."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--rounds", type=int, default=12, help="rounds of the three cases (default 12)")
    p.add_argument("--seconds", type=float, default=3.0, help="timed seconds per case (default 3)")
    p.add_argument("--batch", type=int, default=64, help="runs of the batched cases (default 64)")
    p.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.seconds <= 0 or args.batch < 2:
        p.error("--rounds must be >= 1, --seconds > 0 and --batch >= 2")
    for case in CASES:
        _rate(case, args.batch, 0.2)  # compile everything first
    rounds, med = rotating_rounds({case: partial(_rate, case, args.batch, args.seconds)
                                   for case in CASES}, args.rounds)  # fmt: skip
    queue_over_fixed = [r["queue"] / r["fixed"] for r in rounds]
    ratios = {
        "fixed_over_single": median_ratio(rounds, "fixed", "single"),
        "queue_over_single": median_ratio(rounds, "queue", "single"),
        "queue_over_fixed": statistics.median(queue_over_fixed),
        "queue_over_fixed_min": min(queue_over_fixed),
        "queue_over_fixed_max": max(queue_over_fixed),
    }
    print(f"median of {args.rounds}: single {med['single']:.0f}, fixed {med['fixed']:.0f}, "
          f"queue {med['queue']:.0f} trials/s; fixed/single {ratios['fixed_over_single']:.2f}, "
          f"queue/single {ratios['queue_over_single']:.2f}, queue/fixed "
          f"{ratios['queue_over_fixed']:.3f} (range {ratios['queue_over_fixed_min']:.3f}-"
          f"{ratios['queue_over_fixed_max']:.3f}; medians of the rounds' ratios)")  # fmt: skip
    if args.json is not None:
        keys = ("rounds", "seconds", "batch")
        out = {"config": {k: getattr(args, k) for k in keys}
               | {"cpus": os.cpu_count(), "gains": GAINS, "trials_per_run": N_TRIALS},
               "rounds": rounds, "median": med, "ratios": ratios}  # fmt: skip
        write_json_atomic(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
