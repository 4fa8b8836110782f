"""The continuous kernel of this checkout against an old checkout's, in one process.

0.2.0's continuous kernel takes about 11 minutes to compile, so this runs in a process
of the *old* checkout with its warm numba cache, and loads this checkout's kernel
modules under a private package name (``_ilc_new``, written to ``--work``). Both run
the same learning run (40 trials at the paper's gains, through ``run_single`` as
``ILCSimulator.run`` calls it) on the same inputs, interleaved, with the speed probe
``../shared/bench/probe_rk4.py`` beside them; the outputs are compared bit for bit.

    git worktree add --detach /tmp/old f04c696
    PYTHONPATH=/tmp/old NUMBA_CACHE_DIR=/tmp/old-cache \\
        python experiments/bench_continuous_vs_rev.py \\
        --json experiments/results/kernel_speed_continuous.json
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

NEW = Path(__file__).resolve().parents[1] / "ilc_gym" / "sim"
PROBE = Path(__file__).resolve().parents[2] / "shared" / "bench" / "probe_rk4.py"
N_TRIALS = 40
PAPER = np.array([1.0, 8.0, 2.0, 8.0])


def _load_new(work: Path) -> object:
    pkg = work / "_ilc_new"
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text("")
    for name in ("kernel", "kernel_parts", "compile_notice"):
        text = (NEW / f"{name}.py").read_text()
        text = text.replace(
            "from ilc_gym.sim import compile_notice", "from _ilc_new import compile_notice"
        )
        text = text.replace(
            "from ilc_gym.sim.kernel_parts import", "from _ilc_new.kernel_parts import"
        )
        path = pkg / f"{name}.py"
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
    sys.path.insert(0, str(work))
    return importlib.import_module("_ilc_new.kernel")


def main(argv: list[str] | None = None) -> int:
    """Command line of the side-by-side continuous-kernel benchmark."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=15, help="interleaved timed repeats")
    p.add_argument("--work", type=Path, default=Path.home() / ".cache" / "ilc-gym-bench" / "new")
    p.add_argument("--json", type=Path, default=None, help="write the result here")
    args = p.parse_args(argv)
    import ilc_gym  # the old checkout, from PYTHONPATH

    old = importlib.import_module("ilc_gym.kernel")
    new = _load_new(args.work)
    spec = importlib.util.spec_from_file_location("probe_rk4", PROBE)
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    sim = ilc_gym.ILCSimulator()

    def run(kernel: object) -> np.ndarray:
        e_out = np.zeros((N_TRIALS, 7))
        kernel.run_single(
            sim.pt, sim.pe, sim.traj, sim.h, sim.x0, sim.zero_feedforward(),
            np.tile(PAPER, (N_TRIALS, 1)), sim.current_operator, sim.divergence_bound,
            sim.ext, e_out, np.zeros((1, sim.n_samples, 4)),
        )  # fmt: skip
        return e_out

    same = bool(np.array_equal(run(old), run(new)))
    fns = {
        "old": lambda: run(old),
        "new": lambda: run(new),
        "probe": lambda: probe.run(1, 8, 2, 8, N_TRIALS - 1, sim.n_samples, 0.01),
    }
    for f in fns.values():
        f()
    t: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            t[k].append(time.perf_counter() - t0)
    rate = {k: N_TRIALS / statistics.median(v) for k, v in t.items()}

    def ratio(a: str, b: str) -> float:
        return statistics.median(x / y for x, y in zip(t[a], t[b], strict=True))

    doc = {
        "command": " ".join(["python experiments/bench_continuous_vs_rev.py", *sys.argv[1:]]),
        "old": str(Path(ilc_gym.__file__).parent.parent), "repeats": args.repeats,
        "trials_per_s": rate, "new_over_old": ratio("old", "new"),
        "old_over_probe": ratio("probe", "old"), "new_over_probe": ratio("probe", "new"),
        "bit_identical": same,
    }  # fmt: skip
    print(json.dumps(doc, indent=2))
    if args.json is not None:
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        tmp.replace(args.json)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
