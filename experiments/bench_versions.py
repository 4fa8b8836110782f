"""Warm kernel speed of two checkouts of ilc-gym, side by side in one run.

Each round starts one subprocess per checkout (``PYTHONPATH`` set to it), alternating
their order, and times in it, after compiling:

- ``digital_one``: one learning run of the digital task (``LearningRun``, 1 run);
- ``digital_batch``: 64 runs batched on all cores;
- ``continuous_one``: ``ILCSimulator.run`` at the paper's gains (1001-point grid);
- ``probe``: ``../shared/bench/probe_rk4.py``, the yardstick of the continuous kernel.

Each checkout keeps its own warm numba cache (``--cache-root``). The table gives the
medians over rounds of trials/s and the median over rounds of the per-round ratio
new/old (both measured in the same minute), so that drift of the machine cancels.

    python experiments/bench_versions.py --old /tmp/old-checkout --new . --rounds 7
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

_CHILD = r"""
import importlib.util, json, sys, time
import numpy as np
import ilc_gym
from ilc_gym import DigitalSimulator, ILCSimulator, LearningRun
probe_path, repeats = sys.argv[1], int(sys.argv[2])
N_TRIALS, BATCH = 40, 64
RIDGE = np.array([[3000.0, 80.0, 3000.0, 40.0]])  # bench_digital.RIDGE_GAINS
sim = DigitalSimulator()
one = LearningRun(sim, 1, record=False)
many = LearningRun(sim, BATCH, record=False)
many_g = np.ascontiguousarray(np.repeat(RIDGE, BATCH, axis=0))
cont = ILCSimulator()
def runs(run, g):
    run.reset()
    for _ in range(N_TRIALS):
        run.trial(g)
spec = importlib.util.spec_from_file_location("probe_rk4", probe_path)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)
n = cont.n_samples
U = np.zeros((n, 2)); Un = np.zeros((n, 2))
def probe_run():
    u, un = U.copy(), Un
    for _ in range(N_TRIALS):
        probe.trial(u, 1.0, 8.0, 2.0, 8.0, probe.P, probe.E, 0.01, un)
        u, un = un, u
fns = {
    "digital_one": (lambda: runs(one, RIDGE), N_TRIALS),
    "digital_batch": (lambda: runs(many, many_g), N_TRIALS * BATCH),
    "continuous_one": (lambda: cont.run((1.0, 8.0, 2.0, 8.0), N_TRIALS), N_TRIALS),
    "probe": (probe_run, N_TRIALS),
}
for f, _ in fns.values():
    f()
times = {k: [] for k in fns}
for _ in range(repeats):
    for k, (f, _) in fns.items():
        t0 = time.perf_counter(); f(); times[k].append(time.perf_counter() - t0)
print(json.dumps({k: fns[k][1] / sorted(v)[len(v) // 2] for k, v in times.items()}))
"""

DEFAULT_PROBE = str(Path(__file__).resolve().parents[2] / "shared" / "bench" / "probe_rk4.py")


def _one(tree: Path, cache: Path, probe: str, repeats: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, probe, str(repeats)],
        env=env, capture_output=True, text=True, check=False, cwd=tree,
    )  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(f"{tree}: {out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Command line of the side-by-side version benchmark."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old", type=Path, required=True, help="checkout of the old code")
    p.add_argument("--new", type=Path, default=Path("."), help="checkout of the new code")
    p.add_argument("--rounds", type=int, default=7, help="subprocess pairs (medians)")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats per subprocess")
    p.add_argument("--probe", default=DEFAULT_PROBE, help="path of probe_rk4.py")
    p.add_argument("--cache-root", type=Path, default=Path("/tmp/ilc-gym-bench-versions"))
    p.add_argument("--json", type=Path, default=None, help="write the result here")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.repeats < 1:
        p.error("--rounds/--repeats: must be >= 1")
    trees = {"old": args.old.resolve(), "new": args.new.resolve()}
    caches = {k: args.cache_root / k for k in trees}
    for c in caches.values():
        c.mkdir(parents=True, exist_ok=True)
    rounds: list[dict[str, dict[str, float]]] = []
    t0 = time.time()
    for r in range(args.rounds):
        order = ("old", "new") if r % 2 == 0 else ("new", "old")
        rec = {k: _one(trees[k], caches[k], args.probe, args.repeats) for k in order}
        rounds.append(rec)
        print(f"round {r + 1}: " + "  ".join(
            f"{k} {rec[k]['digital_one']:.0f}/{rec[k]['continuous_one']:.0f}" for k in trees
        ), file=sys.stderr, flush=True)  # fmt: skip
    keys = list(rounds[0]["old"])
    rows = {}
    for k in keys:
        old = statistics.median(x["old"][k] for x in rounds)
        new = statistics.median(x["new"][k] for x in rounds)
        ratio = statistics.median(x["new"][k] / x["old"][k] for x in rounds)
        rows[k] = {"old_trials_per_s": old, "new_trials_per_s": new, "new_over_old": ratio}
    probe_ratio = {
        v: statistics.median(x[v]["continuous_one"] / x[v]["probe"] for x in rounds) for v in trees
    }
    print("| case | old trials/s | new trials/s | new/old (median of rounds) |")
    print("|---|---:|---:|---:|")
    for k, r in rows.items():
        print(f"| {k} | {r['old_trials_per_s']:.0f} | {r['new_trials_per_s']:.0f} "
              f"| {r['new_over_old']:.3f} |")  # fmt: skip
    print(f"continuous_one / probe: old {probe_ratio['old']:.2f}, new {probe_ratio['new']:.2f}")
    if args.json is not None:
        doc = {
            "command": "python experiments/bench_versions.py " + " ".join(argv or sys.argv[1:]),
            "rounds": args.rounds, "repeats": args.repeats, "wall_time_s": time.time() - t0,
            "rows": rows, "continuous_over_probe": probe_ratio, "raw": rounds,
        }  # fmt: skip
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
