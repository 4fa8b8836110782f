"""Reproduce the paper's Figs. 4-7 and its numbers, and compare them side by side.

``ilc-gym reproduce --out DIR`` (or ``experiments/reproduce_paper.py``) runs every
gain ladder of section 4 for every variant of :data:`VARIANTS` (Coulomb law sign or
tanh, Coulomb term of the velocity as in eq. (7) or of the position as eq. (10)
literally reads, and two operator combinations), writes the PNGs, a ``summary.json``
of every number the report's tables use, and the report ``paper_reproduction.md``
(rendered from that JSON). ``--check`` recomputes the numbers and compares them with
a committed ``summary.json``, exiting non-zero on a mismatch, and checks that the
committed report's tables are the rendering of it.

Only the public API is used: :class:`ilc_gym.ILCSimulator` (``run``/``run_batch``),
:func:`ilc_gym.convergence_condition` and the Table 1 parameter sets.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from ilc_gym.common.cli import Parser, writable_dir, writable_file
from ilc_gym.common.folder import atomic_write_text, claim_folder, command_locks
from ilc_gym.common.monotone import is_monotone
from ilc_gym.envs.reward import RewardConfig
from ilc_gym.physics.model import convergence_condition
from ilc_gym.physics.params import TT3000_ESTIMATED, TT3000_STANDARD
from ilc_gym.reproduce.plots import plot_all
from ilc_gym.reproduce.report import (
    FRICTIONS,
    REPORT_TEMPLATE,
    generated_tables,
    render_report,
    render_table,
)
from ilc_gym.sim.simulator import ILCSimulator

__all__ = [
    "FIGURES",
    "MONO_ATOL",
    "PLOTTED",
    "READINGS",
    "VARIANTS",
    "check",
    "compute",
    "main",
    "monotone",
    "render_report",
]

#: Absolute tolerance [rad] of the "tolerant" monotonicity verdict: a rise
#: e_{l+1} - e_l <= MONO_ATOL is ignored. The env's ``info["monotone"]`` tolerance at
#: its default ``e_floor`` (2 e_floor; :attr:`ilc_gym.envs.reward.RewardConfig.monotone_atol`),
#: so the report and the env give one verdict.
MONO_ATOL = RewardConfig().monotone_atol
#: Floor [rad] of the "floor" verdict: rises that end below it are ignored (1e-4 rad is
#: far below any tracking spec and above every learned floor seen with tanh friction).
MONO_FLOOR = 1.0e-4
#: Relative tolerance of ``--check`` on floats (the kernel is deterministic, so any
#: difference beyond rounding means the code or its inputs changed).
CHECK_RTOL = 1.0e-6
#: Denominator guard of ``--check`` on floats [rad].
CHECK_ATOL = 1.0e-12

#: figure -> (caption, gains of each curve, n_trials = last l + 1, index of the varied gain)
FIGURES: dict[str, tuple[str, list[tuple[float, float, float, float]], int, int]] = {
    "5b": ("Kp=Kv=Lp=Lv=0, l=0..20", [(0.0, 0.0, 0.0, 0.0)], 21, 0),
    # The paper gives no iteration count for Fig. 6a; we use l = 0..20 like Fig. 5b.
    "6a": (
        "Kv=Lp=Lv=0, l=0..20 (count not stated)",
        [(k, 0, 0, 0) for k in (0.3, 0.6, 0.9, 2)],
        21,
        0,
    ),
    # Fig. 6b as the text reads it (Kp fixed to 1) and as the caption reads it (Kp = 0).
    "6b": ("Kp=1 (text), Lp=Lv=0, l=0..80", [(1, k, 0, 0) for k in (1, 2, 4, 8)], 81, 1),
    "6b_kp0": ("Kp=0 (caption), Lp=Lv=0, l=0..80", [(0, k, 0, 0) for k in (1, 2, 4, 8)], 81, 1),
    "7a": ("Kp=1, Kv=8, Lv=0, l=0..60", [(1, 8, k, 0) for k in (1, 2, 4, 8)], 61, 2),
    "7b": ("Kp=1, Kv=8, Lp=2, l=0..40", [(1, 8, 2, k) for k in (1, 2, 4, 8)], 41, 3),
}
KP_SWEEP = np.round(np.arange(0.0, 3.0001, 0.05), 2)  # fine Kp sweep for argmin e_0 (Kv=0)
TRIAL_5A = 20  # Fig. 5a "twentieth iteration": trial l = 20, the last of Fig. 5b

_S, _E = TT3000_STANDARD, TT3000_ESTIMATED


def _fc(p, k1: float, k2: float | None = None):
    return dataclasses.replace(p, fc1=p.fc1 * k1, fc2=p.fc2 * (k1 if k2 is None else k2))


#: The configurations every figure, the Kp sweep and the comparison table are computed
#: for: name -> (what it reads, ILCSimulator kwargs). ``sign``/``tanh`` are the default
#: reading (Coulomb term of the velocity, eq. (7)); ``*-position`` take the Coulomb term
#: of the joint position, eq. (10)'s Delta f = f(q1, q2, f_c1, f_c2) - f_hat(q1, q2, ...)
#: read literally (``coulomb_argument="position"``, plant and model alike).
VARIANTS: dict[str, tuple[str, dict]] = {
    "sign": ("f_c sign(dq), eq. (7) as printed", {"friction": "sign"}),
    "tanh": ("f_c tanh(dq / 0.01), smoothed eq. (7)", {"friction": "tanh"}),
    "sign-position": (
        "f_c sign(q), eq. (10)'s Delta f(q1, q2) read literally",
        {"friction": "sign", "coulomb_argument": "position"},
    ),
    "tanh-position": (
        "f_c tanh(q / 0.01), smoothed position reading",
        {"friction": "tanh", "coulomb_argument": "position"},
    ),
    "sign-position-current": (
        "f_c sign(q) and L = A_hat(q_{l+1}) (eq. 2 as printed)",
        {"friction": "sign", "coulomb_argument": "position", "operator": "current"},
    ),
    "tanh-position-current": (
        "f_c tanh(q / 0.01) and L = A_hat(q_{l+1})",
        {"friction": "tanh", "coulomb_argument": "position", "operator": "current"},
    ),
}
#: Variants whose PNGs are written (the operator combinations only enter the tables).
PLOTTED = ("sign", "tanh", "sign-position", "tanh-position")

#: Alternative readings: name -> (what it tests, ILCSimulator kwargs, error norm).
#: ``norm`` is "l2" (max_t ||e||_2, the paper's definition) or "maxabs" (max_t max_i |e_i|).
READINGS: dict[str, tuple[str, dict, str]] = {
    "default": ("text-following reading (L = A_hat(q_l), eq. 10)", {}, "l2"),
    "operator=current": ("L = A_hat(q_{l+1}), eq. (2) as printed", {"operator": "current"}, "l2"),
    "swapped sets": (
        "plant = estimated set, model = standard set",
        {"plant": _E, "model": _S},
        "l2",
    ),
    "max-abs norm": ("e^max = max_t max_i |e_i| instead of the 2-norm", {}, "maxabs"),
    "fc2 := fc1": (
        "Table 1 labels both Coulomb columns f_c1: use the first for both joints",
        {
            "plant": dataclasses.replace(_S, fc2=_S.fc1),
            "model": dataclasses.replace(_E, fc2=_E.fc1),
        },
        "l2",
    ),
    "Coulomb not x1e-2": (
        "the x10^-2 of Table 1 not applied to f_c (f_c1 = 6.46 Nm)",
        {"plant": _fc(_S, 100.0), "model": _fc(_E, 100.0)},
        "l2",
    ),
    "no Coulomb mismatch": (
        "model f_c = plant f_c (Delta f = 0); inertia mismatch only",
        {"model": dataclasses.replace(_E, fc1=_S.fc1, fc2=_S.fc2)},
        "l2",
    ),
    "Coulomb x0.3": (
        "both Coulomb sets scaled by 0.3 (sensitivity, not a reading)",
        {"plant": _fc(_S, 0.3), "model": _fc(_E, 0.3)},
        "l2",
    ),
    "Coulomb of position": (
        "f_c sign(q) / tanh(q / eps): eq. (10)'s Delta f(q1, q2) literally",
        {"coulomb_argument": "position"},
        "l2",
    ),
    "position + operator=current": (
        "Coulomb of position and L = A_hat(q_{l+1})",
        {"coulomb_argument": "position", "operator": "current"},
        "l2",
    ),
    "eps=1e-3": ("tanh width 1e-3 rad/s (tanh rows only differ)", {"friction_eps": 1e-3}, "l2"),
    "eps=1e-1": ("tanh width 1e-1 rad/s (tanh rows only differ)", {"friction_eps": 1e-1}, "l2"),
    "n=501": ("grid of 501 points (h = 12.6 ms)", {"n_samples": 501}, "l2"),
    "n=2000": ("grid of 2000 points (t = pi not on the grid)", {"n_samples": 2000}, "l2"),
    "n=2001": ("grid of 2001 points (t = pi on the grid)", {"n_samples": 2001}, "l2"),
}
#: The readings ``--check`` recomputes (the others only in a full run).
CHECK_READINGS = ("default", "swapped sets", "no Coulomb mismatch", "Coulomb of position")
#: Gains each reading is evaluated at: 5b, e_0(1, 8), the final gains, and the Lp ladder.
_READING_GAINS = [(0, 0, 0, 0), (1, 8, 0, 0), (1, 8, 2, 8)] + FIGURES["7a"][1]


# -- verdicts --------------------------------------------------------------------------
monotone = is_monotone  # e_{l+1} <= e_l + atol for every l, ilc_gym.envs.reward


def monotone_above_floor(e: np.ndarray, floor: float = MONO_FLOOR) -> bool:
    """True if every rise e_{l+1} > e_l ends at or below ``floor`` (e_{l+1} <= floor)."""
    e = np.asarray(e, dtype=np.float64)
    return bool(np.all((np.diff(e) <= 0.0) | (e[1:] <= floor)))


def _curve_stats(e: np.ndarray, diverged: bool) -> dict:
    d = np.diff(e)
    return {
        "e0": float(e[0]),
        "e_last": float(e[-1]),
        "peak": float(e.max()),
        "argpeak": int(e.argmax()),
        "peak_over_e0": float(e.max() / e[0]),
        "mono_strict": monotone(e) and not diverged,
        "mono_tol": monotone(e, MONO_ATOL) and not diverged,
        "mono_floor": monotone_above_floor(e) and not diverged,
        "n_rises": int(np.sum(d > 0.0)),
        "n_rises_tol": int(np.sum(d > MONO_ATOL)),
        "max_rise": float(max(d.max(), 0.0)) if d.size else 0.0,
        "diverged": bool(diverged),
    }


# -- computation -----------------------------------------------------------------------
def _progress(total: int, enabled: bool):
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is a dependency, but never let the bar break a run
        return None
    return tqdm(total=total, disable=not enabled, desc="reproduce", unit="job", file=sys.stderr)


def compute(
    variants: tuple[str, ...] = tuple(VARIANTS),
    readings: tuple[str, ...] = tuple(READINGS),
    *,
    progress: bool = True,
) -> tuple[dict, dict]:
    """Run every ladder and the Kp sweep for each variant, then the readings.

    Returns ``(summary, curves)``: ``summary`` holds the JSON-able numbers of the
    report; ``curves`` the arrays the figures plot (not saved to JSON; the Fig. 5a
    trajectories only for the variants of :data:`PLOTTED`).
    """
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"variants: unknown {unknown}, expected some of {tuple(VARIANTS)}")
    unknown = [r for r in readings if r not in READINGS]
    if unknown:
        raise ValueError(f"readings: unknown {unknown}, expected some of {tuple(READINGS)}")
    z = np.linspace(-1.0, 1.0, 2001)
    _, cond = convergence_condition(_S, _E, z)
    summary: dict = {
        "config": {
            "n_samples": ILCSimulator().n_samples,
            "friction_eps": ILCSimulator().plant.friction_eps,
            "mono_atol": MONO_ATOL,
            "mono_floor": MONO_FLOOR,
            "kp_sweep": [float(k) for k in KP_SWEEP],
        },
        "fig4": {
            "max": float(cond.max()),
            "z_at_max": float(z[cond.argmax()]),
            "min": float(cond.min()),
            "z_at_min": float(z[cond.argmin()]),
            "holds": bool(cond.max() < 1.0),
        },
        "variants": {},
        "variant_descriptions": {k: VARIANTS[k][0] for k in variants},
        "readings": {},
        "reading_descriptions": {k: READINGS[k][0] for k in readings},
    }
    curves: dict = {"fig4": (z, cond)}
    jobs = len(variants) * (len(FIGURES) + 2) + len(readings) * len(FRICTIONS)
    bar = _progress(jobs, progress)

    def step(what: str) -> None:
        if bar is not None:
            bar.set_postfix_str(what)
            bar.update(1)

    for v in variants:
        sim = ILCSimulator(**VARIANTS[v][1])
        out: dict = {"figures": {}}
        for fig, (_, gains, n_trials, _) in FIGURES.items():
            b = sim.run_batch(np.asarray(gains, dtype=np.float64), n_trials)
            out["figures"][fig] = [
                {"gains": list(map(float, g)), **_curve_stats(b.e_max[i], bool(b.diverged[i]))}
                for i, g in enumerate(gains)
            ]
            curves[(v, fig)] = b.e_max
            step(f"{v} fig {fig}")
        out["e20_over_e0_5b"] = out["figures"]["5b"][0]["e_last"] / out["figures"]["5b"][0]["e0"]
        sweep = np.zeros((KP_SWEEP.size, 4))
        sweep[:, 0] = KP_SWEEP
        e0 = sim.run_batch(sweep, 1).e_max[:, 0]
        out["kp_sweep_e0"] = [float(x) for x in e0]
        out["kp_sweep_argmin"] = float(KP_SWEEP[int(np.argmin(e0))])
        out["kp_sweep_min"] = float(e0.min())
        curves[(v, "kp_sweep")] = e0
        step(f"{v} Kp sweep")
        if v in PLOTTED:
            rec = sim.run(FIGURES["5b"][1][0], TRIAL_5A + 1, record=True)
            qd, dqd = sim.traj[::2, 0, :], sim.traj[::2, 1, :]
            curves[(v, "5a")] = (qd, dqd, rec.q[0], rec.q[TRIAL_5A])
        step(f"{v} fig 5a")
        summary["variants"][v] = out
    for name in readings:
        _, kwargs, norm = READINGS[name]
        summary["readings"][name] = {}
        for fr in FRICTIONS:
            sim = ILCSimulator(friction=fr, **kwargs)
            b = sim.run_batch(np.asarray(_READING_GAINS, dtype=np.float64), 61)
            e = b.e_max if norm == "l2" else b.e_max_joint.max(axis=-1)
            s5 = _curve_stats(e[0, :21], bool(b.diverged[0]))
            lp = [e[3 + i].max() / e[3 + i, 0] for i in range(4)]
            summary["readings"][name][fr] = {
                "e0_18": float(e[1, 0]),
                "e0_5b": s5["e0"],
                "e20_5b": s5["e_last"],
                "peak_over_e0_5b": s5["peak_over_e0"],
                "mono_5b": [s5["mono_strict"], s5["mono_tol"], s5["mono_floor"]],
                "e40_1828": float(e[2, 40]),
                "mono_tol_1828": monotone(e[2, :41], MONO_ATOL) and not bool(b.diverged[2]),
                "lp_peak_over_e0": [float(v) for v in lp],
            }
            step(f"reading {name} {fr}")
    if bar is not None:
        bar.close()
    return summary, curves


# -- check -----------------------------------------------------------------------------
def _compare(new: object, old: object, path: str, errors: list[str]) -> None:
    if isinstance(new, dict):
        for k, v in new.items():
            if k not in old:
                errors.append(f"{path}.{k}: missing in the committed summary")
            else:
                _compare(v, old[k], f"{path}.{k}", errors)
    elif isinstance(new, list):
        if len(new) != len(old):
            errors.append(f"{path}: length {len(new)} != committed {len(old)}")
        for i, (a, b) in enumerate(zip(new, old, strict=False)):
            _compare(a, b, f"{path}[{i}]", errors)
    elif isinstance(new, bool) or isinstance(old, bool):
        if new != old:
            errors.append(f"{path}: {new} != committed {old}")
    elif isinstance(new, (int, float)):
        if not math.isclose(new, old, rel_tol=CHECK_RTOL, abs_tol=CHECK_ATOL):
            errors.append(f"{path}: {new!r} != committed {old!r} (rtol {CHECK_RTOL:g})")
    elif new != old:
        errors.append(f"{path}: {new!r} != committed {old!r}")


def check(
    summary_path: Path,
    report_path: Path | None,
    variants: tuple[str, ...] = tuple(VARIANTS),
    readings: tuple[str, ...] = CHECK_READINGS,
    *,
    progress: bool = False,
) -> list[str]:
    """Recompute the tables' numbers and compare with the committed ones.

    Returns the list of mismatches (empty: the check passed). Every generated table
    of the report must equal its rendering from the committed ``summary.json``.
    """
    committed = json.loads(summary_path.read_text())
    new, _ = compute(variants, readings, progress=progress)
    errors: list[str] = []
    _compare(new["fig4"], committed["fig4"], "fig4", errors)
    _compare(new["config"], committed["config"], "config", errors)
    for key in ("variants", "variant_descriptions"):
        if key not in committed:
            errors.append(f"{key}: missing in the committed summary")
    for v in variants if not errors else ():
        for key in ("variants", "variant_descriptions"):
            if v not in committed[key]:
                errors.append(f"{key}.{v}: missing in the committed summary")
            else:
                _compare(new[key][v], committed[key][v], f"{key}.{v}", errors)
    for name in readings:
        if name not in committed["readings"]:
            errors.append(f"readings.{name}: missing in the committed summary")
            continue
        _compare(
            new["reading_descriptions"][name], committed["reading_descriptions"][name],
            f"reading_descriptions.{name}", errors,
        )  # fmt: skip
        for fr in FRICTIONS:
            _compare(
                new["readings"][name][fr], committed["readings"][name][fr],
                f"readings.{name}.{fr}", errors,
            )  # fmt: skip
    if report_path is not None and not errors:
        text = report_path.read_text()
        for title, table in generated_tables(committed).items():
            if table not in text:
                errors.append(f"{report_path}: {title} is not the rendering of {summary_path}")
    return errors


# -- CLI -------------------------------------------------------------------------------
DEFAULT_OUT = Path("experiments/results/paper")
DEFAULT_REPORT = Path("experiments/results/paper_reproduction.md")


def main(argv: list[str] | None = None) -> int:
    """``ilc-gym reproduce``; the lock of ``--out`` it takes ends with it."""
    with command_locks():
        return _main(argv)


def _main(argv: list[str] | None = None) -> int:
    """``ilc-gym reproduce``: figures, summary.json and report; or ``--check``."""
    p = Parser(
        prog="ilc-gym reproduce",
        description="Reproduce the paper's Figs. 4-7 and numbers for each variant (Coulomb "
        "law sign/tanh, Coulomb term of the velocity (eq. 7, default) or of the position "
        "(eq. 10 read literally), operator combinations) and write the side-by-side report.",
        epilog="variants: "
        + "; ".join(f"{k} = {d}" for k, (d, _) in VARIANTS.items())
        + ". PNGs are written for: "
        + ", ".join(PLOTTED)
        + ".",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder of PNGs and summary.json")
    p.add_argument("--report", type=Path, default=DEFAULT_REPORT, help="markdown report path")
    p.add_argument(
        "--variant", action="append", choices=tuple(VARIANTS), metavar="NAME",
        help="compute only this variant (repeatable; default: all). OUT/summary.json then "
        "holds only these, so give another --out; the report is written only when all "
        "variants and the readings are computed",
    )  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    p.add_argument("--no-readings", action="store_true", help="skip the alternative readings")
    p.add_argument(
        "--check", action="store_true",
        help="recompute the numbers of the variants (and of the readings "
        f"{', '.join(CHECK_READINGS)}), compare with OUT/summary.json and check that the "
        "report's tables render from it; exit 1 on a mismatch",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an --out that holds another command's results")  # fmt: skip
    a = p.parse_args(argv)
    writable_dir(a.out, "--out")  # before the computation, not after it
    if not a.check:  # --check only reads
        claim_folder(a.out, "--out", "reproduce", overwrite=a.overwrite)
    writable_file(a.report, "--report")
    variants = tuple(VARIANTS) if not a.variant else tuple(dict.fromkeys(a.variant))
    progress = not a.quiet
    t0 = time.perf_counter()
    if a.check:
        report = a.report if a.report.exists() else None
        errors = check(a.out / "summary.json", report, variants, progress=progress)
        for e in errors:
            print("MISMATCH", e)
        dt = time.perf_counter() - t0
        print(f"check {'FAILED' if errors else 'passed'}: {len(errors)} mismatches ({dt:.1f} s)")
        return 1 if errors else 0
    readings = () if a.no_readings else tuple(READINGS)
    summary, curves = compute(variants, readings, progress=progress)
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "summary.json", json.dumps(summary, indent=1) + "\n")
    if not a.no_plots:
        plotted = tuple(v for v in variants if v in PLOTTED)
        plot_all(
            curves, a.out, plotted, FIGURES, KP_SWEEP, TRIAL_5A, summary["variant_descriptions"]
        )
    complete = variants == tuple(VARIANTS) and readings == tuple(READINGS)
    if complete:
        a.report.parent.mkdir(parents=True, exist_ok=True)
        a.report.write_text(render_report(summary, REPORT_TEMPLATE))
        print(f"report: {a.report}")
        print(render_table(summary))
    else:
        print("report not written (needs every variant and the readings)")
    print(f"outputs in {a.out} ({time.perf_counter() - t0:.1f} s, {os.cpu_count()} cpus)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
