"""The digital kernel of this checkout against the one of a git revision, in one process.

The kernel modules of ``--rev`` (default ``f04c696``, the last commit of 0.2.0's kernels)
are extracted with ``git show`` into a private package beside this process's
``ilc_gym``, so that both kernels run in the same process on the same inputs,
interleaved, repeat by repeat: machine drift hits both alike. The old digital kernel
compiles once into ``--cache``.

Timed per repeat: one learning run of 40 trials at the digital task's ridge gains on
one core, through each kernel's ``trial`` exactly as ``LearningRun`` calls it. Every
output of every trial (stats, u_{l+1}) is compared bit for bit between the two.
The continuous kernel is compared by ``experiments/bench_continuous_vs_rev.py`` (0.2.0's
continuous kernel compiles for about 11 minutes, so that one runs in an old checkout).

    python experiments/bench_kernel_vs_rev.py --repeats 15 \
        --json experiments/results/kernel_speed.json
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

import ilc_gym
from ilc_gym import DigitalSimulator, LearningRun
from ilc_gym.bench.timing import interleaved_times, median_ratio

ROOT = Path(__file__).resolve().parents[1]
#: kernel modules of the old layout and what their imports are rewritten to
OLD_FILES = {"ilc_gym/kernel.py": "kernel.py", "ilc_gym/digital_kernel.py": "digital_kernel.py"}
RIDGE = np.array([3000.0, 80.0, 3000.0, 40.0])  # the digital task's ridge gains
N_TRIALS = 40


def load_rev_kernels(rev: str, cache: Path) -> object:
    """The digital kernel module of ``rev``, imported as package ``_ilc_rev_kernels``."""
    pkg = cache / "_ilc_rev_kernels"
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text("")
    for src, dst in OLD_FILES.items():
        text = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:{src}"],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        text = text.replace("from ilc_gym.kernel import", "from _ilc_rev_kernels.kernel import")
        path = pkg / dst
        if not path.exists() or path.read_text() != text:  # keep the mtime: the cache holds
            path.write_text(text)
    sys.path.insert(0, str(cache))
    return importlib.import_module("_ilc_rev_kernels.digital_kernel")


def _digital_new_kernel() -> object:
    run = LearningRun(DigitalSimulator(), 1, record=False)
    for name in ("ilc_gym.sim.digital_kernel", "ilc_gym.digital_kernel"):
        try:
            return run, importlib.import_module(name)
        except ModuleNotFoundError:
            continue
    raise ModuleNotFoundError("ilc_gym's digital kernel")


def digital_run(trial, run, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """40 trials through ``trial`` as LearningRun._trial_one calls it; (stats, u) of each."""
    sim = run.sim
    u, u_next = u0.copy(), np.zeros_like(u0)
    stats = np.zeros((N_TRIALS, run.stats.shape[1]))
    us = np.zeros((N_TRIALS, *u0.shape))
    for ell in range(N_TRIALS):
        trial(
            run.pt[0], run.pe[0], sim.traj, sim.ctl, run.x0[0], run.offset[0], u, RIDGE,
            sim.divergence_bound, run.ext[0], run.noise[0], run.y[0], run.q[0], run.tau[0],
            u_next, stats[ell],
        )  # fmt: skip
        u, u_next = u_next, u
        us[ell] = u
    return stats, us


def main(argv: list[str] | None = None) -> int:
    """Command line of the side-by-side kernel benchmark."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rev", default="f04c696", help="git revision of the old kernels")
    p.add_argument("--repeats", type=int, default=15, help="interleaved timed repeats")
    p.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "ilc-gym-bench")
    p.add_argument("--json", type=Path, default=None, help="write the result here")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats: must be >= 1")
    old = load_rev_kernels(args.rev, args.cache / args.rev)
    run, new = _digital_new_kernel()
    u0 = np.zeros_like(run.u[0])
    s_old, u_old = digital_run(old.trial, run, u0)  # compiles
    s_new, u_new = digital_run(new.trial, run, u0)
    same_bits = bool(np.array_equal(s_old, s_new) and np.array_equal(u_old, u_new))
    fns = {
        "digital_old": lambda: digital_run(old.trial, run, u0),
        "digital_new": lambda: digital_run(new.trial, run, u0),
    }
    rounds = interleaved_times(fns, args.repeats)
    rate = {k: N_TRIALS / statistics.median(r[k] for r in rounds) for k in fns}
    ratio_new_old = median_ratio(rounds, "digital_old", "digital_new")  # time old / time new
    print(f"digital kernel, one run: {args.rev} {rate['digital_old']:.0f} trials/s, "
          f"this checkout {rate['digital_new']:.0f} trials/s; new/old {ratio_new_old:.3f} "
          f"(median of per-repeat ratios); bit-identical: {same_bits}")  # fmt: skip
    if args.json is not None:
        doc = {
            "command": " ".join(["python experiments/bench_kernel_vs_rev.py", *sys.argv[1:]]),
            "rev": args.rev, "version": ilc_gym.__version__, "repeats": args.repeats,
            "trials_per_s": rate, "digital_new_over_old": ratio_new_old,
            "digital_bit_identical": same_bits,
        }  # fmt: skip
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        tmp.replace(args.json)
    return 0 if same_bits else 1


if __name__ == "__main__":
    raise SystemExit(main())
