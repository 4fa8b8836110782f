"""Generalization table: tuned gains replayed on held-out mismatch draws, batched."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from agents.study.generalize import generalize_from
from agents.tuners.evaluate import evaluate
from agents.tuners.protocol import EnvConfig, TuningResult, task_constants
from ilc_gym.envs.reward import RewardConfig, episode_return
from ilc_gym.physics.mismatch import heldout_models
from ilc_gym.physics.model import make_model
from ilc_gym.physics.params import TT3000_ESTIMATED
from ilc_gym.sim.simulator import ILCSimulator

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")

ENV = {"n_samples": 201, "budget": 10}
CONST = np.array([1.0, 8.0, 2.0, 8.0])
SCHEDULE = np.linspace([0.5, 4.0, 1.0, 4.0], [2.0, 8.0, 4.0, 8.0], 10)


def _fake_results(tmp_path):
    rows = []
    for method, gains in (("const", CONST), ("sched", SCHEDULE)):
        res = TuningResult(method, 0, gains, np.zeros(10), 10, 10, 0.0,
                           extra={"env_kwargs": dict(ENV)})  # fmt: skip
        rows.append({"method": method, "seed": 0, "result": res.to_dict(), "eval": {}})
    (tmp_path / "results.json").write_text(json.dumps(rows))


def test_generalization_writes_table_and_plot_and_agrees_with_a_direct_simulator_run(tmp_path):
    _fake_results(tmp_path)
    out = tmp_path / "gen"
    table = generalize_from(tmp_path, out, spreads=(0.1,), n_draws=4)
    for name in ("generalization.md", "generalization.csv", "generalization.json",
                 "generalization.png"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    assert "| 0.1 | const | 4 |" in table and "| 0.1 | sched | 4 |" in table
    csv_rows = csv.DictReader((out / "generalization.csv").read_text().splitlines())
    summary = {(r["method"], float(r["spread"])): r for r in csv_rows}

    # independent computation: 4 held-out draws, their kernel vectors, one run_batch each
    # (exact gains; the env's float32 actions carry them to ~1e-7 relative)
    sim = ILCSimulator(n_samples=201)
    models = np.stack([make_model(p, "tanh", 1e-2).kernel_params()
                       for p in heldout_models(TT3000_ESTIMATED, 0.1, 4)])  # fmt: skip
    cfg = RewardConfig()
    for method, gains in (
        ("const", np.tile(CONST, (4, 1))),
        ("sched", np.tile(SCHEDULE, (4, 1, 1))),
    ):
        b = sim.run_batch(gains, 10, models=models)
        ret = [episode_return(b.e_max[i], None if b.diverged_at[i] < 0 else int(b.diverged_at[i]),
                              cfg, budget=10) for i in range(4)]  # fmt: skip
        row = summary[(method, 0.1)]
        np.testing.assert_allclose(float(row["final_e_max_mean"]), b.e_max[:, -1].mean(), rtol=1e-5)
        np.testing.assert_allclose(
            float(row["peak_e_max_mean"]), b.e_max.max(axis=1).mean(), rtol=1e-5
        )
        np.testing.assert_allclose(float(row["episode_return_mean"]), np.mean(ret), rtol=1e-6)
        np.testing.assert_allclose(float(row["frac_diverged"]), b.diverged.mean(), rtol=0)
        tol = task_constants(EnvConfig.from_env_kwargs(ENV))[1]  # the env's monotone tolerance
        mono = [np.all(np.diff(e) <= tol) for e in b.e_max]
        np.testing.assert_allclose(float(row["frac_monotone_tol"]), np.mean(mono), rtol=0)
    # the draws really differ from the nominal model, and from each other
    assert (
        len(
            {
                float(r["final_e_max"])
                for r in json.loads((out / "generalization.json").read_text())["runs"]
                if r["spread"] == 0.1
            }
        )
        == 8
    )


def test_generalization_nominal_row_reproduces_the_evaluation(tmp_path):
    _fake_results(tmp_path)
    generalize_from(tmp_path, tmp_path / "gen", spreads=(0.2,), n_draws=4)
    runs = json.loads((tmp_path / "gen" / "generalization.json").read_text())["runs"]
    for method, gains in (("const", CONST), ("sched", SCHEDULE)):
        (nom,) = [r for r in runs if r["method"] == method and r["spread"] == 0]
        ev = evaluate(gains, ENV)
        assert nom["final_e_max"] == ev["final_e_max"]
        assert nom["episode_return"] == ev["episode_return"]


def test_generalization_from_a_folder_without_results_raises(tmp_path):
    with pytest.raises(ValueError, match="results_dir"):
        generalize_from(tmp_path, tmp_path / "gen", n_draws=2)


def test_closed_loop_rollout_of_a_saved_rl_model_adds_policy_rows(tmp_path):
    pytest.importorskip("stable_baselines3")
    from agents.study.compare import main as compare_main

    out = tmp_path / "cmp"
    argv = ["--methods", "ppo", "--budget", "32", "--seeds", "0", "--out", str(out),
            "--rl-net-arch", "8", *V0, "--env-kwargs", json.dumps(ENV)]  # fmt: skip
    assert compare_main(argv) == 0
    with pytest.raises(ValueError, match="trust_code=True"):  # a model is a pickle: opt in
        generalize_from(out, tmp_path / "gen", spreads=(0.1,), n_draws=2, closed_loop=True)
    # this test wrote the folder; trust_code also admits models recorded without a sha256
    generalize_from(out, tmp_path / "gen", spreads=(0.1,), n_draws=2, closed_loop=True,
                    trust_code=True)  # fmt: skip
    runs = json.loads((tmp_path / "gen" / "generalization.json").read_text())["runs"]
    assert sorted({(r["method"], r["spread"]) for r in runs}) == [
        ("ppo", 0.0), ("ppo", 0.1), ("ppo (policy)", 0.0), ("ppo (policy)", 0.1)
    ]  # fmt: skip
    # nominal: the closed-loop rollout is the schedule it produced, so the rows agree
    (a,) = [r for r in runs if r["method"] == "ppo" and r["spread"] == 0]
    (b,) = [r for r in runs if r["method"] == "ppo (policy)" and r["spread"] == 0]
    np.testing.assert_allclose(a["episode_return"], b["episode_return"], rtol=1e-12)
