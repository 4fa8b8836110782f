"""The paper-vs-ours comparison tables of :mod:`ilc_gym.reproduce.paper`, and the report.

Everything here renders from the JSON-able ``summary`` that
:func:`ilc_gym.reproduce.paper.compute` returns, so the committed report can be re-rendered
from the committed ``summary.json`` and compared (``ilc-gym reproduce --check``).
The agreement rules are stated next to their thresholds.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = [
    "FRICTIONS",
    "PAPER_E0",
    "PAPER_E40",
    "POSITION_COLUMN",
    "REPORT_TEMPLATE",
    "agreement_counts",
    "generated_tables",
    "render_agreement",
    "render_curves",
    "render_readings",
    "render_report",
    "render_table",
    "table_rows",
]

#: The Coulomb laws; the default reading (Coulomb term of the velocity) is a variant
#: of each, and the readings table runs every reading with both.
FRICTIONS = ("sign", "tanh")
#: The position-reading variant of the comparison table's third result column (eq. (10)
#: read literally gives sign(q), so the printed Coulomb law, not its smoothing).
POSITION_COLUMN = "sign-position"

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
    t = "yes" if c["mono_tol"] else f"no ({c['n_rises_tol']} rises, largest {c['max_rise']:.2g})"
    return f"strict {s}; tol {t}; floor {'yes' if c['mono_floor'] else 'no'}"


def _agree(vals: list[bool | None], names: tuple[str, ...] = FRICTIONS) -> str:
    if any(v is None for v in vals):
        return "n/a"
    if all(vals):
        return "yes"
    if not any(vals):
        return "**no**"
    return (
        "partly ("
        + ", ".join(f"{f}: {'yes' if v else 'no'}" for f, v in zip(names, vals, strict=True))
        + ")"
    )


def _row_specs(summary: dict) -> list[tuple[str, Callable, Callable]]:
    """Each row: (the paper's statement, cell of one variant, agreement of one variant).

    Cell and agreement functions take one variant's summary; agreement returns None
    where the paper words no verdict.
    """

    def c(f: dict, fig: str, i: int = 0) -> dict:
        return f["figures"][fig][i]

    f4 = summary["fig4"]
    kps = [g["gains"][0] for g in next(iter(summary["variants"].values()))["figures"]["6a"]]

    def ladder_argmin(f: dict) -> float:
        return kps[int(np.argmin([x["e0"] for x in f["figures"]["6a"]]))]

    def verdicts(fig: str, k: int, name: str, sl: slice = slice(None)) -> Callable:
        return lambda f: "; ".join(
            f"{name}={x['gains'][k]:g}: {'mono' if x['mono_tol'] else 'not'}"
            for x in f["figures"][fig][sl]
        )

    def peaks(fig: str, sl: slice) -> Callable:
        return lambda f: (
            "peak/e_0 = " + ", ".join(_g(x["peak_over_e0"]) for x in f["figures"][fig][sl])
        )

    return [
        (
            "Fig. 4: condition (11) holds for z in [-1, 1]",
            lambda f: f"max {f4['max']:.4f} at z={f4['z_at_max']:g} (min {f4['min']:.4f})",
            lambda f: f4["holds"],
        ),
        (
            "Fig. 5b: e_0^max (0,0,0,0) is unacceptable",
            lambda f: f"{_g(c(f, '5b')['e0'])} rad",
            lambda f: c(f, "5b")["e0"] > 0.5,
        ),
        (
            "Fig. 5b: e_l^max monotonically decreasing, l=0..20",
            lambda f: _mono(c(f, "5b")),
            lambda f: c(f, "5b")["mono_tol"],
        ),
        (
            f"Fig. 5b: convergence rate very good (read: e_20/e_0 < {FAST_RATIO:g})",
            lambda f: f"e_20/e_0 = {_g(f['e20_over_e0_5b'])}",
            lambda f: f["e20_over_e0_5b"] < FAST_RATIO,
        ),
        (
            "Fig. 6a: reduction of e_0^max not sufficient on Kp = 0.3, 0.6, 0.9, 2 "
            "(read: all e_0 > 0.5 rad)",
            lambda f: ", ".join(_g(x["e0"]) for x in f["figures"]["6a"]),
            lambda f: all(x["e0"] > 0.5 for x in f["figures"]["6a"]),
        ),
        (
            "Fig. 6a: e_0^max smallest at Kp ~ 1 (ladder: Kp=0.9)",
            lambda f: f"ladder: Kp={ladder_argmin(f):g}",
            lambda f: abs(ladder_argmin(f) - 1) < 0.2,
        ),
        (
            "Fig. 6a text: e_0^max minimum for Kp ~ 1 (fine sweep 0..3 step 0.05)",
            lambda f: (
                f"Kp={f['kp_sweep_argmin']:g} (e_0={_g(f['kp_sweep_min'])}); "
                f"Kp=1: {_g(f['kp_sweep_e0'][20])}"
            ),
            lambda f: abs(f["kp_sweep_argmin"] - 1) <= 0.2,
        ),
        (
            "Fig. 6a: significant transients, not monotone",
            peaks("6a", slice(None)),
            lambda f: all(not x["mono_tol"] and x["peak_over_e0"] > 2 for x in f["figures"]["6a"]),
        ),
        (
            "Fig. 6b (Kp=1): good reduction of e_0^max as Kv = 1, 2, 4, 8",
            lambda f: ", ".join(_g(x["e0"]) for x in f["figures"]["6b"]),
            lambda f: bool(np.all(np.diff([x["e0"] for x in f["figures"]["6b"]]) < 0)),
        ),
        (
            f"e_0^max for Kp=1, Kv=8: {PAPER_E0} rad (agree: within {E0_RTOL:.0%})",
            lambda f: f"{c(f, '6b', 3)['e0']:.5f} rad ({c(f, '6b', 3)['e0'] / PAPER_E0 - 1:+.0%})",
            lambda f: abs(c(f, "6b", 3)["e0"] / PAPER_E0 - 1) <= E0_RTOL,
        ),
        (
            "Fig. 6b (Kp=1, text): not monotone, l=0..80",
            verdicts("6b", 1, "Kv"),
            lambda f: not any(x["mono_tol"] for x in f["figures"]["6b"]),
        ),
        (
            "Fig. 6b (Kp=0, caption): not monotone, l=0..80",
            verdicts("6b_kp0", 1, "Kv"),
            lambda f: not any(x["mono_tol"] for x in f["figures"]["6b_kp0"]),
        ),
        (
            "Fig. 7a: not monotone (Lp = 1, 2, 4, 8)",
            verdicts("7a", 2, "Lp"),
            lambda f: not all(x["mono_tol"] for x in f["figures"]["7a"]),
        ),
        (
            "Fig. 7a: e_l^max exceeds e_0^max for Lp = 4 and 8",
            peaks("7a", slice(2, None)),
            lambda f: all(x["peak_over_e0"] > 1 for x in f["figures"]["7a"][2:]),
        ),
        (
            "Fig. 7a (implied by choosing Lp=2): Lp = 1, 2 do not exceed e_0^max",
            peaks("7a", slice(None, 2)),
            lambda f: all(x["peak_over_e0"] <= 1 + 1e-9 for x in f["figures"]["7a"][:2]),
        ),
        (
            "Fig. 7b: (1,8,2,8) very fast monotonic convergence, l=0..40",
            lambda f: _mono(c(f, "7b", 3)),
            lambda f: c(f, "7b", 3)["mono_tol"],
        ),
        (
            "Fig. 7b: Lv = 1, 2, 4 (the paper does not word a verdict)",
            verdicts("7b", 3, "Lv", slice(None, 3)),
            lambda f: None,
        ),
        (
            f"e_40^max for (1,8,2,8): {PAPER_E40} rad (agree: within x{E40_FACTOR:g})",
            lambda f: f"{c(f, '7b', 3)['e_last']:.4g} rad",
            lambda f: 1 / E40_FACTOR <= c(f, "7b", 3)["e_last"] / PAPER_E40 <= E40_FACTOR,
        ),
    ]


def table_rows(summary: dict) -> list[tuple[str, dict[str, str], dict[str, bool | None]]]:
    """Every row of the comparison, evaluated for every variant in ``summary``.

    Returns (the paper's statement, variant -> cell, variant -> agrees or None).
    """
    vs = summary["variants"]
    return [
        (label, {v: cell(f) for v, f in vs.items()}, {v: agree(f) for v, f in vs.items()})
        for label, cell, agree in _row_specs(summary)
    ]


def render_table(summary: dict) -> str:
    """The markdown comparison table: the paper | default (sign, tanh) | position (sign)."""
    lines = [
        "| # | the paper's statement or number | ours (sign) | ours (tanh) | agrees? "
        f"| ours ({POSITION_COLUMN}) | agrees? ({POSITION_COLUMN}) |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, (label, cells, agree) in enumerate(table_rows(summary), 1):
        default = _agree([agree[f] for f in FRICTIONS])
        pos = _agree([agree[POSITION_COLUMN]], (POSITION_COLUMN,))
        lines.append(
            f"| {i} | {label} | {cells['sign']} | {cells['tanh']} | {default} "
            f"| {cells[POSITION_COLUMN]} | {pos} |"
        )
    return "\n".join(lines)


def agreement_counts(summary: dict) -> dict[str, tuple[int, int, list[int]]]:
    """variant -> (rows agreeing, rows with a verdict, numbers of the rows not agreeing)."""
    rows = table_rows(summary)
    out: dict[str, tuple[int, int, list[int]]] = {}
    for v in summary["variants"]:
        judged = [(i, r[2][v]) for i, r in enumerate(rows, 1) if r[2][v] is not None]
        out[v] = (sum(a for _, a in judged), len(judged), [i for i, a in judged if not a])
    return out


def render_agreement(summary: dict) -> str:
    """How many of the comparison table's rows each variant agrees with."""
    lines = [
        "| variant | reading | rows agreeing | rows not agreeing (#) |",
        "|---|---|---|---|",
    ]
    for v, (n, tot, bad) in agreement_counts(summary).items():
        desc = summary["variant_descriptions"][v]
        lines.append(f"| {v} | {desc} | {n} of {tot} | {', '.join(map(str, bad))} |")
    return "\n".join(lines)


def render_curves(summary: dict) -> str:
    """Every curve of Figs. 5b-7b for every variant: e_0, strict/tol/floor verdicts, peak/e_0."""
    vs = summary["variants"]
    first = next(iter(vs.values()))
    lines = [
        "| figure | gains | " + " | ".join(vs) + " |",
        "|---|---|" + "---|" * len(vs),
    ]
    yn = {True: "Y", False: "N"}
    for fig, curves in first["figures"].items():
        for i, c0 in enumerate(curves):
            cells = []
            for f in vs.values():
                x = f["figures"][fig][i]
                mono = "/".join(yn[x[k]] for k in ("mono_strict", "mono_tol", "mono_floor"))
                cells.append(f"{_g(x['e0'])}; {mono}; x{x['peak_over_e0']:.3g}")
            g = ",".join(f"{v:g}" for v in c0["gains"])
            lines.append(f"| {fig} | ({g}) | " + " | ".join(cells) + " |")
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


def generated_tables(summary: dict) -> dict[str, str]:
    """Every table the report holds, by name (``--check`` finds each in the report)."""
    return {
        "comparison table": render_table(summary),
        "agreement counts": render_agreement(summary),
        "per-curve verdicts": render_curves(summary),
        "readings table": render_readings(summary),
    }


def render_report(summary: dict, template: str) -> str:
    """Fill the template's ``{{TABLE}}``, ``{{AGREEMENT}}``, ``{{CURVES}}``,
    ``{{READINGS}}``, ``{{CONFIG}}`` and ``{{MONO_ATOL}}``."""
    cfg = summary["config"]
    config = (
        f"grid n_samples = {cfg['n_samples']} (fixed-step RK4), tanh width = "
        f"{cfg['friction_eps']} (rad/s of dq, or rad of q in the position reading), "
        f"tolerant-monotone atol = {cfg['mono_atol']:g} rad, "
        f"floor-monotone floor = {cfg['mono_floor']:g} rad"
    )
    t = generated_tables(summary)
    return (
        template.replace("{{TABLE}}", t["comparison table"])
        .replace("{{AGREEMENT}}", t["agreement counts"])
        .replace("{{CURVES}}", t["per-curve verdicts"])
        .replace("{{READINGS}}", t["readings table"])
        .replace("{{CONFIG}}", config)
        .replace("{{MONO_ATOL}}", f"{cfg['mono_atol']:g}")
    )


#: The report around the generated tables (markdown, shipped as package data);
#: ``{{...}}`` placeholders are filled by :func:`render_report`.
REPORT_TEMPLATE = (Path(__file__).with_name("paper_reproduction.md.in")).read_text()
