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

import importlib.util
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from ilc_gym.common.cli import Parser, UsageError, writable_file
from ilc_gym.common.gains import PAPER_GAINS
from ilc_gym.sim.simulator import DEFAULT_FRICTION_EPS, DEFAULT_N_SAMPLES, ILCSimulator, run_ilc

__all__ = [
    "DEFAULT_PROBE",
    "BenchConfig",
    "bench_simulator",
    "load_probe",
    "main",
    "median_ratio",
    "rotating_rounds",
]

#: The speed probe of issue 9, in the shared folder next to the repository.
DEFAULT_PROBE = str(Path(__file__).resolve().parents[3] / "shared" / "bench" / "probe_rk4.py")


@dataclass
class BenchConfig:
    """Benchmark settings."""

    n_samples: int = DEFAULT_N_SAMPLES
    """time-grid points per trial"""
    n_trials: int = 40
    """trials per learning run"""
    batch: int = 64
    """independent runs in one batched call"""
    repeats: int = 11
    """timed repeats; the median is reported"""
    reference_trials: int = 3
    """trials timed on the scipy reference (about 1 s each)"""
    friction: str = "tanh"
    """friction model"""
    probe: str = DEFAULT_PROBE
    """path of the speed probe ``probe_rk4.py``; empty: skip it"""


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _interleaved_medians(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median seconds per call of each candidate, one call of each per repeat."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for key, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[key].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def rotating_rounds(
    cases: dict[str, Callable[[], float]], n_rounds: int, unit: str = "trials"
) -> tuple[list[dict[str, float]], dict[str, float]]:
    """Rates of every case once per round, the order rotated by one each round.

    Each case returns a rate (``unit``/s). Each round also records the load average
    before it (``load_before``) and prints one line. Returns the rounds and the median
    rate of each case over them.
    """
    names = list(cases)
    rounds: list[dict[str, float]] = []
    for i in range(n_rounds):
        k = i % len(names)
        load0 = os.getloadavg()[0]
        r = {name: cases[name]() for name in names[k:] + names[:k]}
        r["load_before"] = load0
        rounds.append(r)
        rates = ", ".join(f"{name} {r[name]:.0f}" for name in names)
        print(f"round {i + 1}/{n_rounds} (load {load0:.2f}): {rates} {unit}/s", flush=True)
    return rounds, {name: statistics.median(r[name] for r in rounds) for name in names}


def median_ratio(rounds: list[dict[str, float]], num: str, den: str) -> float:
    """The median over the rounds of each round's ``num / den``."""
    return statistics.median(r[num] / r[den] for r in rounds)


def load_probe(path: str) -> ModuleType | None:
    """The probe module at ``path``, or None (with a message) if there is none."""
    if not path:
        print("# probe: skipped (--probe '')")
        return None
    if not Path(path).is_file():
        print(f"# probe: {path} not found, its row is skipped")
        return None
    spec = importlib.util.spec_from_file_location("ilc_gym_bench_probe_rk4", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench_simulator(cfg: BenchConfig) -> dict[str, float]:
    """Trials/s of the probe, ``run_ilc``, one run and a batch, the reference, and ratios."""
    from ilc_gym.sim.reference import reference_trial

    sim = ILCSimulator(n_samples=cfg.n_samples, friction=cfg.friction)
    gains = np.array(PAPER_GAINS)
    batch_gains = np.tile(gains, (cfg.batch, 1)) * np.linspace(0.5, 1.5, cfg.batch)[:, None]
    nt = cfg.n_trials
    fns: dict[str, Callable[[], object]] = {}
    probe = load_probe(cfg.probe)
    out: dict[str, float] = {}
    if probe is not None:
        # the probe's own friction switch: tanh(x / eps) for eps > 0, sign(x) for eps = 0
        eps = DEFAULT_FRICTION_EPS if cfg.friction == "tanh" else 0.0
        kp, kv, lp, lv = (float(g) for g in gains)
        fns["probe"] = lambda: probe.run(kp, kv, lp, lv, nt - 1, cfg.n_samples, eps)
        e_probe = np.asarray(fns["probe"]())  # compile; and check it computes the same trial
        e_kernel = sim.run(gains, nt).e_max
        out["probe_max_rel_diff_e_max"] = float(np.max(np.abs(e_probe / e_kernel - 1.0)))
    fns["run_ilc"] = lambda: run_ilc(gains, nt, n_samples=cfg.n_samples, friction=cfg.friction)
    fns["single"] = lambda: sim.run(gains, nt)
    fns["batched"] = lambda: sim.run_batch(batch_gains, nt)
    sim.run(gains, 2)  # compile
    sim.run_batch(batch_gains[:2], 2)
    med = _interleaved_medians(fns, cfg.repeats)
    single = nt / med["single"]
    batched = cfg.batch * nt / med["batched"]
    out |= {
        "kernel_single_trials_per_s": single,
        "kernel_batched_trials_per_s": batched,
        "run_ilc_trials_per_s": nt / med["run_ilc"],
    }
    if cfg.reference_trials > 0:  # --reference-trials 0 skips the reference's rows
        u = sim.zero_feedforward()
        t_ref = _median_time(lambda: reference_trial(sim, u, u, gains), cfg.reference_trials)
        ref = 1.0 / t_ref
        out |= {
            "reference_trials_per_s": ref,
            "single_over_reference": single / ref,
            "batched_over_reference": batched / ref,
        }
    out |= {
        "batched_over_single": batched / single,
        "kernel_trial_us": 1e6 / single,
        "kernel_grid_step_ns": 1e9 / (single * (cfg.n_samples - 1)),
    }
    if probe is not None:
        p = nt / med["probe"]
        out |= {
            "probe_trials_per_s": p,
            "run_ilc_over_probe": out["run_ilc_trials_per_s"] / p,
            "single_over_probe": single / p,
            "batched_over_probe": batched / p,
        }
    return out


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
    ns = parser.parse_args(argv)
    for option, value, low in (("--n-samples", ns.n_samples, 11), ("--n-trials", ns.n_trials, 1),
                               ("--batch", ns.batch, 1), ("--repeats", ns.repeats, 1),
                               ("--reference-trials", ns.reference_trials, 0)):  # fmt: skip
        if value < low:
            raise UsageError(option, f"must be >= {low}, got {value}")
    if ns.json is not None:
        writable_file(ns.json, "--json")  # before the benchmark, not after it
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
        try:
            from ilc_gym.bench.env import bench_env
        except ImportError:  # pragma: no cover - env layer not installed
            pass
        else:
            out["env"] = bench_env(n_samples=cfg.n_samples, repeats=cfg.repeats)
    if ns.digital:
        from ilc_gym.bench.digital import bench_digital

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
        with open(ns.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {ns.json}")
    return 0
