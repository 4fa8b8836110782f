"""The ilc-gym console script and the experiment scripts: --help everywhere, real output."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from ilc_gym.cli import COMMANDS, main
from ilc_gym.common.cli import plain_text

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert f"ilc-gym {command}" in capsys.readouterr().out


def test_top_level_help_lists_subcommands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in COMMANDS)


#: reStructuredText a terminal should never show: double backquotes and Sphinx roles
RST = re.compile(r"``|:(mod|func|class|meth|data|attr|exc|obj):`")
#: the subcommands that run a task, and the arguments each needs besides --env
ENV_COMMANDS = {
    "run": [],
    "tune": ["--method", "grid", "--budget", "100", "--out", "{out}"],
    "compare": ["--methods", "grid", "--out", "{out}"],
    "sensitivity": ["--gains", "1", "8", "2", "8", "--out", "{out}"],
    "ladder": ["--methods", "grid", "--out", "{out}"],
    "headroom": ["--out", "{out}"],
    "rl-search": ["--algo", "ppo", "--out", "{out}"],
}


def _help(argv: list[str], capsys) -> str:
    try:
        assert main(argv) == 0
    except SystemExit as exc:  # a subcommand's argparse
        assert exc.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("command", [None, *sorted(COMMANDS)])
def test_help_is_plain_text_without_restructuredtext(command, capsys):
    out = _help(["--help"] if command is None else [command, "--help"], capsys)
    assert out.strip()
    assert not RST.search(out), RST.search(out).group(0)


def test_plain_text_drops_roles_backquotes_and_emphasis_only():
    text = "see :mod:`agents.study.jobstore`, :func:`~ilc_gym.sim.kernel.trial` and ``--out``"
    assert plain_text(text) == "see agents.study.jobstore, trial and --out"
    assert plain_text("**robust** and *anytime* gains") == "robust and anytime gains"
    assert plain_text("2**18 counts, B * horizon trials") == "2**18 counts, B * horizon trials"


@pytest.mark.parametrize("command", sorted(ENV_COMMANDS))
def test_each_command_that_runs_a_task_takes_env_with_the_benchmark_as_default(command, capsys):
    out = " ".join(_help([command, "--help"], capsys).split())
    assert "--env ID" in out and "default TT3000DigitalILC-v0, the benchmark" in out


@pytest.mark.parametrize("command", ["bench", "reproduce", "study"])
def test_the_commands_without_a_task_of_their_own_take_no_env(command, capsys):
    assert "--env " not in _help([command, "--help"], capsys)


@pytest.mark.parametrize("command", sorted(ENV_COMMANDS))
def test_an_unknown_env_is_one_line_naming_env_before_any_work(command, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [a.replace("{out}", str(out)) for a in ENV_COMMANDS[command]]
    try:
        code = main([command, *argv, "--env", "CartPole-v1"])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "argument --env: unknown env 'CartPole-v1'; ilc-gym registers" in err
    assert "TT3000DigitalILC-v0" in err and not out.exists()


def test_run_defaults_to_the_digital_task(capsys):
    from ilc_gym import PAPER_GAINS, DigitalSimulator

    assert main(["run", "--trials", "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("PD-P NILC on TT3000DigitalILC-v0,")
    e0 = DigitalSimulator().run(PAPER_GAINS, 2).e_max[0]
    assert f"{e0:.6e}" in out


def test_run_prints_the_e_max_table(capsys):
    assert main(["run", "--env", "TT3000ILC-v0", "--trials", "3"]) == 0
    out = capsys.readouterr().out
    assert "8.592226e-02" in out  # e_0^max at the paper's gains, default tanh friction
    assert out.count("\n") >= 5


def test_run_rejects_a_negative_gain_naming_it(capsys):
    assert main(["run", "--gains", "1", "8", "-2", "8", "--trials", "2"]) == 2
    err = capsys.readouterr().err
    assert "--gains" in err and "Lp must be >= 0" in err and err.count("\n") == 1


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "experiments").glob("*.py")))
def test_experiment_scripts_have_help(script):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), "--help"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "usage" in proc.stdout.lower()
