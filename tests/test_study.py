"""``ilc-gym study``: parts run through the real commands, resume, and the index page."""

from __future__ import annotations

import json
import time

import pytest

pytest.importorskip("optuna")

from agents.study import parts as study

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")

TINY = study.Part(
    "tiny_ladder",
    (("ladder", "--methods", "grid", "optuna-tpe", "--budgets", "20", "--seeds", "2",
      *V0, "--env-kwargs", json.dumps({"n_samples": 201, "budget": 10}), "--out", "{out}"),),
    "ladder.json",
    "a tiny ladder",
)  # fmt: skip


def test_a_part_runs_resumes_and_lands_on_the_index(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(study, "PARTS", {"tiny": TINY})
    assert study.main(["list", "--root", str(tmp_path)]) == 0
    assert "not finished" in capsys.readouterr().out
    assert study.main(["run", "tiny", "--root", str(tmp_path)]) == 0
    jobs = sorted((tmp_path / "tiny_ladder" / "jobs").glob("*.json"))
    assert len(jobs) == 4
    stamp = [j.stat().st_mtime_ns for j in jobs]
    # 'all' skips a finished part; running it by name again resumes (no job reruns)
    assert study.main(["run", "all", "--root", str(tmp_path)]) == 0
    assert study.main(["run", "tiny", "--root", str(tmp_path)]) == 0
    assert [j.stat().st_mtime_ns for j in jobs] == stamp
    sittings = json.loads((tmp_path / "tiny_ladder" / "wall_time.json").read_text())["sittings"]
    assert len(sittings) == 2 and all(s["status"] == 0 for s in sittings)
    # "started" is when the sitting began: before its first job was written (1 s clock)
    began = time.mktime(time.strptime(sittings[0]["started"], "%Y-%m-%d %H:%M:%S"))
    assert began <= min(stamp) / 1e9 and began >= min(stamp) / 1e9 - 60
    assert study.main(["index", "--root", str(tmp_path)]) == 0
    page = (tmp_path / "STUDY.md").read_text()
    summary = json.loads((tmp_path / "tiny_ladder" / "ladder.json").read_text())["summary"]
    iqm = summary["per_budget"]["grid"]["20"]["IQM"]
    assert f"| grid | {iqm[0]:.1f} [{iqm[1]:.1f}, {iqm[2]:.1f}] |" in page
    assert "![tiny](tiny_ladder/ladder.png)" in page and "| `tiny` |" in page


def test_run_names_an_unknown_part(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        study.main(["run", "nope", "--root", str(tmp_path)])
    assert e.value.code == 2 and "nope" in capsys.readouterr().err


def test_a_part_whose_commands_grew_is_outdated_and_run_all_extends_it(tmp_path, monkeypatch,
                                                                       capsys):  # fmt: skip
    monkeypatch.setattr(study, "PARTS", {"tiny": TINY})
    assert study.main(["run", "tiny", "--root", str(tmp_path)]) == 0
    assert study.state("tiny", tmp_path) == "finished"
    (cmd,) = TINY.commands
    grown = study.Part(TINY.folder, ((*cmd[:6], "40", *cmd[6:]),), TINY.done_file,
                       TINY.what)  # a budget added  # fmt: skip
    assert grown.commands[0][4:8] == ("--budgets", "20", "40", "--seeds")
    monkeypatch.setattr(study, "PARTS", {"tiny": grown})
    assert study.state("tiny", tmp_path) == "outdated"
    assert study.main(["list", "--root", str(tmp_path)]) == 0
    assert "outdated" in capsys.readouterr().out
    assert study.main(["run", "all", "--root", str(tmp_path)]) == 0  # not skipped: resumed
    assert len(list((tmp_path / "tiny_ladder" / "jobs").glob("*.json"))) == 8
    assert study.state("tiny", tmp_path) == "finished"
