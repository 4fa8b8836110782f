"""The names users import do not move with the modules: ``import ilc_gym``'s names, the
registered env ids (and their entry points), ``agents.<Name>`` and the README's imports."""

from __future__ import annotations

import importlib
import importlib.util

import gymnasium as gym
import pytest
from gymnasium.envs.registration import load_env_creator

import agents
import ilc_gym


def test_every_name_of_ilc_gym_all_is_there():
    missing = [n for n in ilc_gym.__all__ if not hasattr(ilc_gym, n)]
    assert not missing


def test_the_readme_imports_resolve():
    from ilc_gym import gains_to_action, run_ilc  # the README's example

    assert callable(gains_to_action) and callable(run_ilc)


@pytest.mark.parametrize("env_id", ilc_gym.ENV_IDS)
def test_each_env_id_is_registered_with_entry_points_that_import(env_id):
    spec = gym.spec(env_id)
    for entry in (spec.entry_point, spec.vector_entry_point):
        assert str(entry).startswith("ilc_gym.envs.")
        assert callable(load_env_creator(entry))


def test_agents_top_level_names_are_the_classes_of_their_modules():
    from agents.tuners.grid import GridTuner
    from agents.tuners.heuristic import HeuristicTuner
    from agents.tuners.protocol import EnvConfig, Tuner, TuningResult

    assert agents.GridTuner is GridTuner and agents.HeuristicTuner is HeuristicTuner
    assert agents.TuningResult is TuningResult and agents.EnvConfig is EnvConfig
    assert isinstance(agents.GridTuner(), Tuner)
    assert set(agents.__all__) <= set(dir(agents))
    with pytest.raises(AttributeError, match="no attribute 'NoSuchTuner'"):
        _ = agents.NoSuchTuner


@pytest.mark.parametrize(
    ("name", "extra"), [("OptunaTuner", "optuna"), ("RLTuner", "stable_baselines3")]
)
def test_the_optional_tuners_import_on_first_use(name, extra):
    if importlib.util.find_spec(extra) is None:
        pytest.skip(f"{extra} is not installed")
    cls = getattr(agents, name)
    assert cls.__module__.startswith("agents.tuners.")


def test_the_sb3_adapter_keeps_its_readme_path():
    if importlib.util.find_spec("stable_baselines3") is None:
        pytest.skip("stable_baselines3 is not installed")
    assert callable(importlib.import_module("agents.sb3_vec").make_sb3_vec_env)


@pytest.mark.parametrize("name", agents.__all__)
def test_each_name_of_agents_all_resolves_to_its_home_module(name):
    if name in ("OptunaTuner", "RLTuner"):
        extra = {"OptunaTuner": "optuna", "RLTuner": "stable_baselines3"}[name]
        if importlib.util.find_spec(extra) is None:
            pytest.skip(f"{extra} is not installed")
    home = importlib.import_module(agents._HOMES[name])
    assert getattr(agents, name) is getattr(home, name)
    assert name in home.__all__


def test_the_plugin_protocol_runner_and_scores_are_top_level_names():
    from agents.study.scores import normalized_score, references
    from agents.tuners.methods import run_tuner
    from agents.tuners.plugins import BudgetSpent, Task, TaskTuner, load_tuner

    assert agents.Task is Task and agents.TaskTuner is TaskTuner
    assert agents.BudgetSpent is BudgetSpent
    assert issubclass(agents.BudgetSpent, agents.BudgetExceeded)
    assert agents.load_tuner is load_tuner and agents.run_tuner is run_tuner
    assert agents.normalized_score is normalized_score and agents.references is references
    refs = agents.references()
    task = "TT3000DigitalILC-v0"
    assert agents.normalized_score(task, refs[task]["centre"]) == pytest.approx(0.0)
    assert agents.normalized_score(task, refs[task]["best"]) == pytest.approx(1.0)


def test_import_agents_imports_none_of_its_modules():
    import subprocess
    import sys

    code = ("import sys, agents; print(sorted(m for m in sys.modules "
            "if m.startswith(('agents.', 'numpy', 'gymnasium', 'ilc_gym'))))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
