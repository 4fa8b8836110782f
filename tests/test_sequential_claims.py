"""The sequential study's numbers quoted in docs/study.md are those of the committed
results (experiments/results/sequential/sequential.json), to the rounding quoted."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = " ".join((ROOT / "docs" / "study.md").read_text().split())
DATA = json.loads((ROOT / "experiments" / "results" / "sequential" / "sequential.json").read_text())
S = DATA["summary"]


def _pm(row: dict, prefix: str = "") -> str:
    return f"{row[prefix + 'diff']:+.2f} ± {row[prefix + 'diff_se']:.2f}".replace("+-", "-")


@pytest.mark.parametrize(
    ("task", "row", "quoted"),
    [("digital", "cmaes-switch", "beats the best constants by {}"),
     ("digital", "cmaes-schedule", "gains {} (z 2.6)"),
     ("digital", "cmaes-constant", "finds nothing better ({})"),
     ("family", "cmaes-switch", "is {} against the robust gains"),
     ("family", "cmaes-schedule", "the schedule {}, constant"),
     ("family", "cmaes-constant", "constant CMA-ES {}:")],
)  # fmt: skip
def test_each_paired_difference_quoted(task, row, quoted):
    assert quoted.format(_pm(S[task][row])) in DOC


def test_the_rule_against_the_schedule_and_the_rl_returns():
    sched = S["digital"]["cmaes-schedule"]
    assert S["digital"]["cmaes-schedule"]["vs_sequential"] == "cmaes-switch"
    assert f"the rule is {-sched['seq_diff']:+.2f} ± {sched['seq_diff_se']:.2f} above" in DOC
    means = {k: v["mean"] for k, v in S["digital"].items()}
    for algo in ("PPO", "SAC", "TD3"):
        a, b = (means[f"{algo.lower()}-res s{s}"] for s in (0, 1))
        assert f"{algo} returns {a:.1f} and {b:.1f}" in DOC or f"{algo} {a:.1f} and {b:.1f}" in DOC
    assert f"against {means['best-constants']:.2f} for the best constants" in DOC
    assert f"{means['cmaes-switch']:.2f} for the switch rule" in DOC
    assert f"its IQM, {S['digital']['cmaes-switch']['iqm'][0]:.2f}" in DOC
    v0 = {k: v["mean"] for k, v in S["v0"].items()}
    fits = {v0[m] for m in ("cmaes-constant", "cmaes-schedule", "cmaes-switch")}
    (fit,) = fits  # all three answer their warm start
    assert f"at {fit:.3f}, {v0['best-constants'] - fit:.3f} below the best constants" in DOC
    assert S["digital"]["best-constants"]["n"] == 128  # the test set
    fam = DATA["results"]["family"]["cmaes-switch"]["policy"]
    assert fam["kind"] == "switch_rule" and np.all(np.array(fam["low"])[[0, 2]] > fam["high"][0])
