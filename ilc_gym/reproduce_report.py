"""The paper-vs-ours comparison tables of :mod:`ilc_gym.reproduce`, and the report.

Everything here renders from the JSON-able ``summary`` that
:func:`ilc_gym.reproduce.compute` returns, so the committed report can be re-rendered
from the committed ``summary.json`` and compared (``ilc-gym reproduce --check``).
The agreement rules are stated next to their thresholds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = [
    "FRICTIONS",
    "PAPER_E0",
    "PAPER_E40",
    "REPORT_TEMPLATE",
    "render_readings",
    "render_report",
    "render_table",
    "table_rows",
]

FRICTIONS = ("sign", "tanh")

#: e_0^max for (Kp, Kv) = (1, 8) "agrees" with the paper's 0.06028 rad within 5 %.
E0_RTOL = 0.05
#: e_40^max for (1, 8, 2, 8) "agrees" with 3.6057e-6 rad within a factor of 2: both
#: sit at the integrator's accuracy floor (paper: 1e-6), where only the order matters.
E40_FACTOR = 2.0
#: "Very good convergence rate" (Fig. 5b) is read as e_20^max / e_0^max < 1e-3.
FAST_RATIO = 1.0e-3

PAPER_E0 = 0.06028  # [rad] e_0^max for Kp = 1, Kv = 8, L = 0 (section 4)
PAPER_E40 = 3.6057e-6  # [rad] e_40^max for (1, 8, 2, 8) (section 4)


def _g(x: float) -> str:
    return f"{x:.4g}"


def _mono(c: dict) -> str:
    s = "yes" if c["mono_strict"] else f"no ({c['n_rises']} rises)"
    t = "yes" if c["mono_tol"] else f"no ({c['n_rises_tol']} rises)"
    return f"strict {s}; tol {t}; floor {'yes' if c['mono_floor'] else 'no'}"


def _agree(vals: list[bool | None]) -> str:
    if any(v is None for v in vals):
        return "n/a"
    if all(vals):
        return "yes"
    if not any(vals):
        return "**no**"
    return (
        "partly ("
        + ", ".join(f"{f}: {'yes' if v else 'no'}" for f, v in zip(FRICTIONS, vals, strict=True))
        + ")"
    )


def table_rows(summary: dict) -> list[tuple[str, str, str, str]]:
    """The comparison table: (paper's statement | ours sign | ours tanh | agrees?)."""
    fr = summary["frictions"]
    rows: list[tuple[str, str, str, str]] = []
    f4 = summary["fig4"]
    cell = f"max {f4['max']:.4f} at z={f4['z_at_max']:g} (min {f4['min']:.4f})"
    rows.append(
        ("Fig. 4: condition (11) holds for z in [-1, 1]", cell, cell, _agree([f4["holds"]] * 2))
    )

    def per(fn, agree_fn) -> tuple[str, str, str]:
        return fn(fr["sign"]), fn(fr["tanh"]), _agree([agree_fn(fr[f]) for f in FRICTIONS])

    def c(f: dict, fig: str, i: int = 0) -> dict:
        return f["figures"][fig][i]

    rows.append(
        (
            "Fig. 5b: e_0^max (0,0,0,0) is unacceptable",
            *per(lambda f: f"{_g(c(f, '5b')['e0'])} rad", lambda f: c(f, "5b")["e0"] > 0.5),
        )
    )
    rows.append(
        (
            "Fig. 5b: e_l^max monotonically decreasing, l=0..20",
            *per(lambda f: _mono(c(f, "5b")), lambda f: c(f, "5b")["mono_tol"]),
        )
    )
    rows.append(
        (
            f"Fig. 5b: convergence rate very good (read: e_20/e_0 < {FAST_RATIO:g})",
            *per(
                lambda f: f"e_20/e_0 = {_g(f['e20_over_e0_5b'])}",
                lambda f: f["e20_over_e0_5b"] < FAST_RATIO,
            ),
        )
    )
    kps = [g["gains"][0] for g in fr["sign"]["figures"]["6a"]]
    rows.append(
        (
            "Fig. 6a: reduction of e_0^max not sufficient on Kp = 0.3, 0.6, 0.9, 2 "
            "(read: all e_0 > 0.5 rad)",
            *per(
                lambda f: ", ".join(_g(x["e0"]) for x in f["figures"]["6a"]),
                lambda f: all(x["e0"] > 0.5 for x in f["figures"]["6a"]),
            ),
        )
    )

    def ladder_argmin(f: dict) -> float:
        return kps[int(np.argmin([x["e0"] for x in f["figures"]["6a"]]))]

    rows.append(
        (
            "Fig. 6a: e_0^max smallest at Kp ~ 1 (ladder: Kp=0.9)",
            *per(
                lambda f: f"ladder: Kp={ladder_argmin(f):g}",
                lambda f: abs(ladder_argmin(f) - 1) < 0.2,
            ),
        )
    )
    rows.append(
        (
            "Fig. 6a text: e_0^max minimum for Kp ~ 1 (fine sweep 0..3 step 0.05)",
            *per(
                lambda f: (
                    f"Kp={f['kp_sweep_argmin']:g} (e_0={_g(f['kp_sweep_min'])}); "
                    f"Kp=1: {_g(f['kp_sweep_e0'][20])}"
                ),
                lambda f: abs(f["kp_sweep_argmin"] - 1) <= 0.2,
            ),
        )
    )
    rows.append(
        (
            "Fig. 6a: significant transients, not monotone",
            *per(
                lambda f: (
                    "peak/e_0 = " + ", ".join(_g(x["peak_over_e0"]) for x in f["figures"]["6a"])
                ),
                lambda f: all(
                    not x["mono_tol"] and x["peak_over_e0"] > 2 for x in f["figures"]["6a"]
                ),
            ),
        )
    )
    rows.append(
        (
            "Fig. 6b (Kp=1): good reduction of e_0^max as Kv = 1, 2, 4, 8",
            *per(
                lambda f: ", ".join(_g(x["e0"]) for x in f["figures"]["6b"]),
                lambda f: bool(np.all(np.diff([x["e0"] for x in f["figures"]["6b"]]) < 0)),
            ),
        )
    )
    rows.append(
        (
            f"e_0^max for Kp=1, Kv=8: {PAPER_E0} rad (agree: within {E0_RTOL:.0%})",
            *per(
                lambda f: (
                    f"{c(f, '6b', 3)['e0']:.5f} rad ({c(f, '6b', 3)['e0'] / PAPER_E0 - 1:+.0%})"
                ),
                lambda f: abs(c(f, "6b", 3)["e0"] / PAPER_E0 - 1) <= E0_RTOL,
            ),
        )
    )
    for fig, label in (("6b", "Kp=1, text"), ("6b_kp0", "Kp=0, caption")):
        rows.append(
            (
                f"Fig. 6b ({label}): not monotone, l=0..80",
                *per(
                    lambda f, fig=fig: "; ".join(
                        f"Kv={x['gains'][1]:g}: {'mono' if x['mono_tol'] else 'not'}"
                        for x in f["figures"][fig]
                    ),
                    lambda f, fig=fig: not any(x["mono_tol"] for x in f["figures"][fig]),
                ),
            )
        )
    rows.append(
        (
            "Fig. 7a: not monotone (Lp = 1, 2, 4, 8)",
            *per(
                lambda f: "; ".join(
                    f"Lp={x['gains'][2]:g}: {'mono' if x['mono_tol'] else 'not'}"
                    for x in f["figures"]["7a"]
                ),
                lambda f: not all(x["mono_tol"] for x in f["figures"]["7a"]),
            ),
        )
    )
    rows.append(
        (
            "Fig. 7a: e_l^max exceeds e_0^max for Lp = 4 and 8",
            *per(
                lambda f: (
                    "peak/e_0 = " + ", ".join(_g(x["peak_over_e0"]) for x in f["figures"]["7a"][2:])
                ),
                lambda f: all(x["peak_over_e0"] > 1 for x in f["figures"]["7a"][2:]),
            ),
        )
    )
    rows.append(
        (
            "Fig. 7a (implied by choosing Lp=2): Lp = 1, 2 do not exceed e_0^max",
            *per(
                lambda f: (
                    "peak/e_0 = " + ", ".join(_g(x["peak_over_e0"]) for x in f["figures"]["7a"][:2])
                ),
                lambda f: all(x["peak_over_e0"] <= 1 + 1e-9 for x in f["figures"]["7a"][:2]),
            ),
        )
    )
    rows.append(
        (
            "Fig. 7b: (1,8,2,8) very fast monotonic convergence, l=0..40",
            *per(lambda f: _mono(c(f, "7b", 3)), lambda f: c(f, "7b", 3)["mono_tol"]),
        )
    )
    rows.append(
        (
            "Fig. 7b: Lv = 1, 2, 4 (the paper does not word a verdict)",
            *per(
                lambda f: "; ".join(
                    f"Lv={x['gains'][3]:g}: {'mono' if x['mono_tol'] else 'not'}"
                    for x in f["figures"]["7b"][:3]
                ),
                lambda f: None,
            ),
        )
    )
    rows.append(
        (
            f"e_40^max for (1,8,2,8): {PAPER_E40} rad (agree: within x{E40_FACTOR:g})",
            *per(
                lambda f: f"{c(f, '7b', 3)['e_last']:.4g} rad",
                lambda f: 1 / E40_FACTOR <= c(f, "7b", 3)["e_last"] / PAPER_E40 <= E40_FACTOR,
            ),
        )
    )
    return rows


def render_table(summary: dict) -> str:
    """The markdown comparison table rendered from ``summary``."""
    lines = [
        "| the paper's statement or number | ours (sign) | ours (tanh) | agrees? |",
        "|---|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in table_rows(summary)]
    return "\n".join(lines)


def render_readings(summary: dict) -> str:
    """The table of alternative readings (e_0, monotonicity verdicts) from ``summary``."""
    lines = [
        "| reading | friction | e_0(1,8) | 5b: e_0 | 5b mono strict/tol/floor | 5b peak/e_0 "
        "| 5b e_20 | e_40(1,8,2,8) | (1,8,2,8) tol-mono | 7a peak/e_0, Lp=1,2,4,8 |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    yn = {True: "yes", False: "no"}
    for name, per in summary["readings"].items():
        for fr, r in per.items():
            mono = "/".join(yn[v] for v in r["mono_5b"])
            lp = ", ".join(f"{v:.3f}" for v in r["lp_peak_over_e0"])
            lines.append(
                f"| {name} | {fr} | {r['e0_18']:.5f} | {_g(r['e0_5b'])} | {mono} | "
                f"{_g(r['peak_over_e0_5b'])} | {_g(r['e20_5b'])} | {_g(r['e40_1828'])} | "
                f"{yn[r['mono_tol_1828']]} | {lp} |"
            )
    lines.append("")
    lines += [f"- **{k}**: {v}" for k, v in summary["reading_descriptions"].items()]
    return "\n".join(lines)


def render_report(summary: dict, template: str) -> str:
    """Fill the report template's ``{{TABLE}}``, ``{{READINGS}}`` and ``{{CONFIG}}``."""
    cfg = summary["config"]
    config = (
        f"grid n_samples = {cfg['n_samples']} (fixed-step RK4), tanh width = "
        f"{cfg['friction_eps']} rad/s, tolerant-monotone atol = {cfg['mono_atol']:g} rad, "
        f"floor-monotone floor = {cfg['mono_floor']:g} rad"
    )
    return (
        template.replace("{{TABLE}}", render_table(summary))
        .replace("{{READINGS}}", render_readings(summary))
        .replace("{{CONFIG}}", config)
    )


#: The report around the generated tables (markdown, shipped as package data);
#: ``{{...}}`` placeholders are filled by :func:`render_report`.
REPORT_TEMPLATE = (Path(__file__).with_name("paper_reproduction.md.in")).read_text()
