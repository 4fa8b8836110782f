"""The README is a user's README whose every example, command, link and number holds.

Its Python runs as written, its two set-up commands are the ones CI runs, every
``ilc-gym`` command and option in it exists, its tables name the registered envs and
the CLI's tuners, its links resolve, and each headline number is in a committed result.
"""

import contextlib
import io
import json
import re
import shlex
from importlib.metadata import entry_points, metadata
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEXT = README.read_text()
RESULTS = ROOT / "experiments" / "results"
SETUP_PREFIX = 'python3 -m venv .venv && .venv/bin/pip install -e ".['
TEST_COMMAND = (
    'python3 -m venv .venv && .venv/bin/pip install -e ".[dev]" -c constraints.txt'
    " && .venv/bin/python -m pytest -n 2"
)


def _blocks(lang: str, text: str = TEXT) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def _section(title: str) -> str:
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", TEXT, flags=re.S | re.M)
    assert m, f"README has no section {title!r}"
    return m.group(1)


def _table_first_column(section: str) -> list[str]:
    rows = [line for line in _section(section).splitlines() if line.startswith("| `")]
    return [name for row in rows for name in re.findall(r"`([^`]+)`", row.split("|")[1])]


def _cli_help(argv: list[str]) -> str:
    """``ilc-gym ARGV --help`` through the installed console script, in this process."""
    (ep,) = entry_points(group="console_scripts", name="ilc-gym")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
        ep.load()([*argv, "--help"])
    return buf.getvalue()


def test_the_readme_is_short_and_speaks_of_no_development_history():
    assert len(TEXT.splitlines()) <= 200
    for word in (r"\bsession", r"\bissue\b", r"#\d+\b", r"\bday \d", r"\btoday\b"):
        assert not re.search(word, TEXT, flags=re.I), word


def test_the_python_example_runs_and_shows_what_it_says():
    (code,) = _blocks("python")
    ns: dict = {}
    exec(compile(code, str(README), "exec"), ns)
    info, result = ns["info"], ns["result"]
    # the paper's gains converge on the digital task: 0.086 rad at trial 0 to ~1e-4 rad
    assert 1e-5 < info["e_max"] < 1e-3 and not info["diverged"]
    assert ns["truncated"] is True and ns["terminated"] is False
    assert -60 < ns["episode_return"] < -30
    assert np.shape(result.gains) == (4,) and 0 < result.trials_spent <= 400


def test_the_two_setup_commands_install_and_the_test_one_is_what_ci_runs():
    commands = _blocks("bash", _section("Set up"))
    assert len(commands) == 2 and all(c.count("\n") == 1 for c in commands)
    main_job, tests = (c.strip() for c in commands)
    assert tests == TEST_COMMAND
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert TEST_COMMAND in ci, ".ci/run must run the README's test command verbatim"
    extras = metadata("ilc-gym").get_all("Provides-Extra")
    for cmd in (main_job, tests):
        assert cmd.startswith(SETUP_PREFIX)
        assert cmd[len(SETUP_PREFIX) :].split("]")[0] in extras
    assert " && .venv/bin/ilc-gym " in main_job


def _ilc_gym_commands() -> list[list[str]]:
    found = []
    for block in _blocks("bash"):
        for part in block.replace("\\\n", " ").replace("&&", "\n").splitlines():
            words = shlex.split(part.strip())
            if words and Path(words[0]).name == "ilc-gym":
                found.append(words[1:])
    return found


def test_every_ilc_gym_command_and_option_in_the_readme_exists():
    commands = _ilc_gym_commands()
    assert len(commands) >= 2
    for argv in commands:
        help_text = _cli_help(argv[:1])
        assert f"ilc-gym {argv[0]}" in help_text, argv
        for opt in (w for w in argv[1:] if w.startswith("--")):
            assert re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])", help_text), (argv, opt)


def test_the_env_table_lists_every_registered_env():
    listed = _table_first_column("Environments")
    registered = [k for k, s in gym.registry.items() if str(s.entry_point).startswith("ilc_gym")]
    assert sorted(listed) == sorted(registered) == sorted(ilc_gym.ENV_IDS)
    assert listed[0] == "TT3000DigitalILC-v0"  # the benchmark comes first


def test_the_tuner_table_names_the_cli_methods():
    listed = _table_first_column("Tuners")
    text = " ".join(_cli_help(["tune"]).split())
    builtin = re.search(r"a built-in method \(([^)]*)\)", text).group(1).split(", ")
    assert sorted(listed) == sorted(builtin)


@pytest.mark.parametrize("link", re.findall(r"\]\((?!https?://)([^)#]+)\)", TEXT))
def test_every_relative_link_resolves(link):
    assert (ROOT / link).exists(), link


# Each headline number of the README, and where the committed results hold it: a part of
# STUDY.md (the study's generated index) or a results file.
CLAIMS = [
    ("CMA-ES returns -11.2 [-11.4, -11.1]", "ladder-digital",
     r"\| optuna-cmaes \|.*\| -11\.2 \[-11\.4, -11\.1\] \|[^|]*\| 20000 \(4/5 seeds\)"),
    ("TPE -11.5 [-13.9, -11.3] in 2/5", "ladder-digital",
     r"\| optuna-tpe \|.*\| -11\.5 \[-13\.9, -11\.3\] \|[^|]*\| > 20000 \(2/5\)"),
    ("every gain about 100:\n  -13.33 ± 0.44", "normalized_score_refs.md",
     r"^\| `TT3000DigitalILC-v0` \| -13\.335 ± 0\.444 \|"),
    ("plays about it (-13.7)", "compare_digital_quick/table.md", r"^\| ppo \|.*\| -13\.73 ± "),
    ("grid -25.5, CMA-ES -26.8", "ladder-digital",
     r"^\| grid \| [^|]*\| [^|]*\| -25\.5 \[(?s:.*)^\| optuna-cmaes \| [^|]*\| [^|]*\| -26\.8 \["),
    ("(-106.3 at 20,000 trials", "compare_digital/table.md", r"^\| ppo \|.*\| -106\.3 ± "),
    ("among the 81 constant answers", "best_constants.md", r"^81 distinct constant answers"),
    ("gains\n  +0.70 ± 0.06", "sequential/sequential.md",
     r"^\| cmaes-switch \| -10\.429 \|.*\| \+0\.701 ± 0\.064 \| 11\.0 \|"),
    ("a two-phase schedule +0.16 ± 0.06", "sequential/sequential.md",
     r"^\| cmaes-schedule \| .*\| \+0\.158 ± 0\.060 \|"),
    ("-0.13 ± 0.05", "sequential/sequential.md", r"^\| cmaes-constant \| .*\| -0\.129 ± 0\.048 \|"),
    ("returns -12.9\n  from 5,000 trials on in every seed", "ladder-v0",
     r"\| heuristic \|(?:[^|]*\|){4} -12\.9 \[-12\.9, -12\.9\] \|[^|]*"
     r"\| -12\.9 \[-12\.9, -12\.9\] \|"),
    ("(19.45, 20, 20, 19.29),\n  return -12.37", "v0_recheck.md",
     r"^\| best constants \| \(19\.4517, 20\.0000, 20\.0000, 19\.2868\) \| -12\.3732 \|"),
    ("then (20, 20, 20, 14.35), return -11.87", "v0_recheck.md",
     r"^\| best two-phase schedule \| .* then \(20\.0000, 20\.0000, 20\.0000, 14\.3489\) "
     r"\| -11\.8701 \|"),
]  # fmt: skip


def _source(where: str) -> str:
    if "." in where:
        return (RESULTS / where).read_text()
    study = (RESULTS / "STUDY.md").read_text()
    m = re.search(rf"^## `{re.escape(where)}`.*?(?=^## |\Z)", study, flags=re.S | re.M)
    assert m, f"STUDY.md has no part {where!r}"
    return m.group(0)


@pytest.mark.parametrize(("quoted", "where", "pattern"), CLAIMS)
def test_each_headline_number_is_in_a_committed_result(quoted, where, pattern):
    assert quoted in TEXT
    assert re.search(pattern, _source(where), flags=re.M), (where, pattern)


def test_only_cmaes_and_tpe_come_within_a_unit_of_the_best_known_policy():
    assert "no other method gets\n  there" in TEXT
    rows = [r.split("|") for r in _source("ladder-digital").splitlines() if r.startswith("| ")]
    assert rows[0][-3].strip().startswith("budget to target")
    reached = {r[1].strip(): int(re.search(r"\((\d+)/", r[-3]).group(1)) for r in rows[2:]}
    assert {m for m, k in reached.items() if k > 0} == {"optuna-tpe", "optuna-cmaes"}


def test_the_figure_is_committed_and_made_from_the_ladders():
    png = RESULTS / "best_so_far.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    script = (ROOT / "experiments" / "plot_headline.py").read_text()
    assert "ladder_digital" in script and "ladder_v0" in script


def test_the_residual_rl_rows_lose_what_the_readme_says():
    """ "lose 1.7 to 25 units": every residual RL row of the committed sequential study,
    paired against the best constants on the digital task, to the rounding quoted."""
    assert "lose 1.8 to 25.0 units" in " ".join(TEXT.split())
    doc = json.loads((RESULTS / "sequential" / "sequential.json").read_text())
    diffs = [v["diff"] for k, v in doc["summary"]["digital"].items() if "-res " in k]
    assert len(diffs) == 6 and all(d < 0 for d in diffs)
    assert round(-max(diffs), 1) == 1.8 and round(-min(diffs), 1) == 25.0
