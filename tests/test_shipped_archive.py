"""The archive that ships: one checked file of the baseline runs, what ``ilc-gym
leaderboard`` compares against in any install (``--archive FILE``, ``--check DIR``)."""

from __future__ import annotations

import gzip
import json

import pytest

from agents.study import archive, leaderboard
from ilc_gym.cli import main as cli

DIGITAL = "TT3000DigitalILC-v0"


def test_the_shipped_archive_is_the_committed_folders_built_again(tmp_path):
    version = archive.read_archive()["version"]
    doc = archive.build_archive([archive.RESULTS / n for n in archive.ARCHIVE_SOURCES], version)
    out = archive.write_archive(doc, tmp_path / "a.json.gz")
    assert out.read_bytes() == archive.shipped_archive().read_bytes()  # same runs, same bytes
    assert out.stat().st_size < 3_000_000  # a few MB at most: it goes in the wheel


def test_the_shipped_archive_holds_the_ladders_the_sequential_baselines_and_the_rl_rows():
    doc = archive.read_archive()
    assert doc["format"] == archive.ARCHIVE_FORMAT and doc["version"] >= 1
    names = {(s["name"], s["task"]) for s in doc["sources"]}
    assert {("ladder_digital", DIGITAL), ("ladder_v0", "TT3000ILC-v0"),
            ("sequential", DIGITAL), ("sequential", "TT3000ILC-v0")} <= names  # fmt: skip
    runs = [r for s in doc["sources"] for r in s["runs"]]
    seq = {r["method"] for s in doc["sources"] if s["name"] == "sequential" for r in s["runs"]}
    assert {"cmaes-switch", "cmaes-schedule", "cmaes-constant"} <= seq
    rl = [r for r in runs if r["method"].split("-")[0] in ("ppo", "sac", "td3")]
    assert rl and all(r["answer"] is None and r["no_answer"] for r in rl)  # said so
    # the RL agents set up by field practice, on each task, with their test-set verdicts
    study = {(s["task"], r["method"]) for s in doc["sources"] if s["kind"] == "rl-study"
             for r in s["runs"]}  # fmt: skip
    assert {(t, f"{a}-zoo-res") for t in (DIGITAL, "TT3000ILC-v0")
            for a in ("ppo", "sac", "td3")} <= study  # fmt: skip
    for r in runs:  # method, budget, seed, the referee's verdict and the answer
        assert {"method", "budget", "seed", "test", "answer"} <= set(r)
    assert archive.comparison_points(doc, DIGITAL) == {
        200: list(range(10)), 1000: list(range(10)), 5000: list(range(5)),
        20000: list(range(5))}  # fmt: skip


def test_an_edited_archive_is_refused_naming_the_file(tmp_path):
    doc = json.loads(gzip.decompress(archive.shipped_archive().read_bytes()))
    doc["sources"][0]["runs"][0]["test"]["mean"] += 1.0
    bad = tmp_path / "edited.json.gz"
    bad.write_bytes(gzip.compress(json.dumps(doc).encode()))
    with pytest.raises(ValueError, match="sha256"):
        archive.read_archive(bad)
    assert cli(["leaderboard", "--archive", str(bad), "--out", str(tmp_path / "lb")]) == 2


def test_leaderboard_names_the_archive_version_and_states_the_score_references(tmp_path):
    out = tmp_path / "lb"
    assert leaderboard.main(["--out", str(out)]) == 0
    md = (out / "leaderboard.md").read_text()
    doc = json.loads((out / "leaderboard.json").read_text())
    assert doc["archive"]["version"] == archive.read_archive()["version"]
    assert f"archive version {doc['archive']['version']}" in md
    assert md.count("Score 0: test-set mean return") == len(doc["table"])  # every table
    assert "Below 0: worse than not tuning at all" in md
    assert "| cmaes-switch |" in md  # the sequential baselines, the score's 1 among them
    assert "Comparison points (the archive's ladder budgets and seeds): 200 (seeds 0-9)" in md


def test_archive_build_and_show_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "mine.json.gz"
    src = archive.RESULTS / "ladder_v0"
    assert cli(["archive", "build", str(src), "--version", "7", "--out", str(out)]) == 0
    assert cli(["archive", "show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "archive version 7" in text and "325 runs" in text
    assert cli(["archive", "build", str(tmp_path), "--version", "1", "--out", str(out)]) == 2


def test_a_run_at_another_budget_is_shown_at_the_next_archived_budget_below(tmp_path):
    folder = _ladder(tmp_path, [("heuristic", 400, s) for s in range(2)])
    runs, notes = leaderboard.collect([folder], archive=archive.read_archive())
    mine = [r for r in runs if not r["archive"]]
    assert {(r["budget"], r["run_budget"]) for r in mine} == {(200, 400)}
    assert any("shown at the archive's next budget below, 200" in n for n in notes)


def test_check_accepts_a_complete_refereed_folder_and_lists_every_problem(tmp_path, capsys):
    good = _ladder(tmp_path / "good", [("heuristic", 200, s) for s in range(10)])
    assert cli(["leaderboard", "--check", str(good)]) == 0
    assert "ready to submit" in capsys.readouterr().out
    bad = _ladder(tmp_path / "bad", [("heuristic", 400, 0), ("heuristic", 200, 0)],
                  forge=True)  # fmt: skip
    assert cli(["leaderboard", "--check", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "400 is not an archived budget" in err
    assert "seeds 1-9 missing" in err
    assert "is not the referee's" in err  # the forged verdict, judged again


def test_one_label_per_method_the_path_of_an_installed_tuner_is_its_name(monkeypatch):
    leaderboard._entry_point_names.cache_clear()
    monkeypatch.setattr(leaderboard, "_entry_point_names",
                        lambda: {"ilc_gym_random_tuner:RandomSearch": "random"})  # fmt: skip
    assert leaderboard.method_label("ilc_gym_random_tuner:RandomSearch") == "random"
    assert leaderboard.method_label("ilc_gym_random_tuner:RandomSearch-inc") == "random-inc"
    assert leaderboard.method_label("random") == "random"


def _ladder(folder, jobs, forge=False):
    """A ladder folder holding the archive's own heuristic answers at ``jobs``' keys."""
    from agents.study.jobstore import JobStore

    doc = json.loads((archive.RESULTS / "ladder_digital" / "ladder.json").read_text())
    base = {(r["method"], r["budget"], r["seed"]): r for r in doc["records"]}
    folder.mkdir(parents=True, exist_ok=True)
    cmd = {"command": "ladder", "env_kwargs": {"env_id": DIGITAL}, "rl_overrides": None}
    (folder / "command.json").write_text(json.dumps(cmd))
    store = JobStore(folder / "jobs")
    for i, (m, b, s) in enumerate(jobs):
        rec = dict(base[(m, 200, s)], budget=b, budget_of_result=b)
        if forge and i == 0:
            rec["test"] = dict(rec["test"], returns=[x + 1 for x in rec["test"]["returns"]])
            rec["test"]["mean"] += 1
        store.save(f"{m}__b{b}__s{s}", rec)
    return folder


def test_ladder_like_archive_runs_exactly_the_archives_budgets_and_seeds(tmp_path, capsys):
    out = tmp_path / "l"
    argv = ["ladder", "--like-archive", "--budgets", "200", "--env", "TT3000ILC-v0",
            "--methods", "grid", "--out", str(out)]  # fmt: skip
    assert cli(argv) == 0
    runs = json.loads((out / "ladder.json").read_text())["records"]
    assert sorted((r["budget"], r["seed"]) for r in runs) == [(200, s) for s in range(10)]
    assert cli(["leaderboard", "--check", str(out)]) == 0  # comparable as it stands
    capsys.readouterr()
    assert cli([*argv[:-2], "--seeds", "3", "--out", str(tmp_path / "x")]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert cli(["ladder", "--like-archive", "--budgets", "300", "--env", "TT3000ILC-v0",
                "--methods", "grid", "--out", str(tmp_path / "y")]) == 2  # fmt: skip
    assert "not an archived budget" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
