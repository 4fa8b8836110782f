"""`ilc-gym tune --method ppo --tensorboard DIR` writes event files TensorBoard's reader loads."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("tensorboard")

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from agents.tuners.rl import RLTuner

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")

FAST_ENV = {"n_samples": 201, "budget": 10}


def scalars(run_dir) -> dict[str, list[float]]:
    ea = EventAccumulator(str(run_dir))
    ea.Reload()
    return {tag: [e.value for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


def test_rl_tuner_logs_training_curves_to_tensorboard(tmp_path):
    hp = {"n_envs": 4, "n_steps": 8, "batch_size": 16, "n_epochs": 1,
          "policy_kwargs": {"net_arch": [16]}}  # fmt: skip
    RLTuner("ppo", hyperparams=hp, tensorboard=tmp_path / "tb").tune(96, 0, FAST_ENV)
    curves = scalars(tmp_path / "tb" / "ppo__seed0")
    assert len(curves["rollout/ep_rew_mean"]) >= 1  # episodes of 10 trials ended
    assert all(r < 0 for r in curves["rollout/ep_rew_mean"])
    assert "train/loss" in curves


@pytest.mark.slow
def test_tune_cli_tensorboard_option_writes_loadable_event_files(tmp_path):
    # the smallest CLI budget with a logged PPO iteration: rollouts of 2048 env steps
    cmd = [sys.executable, "-m", "ilc_gym.cli", "tune", "--method", "ppo", "--budget", "4096",
           "--out", str(tmp_path / "out"), "--tensorboard", str(tmp_path / "tb"),
           *V0, "--env-kwargs", '{"n_samples": 201, "budget": 10}']  # fmt: skip
    subprocess.run(cmd, check=True, cwd=tmp_path, capture_output=True, timeout=600)
    run = tmp_path / "tb" / "ppo__seed0"
    assert list(run.glob("events.out.tfevents.*"))
    assert scalars(run)["rollout/ep_rew_mean"]


def test_tune_cli_tensorboard_option_creates_the_run_folder(tmp_path):
    from agents.study.tune import main

    assert main(["--method", "ppo", "--budget", "32", "--out", str(tmp_path / "out"),
                 "--tensorboard", str(tmp_path / "tb"), *V0, "--env-kwargs",
                 '{"n_samples": 101, "budget": 4}']) == 0  # fmt: skip
    run = tmp_path / "tb" / "ppo__seed0"
    assert list(run.glob("events.out.tfevents.*"))
    EventAccumulator(str(run)).Reload()  # a valid event file (no PPO iteration in 32 steps)
