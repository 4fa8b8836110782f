"""``ilc-gym bench``: throughput of the compiled kernel against the scipy reference.

Everything is measured in one run on one machine, as medians over repeats (these
machines are noisy). Compilation happens before timing starts.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from ilc_gym.gains import PAPER_GAINS
from ilc_gym.simulator import DEFAULT_N_SAMPLES, ILCSimulator

__all__ = ["BenchConfig", "bench_simulator", "main"]


@dataclass
class BenchConfig:
    """Benchmark settings."""

    n_samples: int = DEFAULT_N_SAMPLES
    """time-grid points per trial"""
    n_trials: int = 40
    """trials per learning run"""
    batch: int = 64
    """independent runs in one batched call"""
    repeats: int = 7
    """timed repeats; the median is reported"""
    reference_trials: int = 3
    """trials timed on the scipy reference (about 3 s each)"""
    friction: str = "tanh"
    """friction model"""


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_simulator(cfg: BenchConfig) -> dict[str, float]:
    """Trials/s of the kernel (one run, batched) and of the scipy reference, and ratios."""
    from ilc_gym.reference import reference_trial

    sim = ILCSimulator(n_samples=cfg.n_samples, friction=cfg.friction)
    gains = np.array(PAPER_GAINS)
    batch_gains = np.tile(gains, (cfg.batch, 1)) * np.linspace(0.5, 1.5, cfg.batch)[:, None]
    sim.run(gains, 2)  # compile
    sim.run_batch(batch_gains[:2], 2)
    t_single = _median_time(lambda: sim.run(gains, cfg.n_trials), cfg.repeats)
    t_batch = _median_time(lambda: sim.run_batch(batch_gains, cfg.n_trials), cfg.repeats)
    u = sim.zero_feedforward()
    t_ref = _median_time(lambda: reference_trial(sim, u, u, gains), cfg.reference_trials)
    single = cfg.n_trials / t_single
    batched = cfg.batch * cfg.n_trials / t_batch
    ref = 1.0 / t_ref
    return {
        "kernel_single_trials_per_s": single,
        "kernel_batched_trials_per_s": batched,
        "reference_trials_per_s": ref,
        "single_over_reference": single / ref,
        "batched_over_reference": batched / ref,
        "batched_over_single": batched / single,
        "kernel_trial_us": 1e6 / single,
    }


def main(argv: list[str] | None = None) -> int:
    """Command line: ``ilc-gym bench [--n-samples N] [--batch B] [--json FILE] [--no-env]``."""
    parser = argparse.ArgumentParser(prog="ilc-gym bench", description=__doc__)
    d = BenchConfig()
    parser.add_argument("--n-samples", type=int, default=d.n_samples, help="grid points")
    parser.add_argument("--n-trials", type=int, default=d.n_trials, help="trials per run")
    parser.add_argument("--batch", type=int, default=d.batch, help="runs per batched call")
    parser.add_argument("--repeats", type=int, default=d.repeats, help="timed repeats")
    parser.add_argument("--reference-trials", type=int, default=d.reference_trials)
    parser.add_argument("--friction", choices=("sign", "tanh"), default=d.friction)
    parser.add_argument("--no-env", action="store_true", help="skip the env-layer benchmark")
    parser.add_argument("--json", default=None, help="also write the numbers to this file")
    ns = parser.parse_args(argv)
    cfg = BenchConfig(
        n_samples=ns.n_samples, n_trials=ns.n_trials, batch=ns.batch, repeats=ns.repeats,
        reference_trials=ns.reference_trials, friction=ns.friction,
    )  # fmt: skip
    out: dict[str, object] = {
        "config": asdict(cfg),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
    }
    out["simulator"] = bench_simulator(cfg)
    if not ns.no_env:
        try:
            from ilc_gym.env_bench import bench_env
        except ImportError:  # pragma: no cover - env layer not installed
            pass
        else:
            out["env"] = bench_env(n_samples=cfg.n_samples, repeats=cfg.repeats)
    for section in ("simulator", "env"):
        if section in out:
            print(f"== {section}")
            for key, val in out[section].items():  # type: ignore[union-attr]
                print(f"  {key:<36} {val:12.4g}" if isinstance(val, float) else f"  {key}: {val}")
    if ns.json:
        with open(ns.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0
