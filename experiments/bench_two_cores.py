"""How much two cores of this machine give: the batched digital kernel against two processes.

The batched target (1,600 trials/s on both cores) is twice the single-run
target (800). Whether a machine can give twice one core's rate is a property of the
machine, not of the kernel: two vCPUs of a shared VM may share a physical core's
resources, a power budget or a turbo frequency. This script measures it with the same
trial: in each round, in a rotating order,

- ``alone``: one process runs one learning run (ridge gains, 40-trial runs) for
  ``--seconds`` on one core while the other core idles;
- ``pair``: two such processes run at the same time (a start time agreed in advance),
  and their rates are added: the most two independent single runs can get;
- ``batched``: one process runs 64 learning runs through ``trial_batch`` on both cores.

It prints the medians over the rounds and the ratios ``pair / alone`` (the machine's
two-core scaling for this work) and ``batched / alone`` (the kernel's).

``--work compute`` and ``--work stream`` run the same three cases on a control loop
instead of the trial (items/s instead of trials/s): per item, 6,284 steps of a
sin/cos/tanh recursion, and for ``stream`` also a read of a shared (6284, 6) array and a
write of a per-item (6284, 2) array, about the trial's memory traffic per sample.

    PYTHONPATH=. python experiments/bench_two_cores.py --rounds 5 --seconds 8 \
        --json experiments/results/bench_two_cores.json
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from agents.study.jobstore import write_json_atomic
from ilc_gym.bench.timing import median_ratio, rotating_rounds

GAINS = (3000.0, 80.0, 3000.0, 40.0)  # ilc_gym.bench.digital.RIDGE_GAINS
N_TRIALS = 40
N_STEPS = 6284  # the digital trial's samples
WORKS = ("trial", "compute", "stream")


def _control_loops():
    """The control loops of ``--work compute``/``stream``: (one item, a prange batch)."""
    import math

    from numba import njit, prange

    @njit(cache=True)
    def item(x0, traj, out, stream):
        x = x0
        for i in range(N_STEPS):
            x = math.sin(x) * 0.5 + math.cos(x * 1.3) + 1e-3 * math.tanh(x * 7.0)
            if stream:
                x += traj[i, 0] * 1e-9
                out[i, 0] = x
                out[i, 1] = 2.0 * x
        return x

    @njit(cache=True, parallel=True)
    def batch(res, traj, outs, stream):
        for b in prange(res.shape[0]):
            res[b] = item(0.1 + b, traj, outs[b], stream)

    return item, batch


def _control_worker(work: str, n_items: int, seconds: float, start_at: float) -> float:
    """Items/s of the control loop, ``n_items`` per call (1: serial; more: prange)."""
    import numpy as np

    item, batch = _control_loops()
    stream = work == "stream"
    traj = np.random.default_rng(0).random((N_STEPS, 6))
    outs = np.zeros((n_items, N_STEPS, 2))
    res = np.zeros(n_items)
    item(0.1, traj, outs[0], stream)
    batch(res, traj, outs, stream)
    time.sleep(max(0.0, start_at - time.time()))
    done = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(N_TRIALS):
            if n_items == 1:
                item(0.1, traj, outs[0], stream)
            else:
                batch(res, traj, outs, stream)
        done += n_items * N_TRIALS
    return done / (time.perf_counter() - t0)


def _worker(n_runs: int, seconds: float, start_at: float, work: str = "trial") -> float:
    """Trials/s of ``n_runs`` learning runs, timed for ``seconds`` from ``start_at``."""
    import numpy as np

    if work != "trial":
        return _control_worker(work, n_runs, seconds, start_at)
    from ilc_gym.sim.digital import DigitalSimulator
    from ilc_gym.sim.learning_run import LearningRun

    run = LearningRun(DigitalSimulator(), n_runs, record=False)  # as the envs run it
    gains = np.ascontiguousarray(np.repeat(np.array([GAINS]), n_runs, axis=0))
    run.trial(gains)  # compiled (or loaded from numba's cache) before the clock starts
    time.sleep(max(0.0, start_at - time.time()))
    done = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        run.reset()
        for _ in range(N_TRIALS):
            run.trial(gains)
        done += n_runs * N_TRIALS
    return done / (time.perf_counter() - t0)


def _spawn(n_runs: int, seconds: float, start_at: float, work: str) -> subprocess.Popen:
    cmd = [sys.executable, __file__, "--worker", str(n_runs), "--seconds", str(seconds),
           "--start-at", repr(start_at), "--work", work]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)


def _rates(n_procs: int, n_runs: int, seconds: float, lead: float, work: str) -> list[float]:
    """Trials/s of each of ``n_procs`` worker processes started together."""
    start_at = time.time() + lead  # time for every worker to import and warm up first
    procs = [_spawn(n_runs, seconds, start_at, work) for _ in range(n_procs)]
    out = []
    for p in procs:
        stdout, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"a worker failed (exit {p.returncode})")
        out.append(float(stdout.strip()))
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``--rounds`` rounds of alone / pair / batched, medians and ratios."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--rounds", type=int, default=5, help="rounds of the three cases (default 5)")
    p.add_argument("--seconds", type=float, default=8.0, help="timed seconds per case (default 8)")
    p.add_argument("--batch", type=int, default=64, help="runs of the batched case (default 64)")
    p.add_argument(
        "--lead",
        type=float,
        default=6.0,
        help="seconds allowed for the workers to start before timing (default 6)",
    )
    p.add_argument("--work", choices=WORKS, default="trial",
                   help="the digital trial (default) or a control loop (see above)")  # fmt: skip
    p.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    p.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--start-at", type=float, default=0.0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        print(f"{_worker(args.worker, args.seconds, args.start_at, args.work):.3f}")
        return 0
    if args.rounds < 1 or args.seconds <= 0 or args.batch < 2 or args.lead < 0:
        p.error("--rounds must be >= 1, --seconds > 0, --batch >= 2 and --lead >= 0")
    cases = {
        "alone": lambda: _rates(1, 1, args.seconds, args.lead, args.work)[0],
        "pair": lambda: sum(_rates(2, 1, args.seconds, args.lead, args.work)),
        "batched": lambda: _rates(1, args.batch, args.seconds, args.lead, args.work)[0],
    }
    unit = "trials" if args.work == "trial" else "items"
    rounds, med = rotating_rounds(cases, args.rounds, unit)
    ratios = {
        "pair_over_alone": median_ratio(rounds, "pair", "alone"),
        "batched_over_alone": median_ratio(rounds, "batched", "alone"),
        "batched_over_pair": median_ratio(rounds, "batched", "pair"),
    }
    print(f"median of {args.rounds}: alone {med['alone']:.0f}, pair {med['pair']:.0f}, "
          f"batched {med['batched']:.0f} {unit}/s; pair/alone {ratios['pair_over_alone']:.2f}, "
          f"batched/alone {ratios['batched_over_alone']:.2f}, "
          f"batched/pair {ratios['batched_over_pair']:.2f} (medians of the rounds' ratios)"
          )  # fmt: skip
    if args.json is not None:
        keys = ("rounds", "seconds", "batch", "lead", "work")
        out = {"config": {k: getattr(args, k) for k in keys}
               | {"cpus": os.cpu_count(), "gains": GAINS, "trials_per_run": N_TRIALS},
               "rounds": rounds, "median": med, "ratios": ratios}  # fmt: skip
        write_json_atomic(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
