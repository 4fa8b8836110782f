"""Tables, JSON and plots of ``ilc-gym headroom`` (:mod:`agents.study.headroom`).

Two kinds of interval, both 95 % percentile bootstraps from :mod:`agents.study.stats`:

- **over draws** (the family question: would another sample of robots give the same
  number?): per-draw values (mean over the evaluation seeds) resampled across draws,
  for the headroom, each method's gain over the robust gains and its share;
- **stratified** (rliable's convention, draws = tasks, evaluation seeds = runs): the
  returns themselves, seeds resampled within each draw.

Next to the return mean, the normalized score (:mod:`agents.study.scores`) of each
method's mean return, when the study is scored as the robot family's references are
(:func:`score_task`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.study import scores
from agents.study.jobstore import JobStore, atomic_write_text, read_job_file, write_json_atomic
from agents.study.stats import iqm, mean, performance_profile, stratified_bootstrap_ci
from ilc_gym.common.folder import save_figure

__all__ = ["score_task", "share_ci", "summarize", "write_outputs"]

REPS = 2000
#: the split of the draws: those whose peak inverse-dynamics torque is near U_max
PEAK_SPLIT = 0.76
#: the robot family's references are scored on the digital task, held-out draws 0-15 and
#: evaluation seeds 9000-9002 (``scored_as`` of :data:`agents.study.scores.FAMILY`)
SCORED_ENV, SCORED_DRAWS, SCORED_EVAL_SEEDS = "TT3000DigitalILC-v0", 16, 3


def score_task(cfg: Any) -> str | None:
    """:data:`agents.study.scores.FAMILY` if the study's mean return is comparable with its
    references (the digital task's family, every one of the 16 held-out draws, 3
    evaluation seeds each), else None (no score)."""
    same = (cfg.env_id, cfg.n_heldout, cfg.eval_seeds) == (
        SCORED_ENV, SCORED_DRAWS, SCORED_EVAL_SEEDS)  # fmt: skip
    return scores.FAMILY if same and scores.FAMILY in scores.references() else None


def share_ci(gain: np.ndarray, head: np.ndarray, reps: int = REPS, seed: int = 0) -> tuple:
    """(mean gain / mean headroom, lo, hi): draws resampled jointly (paired)."""
    gain, head = np.asarray(gain, float), np.asarray(head, float)
    point = float(gain.mean() / head.mean()) if head.mean() != 0 else float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(gain), size=(reps, len(gain)))
    den = head[idx].mean(axis=1)
    ok = den != 0
    rep = gain[idx].mean(axis=1)[ok] / den[ok]
    lo, hi = np.quantile(rep, [0.025, 0.975]) if rep.size else (np.nan, np.nan)
    return point, float(lo), float(hi)


def _ci(values: np.ndarray, func: Any, seed: int) -> tuple[float, float, float]:
    return stratified_bootstrap_ci(np.asarray(values, float), func, reps=REPS, seed=seed)


def summarize(evals: list[dict[str, Any]], task: str | None = None) -> dict[str, Any]:
    """Every aggregate of the study from the per-draw evaluations; with ``task`` (see
    :func:`score_task`), the normalized score of each method's mean return too."""
    methods = list(evals[0]["returns"])
    ret = {m: np.array([e["returns"][m] for e in evals]).T for m in methods}  # (E, draws)
    per_draw = {m: r.mean(axis=0) for m, r in ret.items()}
    head = per_draw["oracle"] - per_draw["robust"]
    sat = np.array([any(e["trial0_saturates"]) for e in evals])
    peak = np.array([e["peak_torque_ratio"] for e in evals]) >= PEAK_SPLIT
    groups = {"all": np.ones_like(sat), f"peak torque >= {PEAK_SPLIT} U_max": peak,
              f"peak torque < {PEAK_SPLIT} U_max": ~peak, "trial-0 saturating": sat,
              "trial-0 not saturating": ~sat}  # fmt: skip
    headroom = {}
    for g, mask in groups.items():
        if mask.sum() == 0:
            continue
        h = head[mask]
        rel = float(h.mean() / abs(per_draw["oracle"][mask].mean()))
        headroom[g] = {"n_draws": int(mask.sum()), "IQM": _ci(h, iqm, 1), "mean": _ci(h, mean, 2),
                       "relative_mean": rel}  # fmt: skip
    table = {}
    for k, m in enumerate(methods):
        gain = per_draw[m] - per_draw["robust"]
        row = {
            "return_IQM": stratified_bootstrap_ci(ret[m], iqm, reps=REPS, seed=10 + k),
            "return_mean": stratified_bootstrap_ci(ret[m], mean, reps=REPS, seed=40 + k),
            "gain_IQM": _ci(gain, iqm, 70 + k), "gain_mean": _ci(gain, mean, 100 + k),
        }  # fmt: skip
        for g, mask in groups.items():
            if mask.sum() and m not in ("robust",):
                row[f"share_{g}"] = share_ci(gain[mask], head[mask], seed=130 + k)
        table[m] = row
    scored = {}
    if task is not None:  # the mean over every draw and seed (the same seeds per draw)
        scored = {"score_task": task, "scores_version": scores.SCORES_VERSION,
                  "score_mean": {m: scores.normalized_score(task, float(ret[m].mean()))
                                 for m in methods}}  # fmt: skip
    return {
        "methods": methods, **scored, "headroom": headroom, "table": table,
        "per_draw": [
            {"heldout_index": e["heldout_index"], "peak_torque_ratio": e["peak_torque_ratio"],
             "trial0_saturates": e["trial0_saturates"],
             "trial0_saturated_share": e["trial0_saturated_share"],
             **{m: float(per_draw[m][j]) for m in methods},
             "headroom": float(head[j])}
            for j, e in enumerate(evals)
        ],
    }  # fmt: skip


def _f(t: tuple) -> str:
    return f"{t[0]:.2f} [{t[1]:.2f}, {t[2]:.2f}]"


def _markdown(s: dict[str, Any], cfg: Any, wall: tuple[float, float], oracles: list[dict]) -> str:
    methods = s["methods"]
    scored = "score_mean" in s
    n_e = cfg.eval_seeds
    lines = [
        "# Headroom of tuning on the robot family (held-out draws)", "",
        f"Task `{cfg.env_id}` with `robot_family`; {cfg.n_heldout} held-out draws "
        f"(indices 0-{cfg.n_heldout - 1}, never seen in training), {n_e} evaluation seeds per "
        f"draw and method (common seeds {', '.join(str(9000 + j) for j in range(n_e))}); "
        f"tuner seed {cfg.tuner_seed} (1 seed per tuner and draw), tuner budget "
        f"{cfg.tuner_budget} ILC trials, episodes of {cfg.horizon} trials. Robust gains: CMA-ES "
        f"(popsize {cfg.popsize}, {cfg.robust_generations} generations) on {cfg.n_train} training "
        f"robots; oracles: CMA-ES (popsize {cfg.popsize}, {cfg.oracle_generations} generations, "
        f"{cfg.oracle_seeds} search seed(s)) per draw, started at the best of the robust, "
        f"nominal and rule gains; meta-trained RL ({', '.join(cfg.meta_methods)}): "
        f"{cfg.ppo_timesteps} training steps each on training robots. Wall time: "
        f"{wall[0]:.0f} s (the sum over the pieces in jobs/, each timed when it ran; this "
        f"last sitting: {wall[1]:.0f} s).", "",
        "## Headroom = oracle - robust (return units; bootstrap over draws)", "",
        "| draws | n | IQM [95 % CI] | mean [95 % CI] | mean / abs(oracle return) |",
        "|---|---|---|---|---|",
    ]  # fmt: skip
    for g, h in s["headroom"].items():
        lines.append(f"| {g} | {h['n_draws']} | {_f(h['IQM'])} | {_f(h['mean'])} | "
                     f"{100 * h['relative_mean']:.1f} % |")  # fmt: skip
    share_cols = [k for k in ("all", f"peak torque >= {PEAK_SPLIT} U_max", "trial-0 saturating")
                  if k in s["headroom"]]  # fmt: skip
    lines += [
        "", "## Methods on the held-out draws", "",
        "Return: stratified bootstrap (seeds within draws). Gain = method - robust per draw "
        "and share = mean gain / mean headroom: bootstrap over draws (paired).", "",
        "| method | return IQM | return mean | " + ("score (mean) | " if scored else "")
        + "gain IQM | gain mean | " + " | ".join(f"share ({k})" for k in share_cols) + " |",
        "|---|---|---|---|---|" + "---|" * (len(share_cols) + int(scored)),
    ]  # fmt: skip
    for m in methods:
        r = s["table"][m]
        shares = " | ".join(_f(r[f"share_{k}"]) if f"share_{k}" in r else "-" for k in share_cols)
        score = f"{s['score_mean'][m]:.3f} | " if scored else ""
        lines.append(f"| {m} | {_f(r['return_IQM'])} | {_f(r['return_mean'])} | {score}"
                     f"{_f(r['gain_IQM'])} | {_f(r['gain_mean'])} | {shares} |")  # fmt: skip
    if scored:
        oracle = abs(s["score_mean"].get("oracle", np.nan) - 1.0) < 1e-9  # the best known?
        lines += ["", f"Score (mean): the normalized score of the return mean (version "
                  f"{s['scores_version']}, agents/study/scores.json): 0 = the centre of the "
                  "action box, 1 = the best known policy of the family"
                  + (" (the per-draw oracles' mean return)." if oracle else ".")]  # fmt: skip
    others = [m for m in methods if m not in ("robust", "oracle")]
    lines += ["", "## Per draw (mean return over the evaluation seeds)", "",
              "| draw | peak torque / U_max | trial-0 saturated share | robust | oracle | "
              "headroom | " + " | ".join(others) + " |",
              "|---|---|---|---|---|---|" + "---|" * (len(methods) - 2)]  # fmt: skip
    for d in s["per_draw"]:
        rest = " | ".join(f"{d[m]:.2f}" for m in methods if m not in ("robust", "oracle"))
        lines.append(f"| {d['heldout_index']} | {d['peak_torque_ratio']:.2f} | "
                     f"{np.mean(d['trial0_saturated_share']):.3f} | {d['robust']:.2f} | "
                     f"{d['oracle']:.2f} | "
                     f"{d['headroom']:.2f} | {rest} |")  # fmt: skip
    lines += ["", "## Oracle gains (Kp, Kv, Lp, Lv) per draw", "",
              "| draw | gains | search score | candidates |", "|---|---|---|---|"]  # fmt: skip
    for o in oracles:
        g = ", ".join(f"{x:.4g}" for x in o["gains"])
        lines.append(f"| {o['heldout_index']} | ({g}) | {o['search_score']:.2f} | "
                     f"{o['n_candidates']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def _plot(s: dict[str, Any], evals: list[dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    pd = s["per_draw"]
    x = [d["peak_torque_ratio"] for d in pd]
    h = [d["headroom"] for d in pd]
    c = ["C3" if any(d["trial0_saturates"]) else "C0" for d in pd]
    ax1.scatter(x, h, c=c)
    for d in pd:
        ax1.annotate(str(d["heldout_index"]), (d["peak_torque_ratio"], d["headroom"]), fontsize=7)
    ax1.axhline(0.0, color="k", lw=0.5)
    ax1.set_xlabel("peak inverse-dynamics torque / U_max (max over joints)")
    ax1.set_ylabel("headroom = oracle - robust [return]")
    ax1.set_title("red: robust gains saturate at trial 0", fontsize=9)
    oracle = np.array([e["returns"]["oracle"] for e in evals]).T.mean(axis=0)
    taus = np.linspace(-30.0, 5.0, 141)
    for m in s["methods"]:
        if m == "oracle":
            continue
        r = np.array([e["returns"][m] for e in evals]).T - oracle[None, :]
        prof, lo, hi = performance_profile(r, taus, reps=500)
        ax2.plot(taus, prof, label=m)
        ax2.fill_between(taus, lo, hi, alpha=0.15)
    ax2.set_xlabel("tau: return - the draw's oracle return")
    ax2.set_ylabel("fraction of (seed, draw) runs > tau")
    ax2.legend(fontsize=7)
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    save_figure(fig, out / "headroom.png", dpi=110)
    plt.close(fig)


def write_outputs(evals: list[dict[str, Any]], cfg: Any, out: Path, wall: float) -> str:
    """Write headroom.md/.json/.png and oracle_gains.json; return the markdown."""
    from dataclasses import asdict

    store = JobStore(out / "jobs")
    oracles = [store.load(f"oracle__d{e['heldout_index']}") for e in evals]
    s = summarize(evals, score_task(cfg))
    keep = ("heldout_index", "gains", "search_score", "n_candidates", "search_seeds")
    write_json_atomic(out / "oracle_gains.json", [{k: o[k] for k in keep} for o in oracles])
    pieces = [read_job_file(p)[0] for p in sorted((out / "jobs").glob("*.json"))]
    piece_wall = float(sum(p.get("piece_wall_time", 0.0) for p in pieces))
    write_json_atomic(out / "headroom.json", {
        "config": asdict(cfg), "wall_time_this_run": wall, "wall_time_pieces": piece_wall,
        "robust": store.load("robust")["gains"], "rule": store.load("rule"),
        "summary": s, "evals": evals,
    })  # fmt: skip
    md = _markdown(s, cfg, (piece_wall, wall), oracles)
    atomic_write_text(out / "headroom.md", md)
    _plot(s, evals, out)
    return md
