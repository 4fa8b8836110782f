"""The RL study's numbers quoted in the README and docs/study.md are those of the
committed results (experiments/results/rl_study), to the rounding quoted, and the
committed report is what its job files give."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "experiments" / "results" / "rl_study"
DOC = " ".join((ROOT / "docs" / "study.md").read_text().split())
README = " ".join((ROOT / "README.md").read_text().split())
S = json.loads((FOLDER / "rl_study.json").read_text())["summary"]


def _pm(v: dict) -> str:
    return f"{v['mean']:+.2f} ± {v['se_seeds']:.2f}"


def _share(r: dict) -> str:
    h = r["headroom_share"]
    return f"{h['share']:.0%} [{h['ci95'][0]:.0%}, {h['ci95'][1]:.0%}]".replace("%", " %")


def test_the_report_is_what_the_job_files_give():
    pytest.importorskip("stable_baselines3")
    from agents.study import rl_study
    from agents.study.jobstore import JobStore

    store = JobStore(FOLDER / "jobs", describe=lambda k: {"key": k, "judged_on": "test set"})
    records = {p.stem: store.load(p.stem) for p in sorted((FOLDER / "jobs").glob("*.json"))}
    assert len(records) == 37 and "the committed folder holds the 37 done so far" in DOC
    assert json.loads(json.dumps(rl_study.summarize(records))) == S
    assert (FOLDER / "rl_study.md").read_text() == rl_study.render(S)


def test_ppo_on_the_benchmark():
    r = S["digital"]["ppo-zoo"]
    last = sum(s == 301_056 for s in r["selected_train_steps"])
    assert r["n_seeds"] == 5 and last == 4 and 200_080 in r["selected_train_steps"]
    assert "four of the five seeds chose their last checkpoint" in DOC
    assert min(r["vs_best-constants"]["per_seed"]) > 0  # every seed beats the constants
    vb, vs = _pm(r["vs_best-constants"]), r["vs_cmaes-switch"]
    short = f"{-vs['mean']:.2f} ± {vs['se_seeds']:.2f} short of"
    for text in (DOC, README):
        assert f"constants by {vb} on the test set (5 seeds)" in text
        assert short in text
    lo, hi = min(r["vs_best-constants"]["per_seed"]), max(r["vs_best-constants"]["per_seed"])
    assert f"(by {lo:+.2f} to {hi:+.2f}), {vb} in all" in DOC
    assert f"its IQM, {r['iqm'][0]:.2f}," in DOC


def test_the_robot_family_and_v0():
    fam = S["family"]["ppo-zoo"]
    assert f"takes {_share(fam)} of the headroom" in README
    assert f"robust constants by {_pm(fam['vs_best-constants'])}" in DOC
    assert f"switch rule by {_pm(fam['vs_cmaes-switch'])}" in DOC
    assert f"{_share(fam)} of the headroom" in DOC
    assert f"(5 seeds) beats the robust constants by {_pm(fam['vs_best-constants'])}" in DOC
    v0 = S["v0"]["ppo-zoo"]
    per = v0["test_means"]
    assert v0["n_seeds"] == 5 and round(v0["mean"], 3) == -11.187
    assert f"(5 seeds) {v0['mean']:.3f}" in README and "-11.187 over 5 seeds" in DOC
    assert f"it returns {v0['mean']:.3f} ({min(per):.3f} to {max(per):.3f}), " in DOC
    assert f"{_pm(v0['vs_best-constants'])} over the best" in DOC


def test_sac_and_td3_answer_their_start_and_the_ablation():
    for algo in ("sac", "td3"):
        r = S["digital"][f"{algo}-zoo"]
        assert all(s is not None and s < 1000 for s in r["selected_train_steps"])
        assert f"{algo.upper()} {_pm(r['vs_best-constants'])}" in DOC
    abl = {n.removeprefix("ppo "): r for n, r in S["digital"].items() if n.startswith("ppo ")}
    assert f"returns {abl['old']['mean']:.1f}; the residual mode alone" in DOC
    for name in ("+residual", "+small-std", "+normalize", "+end-terminal"):
        assert f"{abl[name]['mean']:.1f}" in DOC
    assert (
        f"together return {abl['zoo']['mean']:.2f}, {_pm(abl['zoo']['vs_best-constants'])}" in DOC
    )


def test_ppo_trained_to_a_million_steps():
    long = json.loads((ROOT / "experiments/results/rl_study_long/rl_study.json").read_text())
    r = long["summary"]["digital"]["ppo-zoo"]
    assert r["n_seeds"] == 1 and r["selected_train_steps"] == [375_136]
    assert r["train_steps"] == [1_001_472] and round(r["wall_s"][0] / 60) == 46
    assert "(seed 0, 46 minutes," in DOC
    assert f"returns {r['mean']:.3f} on the test set" in DOC
    assert f"+{r['vs_best-constants']['mean']:.2f} over the best constants" in DOC
    assert f"{-r['vs_cmaes-switch']['mean']:.2f} short of the switch rule" in DOC
    short = S["digital"]["ppo-zoo"]["vs_best-constants"]["per_seed"][0]  # seed 0, 3e5 steps
    assert f"(the same seed at 300,000 steps: {short:+.2f})" in DOC
