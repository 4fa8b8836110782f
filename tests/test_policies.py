"""Gain policies in the protocol: the referee plays them as it plays gains, a tuner may
answer with one, the sequential baselines fit them within their budget, and the env's
residual action mode is a bounded log-factor around base gains."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym  # noqa: F401
from agents.tuners.budget import episode_seed, training_seed
from agents.tuners.evaluate import evaluate, policy_episodes
from agents.tuners.methods import run_tuner
from agents.tuners.plugins import referee
from agents.tuners.policies import (
    ConstantGains,
    GainPolicy,
    PhaseSchedule,
    SwitchRule,
    as_policy,
    policy_from_dict,
)
from agents.tuners.protocol import EnvConfig, TuningResult
from agents.tuners.sequential import SequentialConfig, SequentialTuner

DIGITAL = {"env_id": "TT3000DigitalILC-v0"}
V0 = {"env_id": "TT3000ILC-v0"}
BEST = [3528.342200436486, 105.05556097171699, 3428.0676446224734, 51.13116065492406]
SOFT = [1000.0, 60.0, 1000.0, 20.0]


def test_constant_policy_is_the_gains_bit_for_bit():
    a = evaluate(BEST, DIGITAL, eval_seed=3)
    b = evaluate(ConstantGains(BEST), DIGITAL, eval_seed=3)
    assert a["episode_return"] == b["episode_return"]
    assert a["e_max"] == b["e_max"]


def test_phase_schedule_is_its_open_loop_schedule_bit_for_bit():
    sched = np.array([BEST] * 7 + [SOFT] * 33)
    a = evaluate(sched, DIGITAL, eval_seed=5)
    b = evaluate(PhaseSchedule([BEST, SOFT], [7]), DIGITAL, eval_seed=5)
    assert a["episode_return"] == b["episode_return"] and a["e_max"] == b["e_max"]
    # the applied gains pass through the env's float32 action: rtol 1e-6
    np.testing.assert_allclose(np.array(b["gains"])[6:8], np.array([BEST, SOFT]), rtol=1e-6)


def test_switch_rule_thresholds_and_latch():
    """Threshold 1 rad: every error is below it, so the rule switches after trial 0 (the
    phase schedule switching at 1); 1e-12 rad: never reached, so the high gains
    throughout. The latch holds once switched, whatever the error does next."""
    hi = SwitchRule(BEST, SOFT, 1.0)
    assert evaluate(hi, DIGITAL)["e_max"] == evaluate(PhaseSchedule([BEST, SOFT], [1]),
                                                      DIGITAL)["e_max"]  # fmt: skip
    lo = SwitchRule(BEST, SOFT, 1e-12)
    assert evaluate(lo, DIGITAL)["episode_return"] == evaluate(BEST, DIGITAL)["episode_return"]
    rule = SwitchRule(BEST, SOFT, 1e-4)
    rule.reset(2)
    obs = np.zeros((2, 10), np.float32)
    obs[:, 0] = [-3.0, -5.0]  # log10 e: 1e-3 (above) and 1e-5 (below the threshold)
    assert np.array_equal(rule.gains(0, obs), np.array([BEST, BEST]))  # trial 0: high
    assert np.array_equal(rule.gains(1, obs), np.array([BEST, SOFT]))
    obs[:, 0] = [-5.0, -2.0]  # the second one's error rises again: it stays switched
    assert np.array_equal(rule.gains(2, obs), np.array([SOFT, SOFT]))


def test_policies_round_trip_and_bad_dicts():
    for p in (ConstantGains(BEST), PhaseSchedule([BEST, SOFT, BEST], [3, 9]),
              SwitchRule(BEST, SOFT, 2e-6)):  # fmt: skip
        d = json.loads(json.dumps(p.to_dict()))
        assert policy_from_dict(d).to_dict() == p.to_dict()
    assert isinstance(as_policy(BEST), ConstantGains)
    with pytest.raises(ValueError, match="kind"):
        policy_from_dict({"kind": "nope"})
    with pytest.raises(ValueError, match="refused"):  # not a policy class: never imported
        policy_from_dict({"class": "agents.tuners.policies:as_policy"})
    with pytest.raises(ValueError, match="GainPolicy"):  # imported when trusted, then refused
        policy_from_dict({"class": "agents.tuners.policies:as_policy"}, trust_code=True)
    with pytest.raises(ValueError, match="switch_at"):
        PhaseSchedule([BEST, SOFT], [0])
    with pytest.raises(ValueError, match="threshold"):
        SwitchRule(BEST, SOFT, float("nan"))


def test_result_round_trip_keeps_the_policy_and_old_results_their_keys():
    r = TuningResult("m", 0, np.zeros((40, 4)), np.zeros(40), 80, 80, 1.0,
                     policy=SwitchRule(BEST, SOFT, 1e-5))  # fmt: skip
    d = r.to_dict()
    assert TuningResult.from_dict(json.loads(json.dumps(d))).policy == d["policy"]
    plain = TuningResult("m", 0, np.ones(4), np.zeros(40), 40, 40, 1.0).to_dict()
    assert "policy" not in plain  # constant-gain results keep their bytes


class _Switcher:
    """An outside tuner that fits nothing and answers with a switch rule it played."""

    name = "switcher"

    def search(self, task):
        self.seeds = task.training_seeds(2)
        rule = SwitchRule(BEST, SOFT, 2 * task.e_floor)
        task.play([rule, BEST], self.seeds)  # 4 episodes
        return rule


def test_referee_takes_a_policy_answer_and_scores_it_closed_loop():
    tuner = _Switcher()
    res = referee(tuner, 400, 7, DIGITAL, "switcher")
    assert res.trials_spent == 160 and res.policy["kind"] == "switch_rule"
    assert evaluate(res, DIGITAL)["episode_return"] == evaluate(
        SwitchRule(BEST, SOFT, res.policy["threshold"]), DIGITAL)["episode_return"]  # fmt: skip
    # training seeds are the run's own, disjoint from its fresh episodes
    assert tuner.seeds == [training_seed(7, 0), training_seed(7, 1)]
    assert not set(tuner.seeds) & {episode_seed(7, k) for k in range(1000)}


class _Greedy:
    name = "greedy"

    def search(self, task):
        task.play([BEST], task.training_seeds(1))  # 40 trials
        task.play([BEST, SOFT], task.training_seeds(2))  # 160 more: does not fit in 120


def test_play_overspending_is_stopped_and_charged():
    res = referee(_Greedy(), 160, 0, V0, "greedy")
    assert res.trials_spent == 160 and res.extra["stopped"]
    # the batch of 4 that did not fit ran its first 3 (BEST on both seeds, SOFT on one)
    assert len(res.log) == 4
    assert [e["episode_seed"] for e in res.log[1:]] == [
        training_seed(0, 0),
        training_seed(0, 1),
        training_seed(0, 0),
    ]


def test_a_policy_answer_goes_through_ladder_records(tmp_path):
    from agents.study.ladder import run_job

    rec = run_job("cmaes-switch", 1200, 0, V0, tmp_path)
    assert rec["trials_spent"] <= 1200 and rec["policy"]["kind"] == "switch_rule"
    res_again = run_job("cmaes-switch", 1200, 0, V0, tmp_path)
    assert res_again["episode_return"] == rec["episode_return"]  # deterministic


def test_sequential_tuner_is_deterministic_and_within_budget():
    cfg = SequentialConfig(n_train=2, popsize=4, max_generations=3, start=tuple(BEST))
    runs = [run_tuner(SequentialTuner("schedule", cfg), 2000, 1, DIGITAL) for _ in range(2)]
    assert runs[0].policy == runs[1].policy and runs[0].policy["kind"] == "phase_schedule"
    # three generations of 4 (the first also plays the start), then it stops
    assert runs[0].trials_spent == (3 * 4 + 1) * 2 * 40
    start = runs[0].log[0]["policy"]  # the start: both phases at the given gains
    np.testing.assert_allclose(start["phases"], [BEST, BEST], rtol=1e-6)  # float32 coords
    # the answer is the candidate with the best training mean
    means = [np.mean([e["score"] for e in runs[0].log[i : i + 2]]) for i in range(0, 26, 2)]
    best = int(np.argmax(means))
    assert runs[0].log[2 * best]["policy"] == runs[0].policy


def test_policy_episodes_batch_equals_single_episodes():
    """One batched call over 3 seeds gives each seed's single-episode numbers bit for bit
    (the closed loop reads each sub-env's own observation)."""
    cfg = EnvConfig.from_env_kwargs(DIGITAL)
    rule = SwitchRule(BEST, SOFT, 3e-5)
    batch = policy_episodes(rule, cfg, [11, 12, 13])
    for b, s in enumerate([11, 12, 13]):
        one = policy_episodes(rule, cfg, [s])
        assert one.returns[0] == batch.returns[b]
        assert np.array_equal(one.gains[0], batch.gains[b])


# -- the residual action mode ---------------------------------------------------------
def test_residual_mode_is_a_log_factor_around_the_base_gains():
    kw = {"action_mode": "residual", "base_gains": BEST}
    env = gym.make("TT3000DigitalILC-v0", **kw)
    env.reset(seed=0)
    g0 = env.step(np.zeros(4, np.float32))[4]["gains"]
    np.testing.assert_allclose(g0, BEST, rtol=1e-12)  # action 0: the base gains
    g1 = env.step(np.array([1, -1, 0.5, 0], np.float32))[4]["gains"]
    np.testing.assert_allclose(g1, np.array(BEST) * [10, 0.1, 10**0.5, 1], rtol=1e-12)
    # a batch gives its rows' bits
    venv = gym.make_vec("TT3000DigitalILC-v0", num_envs=2, **kw)
    venv.reset(seed=[0, 1])
    a = np.array([[0.3, -0.2, 0.1, 0.9], [0, 0, 0, 0]], np.float32)
    gv = venv.step(a)[4]["gains"]
    env.reset(seed=0)
    assert np.array_equal(env.step(a[0])[4]["gains"], gv[0])


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"action_mode": "residual"}, "base_gains"),
     ({"base_gains": BEST}, "base_gains needs"),
     ({"action_mode": "residual", "base_gains": [1e9, 1, 1, 1]}, "base_gains"),
     ({"action_mode": "residual", "base_gains": BEST, "residual_decades": 5}, "residual_decades")],
)  # fmt: skip
def test_residual_mode_bad_input_names_the_argument(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make("TT3000DigitalILC-v0", **kw)


# -- the study command ------------------------------------------------------------------
def test_sequential_command_runs_resumes_and_refuses_bad_input(tmp_path):
    out = tmp_path / "seq"
    cmd = [sys.executable, "-m", "ilc_gym.cli", "sequential", "--tasks", "v0",
           "--generations", "2", "--popsize", "4", "--out", str(out)]  # fmt: skip
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    data = (out / "sequential.json").read_bytes()
    table = json.loads(data)["summary"]["v0"]
    assert set(table) == {"best-constants", "cmaes-constant", "cmaes-schedule", "cmaes-switch"}
    assert table["best-constants"]["diff"] == 0.0
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "done before, skipped" in again.stderr
    assert (out / "sequential.json").read_bytes() == data
    bad = subprocess.run([*cmd[:-2], "--popsize", "2", "--out", str(tmp_path / "x")],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and "--popsize" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_gain_policy_subclass_from_outside():
    class Half(GainPolicy):
        def gains(self, ell, obs):
            return np.tile(np.array(BEST) / 2, (len(obs), 1))

        def to_dict(self):
            return {"class": "x:Half"}

    assert evaluate(Half(), DIGITAL)["episode_return"] == evaluate(
        np.array(BEST) / 2, DIGITAL)["episode_return"]  # fmt: skip


def _python_block(page: str, marker: str) -> str:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / page).read_text()
    blocks = [b for b in text.split("```python\n")[1:] if marker in b.split("```")[0]]
    assert len(blocks) == 1, f"docs/{page}: {len(blocks)} python blocks hold {marker!r}"
    return blocks[0].split("```")[0]


def test_the_docs_sequential_tuner_example_runs_in_the_protocol():
    """docs/own_tuner.md's SwitchFit, as written: it spends its 400 trials exactly, and its
    answer is its constant gains or one of its four rules around them."""
    ns: dict = {}
    exec(_python_block("own_tuner.md", "class SwitchFit"), ns)
    res = run_tuner(ns["SwitchFit"](), 400, 0, DIGITAL)
    assert res.trials_spent == 400 and not res.extra["stopped"]
    if res.policy is not None:
        assert res.policy["kind"] == "switch_rule"
        counts = res.policy["threshold"] / referee_floor()
        assert min(abs(counts - k) for k in (1, 2, 4, 8)) < 1e-9


def referee_floor() -> float:
    env = gym.make("TT3000DigitalILC-v0")
    return float(env.unwrapped.core.reward_cfg.e_floor)


def test_the_docs_gain_policy_example_runs(capsys):
    exec(_python_block("tuners.md", "SwitchRule(high=high"), {})
    out = capsys.readouterr().out.splitlines()
    assert np.isfinite(float(out[0])) and "phase_schedule" in out[1]


def test_the_studys_best_constants_and_warm_starts_are_the_committed_ones():
    """``ilc-gym sequential`` pairs every row with its task's best constants and starts
    every fit from its warm start: each must be the committed result its source names
    (exact floats)."""
    from pathlib import Path

    from agents.study.sequential import BEST_CONSTANTS, WARM_START

    res = Path(__file__).resolve().parents[1] / "experiments" / "results"
    best = json.loads((res / "best_constants.json").read_text())
    assert list(BEST_CONSTANTS["digital"][0]) == best["gains"]
    v0 = json.loads((res / "v0_recheck.json").read_text())
    assert list(BEST_CONSTANTS["v0"][0]) == v0["best_constants"]["gains"]
    lad = [json.loads(p.read_text()) for p in (res / "ladder_digital" / "jobs").glob("*.json")]
    seed0 = max((d["data"] for d in lad), key=lambda r: r["episode_return"])
    assert list(WARM_START["digital"][0]) == seed0["gains"]  # the best single seed-0 episode
    v0_opt = json.loads((res / "v0_optimum.json").read_text())["points"]["refined"]["gains"]
    assert list(WARM_START["v0"][0]) == v0_opt
    fam = json.loads((res / "headroom_digital" / "headroom.json").read_text())["robust"]
    assert list(BEST_CONSTANTS["family"][0]) == list(WARM_START["family"][0]) == fam
