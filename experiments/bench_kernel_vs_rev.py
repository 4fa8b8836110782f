"""The digital kernel of this checkout against the one of a git revision, in one process.

The kernel modules of ``--rev`` (default ``f04c696``, the last commit of 0.2.0's kernels)
are extracted with ``git show`` into a private package beside this process's
``ilc_gym``, so that both kernels run in the same process on the same inputs,
interleaved, repeat by repeat: machine drift hits both alike. The old kernels compile
once into ``--cache`` (0.2.0's continuous kernel takes about 11 minutes to compile).

Timed per repeat: one learning run of 40 trials at the digital task's ridge gains on
one core, through each kernel's ``trial`` exactly as ``LearningRun`` calls it. Every
output of every trial (stats, u_{l+1}) is compared bit for bit between the two.
The same for the continuous kernel (a learning run of 40 trials at the paper's gains
through each ``run_single``), both against the speed probe
``../shared/bench/probe_rk4.py`` in the same loop.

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
import time
from pathlib import Path

import numpy as np

import ilc_gym
from ilc_gym import DigitalSimulator, ILCSimulator, LearningRun

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT.parent / "shared" / "bench" / "probe_rk4.py"
#: kernel modules of the old layout and what their imports are rewritten to
OLD_FILES = {"ilc_gym/kernel.py": "kernel.py", "ilc_gym/digital_kernel.py": "digital_kernel.py"}
RIDGE = np.array([3000.0, 80.0, 3000.0, 40.0])  # the digital task's ridge gains
PAPER = np.array([1.0, 8.0, 2.0, 8.0])  # the paper's gains, on the continuous task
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
    old_cont = importlib.import_module("_ilc_rev_kernels.kernel")
    run, new = _digital_new_kernel()
    new_cont = importlib.import_module(new.__name__.replace("digital_kernel", "kernel"))
    u0 = np.zeros_like(run.u[0])
    s_old, u_old = digital_run(old.trial, run, u0)  # compiles
    s_new, u_new = digital_run(new.trial, run, u0)
    same_bits = bool(np.array_equal(s_old, s_new) and np.array_equal(u_old, u_new))
    spec = importlib.util.spec_from_file_location("probe_rk4", PROBE)
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    cont = ILCSimulator()

    def cont_run(kernel: object) -> np.ndarray:  # ILCSimulator.run's call of run_single
        e_out = np.zeros((N_TRIALS, 7))
        kernel.run_single(
            cont.pt, cont.pe, cont.traj, cont.h, cont.x0, cont.zero_feedforward(),
            np.tile(PAPER, (N_TRIALS, 1)), cont.current_operator, cont.divergence_bound,
            cont.ext, e_out, np.zeros((1, cont.n_samples, 4)),
        )  # fmt: skip
        return e_out

    same_bits = same_bits and bool(np.array_equal(cont_run(old_cont), cont_run(new_cont)))

    def probe_run() -> None:  # as ilc-gym bench runs it (tanh friction, eps 0.01 rad/s)
        probe.run(1.0, 8.0, 2.0, 8.0, N_TRIALS - 1, cont.n_samples, 0.01)

    fns = {
        "digital_old": lambda: digital_run(old.trial, run, u0),
        "digital_new": lambda: digital_run(new.trial, run, u0),
        "continuous_old": lambda: cont_run(old_cont),
        "continuous_new": lambda: cont_run(new_cont),
        "probe": probe_run,
    }
    for f in fns.values():
        f()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    rate = {k: N_TRIALS / statistics.median(v) for k, v in times.items()}
    ratio_new_old = statistics.median(
        o / n for o, n in zip(times["digital_old"], times["digital_new"], strict=True)
    )
    ratio_probe = {
        v: statistics.median(
            p_ / c for p_, c in zip(times["probe"], times[f"continuous_{v}"], strict=True)
        )
        for v in ("old", "new")
    }
    ratio_cont = statistics.median(
        o / n for o, n in zip(times["continuous_old"], times["continuous_new"], strict=True)
    )
    print(f"digital kernel, one run: {args.rev} {rate['digital_old']:.0f} trials/s, "
          f"this checkout {rate['digital_new']:.0f} trials/s; new/old {ratio_new_old:.3f} "
          f"(median of per-repeat ratios); bit-identical: {same_bits}")  # fmt: skip
    print(f"continuous kernel, one run: {args.rev} {rate['continuous_old']:.0f} trials/s "
          f"({ratio_probe['old']:.2f}x the probe), this checkout {rate['continuous_new']:.0f} "
          f"({ratio_probe['new']:.2f}x); new/old {ratio_cont:.3f}")  # fmt: skip
    if args.json is not None:
        doc = {
            "command": " ".join(["python experiments/bench_kernel_vs_rev.py", *sys.argv[1:]]),
            "rev": args.rev, "version": ilc_gym.__version__, "repeats": args.repeats,
            "trials_per_s": rate, "digital_new_over_old": ratio_new_old,
            "continuous_over_probe": ratio_probe, "continuous_new_over_old": ratio_cont,
            "bit_identical": same_bits,
        }  # fmt: skip
        md = (
            f"| one learning run, one core | {args.rev} | this version | this / {args.rev} |\n"
            "|---|---:|---:|---:|\n"
            f"| digital kernel [trials/s] | {rate['digital_old']:.0f} "
            f"| {rate['digital_new']:.0f} | {ratio_new_old:.3f} |\n"
            f"| continuous kernel [trials/s] | {rate['continuous_old']:.0f} "
            f"| {rate['continuous_new']:.0f} | {ratio_cont:.3f} |\n"
            f"| continuous kernel over the probe ({rate['probe']:.0f} trials/s) "
            f"| {ratio_probe['old']:.2f}x | {ratio_probe['new']:.2f}x | |\n\n"
            f"Every output of 40 digital and 40 continuous trials bit-identical: "
            f"{'yes' if same_bits else 'NO'}. "
            f"Medians of {args.repeats} interleaved repeats in one process (the ratio: the "
            f"median of the per-repeat ratios); made by `{doc['command']}`.\n"
        )
        for path, text in (
            (args.json, json.dumps(doc, indent=2) + "\n"),
            (args.json.with_suffix(".md"), md),
        ):
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(text)
            tmp.replace(path)
    return 0 if same_bits else 1


if __name__ == "__main__":
    raise SystemExit(main())
