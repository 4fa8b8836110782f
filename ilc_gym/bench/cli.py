"""``ilc-gym bench``: kernel throughput against a speed probe and the scipy reference.

Everything is measured in one run on one machine, as medians over repeats (these
machines are noisy). The fast candidates are interleaved, one call of each per
repeat, so that drift of the machine hits all of them alike; compilation happens
before timing starts. Rates are trials/s of wall time:

- ``probe``: the minimal scalar numba RK4 of the same trial in
  ``../shared/bench/probe_rk4.py`` (next to the repository; ``--probe`` gives another
  path, ``--probe ''`` skips it). It records e_l^max only and has no options, so it
  is the yardstick for the continuous kernel's overhead;
- ``run_ilc``: the one-call entry point, set-up included;
- ``ILCSimulator.run``: one learning run on one core;
- ``ILCSimulator.run_batch``: ``batch`` runs on all cores;
- the scipy ``solve_ivp`` reference, timed apart (seconds per trial).

``--digital`` adds the sampled-data task (:func:`ilc_gym.bench.digital.bench_digital`):
its kernel for one run and batched, its env and vector env, the continuous kernel on
the same sample grid (cost per sample against cost per grid step), and
``--reference-trials`` trials of its own scipy reference (about 4 s each);
``--kernel simd`` times its SIMD kernel instead of the default one.

``--compare-kernels`` adds the digital task's kernels side by side
(:func:`ilc_gym.bench.kernels.bench_kernels`): trials/s of each kernel on one core and
on all cores and of its vector env, at the batch sizes ``--sizes`` (16, 64, 256);
``--md`` writes that table. ``--no-simulator`` skips the continuous kernel's section.
The committed comparison is made by::

    ilc-gym bench --no-simulator --no-env --compare-kernels --repeats 5 \
        --json experiments/results/bench_kernels.json --md experiments/results/bench_kernels.md
"""

from __future__ import annotations

import json
import os
import platform
import sys
from dataclasses import asdict

from ilc_gym.bench.digital import bench_digital
from ilc_gym.bench.env import bench_env
from ilc_gym.bench.kernels import DEFAULT_SIZES, bench_kernels, kernels_table
from ilc_gym.bench.simulator import BenchConfig, bench_simulator
from ilc_gym.common.cli import Parser, UsageError, writable_file
from ilc_gym.common.folder import atomic_write_text, check_not_owned
from ilc_gym.sim.digital import KERNELS

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Command line: ``ilc-gym bench [--n-samples N] [--batch B] [--json FILE] [--no-env]``."""
    parser = Parser(prog="ilc-gym bench", description=__doc__)
    d = BenchConfig()
    parser.add_argument("--n-samples", type=int, default=d.n_samples, help="grid points")
    parser.add_argument("--n-trials", type=int, default=d.n_trials, help="trials per run")
    parser.add_argument("--batch", type=int, default=d.batch, help="runs per batched call")
    parser.add_argument("--repeats", type=int, default=d.repeats, help="timed repeats")
    parser.add_argument("--reference-trials", type=int, default=d.reference_trials,
                        help="trials timed on the scipy reference(s) (0: skip)")  # fmt: skip
    parser.add_argument("--friction", choices=("sign", "tanh"), default=d.friction,
                        help="Coulomb law of the continuous kernel's set-up")  # fmt: skip
    parser.add_argument("--probe", default=d.probe, help="probe_rk4.py path ('' to skip)")
    parser.add_argument("--no-env", action="store_true", help="skip the env-layer benchmark")
    parser.add_argument("--no-simulator", action="store_true",
                        help="skip the continuous kernel's section")  # fmt: skip
    parser.add_argument("--digital", action="store_true", help="also the sampled-data task")
    parser.add_argument("--kernel", choices=KERNELS, default="default",
                        help="the digital kernel of --digital's rows")  # fmt: skip
    parser.add_argument("--compare-kernels", action="store_true",
                        help="the digital kernels side by side at --sizes")  # fmt: skip
    parser.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES),
                        help="batch sizes of --compare-kernels")  # fmt: skip
    parser.add_argument("--md", default=None, help="write --compare-kernels' table here")
    parser.add_argument("--json", default=None, help="also write the numbers to this file")
    parser.add_argument("--overwrite", action="store_true",
                        help="allow --json in another command's results folder")  # fmt: skip
    ns = parser.parse_args(argv)
    for option, value, low in (("--n-samples", ns.n_samples, 11), ("--n-trials", ns.n_trials, 1),
                               ("--batch", ns.batch, 1), ("--repeats", ns.repeats, 1),
                               ("--reference-trials", ns.reference_trials, 0)):  # fmt: skip
        if value < low:
            raise UsageError(option, f"must be >= {low}, got {value}")
    if any(b < 1 for b in ns.sizes):
        raise UsageError("--sizes", f"must be >= 1, got {ns.sizes}")
    if ns.md is not None and not ns.compare_kernels:
        raise UsageError("--md", "needs --compare-kernels")
    for option, path in (("--json", ns.json), ("--md", ns.md)):
        if path is not None:
            writable_file(path, option)
            check_not_owned(path, option, "bench", overwrite=ns.overwrite, file=True)
    cfg = BenchConfig(
        n_samples=ns.n_samples, n_trials=ns.n_trials, batch=ns.batch, repeats=ns.repeats,
        reference_trials=ns.reference_trials, friction=ns.friction, probe=ns.probe,
    )  # fmt: skip
    out: dict[str, object] = {
        "config": asdict(cfg),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
    }
    if not ns.no_simulator:
        out["simulator"] = bench_simulator(cfg)
    if not ns.no_env:
        out["env"] = bench_env(n_samples=cfg.n_samples, repeats=cfg.repeats)
    if ns.digital:
        out["digital"] = bench_digital(
            repeats=cfg.repeats, n_trials=cfg.n_trials, batch=cfg.batch,
            reference_trials=cfg.reference_trials, kernel=ns.kernel,
        )  # fmt: skip
    for section in ("simulator", "env", "digital"):
        if section in out:
            print(f"== {section}")
            for key, val in out[section].items():  # type: ignore[union-attr]
                print(f"  {key:<36} {val:12.4g}" if isinstance(val, float) else f"  {key}: {val}")
    if ns.compare_kernels:
        res = bench_kernels(sizes=tuple(ns.sizes), n_trials=cfg.n_trials, repeats=cfg.repeats)
        out["kernels"] = res
        table = kernels_table(res)
        print(f"== kernels (medians of {cfg.repeats}; load average {res['load_avg_before']})")
        print(table)
        if ns.md:
            cmd = " ".join(["ilc-gym bench", *(argv if argv is not None else sys.argv[1:])])
            text = (
                f"{table}\n\nMade by `{cmd}` ({cfg.n_trials}-trial runs at the ridge gains, "
                f"medians of {cfg.repeats} interleaved repeats; {os.cpu_count()} CPUs, "
                f"{res['threads']} numba threads; load average before "
                f"{', '.join(f'{x:.2f}' for x in res['load_avg_before'])}).\n"
            )
            atomic_write_text(ns.md, text, option="--md")
            print(f"wrote {ns.md}")
    if ns.json:
        atomic_write_text(ns.json, json.dumps(out, indent=2), option="--json")
        print(f"wrote {ns.json}")
    return 0
