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
from agents.tuners import plugins
from agents.tuners.grid import GridTuner
from agents.tuners.heuristic import HeuristicTuner
from agents.tuners.methods import METHODS, RL_METHODS, check_method, make_tuner, run_tuner
from agents.tuners.plugins import BudgetSpent, SearchTuner, Task, load_tuner
from agents.tuners.protocol import TuningResult
from ilc_gym.sim import ledger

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


class _Overasks:
    """Asks for 3 episodes with 2 left, by ``evaluate_gains`` or by ``play``."""

    def __init__(self, how: str) -> None:
        self.name, self.how = how, how

    def search(self, task: Task) -> None:
        task.evaluate_gains([[1.0, 8.0, 2.0, 8.0]])
        batch = [[1.0, 8.0, 2.0, 8.0], [2.0, 8.0, 2.0, 8.0], [4.0, 8.0, 2.0, 8.0]]
        if self.how == "evaluate":
            task.evaluate_gains(batch)
        elif self.how == "play":
            task.play(batch)
        else:  # play on seeds: 2 gains x 2 seeds asked for, the first gains' 2 fit
            task.play(batch[:2], task.training_seeds(2))


def test_play_and_evaluate_treat_a_batch_that_does_not_fit_alike():
    """Both run the episodes that fit, in order, then stop the tuner and charge it the
    whole budget; the result is the best of what ran."""
    runs = {how: run_tuner(_Overasks(how), 30, 0, ENV) for how in ("evaluate", "play", "seeds")}
    for how, res in runs.items():
        assert res.trials_spent == 30 and res.extra["stopped"] is True, how
        assert len(res.log) == 3, how  # 1 episode, then 2 of the 3 asked for
    returns = [[e["score"] for e in runs[h].log] for h in ("evaluate", "play")]
    assert returns[0] == returns[1]  # the same fresh episodes, gains or policies alike
    seeded = runs["seeds"].log[1:]
    assert [e["policy"]["gains"] for e in seeded] == [[1.0, 8.0, 2.0, 8.0]] * 2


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
    assert run_tuner(GridTuner(), 20, 0, ENV).method == "grid"  # a built-in one alike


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


# -- one protocol: built-in tuners, their subclasses, and no self-reported count --------
@pytest.fixture
def subclasses(tmp_path, monkeypatch) -> Path:
    """docs/own_tuner.md's subclasses of built-in tuners, as written, as a module."""
    import re

    text = (ROOT / "docs" / "own_tuner.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    (code,) = [b for b in blocks if "class CoarseGrid(GridTuner)" in b]
    (tmp_path / "my_subclasses.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


class ReportsItsOwnCount:
    """Reports its own result from ``tune``, claiming it spent nothing and answering
    gains it never paid for."""

    name = "reports-its-own-count"

    def tune(self, budget: int, seed: int, env_kwargs: dict) -> TuningResult:
        return TuningResult(method=self.name, seed=seed, gains=np.array([1.0, 8.0, 2.0, 8.0]),
                            e_max=np.zeros(0), trials_spent=0, budget=budget,
                            wall_time=0.0)  # fmt: skip


@pytest.mark.parametrize("method", [m for m in METHODS if m not in RL_METHODS])
def test_every_built_in_tuner_but_rl_is_a_search_tuner(method):
    tuner = make_tuner(method)
    assert isinstance(tuner, SearchTuner) and load_tuner(tuner) is tuner


@pytest.mark.parametrize("method", ["heuristic", "grid", "optuna-tpe", "cmaes-constant"])
def test_a_built_in_tuner_runs_through_the_referee_whose_count_is_the_result(method, monkeypatch):
    calls = []
    real = plugins.referee

    def referee(tuner, budget, seed, env_kwargs, label):
        calls.append(label)
        return real(tuner, budget, seed, env_kwargs, label)

    monkeypatch.setattr(plugins, "referee", referee)
    res = run_tuner(method, 50, 0, ENV)
    assert calls == [res.method] == [make_tuner(method).name]
    assert res.trials_spent == sum(e["n_trials"] for e in res.log) <= 50
    assert res.extra["stopped"] is False and res.extra["unrefereed_trials"] == 0
    assert make_tuner(method).tune(50, 0, ENV).to_dict(include_wall_time=False) == res.to_dict(
        include_wall_time=False)  # fmt: skip


def test_a_subclass_of_a_built_in_tuner_is_a_plug_in(subclasses):
    spec = "my_subclasses:CoarseGrid"
    assert check_method(spec) == spec
    res = run_tuner(spec, 40, 0, ENV)
    ref = GridTuner(levels=(1, 2, 1, 1)).tune(40, 0, ENV)
    assert res.method == spec and res.extra["tuner"] == "coarse-grid"
    assert res.trials_spent == ref.trials_spent == 20 and len(res.log) == 2
    np.testing.assert_array_equal(res.gains, ref.gains)
    again = run_tuner("my_subclasses:HeuristicPlayedTwice", 100, 0, ENV)
    plain = HeuristicTuner().tune(100, 0, ENV)
    assert again.trials_spent == min(100, plain.trials_spent + 10)
    np.testing.assert_array_equal(again.gains, plain.gains)
    np.testing.assert_array_equal(again.e_max, plain.e_max)


def test_the_cli_runs_a_subclass_of_a_built_in_tuner(subclasses, tmp_path):
    out = tmp_path / "tune"
    p = subprocess.run([sys.executable, "-m", "ilc_gym.cli", "tune", "--method",
                        "my_subclasses:CoarseGrid", "--budget", "40", "--out", str(out),
                        *CLI_ENV], capture_output=True, text=True,
                       env=_env(subclasses), timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    (res,) = read_job_file(out / "my_subclasses+CoarseGrid__seed0.json")[:1]
    assert res["trials_spent"] == 20 and res["method"] == "my_subclasses:CoarseGrid"


@pytest.mark.parametrize(
    "given", [ReportsItsOwnCount, ReportsItsOwnCount()], ids=["class", "object"]
)
def test_no_path_takes_a_self_reported_trial_count(given):
    before = ledger.trials_run()
    with pytest.raises(ValueError, match=r"needs a search\(task\) method"):
        run_tuner(given, 40, 0, ENV)
    with pytest.raises(ValueError, match=r"needs a search\(task\) method"):
        make_tuner(given)
    assert ledger.trials_run() == before  # refused before anything ran


def test_the_cli_refuses_a_tuner_that_reports_its_own_count(tmp_path):
    (tmp_path / "own_count.py").write_text(
        "class ReportsItsOwnCount:\n    name = 'x'\n\n"
        "    def tune(self, budget, seed, env_kwargs):\n        raise AssertionError\n"
    )
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "ilc_gym.cli", "tune", "--method",
                        "own_count:ReportsItsOwnCount", "--budget", "40", "--out", str(out),
                        *CLI_ENV], capture_output=True, text=True, env=_env(tmp_path),
                       timeout=120)  # fmt: skip
    assert p.returncode == 2 and "search(task)" in p.stderr and "--method" in p.stderr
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
    (code,) = [b for b in blocks if "RandomSearch(batch=8)" in b]  # the run_tuner example
    ns: dict = {}
    exec(compile(code, "docs/own_tuner.md", "exec"), ns)  # at its budget: about 3 s
    assert ns["result"].trials_spent == 400 and ns["result"].extra["stopped"] is False
