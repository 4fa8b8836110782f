"""Every Python and bash block of the user docs' examples is run by a test at the budget
it states, in a temporary working directory, or marked as not run with its reason.

The pages: README.md's "Use" section, docs/own_tuner.md, docs/tuners.md,
docs/archive.md, docs/recipes.md and docs/long_runs.md. A block that is not run is
preceded by ``<!-- not run by the tests...: REASON -->``; every other block is listed
in :data:`RUN_BY` with the test that runs it (here or in another test file). Blocks
taking more than about 20 s are marked ``slow``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "ilc_gym_random_tuner"
PAGES = ["README.md", "docs/own_tuner.md", "docs/tuners.md", "docs/archive.md",
         "docs/recipes.md", "docs/long_runs.md"]  # fmt: skip
NOT_RUN = "<!-- not run by the tests"

#: (page, the block's first line) -> the test that runs the block
RUN_BY = {
    ("README.md", "import gymnasium as gym"):
        "test_readme.py::test_the_python_example_runs_and_shows_what_it_says",
    ("README.md", "ilc-gym tune --method grid --budget 400 --seed 0 --out runs/g"):
        "test_the_readmes_and_tuners_pages_tune_commands_run",
    ("docs/own_tuner.md", "from agents.tuners.grid import GridTuner"):
        "test_own_tuner.py::test_a_subclass_of_a_built_in_tuner_is_a_plug_in",
    ("docs/own_tuner.md", "import numpy as np"): "test_the_sequential_example_fits_its_budget",
    ("docs/own_tuner.md", "from agents import run_tuner"):
        "test_the_sequential_example_fits_its_budget",
    ("docs/own_tuner.md", "PYTHONPATH=examples/ilc_gym_random_tuner ilc-gym tune \\"):
        "test_the_own_tuner_pages_tune_command_runs",
    ("docs/own_tuner.md", "ilc-gym ladder --like-archive --budgets 200 --methods random-search "
                          "--out runs/ladder_mine"):
        "test_the_own_tuner_pages_ladder_compare_and_leaderboard_run",
    ("docs/own_tuner.md", "ilc-gym leaderboard runs/ladder_mine --out runs/leaderboard"):
        "test_the_own_tuner_pages_ladder_compare_and_leaderboard_run",
    ("docs/own_tuner.md", "from agents import run_tuner\nfrom ilc_gym_random_tuner"):
        "test_own_tuner.py::test_the_docs_python_example_runs",
    ("docs/tuners.md", "import numpy as np"):
        "test_test_set.py::test_the_tuners_page_judge_example_runs_as_written",
    ("docs/tuners.md", "from agents import GridTuner, run_tuner"):
        "test_the_tuners_pages_python_example_writes_under_runs",
    ("docs/tuners.md", "from agents import evaluate, run_tuner"):
        "test_policies.py::test_the_docs_gain_policy_example_runs",
    ("docs/tuners.md", "ilc-gym tune --method grid --budget 400 --seed 0 --out runs/g"):
        "test_the_readmes_and_tuners_pages_tune_commands_run",
    ("docs/archive.md", "import json"): "test_archive.py::test_the_documented_example_runs",
    ("docs/archive.md", "ilc-gym ladder --like-archive --budgets 200 --env TT3000ILC-v0 "
                        "--methods random-search \\"):
        "test_the_archive_pages_like_archive_ladder_runs",
    ("docs/recipes.md", "python experiments/cleanrl_ppo.py"):
        "test_recipes.py::test_cleanrl_style_recipe_trains_and_logs_episode_returns",
    ("docs/recipes.md", "python -m rl_zoo3.train"):
        "test_recipes.py::test_rl_zoo3_recipe_trains_a_few_hundred_steps",
    ("docs/recipes.md", "import ilc_gym  # noqa: F401  (registers the env ids)"):
        "test_the_recipes_sb3_block_runs",
    ("docs/recipes.md", "ilc-gym tune --method ppo --budget 4096 --out runs/ppo --tensorboard "
                        "runs/tb"):
        "test_the_recipes_tensorboard_tune_runs",
    ("docs/recipes.md", "import gymnasium as gym"): "test_the_recipes_vector_env_block_runs",
}  # fmt: skip


def _text(page: str) -> str:
    text = (ROOT / page).read_text()
    if page == "README.md":  # the Use section only
        text = re.search(r"^## Use\n(.*?)(?=^## )", text, flags=re.S | re.M).group(1)
    return text


def _blocks(page: str) -> list[tuple[str, bool]]:
    """The page's Python and bash blocks, each with whether it is marked not run."""
    text = _text(page)
    found = []
    for m in re.finditer(r"^```(python|bash)\n(.*?)^```", text, flags=re.S | re.M):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        found.append((m.group(2), before.startswith(NOT_RUN)))
    return found


def _run_by(page: str, code: str) -> str | None:
    keys = [k for k in RUN_BY if k[0] == page and code.startswith(k[1])]
    return RUN_BY[max(keys, key=lambda k: len(k[1]))] if keys else None


def _block(page: str, start: str) -> str:
    (code,) = [c for c, _ in _blocks(page) if c.startswith(start)]
    return code


@pytest.mark.parametrize("page", PAGES)
def test_every_block_is_run_by_a_test_or_marked_not_run(page):
    blocks = _blocks(page)
    assert blocks, page
    for code, marked in blocks:
        runner = _run_by(page, code)
        assert marked or runner, f"{page}: a block run by no test:\n{code}"
        assert not (marked and runner), f"{page}: a block marked not run is run by {runner}"
        if runner and "::" in runner:  # a test of another file: it exists
            file, name = runner.split("::")
            assert f"def {name}(" in (ROOT / "tests" / file).read_text(), runner
        elif runner:
            assert f"def {runner}(" in Path(__file__).read_text(), runner
    for p, start in RUN_BY:  # no entry names a block the page no longer has
        if p == page:
            assert any(c.startswith(start) for c, _ in blocks), (page, start)


def test_every_marked_block_says_why():
    for page in PAGES:
        for m in re.finditer(rf"{re.escape(NOT_RUN)}([^>]*)-->", _text(page)):
            assert re.search(r": \S.{10,}", m.group(1)), (page, m.group(0))


# -- running blocks --------------------------------------------------------------------
def _env(*paths: Path) -> dict[str, str]:
    pp = [str(p) for p in paths] + [str(ROOT)]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(pp), "MPLBACKEND": "Agg"}


def _commands(code: str) -> list[tuple[dict[str, str], list[str]]]:
    """A bash block's commands: (environment assignments, argv), one per command."""
    out = []
    for part in code.replace("\\\n", " ").replace("&&", "\n").splitlines():
        words = shlex.split(part, comments=True)
        assign = {}
        while words and re.fullmatch(r"[A-Z_]+=.*", words[0]):
            k, _, v = words.pop(0).partition("=")
            assign[k] = v
        if words:
            out.append((assign, words))
    return out


def _run_bash(code: str, cwd: Path, *paths: Path, timeout: int = 900) -> list[str]:
    """Run a bash block's commands in ``cwd`` (``ilc-gym`` and ``python`` as this
    interpreter); their stdouts."""
    outs = []
    for assign, argv in _commands(code):
        exe = {"ilc-gym": [sys.executable, "-m", "ilc_gym.cli"], "python": [sys.executable]}
        cmd = [*exe[argv[0]], *argv[1:]]
        extra = [cwd / v for v in assign.pop("PYTHONPATH", "").split(os.pathsep) if v]
        env = {**_env(*extra, *paths), **assign}
        p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                           timeout=timeout)  # fmt: skip
        assert p.returncode == 0, (argv, p.stderr[-3000:])
        outs.append(p.stdout)
    return outs


@pytest.fixture
def cwd(tmp_path, monkeypatch) -> Path:
    """A temporary working directory, with the checkout's examples/ at hand."""
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """examples/ilc_gym_random_tuner installed into a folder of its own (its entry
    points as declared), in place of the page's ``pip install -e``."""
    tmp = tmp_path_factory.mktemp("plugin")
    src = shutil.copytree(
        EXAMPLE, tmp / "src", ignore=shutil.ignore_patterns("build", "*.egg-info")
    )
    target = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                    "--no-index", "--quiet", "--target", str(target), str(src)],
                   check=True, timeout=300)  # fmt: skip
    return target


def _written(cwd: Path) -> set[str]:
    return {p.name for p in cwd.iterdir()} - {"examples"}


# README "Use", docs/tuners.md "From the command line": about 50 s together
@pytest.mark.slow
def test_the_readmes_and_tuners_pages_tune_commands_run(cwd):
    readme = _block("README.md", "ilc-gym tune --method grid")
    tuners = _block("docs/tuners.md", "ilc-gym tune --method grid")
    assert readme.strip() == tuners.splitlines()[0]  # the README's is the page's first
    _run_bash(tuners, cwd)
    assert _written(cwd) == {"runs"}
    for out, method in (("g", "grid"), ("cmaes", "optuna-cmaes"), ("h_v0", "heuristic")):
        (res,) = (cwd / "runs" / out).glob(f"{method}__seed0.json")
        rec = json.loads(res.read_text())
        data = rec.get("data", rec)
        assert data["trials_spent"] <= data["budget"]


def test_the_sequential_example_fits_its_budget(cwd):
    """docs/own_tuner.md's SwitchFit finds (or takes) its gains and spends its 400 trials
    exactly; at 200 the last batch does not fit, runs what fits, and the run stands."""
    ns: dict = {}
    code = _block("docs/own_tuner.md", "import numpy as np\n\nfrom agents.tuners.policies")
    assert not re.search(r"\d{3,}\.\d", code)  # no gains written out
    exec(compile(code, "docs/own_tuner.md", "exec"), ns)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(_block("docs/own_tuner.md", "from agents import run_tuner\n\nenv"),
                     "docs/own_tuner.md", "exec"), ns)  # fmt: skip
    assert len(out.getvalue().splitlines()) == 2
    for r in (ns["found"], ns["given"]):
        assert r.trials_spent == 400 and r.extra["stopped"] is False and len(r.log) == 10
    assert ns["given"].log[0]["policy"]["gains"] == list(ns["grid"].gains)  # `high` held

    from agents import run_tuner

    small = run_tuner(ns["SwitchFit"], budget=200, seed=0, env_kwargs=ns["env"])
    assert small.trials_spent == 200 and small.extra["stopped"] is True
    assert len(small.log) == 5  # 2 random episodes, then 3 of the 5 candidates asked for
    assert _written(cwd) == set()


def test_the_own_tuner_pages_tune_command_runs(cwd):
    """By import path, at 400 trials: about 12 s."""
    (out,) = _run_bash(_block("docs/own_tuner.md", "PYTHONPATH="), cwd)
    assert "trials 400/400" in out
    assert (cwd / "runs" / "random" / "ilc_gym_random_tuner+RandomSearch__seed0.json").is_file()
    assert _written(cwd) == {"runs"}


@pytest.mark.slow
def test_the_own_tuner_pages_ladder_compare_and_leaderboard_run(cwd, installed):
    """The installed tuners through ladder, compare and leaderboard, as written (about
    5 minutes)."""
    _run_bash(_block("docs/own_tuner.md", "ilc-gym ladder --like-archive"), cwd, installed)
    records = json.loads((cwd / "runs" / "ladder_mine" / "ladder.json").read_text())["records"]
    assert {(r["budget"], r["seed"]) for r in records} == {(200, s) for s in range(10)}
    rows = json.loads((cwd / "runs" / "cmp" / "results.json").read_text())
    assert {r["method"] for r in rows} == {"random-search", "ngopt", "heuristic", "grid"}
    _run_bash(_block("docs/own_tuner.md", "ilc-gym leaderboard"), cwd, installed)
    board = (cwd / "runs" / "leaderboard" / "leaderboard.md").read_text()
    assert "random-search" in board and "cmaes-switch" in board
    assert _written(cwd) == {"runs"}


def test_the_archive_pages_like_archive_ladder_runs(cwd, installed):
    _run_bash(_block("docs/archive.md", "ilc-gym ladder --like-archive"), cwd, installed)
    records = json.loads((cwd / "runs" / "mine" / "ladder.json").read_text())["records"]
    assert {(r["budget"], r["seed"]) for r in records} == {(200, s) for s in range(10)}
    assert _written(cwd) == {"runs"}


def test_the_tuners_pages_python_example_writes_under_runs(cwd, capsys):
    exec(compile(_block("docs/tuners.md", "from agents import GridTuner"), "docs/tuners.md",
                 "exec"), {})  # fmt: skip
    assert (cwd / "runs" / "grid.json").is_file() and _written(cwd) == {"runs"}
    assert len(capsys.readouterr().out.splitlines()) == 1


def test_the_recipes_vector_env_block_runs(cwd):
    ns: dict = {}
    exec(compile(_block("docs/recipes.md", "import gymnasium"), "docs/recipes.md", "exec"), ns)
    assert ns["venv"].num_envs == 8
    ns["venv"].close()
    assert _written(cwd) == set()


@pytest.mark.slow
def test_the_recipes_sb3_block_runs(cwd):
    pytest.importorskip("stable_baselines3")
    ns: dict = {}
    exec(compile(_block("docs/recipes.md", "import ilc_gym  # noqa"), "docs/recipes.md", "exec"),
         ns)  # fmt: skip
    assert ns["model"].num_timesteps >= 1_024
    assert _written(cwd) == set()


@pytest.mark.slow
def test_the_recipes_tensorboard_tune_runs(cwd):
    pytest.importorskip("tensorboard")
    (out,) = _run_bash(_block("docs/recipes.md", "ilc-gym tune --method ppo"), cwd)
    assert "4096" in out
    assert list((cwd / "runs" / "tb").rglob("events.out.tfevents.*"))
    assert _written(cwd) == {"runs"}
