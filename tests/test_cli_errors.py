"""Every user error of the ``ilc-gym`` CLI: one line on stderr naming the option, exit 2.

Each call is detected before any computation (the table runs in seconds), and no
call shows a traceback (``--debug`` would).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from ilc_gym.cli import main

pytest.importorskip("optuna")

ENV = '{"n_samples": 101, "budget": 10}'


def _tune(*extra: str, out: str = "{out}") -> list[str]:
    return ["tune", "--method", "heuristic", "--budget", "100", "--out", out, *extra]


def _cmp(*extra: str, out: str = "{out}") -> list[str]:
    return ["compare", "--methods", "heuristic", "--seeds", "0", "--budget", "20",
            "--env", "TT3000ILC-v0", "--env-kwargs", ENV, "--out", out, *extra]  # fmt: skip


def _sens(*extra: str) -> list[str]:
    return ["sensitivity", "--gains", "1", "8", "2", "8", "--out", "{out}", *extra]


BAD_CALLS = [
    # ilc-gym run
    (["run", "--trials", "0"], "--trials"),
    (["run", "--trials", "-3"], "--trials"),
    (["run", "--trials", "abc"], "--trials"),
    (["run", "--gains", "1", "8", "-2", "8"], "--gains"),
    (["run", "--gains", "1", "8", "nan", "8"], "--gains"),
    (["run", "--gains", "1", "8", "2"], "--gains"),
    (["run", "--n-samples", "5"], "--n-samples"),
    (["run", "--friction-eps", "0"], "--friction-eps"),
    (["run", "--friction-eps", "-1"], "--friction-eps"),
    (["run", "--friction-eps", "inf"], "--friction-eps"),
    (["run", "--friction", "foo"], "--friction"),
    (["run", "--operator", "foo"], "--operator"),
    (["run", "--trials", "2", "--json", "/proc/x/out.json"], "--json"),
    (["run", "--trials", "2", "--json", ""], "--json"),
    (["run", "--trials", "2", "--json", "{tmp}"], "--json"),
    (["run", "--env", "Nope-v0"], "--env"),
    (["run", "--n-samples", "101"], "--n-samples"),  # the digital task has no grid option
    (["run", "--env", "TT3000DigitalILC-v0", "--operator", "current"], "--operator"),
    # ilc-gym sensitivity
    (_sens("--seeds", "1"), "--seeds"),
    (_sens("--env-kwargs", "{"), "--env-kwargs"),
    (_sens("--env-kwargs", '{"velocty": "ideal"}'), "--env-kwargs"),
    (_sens("--env-kwargs", '{"env_id": "TT3000ILC-v0"}'), "--env-kwargs"),
    # ilc-gym bench
    (["bench", "--repeats", "0"], "--repeats"),
    (["bench", "--batch", "0"], "--batch"),
    (["bench", "--n-samples", "3"], "--n-samples"),
    (["bench", "--n-trials", "0"], "--n-trials"),
    (["bench", "--reference-trials", "-1"], "--reference-trials"),
    (["bench", "--json", "/proc/x/bench.json"], "--json"),
    # ilc-gym tune
    (["tune", "--method", "heuristic", "--budget", "10", "--out", "{out}"], "--budget"),
    (["tune", "--method", "grid", "--budget", "0", "--out", "{out}"], "--budget"),
    (
        ["tune", "--method", "optuna-tpe", "--budget", "100", "--seed", "-1", "--out", "{out}"],
        "--seed",
    ),
    (["tune", "--method", "foo", "--budget", "100", "--out", "{out}"], "--method"),
    (["tune", "--method", "heuristic", "--budget", "100"], "--out"),
    (["tune", "--method", "heuristic", "--budget", "x", "--out", "{out}"], "--budget"),
    (_tune(out="/proc/x"), "--out"),
    (_tune(out=""), "--out"),
    (_tune(out="{tmp}"), "--out"),
    (_tune("--storage", "sqlite:///{out}/x.db"), "--storage"),
    (
        [
            "tune",
            "--method",
            "optuna-tpe",
            "--budget",
            "100",
            "--out",
            "{out}",
            "--storage",
            "not a url",
        ],
        "--storage",
    ),
    (
        [
            "tune",
            "--method",
            "optuna-tpe",
            "--budget",
            "100",
            "--out",
            "{out}",
            "--storage",
            "nosuchdb://user@host/db",
        ],
        "--storage",
    ),
    (
        [
            "tune",
            "--method",
            "optuna-tpe",
            "--budget",
            "100",
            "--out",
            "{out}",
            "--storage",
            "sqlite:////proc/x/optuna.db",
        ],
        "--storage",
    ),
    (_tune("--env-kwargs", '{"friction": "foo"}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"mismatch_spread": 2}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"env_id": "CartPole-v1"}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"action_mode": "foo"}'), "--env-kwargs"),
    (_tune("--env-kwargs", "not json"), "--env-kwargs"),
    (_tune("--env-kwargs", "[1, 2]"), "--env-kwargs"),
    (_tune("--env-kwargs", '{"bogus": 1}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"divergence_bound": 1e308}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"e_floor": 1e-310}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"w_mono": 1e308}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"rise_cap": 1e308}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"g_max": 1e306}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"decades": 400}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"budget": 0}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"budget": true}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"n_samples": "many"}'), "--env-kwargs"),
    (_tune("--env-kwargs", '{"torque_limits": [1, -1]}'), "--env-kwargs"),
    (_tune("--preset", "nope"), "--preset"),
    (_tune("--env", "CartPole-v1"), "--env"),
    (_tune("--env", "TT3000ILC-v0", "--preset", "digital"), "--preset"),
    (_tune("--env", "Vertical2LinkILC-v0", "--preset", "digital"), "--preset"),
    (_tune("--env-kwargs", '{"env_id": "TT3000ILC-v0"}'), "give the env with --env"),
    (_sens("--env", "nope"), "--env"),
    (["headroom", "--env", "Vertical2LinkILC-v0", "--out", "{out}"], "--env"),
    (["ladder", "--env", "nope", "--out", "{out}"], "--env"),
    (["rl-search", "--algo", "ppo", "--env", "nope", "--out", "{out}"], "--env"),
    # ilc-gym compare
    (_cmp("--budget", "0"), "--budget"),
    (_cmp("--budget", "5"), "--budget"),
    (_cmp("--seeds", "-1"), "--seeds"),
    (_cmp("--methods", "foo"), "--methods"),
    (_cmp(out=""), "--out"),
    (_cmp(out="/proc/x"), "--out"),
    (_cmp(out="{tmp}"), "--out"),
    (_cmp("--executor", "foo"), "--executor"),
    (_cmp("--executor", "process", "--workers", "0"), "--workers"),
    (_cmp("--address", "auto"), "--address"),
    (_cmp("--n-draws", "0"), "--n-draws"),
    (_cmp("--spreads", "1.5"), "--spreads"),
    (_cmp("--rl-net-arch", "0"), "--rl-net-arch"),
    (_cmp("--env-kwargs", '{"g_max": 1e306}'), "--env-kwargs"),
    (_cmp("--generalize-from", "/nonexistent/dir"), "--generalize-from"),
    (_cmp("--env", "TT3000ilc-v0"), "--env"),
    # ilc-gym reproduce, and the dispatcher
    (["reproduce", "--out", "/proc/x"], "--out"),
    (["reproduce", "--variant", "nope"], "--variant"),
    (["nope"], "subcommand"),
]


@pytest.mark.parametrize(("argv", "option"), BAD_CALLS, ids=[" ".join(a) for a, _ in BAD_CALLS])
def test_bad_cli_call_exits_2_with_one_line_naming_the_option(argv, option, tmp_path, capsys):
    out = tmp_path / "out"
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    argv = [a.replace("{out}", str(out)).replace("{tmp}", str(a_file if "--json" not in argv
            else tmp_path)) for a in argv]  # fmt: skip
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert option in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out.exists() or not any(p.suffix == ".json" and "seed" in p.name
                                       for p in out.rglob("*"))  # fmt: skip


def test_the_table_has_at_least_40_calls():
    assert len(BAD_CALLS) >= 40


def test_the_console_script_exits_2_without_traceback_and_debug_shows_it(tmp_path):
    argv = [sys.executable, "-m", "ilc_gym.cli", "tune", "--method", "heuristic", "--budget",
            "10", "--out", str(tmp_path / "o")]  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--budget" in proc.stderr
    proc = subprocess.run([*argv, "--debug"], capture_output=True, text=True, timeout=120,
                          check=False)  # fmt: skip
    assert "Traceback" in proc.stderr
