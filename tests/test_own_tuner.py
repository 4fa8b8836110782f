"""A tuner from outside the package: the referee's budget, and the example package
(examples/ilc_gym_random_tuner) installed and run through tune, compare and ladder by
its import path and by its entry point."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.study.jobstore import read_job_file
from agents.tuners.grid import GridTuner
from agents.tuners.methods import check_method, run_tuner
from agents.tuners.plugins import BudgetSpent, Task, load_tuner

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "ilc_gym_random_tuner"
#: the benchmark task with 10-trial episodes: a 5-episode run takes well under a second
ENV = {"env_id": "TT3000DigitalILC-v0", "budget": 10}
CLI_ENV = ("--env", "TT3000DigitalILC-v0", "--env-kwargs", '{"budget": 10}')


class Overspender:
    """Asks for a hundred episodes at once, then keeps asking after it was stopped."""

    name = "overspender"

    def __init__(self) -> None:
        self.refusals = 0

    def search(self, task: Task) -> None:
        for _ in range(3):
            try:
                task.evaluate(np.zeros((100, 4)))
            except BudgetSpent:
                self.refusals += 1


class NeedsArguments:
    def __init__(self, x: int) -> None:
        self.x = x

    def search(self, task: Task) -> None:  # pragma: no cover - never built
        pass


@pytest.fixture
def example_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE))


def test_an_overspending_tuner_is_stopped_and_charged_exactly_the_budget():
    tuner = Overspender()
    res = run_tuner(tuner, 45, 0, ENV)
    assert res.trials_spent == res.budget == 45
    assert len(res.log) == 4  # the 4 episodes of 10 trials that fit; the 5 left are forfeit
    assert tuner.refusals == 3  # every later request refused too: nothing more runs
    assert res.extra["stopped"] is True and res.method == "overspender"


def test_a_tuner_within_its_budget_is_charged_what_it_played(example_on_path):
    from ilc_gym_random_tuner import RandomSearch

    res = run_tuner(RandomSearch(batch=3), 50, 4, ENV)
    assert res.trials_spent == 50 and len(res.log) == 5 and res.extra["stopped"] is False
    best = max(res.log, key=lambda e: e["score"])
    np.testing.assert_allclose(res.gains, best["gains"], rtol=0, atol=0)


def test_the_python_api_takes_a_class_an_object_or_a_spec_alike(example_on_path):
    from ilc_gym_random_tuner import RandomSearch

    spec = "ilc_gym_random_tuner:RandomSearch"
    runs = [run_tuner(m, 30, 2, ENV) for m in (RandomSearch, RandomSearch(), spec)]
    assert [r.method for r in runs] == ["random-search", "random-search", spec]
    for r in runs[1:]:
        np.testing.assert_array_equal(r.gains, runs[0].gains)
        assert [e["score"] for e in r.log] == [e["score"] for e in runs[0].log]
    assert run_tuner(GridTuner(), 20, 0, ENV).method == "grid"  # the built-in protocol too


def test_task_refuses_what_the_env_box_refuses():
    task = Task(ENV, 40, 0)
    try:
        with pytest.raises(ValueError, match="shape"):
            task.evaluate(np.zeros((2, 3)))
        assert task.spent == 0
        returns = task.evaluate([0.0, 0.0, 0.0, 0.0])
        assert returns.shape == (1,) and task.spent == 10 and task.max_episodes == 3
    finally:
        task.close()


def test_bad_specs_name_what_is_wrong():
    with pytest.raises(ValueError, match="no 'nope'"):
        check_method("agents.tuners.grid:nope")
    with pytest.raises(ValueError, match="search"):
        check_method("json:dumps")
    with pytest.raises(ValueError, match="no arguments"):
        load_tuner(NeedsArguments)
    with pytest.raises(ValueError, match="installed tuner"):
        check_method("no-such-tuner")


@pytest.mark.parametrize(
    "cmd",
    [["tune", "--method", "nope:Tuner", "--budget", "40"],
     ["compare", "--methods", "grid", "nope"], ["ladder", "--methods", "x.y:Z"]],
)  # fmt: skip
def test_cli_refuses_a_bad_method_in_one_line_before_any_work(tmp_path, cmd):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "ilc_gym.cli", *cmd, "--out", str(out)],
                       capture_output=True, text=True, env=_env(), timeout=120)  # fmt: skip
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "--method" in p.stderr
    assert not out.exists()


# -- the example package, installed ------------------------------------------------------
def _env(*paths: Path) -> dict[str, str]:
    pp = [str(p) for p in paths] + [str(ROOT)]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(pp)}


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The example package installed (not editable, offline) into a folder of its own:
    its entry points are those its pyproject.toml declares."""
    tmp = tmp_path_factory.mktemp("plugin")
    src = shutil.copytree(EXAMPLE, tmp / "src")  # the build writes into its source folder
    target = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                    "--no-index", "--quiet", "--target", str(target), str(src)],
                   check=True, timeout=300)  # fmt: skip
    return target


def _cli(installed: Path, *args: str) -> subprocess.CompletedProcess:
    p = subprocess.run([sys.executable, "-m", "ilc_gym.cli", *args], capture_output=True,
                       text=True, env=_env(installed), timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    return p


def test_ladder_runs_the_installed_tuner_by_import_path_and_by_entry_point(installed, tmp_path):
    methods = ["ilc_gym_random_tuner:RandomSearch", "random-search"]
    has_ng = subprocess.run([sys.executable, "-c", "import nevergrad"]).returncode == 0
    methods += ["ngopt"] if has_ng else []
    out = tmp_path / "ladder"
    _cli(installed, "ladder", "--methods", *methods, "--budgets", "30", "50", "--seeds", "2",
         "--seeds-large", "2", "--out", str(out), *CLI_ENV)  # fmt: skip
    records = json.loads((out / "ladder.json").read_text())["records"]
    assert {r["method"] for r in records} == set(methods)
    assert all(r["trials_spent"] == r["budget"] for r in records)
    by = {(r["method"], r["budget"], r["seed"]): r["episode_return"] for r in records}
    for b in (30, 50):  # the same tuner by either name: the same episodes, the same returns
        for s in (0, 1):
            assert by[(methods[0], b, s)] == by[("random-search", b, s)]
    assert (out / "jobs" / "ilc_gym_random_tuner+RandomSearch__b30__s0.json").is_file()
    assert "| random-search | 50 | 2 |" in (out / "ladder.md").read_text()


def test_tune_and_compare_run_the_installed_tuner(installed, tmp_path):
    p = _cli(installed, "tune", "--method", "random-search", "--budget", "40", "--out",
             str(tmp_path / "tune"), *CLI_ENV)  # fmt: skip
    assert "trials 40/40" in p.stdout
    assert read_job_file(tmp_path / "tune" / "random-search__seed0.json")[0][
        "trials_spent"] == 40  # fmt: skip
    out = tmp_path / "compare"
    _cli(installed, "compare", "--methods", "random-search", "ilc_gym_random_tuner:RandomSearch",
         "--budget", "40", "--seeds", "0", "1", "--out", str(out), *CLI_ENV)  # fmt: skip
    rows = json.loads((out / "results.json").read_text())
    assert {r["method"] for r in rows} == {"random-search", "ilc_gym_random_tuner:RandomSearch"}
    assert all(r["result"]["trials_spent"] == 40 for r in rows)


def test_the_docs_python_example_runs(example_on_path):
    import re

    text = (ROOT / "docs" / "own_tuner.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    (code,) = [b for b in blocks if "run_tuner(" in b]  # the run_tuner example
    code = code.replace("budget=400", "budget=80")  # the same call, on a smaller budget
    ns: dict = {}
    exec(compile(code, "docs/own_tuner.md", "exec"), ns)
    assert ns["result"].trials_spent == 80 and ns["result"].extra["stopped"] is False
