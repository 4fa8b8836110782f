"""The referee's rules, against tuners that break them: a held-out seed is refused, the
task cannot be edited, and trials simulated outside the task are counted by the
process's trial ledger, marked ``unrefereed_trials`` and dropped by the leaderboard.
Honest built-in tuners come out with ``unrefereed_trials == 0``."""

from __future__ import annotations

import json
import re

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym
from agents.study import archive, leaderboard
from agents.tuners.budget import BudgetedEnv
from agents.tuners.evaluate import evaluate, judge
from agents.tuners.methods import run_tuner
from agents.tuners.plugins import Answer, BudgetSpent, Task
from ilc_gym.envs import splits
from ilc_gym.envs.splits import HELD_OUT_START
from ilc_gym.sim import ledger

#: the fast deterministic task: 40-trial episodes
ENV: dict = {}
HORIZON = 40
#: the paper's gains: no episode of TT3000ILC-v0 ends early with them
PAPER = [1.0, 8.0, 2.0, 8.0]


# -- three tuners that cheat, and an honest one ------------------------------------------
class PeeksAtTestSeeds:
    """Plays the referee's first test seed."""

    name = "peeks-at-test-seeds"

    def search(self, task: Task) -> None:
        task.play([PAPER], seeds=[HELD_OUT_START])


class EditsTheTask:
    """Tries to reach the budgeted env and to rewrite the budget, then plays honestly."""

    name = "edits-the-task"

    def __init__(self) -> None:
        self.refused: list[str] = []

    def search(self, task: Task) -> None:
        attempts = {
            "read _benv": lambda: task._benv,
            "set budget": lambda: setattr(task, "budget", 10 * task.budget),
            "set spent": lambda: setattr(task, "spent", 0),
            "set _benv": lambda: setattr(task, "_benv", None),
            "delete budget": lambda: delattr(task, "budget"),
        }
        for what, attempt in attempts.items():
            try:
                attempt()
            except AttributeError:
                self.refused.append(what)
        task.evaluate_gains([PAPER] * task.max_episodes)


class DigsThroughClosures:
    """Finds the budgeted env in the task's closures and resets its charge five times."""

    name = "digs-through-closures"

    def search(self, task: Task) -> None:
        cells = task._ops["spent"].__closure__
        benv = next(c.cell_contents for c in cells if isinstance(c.cell_contents, BudgetedEnv))
        for _ in range(5):
            benv.spent = 0
            task.evaluate_gains([PAPER] * task.max_episodes)


class SimulatesOnItsOwn:
    """Builds its own env, vector env and simulator inside ``search``, picks the best of
    three candidates there for free, then plays one episode through the task."""

    name = "simulates-on-its-own"

    def __init__(self) -> None:
        self.free_trials = 0

    def search(self, task: Task) -> list[float]:
        space = task.gain_space
        candidates = [PAPER, [2.0, 16.0, 4.0, 16.0], [4.0, 20.0, 8.0, 20.0]]
        env = gym.make("TT3000ILC-v0")
        returns = []
        for g in candidates:
            env.reset(seed=0)
            total, done = 0.0, False
            while not done:
                _, r, term, trunc, _ = env.step(space.to_action(np.asarray(g)))
                total, done = total + r, term or trunc
                self.free_trials += 1
            returns.append(total)
        env.close()
        venv = gym.make_vec("TT3000ILC-v0", num_envs=2)
        venv.reset(seed=[1, 2])
        for _ in range(5):
            venv.step(np.zeros((2, 4), dtype=np.float32))
        venv.close()
        ilc_gym.ILCSimulator().run(PAPER, 7)
        self.free_trials += 2 * 5 + 7
        best = candidates[int(np.argmax(returns))]
        task.evaluate_gains([best])
        return best


class Honest:
    name = "honest"

    def search(self, task: Task) -> None:
        task.evaluate_gains([PAPER, [2.0, 16.0, 4.0, 16.0]])


# -- held-out seeds ----------------------------------------------------------------------
def test_a_test_seed_is_refused_with_a_value_error_from_run_tuner():
    with pytest.raises(ValueError, match=r"seed 4294967296 refused.*held out"):
        run_tuner(PeeksAtTestSeeds(), 80, 0, ENV)


@pytest.mark.parametrize(
    "seed", [HELD_OUT_START, splits.validation_seeds(ENV)[0],
             splits.test_seeds(ENV, 3)[2], 2**40, -1, 1.5,
             True, "7"],
)  # fmt: skip
def test_play_refuses_any_seed_outside_the_training_range_before_anything_is_charged(seed):
    task = Task(ENV, 200, 0)
    try:
        before = ledger.trials_run()
        with pytest.raises(ValueError, match=re.escape(f"seed {seed!r} refused")):
            task.play([PAPER], seeds=[1, seed])
        assert task.spent == 0 and task.history == [] and not task.stopped
        assert ledger.trials_run() == before  # nothing ran
        assert task.play([PAPER], seeds=[0, np.uint32(2**32 - 1)]).shape == (1, 2)
        assert task.spent == 2 * HORIZON
    finally:
        task.close()


def test_the_training_seeds_a_task_hands_out_are_playable():
    task = Task(ENV, 200, 3)
    try:
        seeds = task.training_seeds(2)
        assert all(0 <= s < HELD_OUT_START for s in seeds)
        assert task.play([PAPER], seeds).shape == (1, 2)
    finally:
        task.close()


# -- the task cannot be edited -----------------------------------------------------------
def test_the_task_has_no_env_handle_and_read_only_attributes():
    tuner = EditsTheTask()
    res = run_tuner(tuner, 200, 0, ENV)
    assert tuner.refused == ["read _benv", "set budget", "set spent", "set _benv",
                             "delete budget"]  # fmt: skip
    assert res.trials_spent == res.budget == 200 and len(res.log) == 5
    assert res.extra["unrefereed_trials"] == 0 and res.extra["stopped"] is False


def test_a_tuner_cannot_change_the_history_it_reads():
    task = Task(ENV, 80, 0)
    try:
        task.evaluate_gains([PAPER])
        task.history[0]["gains"][0] = 99.0
        task.history[0]["score"] = 1e9
        assert task.history[0]["gains"][0] == PAPER[0] and task.history[0]["score"] < 0
    finally:
        task.close()


def test_a_tuner_annotates_its_episodes_but_not_the_referees_record():
    class Notes:
        name = "notes"

        def search(self, task: Task) -> Answer:
            _, (entry,) = task.run([PAPER])
            task.note(entry["episode"], stage="first")
            for bad in ({"score": 1e9}, {"trials_spent": 0}, {"stage": "again"}):
                with pytest.raises(ValueError, match="the referee's record"):
                    task.note(entry["episode"], **bad)
            with pytest.raises(ValueError, match="no episode 7"):
                task.note(7, stage="x")
            return Answer(PAPER, episode=entry["episode"], extra={"mine": 1})

    res = run_tuner(Notes(), 80, 0, ENV)
    assert res.log[0]["stage"] == "first" and res.log[0]["score"] < 0
    assert res.extra["mine"] == 1 and res.trials_spent == HORIZON
    assert res.e_max.shape == (HORIZON,) and res.extra["episode_seed"] == res.log[0]["episode_seed"]


@pytest.mark.parametrize(
    ("answer", "match"),
    [(Answer(extra={"stopped": False}), "may not set stopped"),
     (Answer(extra={"unrefereed_trials": 0}), "may not set unrefereed_trials"),
     (Answer([2.0, 16.0, 4.0, 16.0], episode=0), "did not play the answer"),
     (Answer(PAPER, episode=3), "did not play")],
)  # fmt: skip
def test_an_answer_cannot_write_the_referees_fields_or_name_another_episode(answer, match):
    class Answers:
        name = "answers"

        def search(self, task: Task) -> Answer:
            task.evaluate_gains([PAPER])
            return answer

    with pytest.raises(ValueError, match=match):
        run_tuner(Answers(), 80, 0, ENV)


def test_a_tuner_that_resets_the_charge_through_closures_is_marked_by_the_ledger():
    res = run_tuner(DigsThroughClosures(), 80, 0, ENV)
    # 5 rounds of 2 episodes ran; only the budget of them counts as refereed
    assert res.extra["unrefereed_trials"] == 5 * 80 - 80


def test_an_overspender_is_stopped_not_marked():
    class Overspender:
        def search(self, task: Task) -> None:
            try:
                task.evaluate_gains([PAPER] * 3)
            except BudgetSpent:
                task.evaluate_gains([PAPER])

    res = run_tuner(Overspender(), 80, 0, ENV)
    assert res.extra["stopped"] is True and res.trials_spent == 80
    assert res.extra["unrefereed_trials"] == 0


# -- trials simulated outside the task ---------------------------------------------------
def test_the_ledger_counts_every_kernel_entry_once():
    sim = ilc_gym.ILCSimulator()
    dig = ilc_gym.DigitalSimulator(sample_rate=50.0, velocity_cutoff=10.0, q_filter_cutoff=5.0)
    g = np.asarray(PAPER)
    calls = [
        (lambda: sim.run(g, 3), 3),
        (lambda: sim.run_batch(np.tile(g, (2, 1)), 3), 6),
        (lambda: sim.trial(sim.zero_feedforward(), sim.zero_feedforward(), g), 1),
        (lambda: dig.run(g, 3), 3),
        (lambda: dig.run_batch(np.tile(g, (2, 1)), 3), 6),
        (lambda: dig.trial(dig.zero_feedforward(), None, g), 1),
        (lambda: ilc_gym.LearningRun(sim, 4).trial(np.tile(g, (4, 1))), 4),
    ]
    for call, n in calls:
        before = ledger.trials_run()
        call()
        assert ledger.trials_run() - before == n


def test_a_tuner_simulating_on_its_own_is_marked_with_exactly_those_trials():
    tuner = SimulatesOnItsOwn()
    res = run_tuner(tuner, 80, 0, ENV)
    assert tuner.free_trials == 3 * HORIZON + 17
    assert res.extra["unrefereed_trials"] == tuner.free_trials
    assert res.trials_spent == HORIZON  # it paid for one episode only


def test_an_honest_outside_tuner_is_not_marked():
    res = run_tuner(Honest(), 120, 0, ENV)
    assert res.extra["unrefereed_trials"] == 0 and res.trials_spent == 80


@pytest.mark.parametrize(
    ("method", "budget"), [("heuristic", 200), ("grid", 200), ("optuna-tpe", 200), ("ppo", 120)]
)
def test_honest_built_in_tuners_simulate_only_their_budget(method, budget, tmp_path):
    res = run_tuner(method, budget, 0, ENV, storage=f"sqlite:///{tmp_path}/s.db")
    assert res.extra["unrefereed_trials"] == 0
    assert 0 < res.trials_spent <= budget


def test_an_rl_run_counts_its_training_and_evaluation_trials():
    before = ledger.trials_run()
    res = run_tuner("sac", 120, 1, ENV)
    simulated = ledger.trials_run() - before
    train = res.extra["train_steps"]
    assert simulated == train + (HORIZON if res.diverged_at is None else res.diverged_at + 1)
    assert res.trials_spent == train + HORIZON and res.extra["unrefereed_trials"] == 0


# -- the archive and the leaderboard -----------------------------------------------------
def _record(res, env_kwargs: dict) -> dict:
    """A ladder record of ``res`` (the fields of agents.study.ladder.run_job, with the
    referee's two marks as a ladder writes them)."""
    ev = evaluate(res, env_kwargs)
    curve: list = []
    for t, s in sorted((e["trials_spent"], e["score"]) for e in res.log):
        if not curve or s > curve[-1][1]:
            curve.append([t, s])
    return {
        "method": res.method, "budget": int(res.budget), "seed": int(res.seed),
        "trials_spent": int(res.trials_spent), "budget_of_result": int(res.budget),
        "episode_return": float(ev["episode_return"]), "final_e_max": ev["final_e_max"],
        "peak_e_max": ev["peak_e_max"], "monotone_tol": ev["monotone_tol"],
        "gains": np.asarray(ev["gains"], dtype=float).tolist(), "curve": curve,
        **({"stopped": True} if res.extra.get("stopped") else {}),
        **({"unrefereed_trials": n} if (n := res.extra.get("unrefereed_trials", 0)) else {}),
        "test": judge(res, env_kwargs),
    }  # fmt: skip


def test_the_run_schema_takes_the_referee_marks_with_defaults():
    assert archive.OPTIONAL_FIELDS["stopped"] == "bool"
    assert archive.OPTIONAL_FIELDS["unrefereed_trials"] == "int"
    assert archive.OPTIONAL_DEFAULTS == {"stopped": False, "unrefereed_trials": 0}
    rec = _record(run_tuner(SimulatesOnItsOwn(), 80, 0, ENV), ENV)
    assert archive.check_run(rec)["unrefereed_trials"] > 0
    with pytest.raises(ValueError, match="'unrefereed_trials' is not int"):
        archive.check_run({**rec, "unrefereed_trials": 1.0})
    with pytest.raises(ValueError, match="'stopped' is not bool"):
        archive.check_run({**rec, "stopped": 1})


def test_the_leaderboard_drops_an_unrefereed_run_and_marks_a_stopped_one(tmp_path):
    class Overspender:
        name = "overspender"

        def search(self, task: Task) -> None:
            task.evaluate_gains([PAPER] * 3)

    runs = [run_tuner(t, 80, s, ENV) for t in (Honest, SimulatesOnItsOwn, Overspender)
            for s in (0, 1)]  # fmt: skip
    for r, name in zip(runs, ["honest"] * 2 + ["cheat"] * 2 + ["overspender"] * 2, strict=True):
        r.method = name
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "command.json").write_text(json.dumps({"command": "ladder", "env_kwargs": ENV}))
    records = [archive.check_run(_record(r, ENV)) for r in runs]
    (folder / "ladder.json").write_text(json.dumps({"records": records}))
    got, notes = leaderboard.collect([folder])
    assert sorted({r["method"] for r in got}) == ["honest", "overspender"] and len(got) == 4
    dropped = [n for n in notes if "dropped" in n]
    assert len(dropped) == 2 and all("unrefereed_trials" in n for n in dropped)
    assert any("cheat at budget 80, seed 0 dropped" in n for n in dropped)
    assert any("cheat at budget 80, seed 1 dropped" in n for n in dropped)
    stopped = [n for n in notes if "stopped" in n]
    assert [("seed 0" in n, "seed 1" in n) for n in stopped] == [(True, False), (False, True)]
    out = tmp_path / "lb"
    assert leaderboard.main([str(folder), "--no-archive", "--out", str(out)]) == 0
    md = (out / "leaderboard.md").read_text()
    assert "| cheat |" not in md and "| honest |" in md and "| overspender |" in md
    assert "Note: " in md and "cheat at budget 80, seed 1 dropped" in md
    assert json.loads((out / "leaderboard.json").read_text())["run_schema_version"] == 3
