"""``ilc-gym leaderboard``: a user's ladder beside the committed baselines, normalized."""

from __future__ import annotations

import json

import numpy as np

from agents.study import leaderboard, scores
from agents.study.ladder import main as ladder_main


def test_leaderboard_puts_a_new_method_among_the_committed_baselines(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(leaderboard.ARCHIVE[0].parents[2] / "examples"
                                    / "ilc_gym_random_tuner"))  # fmt: skip
    runs = tmp_path / "mine"
    assert ladder_main(["--methods", "ilc_gym_random_tuner:RandomSearch", "--budgets", "40", "80",
                        "--seeds", "2", "--seeds-large", "2", "--out", str(runs)]) == 0  # fmt: skip
    out = tmp_path / "lb"
    assert leaderboard.main([str(runs), "--out", str(out)]) == 0
    doc = json.loads((out / "leaderboard.json").read_text())
    digital = doc["table"]["TT3000DigitalILC-v0"]
    mine = digital["ilc_gym_random_tuner:RandomSearch"]
    assert set(mine) == {"40", "80"} and mine["80"]["n"] == 2
    records = json.loads((runs / "ladder.json").read_text())["records"]
    r80 = sorted(scores.normalized_score("TT3000DigitalILC-v0", r["episode_return"])
                 for r in records if r["budget"] == 80)  # fmt: skip
    lo, hi = mine["80"]["IQM"][1:]
    assert r80[0] - 1e-12 <= lo <= hi <= r80[-1] + 1e-12
    assert "optuna-cmaes" in digital and "TT3000ILC-v0" in doc["table"]  # the archive
    assert doc["scores_version"] == scores.SCORES_VERSION
    for curve in doc["ecdf"].values():
        y = np.array(curve["fraction"])
        assert np.all((0 <= y) & (y <= 1)) and np.all(np.diff(y) >= 0)
    assert (out / "leaderboard_ecdf.png").stat().st_size > 0
    md = (out / "leaderboard.md").read_text()
    assert "| method | 40 | 80 | 200 | 1000 | 5000 | 20000 |" in md
    assert "| ilc_gym_random_tuner:RandomSearch | " in md
