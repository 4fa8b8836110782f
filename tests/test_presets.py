"""Named env variants and --env-kwargs reach every tuner; bad names raise."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.study.compare import main as compare_main
from agents.study.tune import main as tune_main
from agents.tuners.budget import BudgetedEnv
from agents.tuners.evaluate import evaluate
from agents.tuners.heuristic import HeuristicTuner
from agents.tuners.presets import LIMITS_JOINT, LIMITS_TORQUE, PRESETS, resolve_env_kwargs
from agents.tuners.protocol import EnvConfig

SMALL = {"n_samples": 201, "budget": 10}


def test_env_kwargs_apply_on_top_of_the_preset():
    kw = resolve_env_kwargs("sign", '{"n_samples": 201, "friction_eps": 0.02}')
    assert kw == {"friction": "sign", "n_samples": 201, "friction_eps": 0.02}
    assert resolve_env_kwargs("sign", {"friction": "tanh"}) == {"friction": "tanh"}
    assert resolve_env_kwargs(None, None) == {}
    assert resolve_env_kwargs("nominal") == {}


def test_unknown_preset_key_or_bad_json_raise_value_error_naming_it():
    with pytest.raises(ValueError, match="'bogus'"):
        resolve_env_kwargs("bogus")
    with pytest.raises(ValueError, match="frictoin"):
        resolve_env_kwargs("sign", '{"frictoin": "sign"}')
    with pytest.raises(ValueError, match="JSON"):
        resolve_env_kwargs(None, "{friction: sign}")
    with pytest.raises(ValueError, match="JSON object"):
        resolve_env_kwargs(None, "[1, 2]")
    with pytest.raises(ValueError, match="env_id"):
        resolve_env_kwargs(None, {"env_id": "NoSuchILC-v0"})


def test_tune_cli_rejects_an_unknown_env_kwarg_by_name(tmp_path, capsys):
    argv = ["--method", "heuristic", "--budget", "10", "--out", str(tmp_path), "--env-kwargs",
            '{"bogus_key": 1}']  # fmt: skip
    assert tune_main(argv) == 2
    err = capsys.readouterr().err
    assert "bogus_key" in err and "--env-kwargs" in err


def test_sign_preset_reaches_the_heuristic_and_changes_its_result():
    nominal = HeuristicTuner().tune(2000, 0, resolve_env_kwargs("nominal", SMALL))
    sign = HeuristicTuner().tune(2000, 0, resolve_env_kwargs("sign", SMALL))
    assert nominal.log[0]["score"] != sign.log[0]["score"]  # the same first run (zeros)
    assert evaluate(sign, resolve_env_kwargs("sign", SMALL))["e_max"] == sign.e_max.tolist()


def test_limits_preset_terminates_a_saturating_run_on_the_env_for_the_tuners():
    kw = resolve_env_kwargs("limits", SMALL)
    env = EnvConfig.from_env_kwargs(kw).make()
    np.testing.assert_array_equal(env.unwrapped.core.sim.ext[:2], LIMITS_TORQUE)
    np.testing.assert_array_equal(
        env.unwrapped.core.sim.ext[2:6], np.asarray(LIMITS_JOINT).T.ravel()
    )
    env.close()
    with BudgetedEnv(kw, 20) as benv:
        ep, (zeros, paper) = benv.evaluate([(0, 0, 0, 0), (1, 8, 2, 8)])
    assert zeros["diverged_at"] == 0 and ep.saturated[0] and not ep.diverged[0]
    assert paper["diverged_at"] is None and not ep.saturated[1]  # inside the limits


def test_every_preset_parses():
    for name in PRESETS:
        cfg = EnvConfig.from_env_kwargs(resolve_env_kwargs(name))
        assert cfg.horizon == 40


def test_vertical_preset_gives_the_tuners_the_vertical_arm():
    cfg = EnvConfig.from_env_kwargs(resolve_env_kwargs("vertical"))
    assert cfg.env_id == "Vertical2LinkILC-v0"
    env = cfg.make()
    assert env.unwrapped.core.sim.plant.params.name == "vertical2link_standard"
    assert env.unwrapped.core.sim.model.params.name == "vertical2link_estimated"
    env.close()


def test_limit_termination_scores_the_same_for_a_tuner_and_the_referee():
    """(2, 2, 8, 8) breaks the 'limits' preset at trial 1: the env ends it there."""
    kw = resolve_env_kwargs("limits", SMALL)
    with BudgetedEnv(kw, 10) as benv:
        _, (entry,) = benv.evaluate([(2, 2, 8, 8)])
    assert entry["diverged_at"] == 1
    ev = evaluate((2, 2, 8, 8), kw)
    assert ev["diverged_at"] == 1 and ev["episode_return"] == entry["score"]
    with BudgetedEnv({**kw, "terminate_on_limit": False}, 10) as benv:
        assert benv.evaluate([(2, 2, 8, 8)])[1][0]["diverged_at"] is None


def test_noisy_preset_is_refereed_on_the_env_with_the_eval_seed():
    kw = resolve_env_kwargs("noisy", SMALL)
    a = evaluate((1, 8, 2, 8), kw, eval_seed=3)
    assert evaluate((1, 8, 2, 8), kw, eval_seed=3)["e_max"] == a["e_max"]
    assert evaluate((1, 8, 2, 8), kw, eval_seed=4)["e_max"] != a["e_max"]
    nominal = evaluate((1, 8, 2, 8), SMALL)
    assert a["final_e_max"] > 1.2 * nominal["final_e_max"]  # 6.7e-4 vs 4.5e-4 rad


def test_compare_runs_a_preset_and_its_generalization_table(tmp_path):
    out = tmp_path / "cmp"
    argv = ["--methods", "heuristic", "grid", "--budget", "40", "--seeds", "0",
            "--env", "TT3000ILC-v0", "--preset", "sign", "--env-kwargs",
            '{"n_samples": 201, "budget": 10}',
            "--out", str(out), "--generalize", "--spreads", "0.1", "--n-draws", "2"]  # fmt: skip
    assert compare_main(argv) == 0
    rows = json.loads((out / "results.json").read_text())
    assert {r["result"]["extra"]["env_kwargs"]["friction"] for r in rows} == {"sign"}
    table = (out / "generalization.md").read_text()
    assert "| 0.1 | heuristic | 2 |" in table and "| 0.1 | grid | 2 |" in table
    assert (out / "generalization.png").exists()


# -- --env, --preset and --env-kwargs on the command line ----------------------------------
def _cli_env_kwargs(*argv: str) -> dict:
    from agents.study.options import add_env_arguments, env_kwargs_from_args
    from ilc_gym.common.cli import Parser

    p = Parser(prog="test")
    add_env_arguments(p)
    return env_kwargs_from_args(p, p.parse_args(list(argv)))


def test_the_command_line_env_is_the_benchmark_unless_told_otherwise():
    digital = {"env_id": "TT3000DigitalILC-v0"}
    assert _cli_env_kwargs() == digital
    assert _cli_env_kwargs("--env", "TT3000DigitalILC-v0") == digital
    # the commands recorded before --env existed keep their canonical config
    assert _cli_env_kwargs("--preset", "digital") == digital
    vertical = _cli_env_kwargs("--preset", "vertical")
    assert list(vertical.items()) == list(PRESETS["vertical"].items())  # env_id first
    # the idealized task is the tuners' own default: its env_id is not written
    assert _cli_env_kwargs("--env", "TT3000ILC-v0") == {}
    assert _cli_env_kwargs("--env", "TT3000ILC-v0", "--preset", "sign") == {"friction": "sign"}
    assert _cli_env_kwargs("--preset", "sign", "--env-kwargs", '{"budget": 5}') == {
        **digital, "friction": "sign", "budget": 5}  # fmt: skip


def test_a_preset_of_another_env_and_env_id_inside_env_kwargs_are_refused():
    from ilc_gym.common.cli import UsageError

    with pytest.raises(UsageError, match="--preset: digital is a variant of TT3000DigitalILC-v0"):
        _cli_env_kwargs("--env", "TT3000ILC-v0", "--preset", "digital")
    with pytest.raises(UsageError, match="give the env with --env TT3000ILC-v0") as exc:
        _cli_env_kwargs("--env-kwargs", '{"env_id": "TT3000ILC-v0"}')
    assert exc.value.option == "--env-kwargs"
    # a kwarg the chosen env does not take names the env
    with pytest.raises(UsageError, match=r"on TT3000DigitalILC-v0: .*n_samples"):
        _cli_env_kwargs("--env-kwargs", '{"n_samples": 101}')
