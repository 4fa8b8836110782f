"""The ``zoo`` RL setup (``agents/hyperparams/zoo``): what each training-loop change does.

Each test trains for a few hundred steps at most; they check the mechanism (terminal
budget end, normalizer statistics, warm-up actions, checkpoint selection, budget
accounting), not the learning, which ``ilc-gym rl-study`` measures.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from agents.sb3_vec import make_sb3_vec_env
from agents.study.sequential import BEST_CONSTANTS
from agents.tuners.evaluate import rollout_episodes
from agents.tuners.protocol import EnvConfig
from agents.tuners.rl import (
    EndIsTerminal,
    NormalizedPredictor,
    RLTuner,
    load_hyperparams,
    normalizer_stats,
)
from ilc_gym.envs import splits

DIGITAL = "TT3000DigitalILC-v0"
BASE = list(BEST_CONSTANTS["digital"][0])
TASK = {"env_id": DIGITAL, "base_gains": BASE}


def test_zoo_files_hold_every_loop_key():
    for algo in ("ppo", "sac", "td3"):
        hp = load_hyperparams(algo, DIGITAL, setup="zoo")
        assert hp["normalize"] == {"obs": True, "reward": True}
        assert hp["end_is_terminal"] is True and hp["init_at_base"] is True
        assert hp["validate_every"] > 0 and hp["validation_seeds"] >= 1
        if algo != "ppo":
            assert hp["warmup"] == "policy"
    assert RLTuner("ppo", "residual", setup="zoo").name == "ppo-zoo-res"
    with pytest.raises(ValueError, match="setup"):
        RLTuner("ppo", setup="nope")
    with pytest.raises(ValueError, match="not both"):
        RLTuner("ppo", setup="zoo", tuned=True)


def _last_infos(wrap: bool) -> list[dict]:
    vec = VecMonitor(make_sb3_vec_env(2, seed=0, env_id=DIGITAL, budget=3))
    if wrap:
        vec = EndIsTerminal(vec)
    vec.reset()
    for _ in range(3):
        _, _, dones, infos = vec.step(np.zeros((2, 4), dtype=np.float32))
    vec.close()
    assert dones.all()
    return infos


def test_budget_end_is_terminal_only_with_the_wrapper():
    assert all(i["TimeLimit.truncated"] for i in _last_infos(False))  # SB3 would bootstrap
    assert not any(i["TimeLimit.truncated"] for i in _last_infos(True))  # a true end


def test_normalized_predictor_matches_vecnormalize():
    vec = VecNormalize(make_sb3_vec_env(4, seed=1, env_id=DIGITAL), gamma=0.99)
    vec.reset()
    for _ in range(5):
        vec.step(np.random.default_rng(0).uniform(-1, 1, (4, 4)).astype(np.float32))
    raw = vec.get_original_obs()
    pred = NormalizedPredictor(None, normalizer_stats(vec))
    np.testing.assert_allclose(pred.normalize(raw), vec.normalize_obs(raw), rtol=1e-5, atol=1e-5)
    vec.close()
    assert NormalizedPredictor(None, None).normalize(raw) is raw  # no statistics: unchanged


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_warmup_acts_near_the_base(algo):
    """Before learning_starts, SB3 draws actions uniformly over the box; the zoo warm-up
    takes the policy's own (noisy) actions, which start at the base (action 0)."""
    out = {}
    for warmup in ("uniform", "policy"):
        t = RLTuner(algo, "residual", setup="zoo", torch_threads=1, hyperparams={
            "n_timesteps": 160, "n_envs": 8, "learning_starts": 1000, "warmup": warmup,
            "validate_every": 0})  # fmt: skip
        t.tune(400, 0, TASK)
        out[warmup] = np.abs(t.model.replay_buffer.actions[:20].reshape(-1, 4))
    assert out["uniform"].max() > 0.8  # spread over the whole box
    assert out["policy"].max() < 0.35  # near the base: std 0.05 around a mean of ~0


def test_validation_selects_a_checkpoint_and_is_charged():
    t = RLTuner("ppo", "residual", setup="zoo", torch_threads=1, hyperparams={
        "n_timesteps": 256, "n_envs": 8, "n_steps": 16, "validate_every": 128,
        "validation_seeds": 4})  # fmt: skip
    budget = 4000
    res = t.tune(budget, 0, TASK)
    ex = res.extra
    curve = ex["validation_curve"]
    assert [c["train_steps"] for c in curve] == [8, 136, 256]  # every 128 steps, and the end
    means = [c["validation_mean"] for c in curve]
    assert ex["selected_validation_mean"] == max(means)
    assert ex["selected_train_steps"] == curve[int(np.argmax(means))]["train_steps"]
    # the answer is the selected checkpoint: replaying it on the validation seeds gives
    # its recorded mean, to the last bit
    cfg = EnvConfig.from_env_kwargs({**TASK, "action_mode": "residual"})
    ep = rollout_episodes(t.predictor, cfg, splits.validation_seeds(False, 4))
    assert float(np.mean(ep.returns)) == ex["selected_validation_mean"]
    # every validation trial is charged: 3 evaluations x 4 episodes x 40 trials
    assert ex["validation_trials"] == 3 * 4 * 40
    assert res.trials_spent == ex["train_steps"] + ex["validation_trials"] + 40 <= budget


def test_default_setup_results_carry_no_loop_keys():
    t = RLTuner("ppo", "absolute", torch_threads=1, hyperparams={"n_timesteps": 64, "n_envs": 8,
                                                                 "n_steps": 8})  # fmt: skip
    res = t.tune(200, 0, {"env_id": DIGITAL})
    assert "loop" not in res.extra and "validation_curve" not in res.extra


def test_zoo_search_scores_on_validation_seeds_and_charges_them(tmp_path):
    pytest.importorskip("optuna")
    from agents.study.rl_search import search, zoo_base

    assert zoo_base({"env_id": DIGITAL}) == BASE
    s = search("ppo", n_trials=1, n_timesteps=200, train_seeds=[1000], eval_seeds=[1, 2],
               out=tmp_path, env_kwargs={"env_id": DIGITAL}, setup="zoo")  # fmt: skip
    assert np.isfinite(s["best_value"])
    params = s["trials"][0]["params"]
    assert {"normalize", "log_std_init", "n_steps_pow"} <= set(params)
    # training (+ its evaluation episode) and the 2 validation episodes, all charged
    assert s["ilc_trials_spent"] <= 200 + 2 * 40
    text = (tmp_path / "ppo.yml").read_text()
    assert "validate_every: 25000" in text  # the zoo file's checkpoint selection is kept


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_gsde_is_an_option(algo):
    """gSDE (``use_sde``) trains in the zoo set; the answer is a finite schedule."""
    t = RLTuner(algo, "residual", setup="zoo", torch_threads=1, hyperparams={
        "n_timesteps": 64, "n_envs": 8, "use_sde": True, "validate_every": 0,
        **({"n_steps": 8} if algo == "ppo" else {"learning_starts": 16})})  # fmt: skip
    res = t.tune(200, 0, TASK)
    assert t.model.use_sde and res.extra["train_steps"] == 64
    assert np.isfinite(res.e_max).all() and np.isfinite(res.gains).all()


@pytest.mark.parametrize(
    ("argv", "option"),
    [(["--seeds", "0"], "--seeds"), (["--ablation-seeds", "21"], "--ablation-seeds"),
     (["--only", "nope__ppo-zoo__s0"], "--only"),
     (["--only", "digital__ppo-zoo__s0", "--report"], "--only")],
)  # fmt: skip
def test_rl_study_refuses_bad_options_before_the_folder(tmp_path, capsys, argv, option):
    from ilc_gym.cli import main

    out = tmp_path / "study"
    assert main(["rl-study", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0]
    assert not out.exists()  # nothing claimed: the corrected command runs here


def test_rl_study_report_of_no_runs(tmp_path, capsys):
    from agents.study.rl_study import main

    assert main(["--out", str(tmp_path / "s"), "--report"]) == 0
    assert "reporting the 0 of 57 runs done" in capsys.readouterr().err
    assert (tmp_path / "s" / "rl_study.md").read_text().startswith("# RL set up by field")
