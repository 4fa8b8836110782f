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
``--reference-trials`` trials of its own scipy reference (about 4 s each).
"""

from __future__ import annotations

import json
import os
import platform
from dataclasses import asdict

from ilc_gym.bench.digital import bench_digital
from ilc_gym.bench.env import bench_env
from ilc_gym.bench.simulator import BenchConfig, bench_simulator
from ilc_gym.common.cli import Parser, UsageError, writable_file
from ilc_gym.common.folder import atomic_write_text, check_not_owned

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
    parser.add_argument("--digital", action="store_true", help="also the sampled-data task")
    parser.add_argument("--json", default=None, help="also write the numbers to this file")
    parser.add_argument("--overwrite", action="store_true",
                        help="allow --json in another command's results folder")  # fmt: skip
    ns = parser.parse_args(argv)
    for option, value, low in (("--n-samples", ns.n_samples, 11), ("--n-trials", ns.n_trials, 1),
                               ("--batch", ns.batch, 1), ("--repeats", ns.repeats, 1),
                               ("--reference-trials", ns.reference_trials, 0)):  # fmt: skip
        if value < low:
            raise UsageError(option, f"must be >= {low}, got {value}")
    if ns.json is not None:
        writable_file(ns.json, "--json")
        check_not_owned(ns.json, "--json", "bench", overwrite=ns.overwrite, file=True)
    cfg = BenchConfig(
        n_samples=ns.n_samples, n_trials=ns.n_trials, batch=ns.batch, repeats=ns.repeats,
        reference_trials=ns.reference_trials, friction=ns.friction, probe=ns.probe,
    )  # fmt: skip
    out: dict[str, object] = {
        "config": asdict(cfg),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
    }
    out["simulator"] = bench_simulator(cfg)
    if not ns.no_env:
        out["env"] = bench_env(n_samples=cfg.n_samples, repeats=cfg.repeats)
    if ns.digital:
        out["digital"] = bench_digital(
            repeats=cfg.repeats, n_trials=cfg.n_trials, batch=cfg.batch,
            reference_trials=cfg.reference_trials,
        )  # fmt: skip
    for section in ("simulator", "env", "digital"):
        if section in out:
            print(f"== {section}")
            for key, val in out[section].items():  # type: ignore[union-attr]
                print(f"  {key:<36} {val:12.4g}" if isinstance(val, float) else f"  {key}: {val}")
    if ns.json:
        atomic_write_text(ns.json, json.dumps(out, indent=2), option="--json")
        print(f"wrote {ns.json}")
    return 0
