"""The Bayesian-optimization baseline ``optuna-gp``: the sampler finds a known optimum,
and the tuner runs within its budget on TT3000ILC-v0."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

optuna = pytest.importorskip("optuna")
pytest.importorskip("torch")

from agents.study.jobstore import read_job_file  # noqa: E402
from agents.study.tune import main as tune_main  # noqa: E402
from agents.tuners.optuna_tuner import OptunaTuner  # noqa: E402

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")

#: the optimum of the synthetic problem, in gain units (log-space quadratic)
X_STAR = (3.0, 0.2)


def _quadratic_in_log_space(trial: optuna.Trial) -> float:
    x = [trial.suggest_float(f"x{i}", 1e-2, 1e2, log=True) for i in range(2)]
    return -sum((math.log10(xi) - math.log10(s)) ** 2 for xi, s in zip(x, X_STAR, strict=True))


def test_gp_sampler_finds_the_optimum_of_a_log_space_quadratic():
    # 15 trials (5 random, 10 GP) over 4 decades per coordinate: within 0.05 decades
    # (12 %) of the optimum in each (seeds 0-2 reach 0.016); the best of 15 random
    # trials lands a median 0.4 decades away
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = OptunaTuner("gp", n_startup_trials=5)._make_sampler(0)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(_quadratic_in_log_space, n_trials=15)
    best = [study.best_params[f"x{i}"] for i in range(2)]
    np.testing.assert_allclose(np.log10(best), np.log10(X_STAR), atol=0.05)
    assert study.best_value > -2 * 0.05**2


def test_gp_sampler_is_seeded():
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    values = []
    for _ in range(2):
        sampler = OptunaTuner("gp", n_startup_trials=3)._make_sampler(3)
        s = optuna.create_study(direction="maximize", sampler=sampler)
        s.optimize(_quadratic_in_log_space, n_trials=6)
        values.append([t.value for t in s.trials])
    assert values[0] == values[1]


def test_tune_optuna_gp_smoke_on_tt3000(tmp_path, capsys):
    # 12 Optuna trials of 10 ILC trials on a coarse grid: 10 random + 2 from the GP
    kw = json.dumps({"n_samples": 201, "budget": 10})
    argv = ["--method", "optuna-gp", "--budget", "120", "--seed", "0", "--out", str(tmp_path),
            *V0, "--env-kwargs", kw]  # fmt: skip
    assert tune_main(argv) == 0
    res = read_job_file(tmp_path / "optuna-gp__seed0.json")[0]  # a checked file
    assert res["method"] == "optuna-gp"
    assert res["trials_spent"] == res["budget"] == 120
    assert res["extra"]["n_optuna_trials"] == 12
    assert (tmp_path / "optuna.db").exists()
    assert "optuna-gp seed 0" in capsys.readouterr().out
