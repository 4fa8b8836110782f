"""A run folder from someone else (issue 27, part B): writes stay inside ``--out`` (no link
is followed), every finished piece is checked, and the leaderboard re-checks instead of
trusting. Each symlink case keeps a sentinel folder outside ``--out`` and asserts nothing
was written there."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import pytest

from agents import load_runs
from agents.study import leaderboard
from agents.study.jobstore import JobStore, read_job_file, write_checked
from agents.study.tune import main as tune_main
from ilc_gym.cli import main as cli_main
from ilc_gym.common.folder import (
    LOCK_NAME,
    LinkedFolder,
    atomic_write_text,
    command_locks,
    lock_folder,
    save_figure,
)

ROOT = Path(__file__).resolve().parents[1]
LADDER_V0 = ROOT / "experiments" / "results" / "ladder_v0"
V0 = ("--env", "TT3000ILC-v0")
ENV = {"n_samples": 201, "budget": 10}
#: a quick ladder on the idealized task (refused before it runs in every case here)
LADDER = ["ladder", "--methods", "grid", "--budgets", "20", "--seeds", "1", "--seeds-large", "1",
          *V0, "--env-kwargs", json.dumps(ENV)]  # fmt: skip


@pytest.fixture
def world(tmp_path: Path) -> tuple[Path, Path]:
    """(``--out``, a sentinel folder outside it holding one file)."""
    out, outside = tmp_path / "out", tmp_path / "outside"
    out.mkdir()
    outside.mkdir()
    (outside / "victim.txt").write_text("precious\n")
    return out, outside


def _untouched(outside: Path) -> None:
    assert sorted(os.listdir(outside)) == ["victim.txt"]
    assert (outside / "victim.txt").read_text() == "precious\n"


def _one_line(capsys: pytest.CaptureFixture[str], *words: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    for w in words:
        assert w in err, err
    return err


# -- writes stay inside --out ----------------------------------------------------------
@pytest.mark.parametrize("target", ["victim.txt", "new.txt"])
def test_a_lock_file_that_links_out_is_refused_and_nothing_outside_is_made(world, target):
    out, outside = world
    (out / LOCK_NAME).symlink_to(outside / target)
    with command_locks(), pytest.raises(LinkedFolder, match="symbolic link"):
        lock_folder(out)
    _untouched(outside)


def test_a_lock_file_hard_linked_to_a_file_outside_is_not_truncated(world):
    out, outside = world
    os.link(outside / "victim.txt", out / LOCK_NAME)
    with command_locks(), pytest.raises(LinkedFolder, match="hard link"):
        lock_folder(out)
    _untouched(outside)


@pytest.mark.parametrize(
    "link",
    ["command.txt", "ladder.md", "ladder.png", "sequential.md", "results.json", LOCK_NAME],
)
def test_a_command_on_a_folder_holding_a_link_out_exits_2_in_one_line_first(world, link, capsys):
    out, outside = world
    (out / link).symlink_to(outside / "victim.txt")
    assert cli_main([*LADDER, "--out", str(out)]) == 2
    _one_line(capsys, "--out", "symbolic link", link)
    _untouched(outside)
    assert sorted(os.listdir(out)) == [link]  # refused before the lock: no trace


@pytest.mark.parametrize("where", ["jobs", "jobs/rejected"])
def test_a_linked_jobs_or_rejected_folder_is_refused_before_anything_runs(world, where, capsys):
    out, outside = world
    (out / where).parent.mkdir(parents=True, exist_ok=True)
    (out / where).symlink_to(outside, target_is_directory=True)
    assert cli_main([*LADDER, "--out", str(out)]) == 2
    _one_line(capsys, "--out", "symbolic link")
    _untouched(outside)


def test_a_link_that_appears_after_the_lock_is_not_written_through(world):
    """The writers open every folder from the locked one with O_NOFOLLOW."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out, outside = world
    with command_locks():
        lock_folder(out)
        for name in ("command.txt", "ladder.md", "sequential.md"):
            (out / name).symlink_to(outside / "victim.txt")
            with pytest.raises(LinkedFolder, match=name):
                atomic_write_text(out / name, "pwned\n")
        (out / "ladder.png").symlink_to(outside / "plot.png")
        fig = plt.figure()
        with pytest.raises(LinkedFolder, match=r"ladder\.png"):
            save_figure(fig, out / "ladder.png")
        plt.close(fig)
        (out / "jobs").symlink_to(outside, target_is_directory=True)
        with pytest.raises(LinkedFolder, match="jobs"):
            JobStore(out / "jobs").save("grid__b20__s0", {"x": 1})
    _untouched(outside)


@pytest.mark.parametrize("locked", [True, False])
def test_a_damaged_job_is_never_moved_out_through_a_linked_rejected_folder(world, locked):
    out, outside = world
    (out / "jobs").mkdir()
    (out / "jobs" / "a.json").write_text("{truncated")
    with command_locks():
        if locked:
            lock_folder(out)
        (out / "jobs" / "rejected").symlink_to(outside, target_is_directory=True)
        with pytest.raises(LinkedFolder, match="rejected"):
            JobStore(out / "jobs").done("a")
    _untouched(outside)
    assert (out / "jobs" / "a.json").read_text() == "{truncated"


# -- re-check, don't trust -------------------------------------------------------------
def _ladder_copy(tmp_path: Path, n: int = 3) -> Path:
    """A ladder folder of ``n`` checked job files of the committed ladder_v0 (grid)."""
    folder = tmp_path / "theirs"
    (folder / "jobs").mkdir(parents=True)
    shutil.copy(LADDER_V0 / "command.json", folder / "command.json")
    for path in sorted((LADDER_V0 / "jobs").glob("heuristic__b200__s*.json"))[:n]:
        shutil.copy(path, folder / "jobs" / path.name)
    return folder


def _forge(path: Path, delta: float = 123.0) -> None:
    """Add ``delta`` to a job file's returns and write it again with a fresh checksum."""
    doc = json.loads(path.read_text())
    rec = doc["data"]
    rec["episode_return"] += delta
    rec["test"]["returns"] = [x + delta for x in rec["test"]["returns"]]
    rec["test"]["mean"] += delta
    rec["test"]["iqm"] += delta
    write_checked(path, doc["job"], rec)


def test_an_older_unchecked_job_file_is_refused_by_the_readers(tmp_path):
    folder = _ladder_copy(tmp_path)
    path = folder / "jobs" / "heuristic__b200__s1.json"
    rec = read_job_file(path)[0]
    rec["episode_return"] += 123.0
    path.write_text(json.dumps(rec))  # the older layout, no checksum: edits leave no trace
    with pytest.raises(ValueError, match=r"heuristic__b200__s1\.json is in the older layout"):
        load_runs(folder)
    with pytest.raises(ValueError, match="older layout"):
        leaderboard.collect([folder])


def test_an_older_unchecked_job_file_is_set_aside_and_redone(tmp_path, capsys):
    store = JobStore(tmp_path / "jobs", describe=lambda key: {"key": key})
    store.root.mkdir()
    (store.root / "k.json").write_text(json.dumps({"episode_return": 123.0}))
    assert not store.done("k")
    assert "older layout" in _one_line(capsys, "k.json", "rejected")
    assert (store.root / "rejected" / "k.json").is_file()
    assert store.run("k", lambda: {"episode_return": -12.0}) == ({"episode_return": -12.0}, True)
    assert json.loads((store.root / "k.json").read_text())["format"] == "ilc-gym-job/1"


def test_a_forged_job_file_with_a_recomputed_checksum_is_marked_by_the_leaderboard(tmp_path):
    folder = _ladder_copy(tmp_path)
    honest = read_job_file(folder / "jobs" / "heuristic__b200__s1.json")[0]["test"]["mean"]
    _forge(folder / "jobs" / "heuristic__b200__s1.json")
    assert load_runs(folder)[1]["test"]["mean"] == honest + 123.0  # the checksum holds
    runs, notes = leaderboard.collect([folder])
    assert [r["differs"] for r in runs] == [False, True, False]
    assert all(r["rechecked"] for r in runs)
    assert runs[1]["return"] == honest  # the referee's verdict, not the forged one
    (line,) = [n for n in notes if "is not the referee's" in n]
    assert "heuristic at budget 200, seed 1" in line
    out = tmp_path / "lb"
    assert leaderboard.main([str(folder), "--no-archive", "--out", str(out)]) == 0
    doc = json.loads((out / "leaderboard.json").read_text())
    assert doc["differs"] == [{"task": "TT3000ILC-v0", "method": "heuristic", "budget": 200,
                               "seed": 1}]  # fmt: skip
    assert doc["table"]["TT3000ILC-v0"]["heuristic"]["200"]["differs"] == 1
    assert leaderboard.DIFFERS in (out / "leaderboard.md").read_text()


def test_no_recheck_is_labelled_in_the_outputs(tmp_path):
    folder = _ladder_copy(tmp_path, 1)
    out = tmp_path / "lb"
    assert leaderboard.main([str(folder), "--no-archive", "--no-recheck", "--out", str(out)]) == 0
    assert "**Not re-checked** (--no-recheck)" in (out / "leaderboard.md").read_text()
    assert json.loads((out / "leaderboard.json").read_text())["rechecked"]["skipped"] is True


TUNE = ["--method", "grid", "--budget", "40", "--seed", "0", *V0, "--env-kwargs", json.dumps(ENV)]


@pytest.mark.parametrize("damage", ["flipped-digit", "truncated", "older-layout"])
def test_a_damaged_tune_result_is_set_aside_and_redone(tmp_path, capsys, damage):
    out = tmp_path / "tune"
    assert tune_main([*TUNE, "--out", str(out)]) == 0
    path = out / "grid__seed0.json"
    good = path.read_bytes()
    assert json.loads(good)["format"] == "ilc-gym-job/1"
    text = good.decode()
    if damage == "flipped-digit":
        i = text.index('"trials_spent": ') + len('"trials_spent": ')
        text = text[:i] + ("5" if text[i] != "5" else "6") + text[i + 1 :]
    elif damage == "truncated":
        text = text[: len(text) // 2]
    else:
        text = json.dumps(json.loads(text)["data"], indent=1)
    path.write_text(text)
    capsys.readouterr()
    assert tune_main([*TUNE, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    (warning,) = [w for w in err.splitlines() if w.startswith("warning")]
    assert "result file" in warning and "rejected" in warning and "error" not in err
    assert (out / "rejected" / "grid__seed0.json").read_text() == text
    assert path.read_bytes() == good  # redone: the same bits


# -- leaderboard: validate, drop non-finite, escape ------------------------------------
def _ladder_json(tmp_path: Path, records: list, name: str = "lj") -> Path:
    folder = tmp_path / name
    folder.mkdir()
    shutil.copy(LADDER_V0 / "command.json", folder / "command.json")
    (folder / "ladder.json").write_text(json.dumps({"summary": {}, "records": records}))
    return folder


def _v0_records(n: int = 2) -> list[dict]:
    recs = json.loads((LADDER_V0 / "ladder.json").read_text())["records"]
    return [r for r in recs if r["method"] == "heuristic" and r["budget"] == 200][:n]


def test_the_leaderboard_refuses_a_budget_of_minus_40_in_one_line(tmp_path, capsys):
    recs = _v0_records()
    recs[1]["budget"] = -40
    folder = _ladder_json(tmp_path, recs)
    assert leaderboard.main([str(folder), "--no-archive", "--out", str(tmp_path / "lb")]) == 2
    _one_line(capsys, "ladder.json record 1", "'budget' must be >= 1, got -40")
    assert not (tmp_path / "lb").exists()


def test_the_leaderboard_escapes_a_method_name_in_markdown(tmp_path):
    evil = "<img src=x onerror=alert(1)>"
    recs = _v0_records()
    for r in recs:
        r["method"] = evil
    folder = _ladder_json(tmp_path, recs)
    out = tmp_path / "lb"
    assert leaderboard.main([str(folder), "--no-archive", "--out", str(out)]) == 0
    md = (out / "leaderboard.md").read_text()
    assert "<img" not in md and "&lt;img src=x onerror=alert(1)&gt;" in md
    assert leaderboard.md_escape("a|b [x](javascript:y) `c`") == (
        "a\\|b \\[x\\](javascript:y) \\`c\\`"
    )


def test_the_leaderboard_drops_runs_with_nan_or_inf_returns_and_says_so(tmp_path, capsys):
    recs = _v0_records(3)
    recs[0]["test"]["returns"] = [math.nan]
    recs[1]["episode_return"] = math.inf
    folder = _ladder_json(tmp_path, recs)
    out = tmp_path / "lb"
    assert leaderboard.main([str(folder), "--no-archive", "--out", str(out)]) == 0
    doc = json.loads((out / "leaderboard.json").read_text())
    dropped = [n for n in doc["notes"] if "dropped" in n and "not finite" in n]
    assert len(dropped) == 2 and "record 0" in dropped[0] and "record 1" in dropped[1]
    assert doc["table"]["TT3000ILC-v0"]["heuristic"]["200"]["n"] == 1


def test_load_runs_refuses_a_run_with_a_nan_return(tmp_path):
    folder = _ladder_copy(tmp_path, 2)
    path = folder / "jobs" / "heuristic__b200__s0.json"
    doc = json.loads(path.read_text())
    doc["data"]["episode_return"] = math.nan
    write_checked(path, doc["job"], doc["data"])
    with pytest.raises(ValueError, match="'episode_return' is not finite"):
        load_runs(folder)


@pytest.mark.parametrize("doc", [{"summary": {}, "records": []}, {"summary": {}}, []])
def test_a_ladder_json_without_records_gives_one_clean_line(tmp_path, capsys, doc):
    folder = tmp_path / "empty"
    folder.mkdir()
    shutil.copy(LADDER_V0 / "command.json", folder / "command.json")
    (folder / "ladder.json").write_text(json.dumps(doc))
    assert leaderboard.main([str(folder), "--no-archive", "--out", str(tmp_path / "lb")]) == 2
    err = _one_line(capsys, "RUNS")
    assert "internal error" not in err and ("holds no runs" in err or "no list of records" in err)


def test_the_leaderboard_writes_nothing_through_a_link_in_its_out(world, tmp_path, capsys):
    out, outside = world
    (out / "leaderboard.md").symlink_to(outside / "victim.txt")
    folder = _ladder_json(tmp_path, _v0_records())
    assert leaderboard.main([str(folder), "--no-archive", "--out", str(out)]) == 2
    _one_line(capsys, "--out", "symbolic link")
    _untouched(outside)


def test_an_rl_run_is_marked_not_re_checkable_rather_than_refuted(tmp_path):
    """Its answer (a trained policy's schedule) is not in the record."""
    folder = _ladder_copy(tmp_path, 1)
    src = LADDER_V0 / "jobs" / "ppo__b200__s0.json"
    shutil.copy(src, folder / "jobs" / src.name)
    runs, notes = leaderboard.collect([folder])
    ppo = next(r for r in runs if r["method"] == "ppo")
    assert ppo["unchecked"] and not ppo["differs"] and not ppo["rechecked"]
    assert any("1 RL runs' verdicts could not be re-checked" in n for n in notes)
