"""How much two cores of this machine give: the batched digital kernel against two processes.

The batched target of issue 9 (1,600 trials/s on both cores) is twice the single-run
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

    PYTHONPATH=. python experiments/bench_two_cores.py --rounds 5 --seconds 8 \
        --json experiments/results/bench_two_cores.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

GAINS = (3000.0, 80.0, 3000.0, 40.0)  # ilc_gym.bench_digital.RIDGE_GAINS
N_TRIALS = 40


def _worker(n_runs: int, seconds: float, start_at: float) -> float:
    """Trials/s of ``n_runs`` learning runs, timed for ``seconds`` from ``start_at``."""
    import numpy as np

    from ilc_gym.digital import DigitalSimulator
    from ilc_gym.learning_run import LearningRun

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


def _spawn(n_runs: int, seconds: float, start_at: float) -> subprocess.Popen:
    cmd = [sys.executable, __file__, "--worker", str(n_runs), "--seconds", str(seconds),
           "--start-at", repr(start_at)]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)


def _rates(n_procs: int, n_runs: int, seconds: float, lead: float) -> list[float]:
    """Trials/s of each of ``n_procs`` worker processes started together."""
    start_at = time.time() + lead  # time for every worker to import and warm up first
    procs = [_spawn(n_runs, seconds, start_at) for _ in range(n_procs)]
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
    p.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    p.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--start-at", type=float, default=0.0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        print(f"{_worker(args.worker, args.seconds, args.start_at):.3f}")
        return 0
    if args.rounds < 1 or args.seconds <= 0 or args.batch < 2 or args.lead < 0:
        p.error("--rounds must be >= 1, --seconds > 0, --batch >= 2 and --lead >= 0")
    cases = {
        "alone": lambda: _rates(1, 1, args.seconds, args.lead)[0],
        "pair": lambda: sum(_rates(2, 1, args.seconds, args.lead)),
        "batched": lambda: _rates(1, args.batch, args.seconds, args.lead)[0],
    }
    names = list(cases)
    rounds: list[dict[str, float]] = []
    for i in range(args.rounds):
        order = names[i % 3 :] + names[: i % 3]
        load0 = os.getloadavg()[0]
        r = {name: cases[name]() for name in order}
        r["load_before"] = load0
        rounds.append(r)
        print(f"round {i + 1}/{args.rounds} (load {load0:.2f}): alone {r['alone']:.0f}, pair "
              f"{r['pair']:.0f}, batched {r['batched']:.0f} trials/s", flush=True)  # fmt: skip
    med = {name: statistics.median(r[name] for r in rounds) for name in names}
    ratios = {
        "pair_over_alone": statistics.median(r["pair"] / r["alone"] for r in rounds),
        "batched_over_alone": statistics.median(r["batched"] / r["alone"] for r in rounds),
        "batched_over_pair": statistics.median(r["batched"] / r["pair"] for r in rounds),
    }
    print(f"median of {args.rounds}: alone {med['alone']:.0f}, pair {med['pair']:.0f}, "
          f"batched {med['batched']:.0f} trials/s; pair/alone {ratios['pair_over_alone']:.2f}, "
          f"batched/alone {ratios['batched_over_alone']:.2f}, "
          f"batched/pair {ratios['batched_over_pair']:.2f} (medians of the rounds' ratios)"
          )  # fmt: skip
    if args.json is not None:
        out = {"config": {k: getattr(args, k) for k in ("rounds", "seconds", "batch", "lead")}
               | {"cpus": os.cpu_count(), "gains": GAINS, "trials_per_run": N_TRIALS},
               "rounds": rounds, "median": med, "ratios": ratios}  # fmt: skip
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(out, indent=1) + "\n")
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
