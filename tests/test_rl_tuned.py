"""The ``-tuned`` RL methods read ``agents/hyperparams/tuned/`` and keep to their budget."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from agents.study.compare import ALL_METHODS, METHOD_CHOICES, TUNED_METHODS
from agents.tuners.hyperparams import tuned_hyperparams_sha256
from agents.tuners.methods import METHODS, make_tuner, run_tuner
from agents.tuners.rl import load_hyperparams

DIGITAL = "TT3000DigitalILC-v0"
#: a short digital task: 10-trial episodes, a tiny net (the YAML's other values stay)
ENV = {"env_id": DIGITAL, "budget": 10}
TINY = {"policy_kwargs": {"net_arch": [16]}}

#: keys the search samples for every algorithm (rl_search.sample_params)
SEARCHED = ("learning_rate", "gamma", "batch_size", "policy_kwargs")


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_tuned_file_differs_from_the_default_in_searched_values(algo):
    tuned = load_hyperparams(algo, DIGITAL, tuned=True)
    default = load_hyperparams(algo, DIGITAL)
    assert {k for k in SEARCHED if tuned[k] != default[k]}, "tuned file equals the default"
    # what the search did not sample is the default file's
    assert tuned["n_envs"] == default["n_envs"] and tuned["policy"] == default["policy"]


def test_tuned_file_holds_only_the_task_it_was_searched_on():
    with pytest.raises(ValueError, match="tuned ppo"):
        load_hyperparams("ppo", "TT3000ILC-v0", tuned=True)


def test_tuned_methods_are_opt_in():
    assert set(TUNED_METHODS) <= set(METHOD_CHOICES) and set(TUNED_METHODS) <= set(METHODS)
    assert not set(TUNED_METHODS) & set(ALL_METHODS)  # the defaults of compare and ladder


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_tuned_method_trains_with_the_tuned_values_within_its_budget(algo):
    tuned = load_hyperparams(algo, DIGITAL, tuned=True)
    tuner = make_tuner(f"{algo}-tuned", rl_overrides=TINY)
    assert tuner.name == f"{algo}-tuned"
    res = run_tuner(f"{algo}-tuned", 60, 0, ENV, rl_overrides=TINY)
    assert res.method == f"{algo}-tuned"
    assert res.trials_spent <= 60
    assert res.trials_spent == res.extra["train_steps"] + 10  # training + its eval episode
    used = res.extra["hyperparams"]
    assert used["learning_rate"] == pytest.approx(tuned["learning_rate"])
    assert used["gamma"] == pytest.approx(tuned["gamma"])
    assert res.extra["hyperparams_file"] == f"agents/hyperparams/tuned/{algo}.yml"
    assert res.extra["hyperparams_sha256"] == tuned_hyperparams_sha256(algo)


def test_default_method_reports_no_tuned_file():
    res = run_tuner("ppo", 40, 0, ENV, rl_overrides=TINY)
    assert "hyperparams_file" not in res.extra and res.method == "ppo"


@pytest.mark.parametrize("command", ["ladder", "compare"])
def test_a_resume_refuses_tuned_runs_made_with_another_tuned_file(command, tmp_path, monkeypatch,
                                                                  capsys):  # fmt: skip
    """After a new rl-search rewrites agents/hyperparams/tuned/, the old -tuned jobs in an
    --out must not be mixed into the new tables: the resume names them; --overwrite reruns."""
    import json

    from agents.study import jobstore
    from ilc_gym.cli import main

    out = str(tmp_path / "o")
    sizes = (["--budgets", "20", "--seeds", "1"] if command == "ladder"
             else ["--budget", "20", "--seeds", "0"])  # fmt: skip
    task = {k: v for k, v in ENV.items() if k != "env_id"}  # the env is --env on the CLI
    argv = [command, "--methods", "grid", "td3-tuned", *sizes, "--rl-net-arch", "16",
            "--env", DIGITAL, "--env-kwargs", json.dumps(task), "--out", out]  # fmt: skip
    assert main(argv) == 0
    assert main(argv) == 0  # same file: a plain resume
    monkeypatch.setattr(jobstore, "tuned_hyperparams_sha256", lambda algo: "0" * 64)  # a new search
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "td3-tuned" in err and "agents/hyperparams/tuned/td3.yml" in err and "--out" in err
    assert main([*argv, "--overwrite"]) == 0
