"""A tiny RL run trains within its budget, saves, loads and scores the same."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.tuners.evaluate import evaluate
from agents.tuners.rl import RLTuner, load_hyperparams, load_model

ENV = {"n_samples": 201, "budget": 10}


@pytest.mark.parametrize(
    ("algo", "mode"), [("ppo", "absolute"), ("sac", "increment"), ("td3", "absolute")]
)
def test_tiny_rl_run_trains_saves_and_loads(tmp_path, algo, mode):
    tuner = RLTuner(algo, mode, hyperparams={"policy_kwargs": {"net_arch": [16]}}, out_dir=tmp_path)
    res = tuner.tune(64, 0, ENV)
    # training and its 10-trial evaluation episode are both charged
    assert res.trials_spent <= 64
    assert res.trials_spent == res.extra["train_steps"] + 10
    assert res.gains.shape == (10, 4)
    assert (tmp_path / "model.zip").exists()
    assert list((tmp_path / "logs").glob("progress.csv"))
    model = load_model(tmp_path / "model.zip", algo)
    ev_loaded = evaluate(model, {**ENV, "action_mode": mode})
    ev_result = evaluate(res, ENV)
    np.testing.assert_allclose(ev_loaded["e_max"], res.e_max, rtol=1e-12)
    # the schedule replayed as absolute float32 actions: the gains to ~1e-7 relative
    # (exact in absolute mode, where the schedule came from float32 actions)
    rtol = 0 if mode == "absolute" else 1e-6
    np.testing.assert_allclose(ev_loaded["e_max"], ev_result["e_max"], rtol=rtol)


def test_hyperparameters_are_keyed_by_env_id():
    import ilc_gym

    for algo in ("ppo", "sac", "td3"):
        for env_id in ilc_gym.ENV_IDS:  # every registered task, the sampled-data one too
            hp = load_hyperparams(algo, env_id)
            assert hp["policy"] == "MlpPolicy" and hp["n_timesteps"] > 0
    with pytest.raises(ValueError, match="env_id"):
        load_hyperparams("ppo", env_id="CartPole-v1")
