"""The RL agents are refereed tuners: ``search(task)`` on the task's charged vector env.

Every trial an RL agent spends (training steps of every sub-env, validation episodes,
its answer's episode) is charged by the task, and the result's ``trials_spent`` is the
referee's count. A subclass of the RL tuner is a plug-in like any other, and the
task's training env refuses what does not fit and what would change the task.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.tuners.methods import run_tuner
from agents.tuners.plugins import Answer, SearchTuner, Task, referee
from agents.tuners.protocol import BudgetExceeded
from agents.tuners.rl import RLTuner
from ilc_gym.envs.splits import HELD_OUT_START
from ilc_gym.sim import ledger

DIGITAL = {"env_id": "TT3000DigitalILC-v0"}
BASE = {"base_gains": [30.0, 10.0, 30.0, 10.0], "residual_decades": 0.5}
HORIZON = 40


class SmallZooPPO(RLTuner):
    """An outside tuner: the field-practice PPO, small, by subclassing."""

    def __init__(self) -> None:
        super().__init__(
            "ppo", "residual", setup="zoo", torch_threads=1,
            hyperparams={"n_timesteps": 640, "n_envs": 8, "n_steps": 40,
                         "validate_every": 320, "validation_seeds": 2},
        )  # fmt: skip
        self.name = "small-zoo-ppo"


def test_an_rl_subclass_is_a_plugin_and_every_trial_is_the_referees():
    before = ledger.trials_run()
    res = run_tuner(SmallZooPPO(), 10_000, 3, {**DIGITAL, **BASE})
    simulated = ledger.trials_run() - before
    ex = res.extra
    assert res.method == "small-zoo-ppo" and ex["tuner"] == "small-zoo-ppo"
    # training + validation (2 seeds x 40 trials at 0, 320 and 640 steps) + the answer
    assert ex["train_steps"] == 640 and ex["validation_trials"] == 3 * 2 * HORIZON
    assert res.trials_spent == 640 + 240 + HORIZON == simulated
    assert ex["unrefereed_trials"] == 0 and ex["stopped"] is False
    # the referee's record: training episodes, then the answer's closed-loop episode
    kinds = [e.get("kind") for e in res.log]
    assert kinds[-1] == "closed_loop" and set(kinds[:-1]) == {"training"}
    answer = res.log[-1]
    assert answer["trials_spent"] == res.trials_spent and answer["episode_seed"] == 0
    assert res.gains.shape == (HORIZON, 4) and res.e_max.shape == (HORIZON,)
    assert res.e_max[-1] == pytest.approx(answer["final"], rel=0, abs=0)
    # the training entries carry the env's own (unnormalized) returns, cumulative cost
    spent = [e["trials_spent"] for e in res.log]
    assert spent == sorted(spent) and all(np.isfinite(e["score"]) for e in res.log)
    assert ex["env_kwargs"] == {**DIGITAL, **BASE}


def test_the_rl_agent_given_the_interface_and_run_by_tune_is_the_same_run():
    a = SmallZooPPO().tune(10_000, 1, {**DIGITAL, **BASE})
    b = run_tuner(SmallZooPPO(), 10_000, 1, {**DIGITAL, "action_mode": "residual", **BASE})
    assert np.array_equal(a.gains, b.gains) and np.array_equal(a.e_max, b.e_max)
    assert a.trials_spent == b.trials_spent


def test_an_action_mode_other_than_the_agents_is_refused():
    with pytest.raises(ValueError, match="acts in the 'residual' mode"):
        run_tuner(SmallZooPPO(), 10_000, 0, {**DIGITAL, **BASE, "action_mode": "absolute"})


class Overstepper(SearchTuner):
    """Steps its training env past the budget."""

    name = "overstepper"

    def search(self, task: Task) -> object:
        vec = task.vector_env(4)
        vec.reset()
        for _ in range(100):  # 400 trials asked for, 200 allowed
            vec.step(np.zeros((4, 4), dtype=np.float32))
        return None


def test_a_training_env_step_that_does_not_fit_stops_the_tuner():
    before = ledger.trials_run()
    # stopped at the step past the budget (which never ran), with no answer: no result
    with pytest.raises(BudgetExceeded, match="it played no episode"):
        referee(Overstepper(), 200, 0, DIGITAL, "overstepper")
    assert ledger.trials_run() - before == 200


class StepsThenAnswers(SearchTuner):
    name = "steps-then-answers"

    def search(self, task: Task) -> object:
        vec = task.vector_env(4)
        vec.reset()
        for _ in range(10):  # two training episodes of 40 trials would need 40 steps
            vec.step(np.zeros((4, 4), dtype=np.float32))
        vec.close()
        return Answer(value=[30.0, 10.0, 30.0, 10.0])


def test_training_steps_are_charged_and_counted():
    res = referee(StepsThenAnswers(), 200, 0, DIGITAL, "steps-then-answers")
    assert res.trials_spent == 40 and res.extra["unrefereed_trials"] == 0


class Peeker(SearchTuner):
    name = "peeker"

    def __init__(self, how: str) -> None:
        self.how = how

    def search(self, task: Task) -> object:
        if self.how == "task-kwarg":
            task.vector_env(2, noise_std=0.0)
        if self.how == "test-seed":
            task.rollout(_Zero(), HELD_OUT_START + 5)
        if self.how == "too-many":
            task.vector_env(10_000)
        if self.how == "validate-overspend":
            task.validate(_Zero(), 32)
        return None


class _Zero:
    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 4), dtype=np.float32), None


@pytest.mark.parametrize(
    ("how", "match"),
    [("task-kwarg", "'noise_std': a tuner chooses only how it acts"),
     ("test-seed", "held out from tuners"),
     ("too-many", r"n must be an integer in \[1, 4096\]")],
)  # fmt: skip
def test_the_training_env_cannot_change_the_task_or_reach_held_out_seeds(how, match):
    with pytest.raises(ValueError, match=match):
        referee(Peeker(how), 400, 0, DIGITAL, "peeker")


def test_validation_that_does_not_fit_stops_the_tuner_before_it_runs():
    before = ledger.trials_run()
    with pytest.raises(BudgetExceeded, match="it played no episode"):
        referee(Peeker("validate-overspend"), 400, 0, DIGITAL, "peeker")
    assert ledger.trials_run() - before == 0


class Validator(SearchTuner):
    name = "validator"

    def search(self, task: Task) -> object:
        self.size = task.validation_size(3)
        self.returns = task.validate(_Zero(), 3)
        return Answer(episode=task.rollout(_Zero(), 7))


def test_validation_and_rollout_are_charged_and_the_rollout_is_the_answer():
    tuner = Validator()
    res = referee(tuner, 400, 0, DIGITAL, "validator")
    assert tuner.size == 3 and tuner.returns.shape == (3,)
    assert np.isfinite(tuner.returns).all()
    assert res.trials_spent == 3 * HORIZON + HORIZON and res.extra["unrefereed_trials"] == 0
    assert res.extra["episode_seed"] == 7 and res.gains.shape == (HORIZON, 4)
