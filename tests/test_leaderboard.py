"""``ilc-gym leaderboard``: a user's ladder beside the committed baselines, normalized."""

from __future__ import annotations

import json

import numpy as np
import pytest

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
    label = leaderboard.method_label("ilc_gym_random_tuner:RandomSearch")  # its installed name
    mine = digital[label]
    assert set(mine) == {"40", "80"} and mine["80"]["n"] == 2
    records = json.loads((runs / "ladder.json").read_text())["records"]
    r80 = sorted(scores.normalized_score("TT3000DigitalILC-v0", r["test"]["mean"])
                 for r in records if r["budget"] == 80)  # fmt: skip
    lo, hi = mine["80"]["IQM"][1:]
    assert r80[0] - 1e-12 <= lo <= hi <= r80[-1] + 1e-12
    assert "optuna-cmaes" in digital and "TT3000ILC-v0" in doc["table"]  # the archive
    assert doc["scores_version"] == scores.SCORES_VERSION
    for curve in doc["ecdf"].values():
        y = np.array(curve["fraction"], dtype=float)
        y = y[np.isfinite(y)]  # NaN past a method's largest budget
        assert y.size and np.all((0 <= y) & (y <= 1)) and np.all(np.diff(y) >= 0)
    assert (out / "leaderboard_ecdf.png").stat().st_size > 0
    md = (out / "leaderboard.md").read_text()
    assert "| method | 40 | 80 | 200 | 1000 | 5000 | 20000 |" in md
    assert f"| {label} | " in md


CENTRE_TUNER = """
import numpy as np


class Centre:
    name = "centre"

    def search(self, task):
        task.evaluate(np.zeros((1, 4)))  # one lucky or unlucky episode: it judges nothing
        return task.gain_space.to_gains(np.zeros(4))
"""


def test_a_tuner_that_never_leaves_the_centre_reaches_no_target_above_score_0(
    tmp_path, monkeypatch
):
    (tmp_path / "centre_tuner.py").write_text(CENTRE_TUNER)
    monkeypatch.syspath_prepend(str(tmp_path))
    runs = tmp_path / "centre"
    assert ladder_main(["--methods", "centre_tuner:Centre", "--budgets", "40", "--seeds", "3",
                        "--out", str(runs)]) == 0  # fmt: skip
    out = tmp_path / "lb"
    assert leaderboard.main([str(runs), "--no-archive", "--out", str(out)]) == 0
    doc = json.loads((out / "leaderboard.json").read_text())
    cell = doc["table"]["TT3000DigitalILC-v0"]["centre_tuner:Centre"]["40"]
    # the centre's test-set mean is the score's 0, to the last bit
    assert cell["IQM"] == [0.0, 0.0, 0.0]
    y = np.array(doc["ecdf"]["TT3000DigitalILC-v0 | centre_tuner:Centre"]["fraction"])
    targets = np.array(doc["targets"])
    # only the target at score 0 is reached: no target above 0, whatever its own episodes
    assert np.nanmax(y) == pytest.approx(np.mean(targets <= 0.0), abs=1e-12)
