"""The normalized score: its committed references and the tables that report it."""

from __future__ import annotations

import numpy as np
import pytest

from agents.study import scores
from agents.tuners.evaluate import judge
from agents.tuners.protocol import EnvConfig, task_constants


def test_the_references_score_zero_and_one_on_every_task():
    refs = scores.references()
    assert set(refs) == {"TT3000DigitalILC-v0", "TT3000ILC-v0", scores.FAMILY}
    for task, ref in refs.items():
        assert ref["best"] > ref["centre"] and ref["centre_source"] and ref["best_source"]
        assert scores.normalized_score(task, ref["centre"]) == 0.0
        assert scores.normalized_score(task, ref["best"]) == pytest.approx(1.0, abs=1e-12)


def test_the_committed_centre_is_the_test_set_mean_at_the_centre_of_the_box():
    env = {"env_id": "TT3000DigitalILC-v0"}
    space, _, _ = task_constants(EnvConfig.from_env_kwargs(env))
    v = judge(space.to_gains(np.zeros(4)), env)
    ref = scores.references()["TT3000DigitalILC-v0"]
    assert v["n"] == 128
    assert v["mean"] == ref["centre"] and v["se"] == ref["centre_se"]  # the same bits


def test_the_best_known_policy_scores_1_on_its_own_test_set_mean():
    import json
    from pathlib import Path

    doc = json.loads((Path(__file__).resolve().parents[1] / "experiments" / "results"
                      / "sequential" / "sequential.json").read_text())  # fmt: skip
    switch = doc["summary"]["digital"]["cmaes-switch"]
    assert scores.normalized_score("TT3000DigitalILC-v0", switch["mean"]) == 1.0


def test_only_the_nominal_tasks_have_a_score():
    assert scores.task_key({}) == "TT3000ILC-v0"
    assert scores.task_key({"env_id": "TT3000DigitalILC-v0"}) == "TT3000DigitalILC-v0"
    assert scores.task_key({"env_id": "TT3000DigitalILC-v0", "budget": 10}) is None
    with pytest.raises(ValueError, match="no normalized-score references"):
        scores.normalized_score("Vertical2LinkILC-v0", -1.0)
