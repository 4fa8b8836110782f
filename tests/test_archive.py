"""The committed run archive is the data set docs/archive.md describes.

Every committed run is loaded through the documented loader and checked against the
documented fields and types; the best-so-far curves are checked against the tuners' own
logs where those are committed (the compare folders), and the documented example runs.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import math
import os
import re
import shutil
from pathlib import Path

import pytest

import agents
from agents.study import archive, leaderboard
from agents.study.jobstore import JobStore, read_job_file, write_checked

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "archive.md").read_text()
RESULTS = ROOT / "experiments" / "results"

#: the doc's run fields: name -> (type, required)
FIELDS = {m[1]: (m[2], m[3] == "yes")
          for m in re.finditer(r"^\| `(\w+)` \| `([^`]+)` \| (yes|no) \|", DOC, re.M)}  # fmt: skip
#: the doc's folders: name -> number of runs
FOLDERS = {m[1]: int(m[2]) for m in re.finditer(r"^\| `(\w+)/` \| (\d+) \|", DOC, re.M)}


def _of_type(value, kind: str) -> bool:
    """The doc's type names, checked on the parsed JSON (bool is not an int here)."""
    scalar = {"str": lambda v: isinstance(v, str),
              "int": lambda v: type(v) is int, "float": lambda v: type(v) is float,
              "bool": lambda v: type(v) is bool}  # fmt: skip
    if kind in scalar:
        return scalar[kind](value)
    if kind == "dict":
        return type(value) is dict
    if kind == "list[float] (4)":
        return type(value) is list and len(value) == 4 and all(type(v) is float for v in value)
    if kind == "list[[int, float]]":
        return type(value) is list and all(
            type(p) is list and len(p) == 2 and type(p[0]) is int and type(p[1]) is float
            for p in value
        )
    raise AssertionError(f"the doc names a type the test does not know: {kind}")


def _curve(log: list[dict]) -> list[list]:
    """The documented derivation: best return so far at each of its rises."""
    out: list[list] = []
    for t, s in sorted((e["trials_spent"], e["score"]) for e in log if "score" in e):
        if not out or s > out[-1][1]:
            out.append([t, s])
    return out


def test_the_doc_and_the_loader_have_the_same_schema():
    assert {k: t for k, (t, req) in FIELDS.items() if req} == archive.RUN_FIELDS
    assert {k: t for k, (t, req) in FIELDS.items() if not req} == archive.OPTIONAL_FIELDS
    assert f"run schema version {archive.RUN_SCHEMA_VERSION}" in DOC
    assert set(FOLDERS) == {*archive.LADDERS, *archive.COMPARES}
    assert set(leaderboard.ARCHIVE) <= {archive.RESULTS / f for f in archive.LADDERS}


@pytest.mark.parametrize("name", archive.LADDERS)
def test_every_committed_ladder_run_has_the_documented_fields(name):
    folder = RESULTS / name
    runs = agents.load_runs(folder)
    assert len(runs) == FOLDERS[name] == len(list((folder / "jobs").glob("*.json")))
    for r in runs:
        where = f"{name}: {r['method']} b{r['budget']} s{r['seed']}"
        assert set(r) <= set(FIELDS), where
        for field, (kind, required) in FIELDS.items():
            assert field in r or not required, (where, field)
            assert field not in r or _of_type(r[field], kind), (where, field, r.get(field))
        assert 0 < r["trials_spent"] <= r["budget"] == r["budget_of_result"], where
        assert math.isfinite(r["episode_return"]) and all(math.isfinite(g) for g in r["gains"])
        trials = [t for t, _ in r["curve"]]
        best = [s for _, s in r["curve"]]
        assert trials == sorted(trials) and all(a < b for a, b in itertools.pairwise(best)), where
        assert not trials or trials[-1] <= r["trials_spent"], where
        assert ("hyperparams_sha256" in r) == r["method"].endswith("-tuned"), where
    # ladder.json holds the same runs, without their wall times
    recorded = json.loads((folder / "ladder.json").read_text())["records"]
    key = lambda r: (r["method"], r["budget"], r["seed"])  # noqa: E731
    assert sorted(recorded, key=key) == sorted(
        ({k: v for k, v in r.items() if k != "wall_time"} for r in runs), key=key
    )


@pytest.mark.parametrize("name", archive.COMPARES)
def test_the_compare_runs_are_ladder_runs_whose_curve_is_their_logs_best_so_far(name):
    ladder = {(r["method"], r["budget"], r["seed"]): r
              for r in agents.load_runs(RESULTS / "ladder_digital")}  # fmt: skip
    files = sorted((RESULTS / name / "jobs").glob("*.json"))
    assert len(files) == FOLDERS[name]
    for path in files:
        run, job = read_job_file(path)
        assert job is not None  # a checked file (re-judged on the test set)
        assert set(run) == {"method", "seed", "result", "eval", "test"}
        res, ev = run["result"], run["eval"]
        curve = _curve(res["log"])
        assert curve and curve[-1][1] == max(e["score"] for e in res["log"] if "score" in e)
        twin = ladder[(run["method"], res["budget"], run["seed"])]
        assert twin["curve"] == curve, path.name  # it ends at the best the tuner recorded
        assert twin["episode_return"] == ev["episode_return"], path.name
        assert twin["trials_spent"] == res["trials_spent"], path.name
        if "mean" in twin["test"]:  # the same answer, the same verdict
            assert twin["test"] == run["test"], path.name


def test_the_headroom_pieces_are_job_files_too():
    files = list((RESULTS / "headroom_digital" / "jobs").glob("*.json"))
    assert len(files) == 184
    assert all(isinstance(read_job_file(p)[0], dict) for p in files)


def test_the_documented_example_runs(monkeypatch):
    (code,) = re.findall(r"```python\n(.*?)```", DOC, flags=re.S)
    monkeypatch.chdir(ROOT)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/archive.md", "exec"), {})
    lines = out.getvalue().splitlines()
    runs = agents.load_runs(RESULTS / "ladder_digital")
    best = max((r for r in runs if "mean" in r["test"]), key=lambda r: r["test"]["mean"])
    assert lines[0] == (f"325 {best['method']} {best['budget']} {best['seed']} "
                        f"{best['gains']}")  # fmt: skip
    # the best constant run scores below 1: the best known policy is a switch rule
    score = agents.normalized_score("TT3000DigitalILC-v0", best["test"]["mean"])
    assert lines[1] == f"{score:.2f}" and score < 1


def _checked_copy(tmp_path: Path, n: int = 3) -> Path:
    """A partial ladder folder whose job files are checked ``ilc-gym-job/1`` files."""
    src = RESULTS / "ladder_digital"
    out = tmp_path / "mine"
    (out / "jobs").mkdir(parents=True)
    shutil.copy(src / "command.json", out / "command.json")
    store = JobStore(out / "jobs", describe=lambda key: {"key": key})
    for path in sorted((src / "jobs").glob("grid__b1000__s*.json"))[:n]:
        store.save(path.stem, read_job_file(path)[0])
    return out


def test_load_runs_and_the_leaderboard_read_checked_job_files(tmp_path):
    folder = _checked_copy(tmp_path)
    first = folder / "jobs" / "grid__b1000__s0.json"
    assert json.loads(first.read_text())["format"] == "ilc-gym-job/1"
    runs = agents.load_runs(folder)
    assert [r["seed"] for r in runs] == [0, 1, 2] and runs[0]["method"] == "grid"
    got, notes = leaderboard.collect([folder])
    assert not notes and [r["seed"] for r in got] == [0, 1, 2]
    assert got[0]["return"] == runs[0]["test"]["mean"]  # the test-set verdict, not seed 0


def test_a_damaged_or_off_schema_run_is_refused_naming_the_file(tmp_path):
    folder = _checked_copy(tmp_path)
    path = folder / "jobs" / "grid__b1000__s1.json"
    doc = json.loads(path.read_text())
    doc["data"]["episode_return"] = 0.0  # edited: the checksum no longer holds
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"grid__b1000__s1\.json fails its checksum"):
        agents.load_runs(folder)
    bare = read_job_file(RESULTS / "ladder_digital" / "jobs" / "grid__b1000__s1.json")[0]
    path.write_text(json.dumps(bare))  # the older layout, without a checksum: refused
    with pytest.raises(ValueError, match=r"grid__b1000__s1\.json is in the older layout"):
        agents.load_runs(folder)
    del bare["curve"]
    write_checked(path, {"key": path.stem}, bare)
    with pytest.raises(ValueError, match=r"grid__b1000__s1\.json: run has no field 'curve'"):
        agents.load_runs(folder)
    # reading sets nothing aside (no jobs/rejected/): that is a resume's job
    assert sorted(os.listdir(folder / "jobs")) == [f"grid__b1000__s{s}.json" for s in range(3)]
