"""The committed re-check of TT3000ILC-v0's best policies replays (experiments/v0_recheck.py).

Its best constants, best two-phase schedule and best switch rule are played again by the
referee (one episode each, reset seed 2**32 as committed, and seed 0 for the switch rule:
the task is deterministic) and must give the committed returns; the differences the
results state must follow from those returns.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.tuners.evaluate import evaluate
from agents.tuners.policies import PhaseSchedule, SwitchRule, policy_from_dict

RESULTS = Path(__file__).resolve().parents[1] / "experiments" / "results"
ENV = {"env_id": "TT3000ILC-v0"}
OUT = json.loads((RESULTS / "v0_recheck.json").read_text())
MD = (RESULTS / "v0_recheck.md").read_text()
TOL = 1e-9


def _ret(policy, seed: int = OUT["reset_seed"]) -> float:
    return evaluate(policy, ENV, eval_seed=seed)["episode_return"]


def test_the_committed_results_are_of_the_test_seed_and_the_committed_optimum():
    assert OUT["env_id"] == "TT3000ILC-v0" and OUT["reset_seed"] == 2**32
    opt = json.loads((RESULTS / "v0_optimum.json").read_text())["points"]["refined"]
    assert OUT["committed_constants"]["gains"] == opt["gains"]
    assert OUT["committed_constants"]["return"] == opt["episode_return"]


@pytest.mark.parametrize(
    "key, policy",
    [
        ("best_constants", lambda d: d["gains"]),
        ("best_schedule", lambda d: d["policy"]),
        ("best_switch_rule", lambda d: d["policy"]),
    ],
    ids=["constants", "schedule", "switch-rule"],
)
def test_a_best_policy_replays_to_its_committed_return(key, policy):
    d = OUT[key]
    assert abs(_ret(policy(d)) - d["return"]) <= TOL


def test_the_policies_are_what_they_say():
    s = policy_from_dict(OUT["best_schedule"]["policy"])
    assert isinstance(s, PhaseSchedule) and s.switch_at == [OUT["best_schedule"]["switch_at"]]
    w = policy_from_dict(OUT["best_switch_rule"]["policy"])
    assert isinstance(w, SwitchRule)
    lo, hi = OUT["threshold_range"]
    assert lo <= w.threshold <= hi
    assert all(0.0 <= g <= 20.0 for g in OUT["best_constants"]["gains"])
    for p in (s.phases[0], s.phases[1], w.high, w.low):
        assert all(0.0 <= g <= 20.0 for g in p)


def test_the_switch_rule_is_deterministic_across_seeds():
    rule = OUT["best_switch_rule"]["policy"]
    assert _ret(rule, 0) == _ret(rule, 2**32)


def test_the_stated_differences_follow_from_the_returns():
    c = OUT["committed_constants"]["return"]
    b = OUT["best_constants"]["return"]
    for key in ("best_constants", "best_schedule", "best_switch_rule"):
        r = OUT[key]["return"]
        assert abs(OUT[key]["vs_committed_constants"] - (r - c)) <= 1e-12
        assert abs(OUT[key]["vs_best_constants"] - (r - b)) <= 1e-12
        assert f"| {r:.4f} | {r - c:+.4f} | {r - b:+.4f} |" in MD
    assert b >= c  # the local search starts at the committed optimum


def test_the_best_schedule_is_the_best_of_every_switch_trial():
    per_k = OUT["schedule_per_k"]
    assert [d["k"] for d in per_k] == list(range(1, 40))
    best = max(per_k, key=lambda d: d["return"])
    assert best["k"] == OUT["best_schedule"]["switch_at"]
    assert best["return"] == OUT["best_schedule"]["return"]
