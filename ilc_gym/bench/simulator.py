"""The continuous kernel's throughput: against the speed probe, batched, and against
the scipy reference (:func:`bench_simulator`, the first section of ``ilc-gym bench``).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from ilc_gym.bench.timing import interleaved_medians, median_time
from ilc_gym.common.gains import PAPER_GAINS
from ilc_gym.sim.reference import reference_trial
from ilc_gym.sim.run import run_ilc
from ilc_gym.sim.simulator import DEFAULT_FRICTION_EPS, DEFAULT_N_SAMPLES, ILCSimulator

__all__ = [
    "DEFAULT_PROBE",
    "BenchConfig",
    "bench_simulator",
    "load_probe",
]

#: The speed probe, in the shared folder next to the repository.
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
    med = interleaved_medians(fns, cfg.repeats)
    single = nt / med["single"]
    batched = cfg.batch * nt / med["batched"]
    out |= {
        "kernel_single_trials_per_s": single,
        "kernel_batched_trials_per_s": batched,
        "run_ilc_trials_per_s": nt / med["run_ilc"],
    }
    if cfg.reference_trials > 0:  # --reference-trials 0 skips the reference's rows
        u = sim.zero_feedforward()
        t_ref = median_time(lambda: reference_trial(sim, u, u, gains), cfg.reference_trials)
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
