"""``ilc-gym rl-search`` on a tiny budget writes a YAML that agents/tuners/rl.py accepts."""

from __future__ import annotations

import json

import optuna
import pytest

pytest.importorskip("stable_baselines3")

from agents.study import rl_search
from agents.tuners.rl import RLTuner, load_hyperparams

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")

ENV = {"n_samples": 201, "budget": 10}


@pytest.mark.parametrize("algo", ["ppo", "td3"])
def test_rl_search_writes_a_yaml_that_rl_tuner_accepts(tmp_path, algo):
    argv = ["--algo", algo, "--n-trials", "2", "--n-timesteps", "160", "--train-seeds", "0",
            "--eval-seeds", "7", "--out", str(tmp_path),
            *V0, "--env-kwargs", json.dumps(ENV)]  # fmt: skip
    assert rl_search.main(argv) == 0
    summary = json.loads((tmp_path / "search.json").read_text())
    assert summary["n_trials"] == 2
    assert summary["ilc_trials_spent"] <= 2 * rl_search.trial_cost(160, 1, 1, 10)
    hp = load_hyperparams(algo, "TT3000ILC-v0", tmp_path / f"{algo}.yml")
    assert {"n_timesteps", "policy", "learning_rate", "gamma", "policy_kwargs"} <= set(hp)
    best = summary["trials"][[t["number"] for t in summary["trials"]].index(summary["best_trial"])]
    assert hp["learning_rate"] == pytest.approx(best["params"]["learning_rate"])
    res = RLTuner(algo, hyperparams=hp).tune(64, 0, ENV)
    assert 0 < res.trials_spent <= 64


def test_rl_search_resumes_up_to_the_trial_count(tmp_path):
    kw = dict(n_timesteps=96, train_seeds=[0], eval_seeds=[5], out=tmp_path, env_kwargs=ENV)
    rl_search.search("ppo", n_trials=1, **kw)
    s = rl_search.search("ppo", n_trials=2, **kw)
    assert [t["number"] for t in s["trials"]] == [0, 1]


def test_sampled_spaces_are_rl_zoo3s():
    trial = optuna.trial.FixedTrial({
        "one_minus_gamma": 0.01, "learning_rate": 1e-3, "batch_size_pow": 6, "train_freq": 4,
        "tau": 0.01, "net_arch": "big", "noise_type": "none", "noise_std": 0.2,
    })  # fmt: skip
    p = rl_search.sample_params("td3", trial)
    assert p["gamma"] == pytest.approx(0.99) and p["batch_size"] == 64
    assert p["gradient_steps"] == p["train_freq"] == 4
    assert p["policy_kwargs"] == {"net_arch": [400, 300]} and p["noise_type"] is None


def test_overlapping_seeds_are_refused(tmp_path):
    with pytest.raises(ValueError, match="overlap"):
        rl_search.search("ppo", n_trials=1, n_timesteps=10, train_seeds=[0], eval_seeds=[0],
                         out=tmp_path)  # fmt: skip


def test_refused_combinations_are_pruned_not_fatal(tmp_path, monkeypatch):
    from agents.tuners import rl

    def refuse(self, budget, seed, env_kwargs):
        raise ValueError("batch_size > buffer")

    monkeypatch.setattr(rl.RLTuner, "tune", refuse)
    with pytest.raises(RuntimeError, match="no trial completed"):
        rl_search.search("sac", n_trials=2, n_timesteps=10, train_seeds=[0], eval_seeds=[1],
                         out=tmp_path, env_kwargs=ENV)  # fmt: skip
    study = optuna.load_study(study_name="rl-search__sac__TT3000ILC-v0",
                              storage=f"sqlite:///{tmp_path / 'optuna.db'}")  # fmt: skip
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.PRUNED] * 2
    assert "buffer" in study.trials[0].user_attrs["error"]


def test_another_search_in_the_same_out_is_refused_and_the_task_is_in_the_yaml(tmp_path,
                                                                              capsys):  # fmt: skip
    from ilc_gym.cli import main

    out = str(tmp_path / "s")
    argv = ["rl-search", "--algo", "ppo", "--n-timesteps", "96", "--train-seeds", "0",
            "--eval-seeds", "5", "--out", out]  # fmt: skip
    assert main([*argv, "--n-trials", "1", *V0, "--env-kwargs", json.dumps(ENV)]) == 0
    assert main([*argv, "--n-trials", "2", *V0, "--env-kwargs", json.dumps(ENV)]) == 0  # grows
    assert json.loads((tmp_path / "s" / "search.json").read_text())["n_trials"] == 2
    other = dict(ENV, friction="sign")
    capsys.readouterr()
    assert main([*argv, "--n-trials", "2", *V0, "--env-kwargs", json.dumps(other)]) == 2
    assert "--out" in capsys.readouterr().err
    header = (tmp_path / "s" / "ppo.yml").read_text()
    assert '# env kwargs of the search: {"budget": 10, "n_samples": 201}' in header
    assert json.loads((tmp_path / "s" / "search.json").read_text())["env_kwargs"] == ENV
