"""The held-out test set and the referee on it: seed splits, verdicts, committed re-scores."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from agents.study.jobstore import read_job_file
from agents.tuners.budget import episode_seed, training_seed
from agents.tuners.evaluate import deterministic, evaluate, judge, split_seeds, verdict
from agents.tuners.policies import PhaseSchedule, SwitchRule
from ilc_gym.envs import splits

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
DIGITAL = {"env_id": "TT3000DigitalILC-v0"}
BEST = (3528.342200436486, 105.05556097171699, 3428.0676446224734, 51.13116065492406)


def test_validation_and_test_seeds_are_disjoint_and_above_every_seed_a_tuner_meets():
    test, val = splits.test_seeds(), splits.validation_seeds()
    assert len(test) == splits.N_TEST == 128 and len(val) == splits.N_VALIDATION == 64
    assert not set(test) & set(val)
    assert min(test + val) >= splits.HELD_OUT_START == 2**32
    assert all(splits.is_held_out(s) for s in test + val)
    # a tuner's episode and training seeds are uint32 draws: below every held-out seed
    rng = np.random.default_rng(0)
    for s, k in rng.integers(0, 2**31, size=(200, 2)):
        assert episode_seed(int(s), int(k)) < splits.HELD_OUT_START
        assert training_seed(int(s), int(k)) < splits.HELD_OUT_START
        assert not splits.is_held_out(episode_seed(int(s), int(k)))


def test_a_deterministic_task_has_one_test_episode_and_a_noisy_one_128():
    assert deterministic({}) and split_seeds({}) == [2**32]
    assert deterministic({"env_id": "Vertical2LinkILC-v0"})
    assert not deterministic(DIGITAL) and len(split_seeds(DIGITAL)) == 128
    # noise on the idealized task makes it a noisy task
    assert not deterministic({"measurement_noise": [1e-6, 1e-5]})
    assert split_seeds(DIGITAL, "validation") == splits.validation_seeds()
    with pytest.raises(ValueError, match="split must be one of"):
        split_seeds(DIGITAL, "train")


def test_verdict_states_mean_standard_error_and_iqm_of_the_returns():
    r = np.random.default_rng(1).normal(-11.0, 2.0, size=37)
    v = verdict(r, "test", r < -13.0)
    np.testing.assert_allclose(v["mean"], r.mean(), rtol=1e-14)
    np.testing.assert_allclose(v["se"], sps.sem(r), rtol=1e-12)
    np.testing.assert_allclose(v["iqm"], sps.trim_mean(r, 0.25), rtol=1e-12)
    assert v["n"] == 37 and v["diverged"] == int((r < -13.0).sum()) and v["returns"] == r.tolist()
    assert verdict([-3.0], "test")["se"] == 0.0
    with pytest.raises(ValueError, match="finite"):
        verdict([1.0, np.nan], "test")


@pytest.mark.parametrize(
    "answer",
    [BEST, SwitchRule(BEST, (900.0, 60.0, 900.0, 30.0), 2e-5),
     PhaseSchedule([BEST, (900.0, 60.0, 900.0, 30.0)], [10])],
    ids=["constant", "switch", "schedule"],
)  # fmt: skip
def test_judge_gives_each_test_seeds_episode_bit_for_bit(answer):
    v = judge(answer, DIGITAL, n=3)
    assert v["n"] == 3
    for i, s in enumerate(splits.test_seeds(n=3)):
        assert v["returns"][i] == evaluate(answer, DIGITAL, eval_seed=s)["episode_return"]


def test_every_answer_meets_the_same_test_seeds():
    from agents.tuners import evaluate as ev

    a = judge(BEST, DIGITAL, n=4)
    b = judge(np.array(BEST) * 0.5, DIGITAL, n=4)
    ev._VERDICTS.clear()  # simulate again, not from the memo
    again = judge(BEST, DIGITAL, n=4)
    assert a == again  # the same seeds, the same bits
    assert a["returns"] != b["returns"]


def test_a_remembered_verdict_is_the_same_and_cannot_be_edited_through_a_copy():
    from agents.tuners import evaluate as ev

    ev._VERDICTS.clear()
    first = judge(list(BEST), DIGITAL, n=2)
    first["returns"][0] = 0.0  # the caller's copy
    second = judge(np.array(BEST), DIGITAL, n=2)  # the same gains as an array: remembered
    assert len(ev._VERDICTS) == 1 and second["returns"][0] != 0.0
    ev._VERDICTS.clear()
    assert judge(tuple(BEST), DIGITAL, n=2) == second


def _rescore_module():
    spec = importlib.util.spec_from_file_location(
        "rescore_test_set", ROOT / "experiments" / "rescore_test_set.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_rescored_job_is_byte_identical_to_a_fresh_one(tmp_path):
    pytest.importorskip("optuna")
    from agents.study import ladder

    out = tmp_path / "lad"
    # keys in sorted order: a bare record's job is rebuilt from command.json, which is
    # written sorted (a job file's own header, where it has one, is kept as it is)
    kw = '{"budget": 10, "n_samples": 201}'
    argv = ["--methods", "grid", "optuna-tpe", "--budgets", "20", "--seeds", "2",
            "--env", "TT3000ILC-v0", "--env-kwargs", kw, "--out", str(out)]  # fmt: skip
    assert ladder.main(argv) == 0
    jobs = sorted((out / "jobs").glob("*.json"))
    fresh = {p.name: p.read_bytes() for p in jobs}
    for p in jobs:  # the bare record of the same job, without its verdict
        rec, _ = read_job_file(p)
        assert rec["test"]["split"] == "test" and rec["test"]["n"] == 1
        assert rec["test"]["mean"] == rec["episode_return"]  # deterministic: one episode
        p.write_text(json.dumps({k: v for k, v in rec.items() if k != "test"}, indent=1))
    mod = _rescore_module()
    assert mod.rescore_folder(out, {}) == (len(jobs), 0)
    assert {p.name: p.read_bytes() for p in jobs} == fresh
    assert mod.rescore_folder(out, {}) == (0, len(jobs))  # a resume: nothing to do


@pytest.mark.parametrize("folder", ["ladder_digital", "ladder_v0", "compare_digital_quick",
                                    "compare_digital"])  # fmt: skip
def test_every_committed_answer_carries_its_test_verdict(folder):
    paths = sorted((RESULTS / folder / "jobs").glob("*.json"))
    assert paths
    for p in paths:
        rec, job = read_job_file(p)
        assert job is not None, f"{p.name}: not a checked job file"
        t = rec["test"]
        assert t["split"] == "test"
        if "unavailable" not in t:
            assert t["n"] == len(t["returns"]) == (1 if folder == "ladder_v0" else 128)
            assert t["mean"] == pytest.approx(np.mean(t["returns"]), rel=1e-12)


@pytest.mark.parametrize("key", ["optuna-cmaes__b20000__s0", "grid__b1000__s3",
                                 "heuristic__b5000__s1"])  # fmt: skip
def test_a_committed_verdict_reproduces_on_its_first_test_seeds(key):
    from agents.study.ladder import record_answer

    rec, _ = read_job_file(RESULTS / "ladder_digital" / "jobs" / f"{key}.json")
    v = judge(record_answer(rec), DIGITAL, n=4)
    assert v["returns"] == rec["test"]["returns"][:4]


def test_the_tuners_page_judge_example_runs_as_written(capsys):
    text = (ROOT / "docs" / "tuners.md").read_text()
    import re

    block = next(b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)
                 if "from agents import judge" in b)  # fmt: skip
    exec(block, {})
    line = capsys.readouterr().out.strip()
    assert re.fullmatch(r"[+-]\d+\.\d\d ± \d+\.\d\d", line), line


def test_the_robot_familys_test_set_is_the_one_headroom_and_sequential_judge_on():
    h = json.loads((RESULTS / "headroom_digital" / "headroom.json").read_text())
    assert [e["heldout_index"] for e in h["evals"]] == list(range(splits.FAMILY_TEST_DRAWS))
    assert all(e["eval_seeds"] == list(splits.FAMILY_TEST_SEEDS) for e in h["evals"])
    from agents.study.sequential import SequentialConfig

    sets = SequentialConfig().eval_sets("family")
    assert [kw["heldout_index"] for kw, _ in sets] == list(range(splits.FAMILY_TEST_DRAWS))
    assert all(seeds == list(splits.FAMILY_TEST_SEEDS) for _, seeds in sets)
