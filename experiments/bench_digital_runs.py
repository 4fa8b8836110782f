"""Repeat ``ilc-gym bench --digital`` several times and report the medians across runs.

One run of :func:`ilc_gym.bench.digital.bench_digital` already takes medians over
interleaved repeats; on a shared VM the run-to-run spread is still about +-15 %, so a
target is judged on the median of several runs. Each run also records the load
average and the share of CPU time the hypervisor stole from this VM while it ran
(``/proc/stat``), so that a slow run can be told from a slow kernel.

    PYTHONPATH=. python experiments/bench_digital_runs.py --runs 5 --repeats 11 \
        --json experiments/results/bench_digital_runs/series_1.json

``--pool`` runs nothing: it reads series written by ``--json`` (of the same code) and
reports each series' medians and the median over all their runs pooled, with how many
runs meet each target:

    python experiments/bench_digital_runs.py --pool \
        experiments/results/bench_digital_runs/series_*.json \
        --json experiments/results/bench_digital_runs/pooled.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import time
from pathlib import Path

from agents.study.jobstore import write_json_atomic

KEYS = (
    "digital_one_trials_per_s",
    "digital_batch_trials_per_s",
    "digital_one_recorded_trials_per_s",
    "digital_batch_recorded_trials_per_s",
    "env_overhead",
    "vec_env_overhead",
    "env_steps_per_s",
    "vec_env_steps_per_s",
)


#: the speed targets: (key, bound, True if the value must be at least the bound)
TARGETS = (
    ("digital_one_trials_per_s", 800.0, True),
    ("digital_batch_trials_per_s", 1600.0, True),
    ("env_overhead", 0.15, False),
    ("vec_env_overhead", 0.15, False),
)


def pool(paths: list[Path]) -> dict:
    """Each series' medians and the medians over all their runs pooled, per target.

    Returns ``{"series": [{"path", "runs", key: median}], "pooled": {key: {"median",
    "runs", "meeting"}}}``, where ``meeting`` counts the runs that meet the target.
    """
    series, runs = [], []
    for path in paths:
        data = json.loads(Path(path).read_text())
        rs = data["runs"]
        if not rs:
            raise ValueError(f"--pool: {path} holds no runs")
        runs.extend(rs)
        medians = {k: statistics.median(r[k] for r in rs) for k, _, _ in TARGETS}
        series.append({"path": str(path), "runs": len(rs), **medians})
    pooled = {}
    for key, bound, at_least in TARGETS:
        vals = [r[key] for r in runs]
        meeting = sum((v >= bound) if at_least else (v <= bound) for v in vals)
        pooled[key] = {"median": statistics.median(vals), "runs": len(vals), "meeting": meeting}
    return {"series": series, "pooled": pooled}


def _print_pool(out: dict) -> None:
    for s in out["series"]:
        print(f"{s['path']}: {s['runs']} runs, medians one "
              f"{s['digital_one_trials_per_s']:.0f}, batched "
              f"{s['digital_batch_trials_per_s']:.0f} trials/s, env overhead "
              f"{100 * s['env_overhead']:.1f} %, vec env "
              f"{100 * s['vec_env_overhead']:.1f} %")  # fmt: skip
    for key, bound, at_least in TARGETS:
        p = out["pooled"][key]
        scale, unit = (100.0, " %") if "overhead" in key else (1.0, "")
        print(f"pooled {key}: median {scale * p['median']:.1f}{unit} over {p['runs']} runs; "
              f"{p['meeting']} of {p['runs']} {'>=' if at_least else '<='} "
              f"{scale * bound:g}{unit}")  # fmt: skip


def _commit() -> str | None:
    """The checkout's git commit (None outside a git checkout): series of the same code
    can be pooled, series of different code cannot."""
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=here, timeout=10, check=False)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _cpu_times() -> tuple[int, int]:
    """(total, steal) jiffies of all CPUs from /proc/stat ((0, 0) where it is missing)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return 0, 0
    vals = [int(x) for x in fields]
    return sum(vals), (vals[7] if len(vals) > 7 else 0)


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``--runs`` runs of the digital bench, each run's numbers and medians."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--runs", type=int, default=5, help="bench runs (default 5)")
    p.add_argument("--repeats", type=int, default=11, help="timed repeats per run (default 11)")
    p.add_argument("--pause", type=float, default=5.0, help="seconds between runs (default 5)")
    p.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    p.add_argument("--pool", type=Path, nargs="+", default=None, metavar="JSON",
                   help="run nothing: pool series written by --json and report them")  # fmt: skip
    args = p.parse_args(argv)
    if args.pool is not None:
        try:
            out = pool(args.pool)
        except (OSError, ValueError, KeyError) as exc:
            p.error(f"--pool: {exc}")
        _print_pool(out)
        if args.json is not None:
            write_json_atomic(args.json, out)
        return 0
    if args.runs < 1 or args.repeats < 1:
        p.error("--runs and --repeats must be >= 1")
    from ilc_gym.bench.digital import bench_digital

    runs = []
    for i in range(args.runs):
        if i:
            time.sleep(args.pause)
        load0, (tot0, st0) = os.getloadavg()[0], _cpu_times()
        t0 = time.time()
        r = bench_digital(repeats=args.repeats)
        tot1, st1 = _cpu_times()
        steal = (st1 - st0) / (tot1 - tot0) if tot1 > tot0 else float("nan")
        run = {**{k: r[k] for k in KEYS}, "seconds": time.time() - t0,
               "load_before": load0, "steal_share": steal}  # fmt: skip
        runs.append(run)
        print(f"run {i + 1}/{args.runs}: one {run['digital_one_trials_per_s']:.0f}, batched "
              f"{run['digital_batch_trials_per_s']:.0f} trials/s, env overhead "
              f"{100 * run['env_overhead']:.1f} %, vec env {100 * run['vec_env_overhead']:.1f} %"
              f" (load {load0:.2f}, steal {100 * steal:.0f} %)", flush=True)  # fmt: skip
    med = {k: statistics.median(r[k] for r in runs) for k in KEYS}
    print(f"median of {args.runs}: one {med['digital_one_trials_per_s']:.0f}, batched "
          f"{med['digital_batch_trials_per_s']:.0f} trials/s, env overhead "
          f"{100 * med['env_overhead']:.1f} %, "
          f"vec env {100 * med['vec_env_overhead']:.1f} %")  # fmt: skip
    if args.json is not None:
        out = {"config": {"runs": args.runs, "repeats": args.repeats, "cpus": os.cpu_count(),
                          "commit": _commit()},
               "runs": runs, "median": med}  # fmt: skip
        write_json_atomic(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
