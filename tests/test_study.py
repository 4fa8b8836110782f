"""``ilc-gym study``: parts run through the real commands, resume, and the index page."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest

pytest.importorskip("optuna")

from agents.study import ladder, scores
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


RESULTS = Path(__file__).resolve().parents[1] / "experiments" / "results"
#: the committed ladder parts: the task their score has references for (None: no score)
LADDER_PARTS = {"ladder-digital": "TT3000DigitalILC-v0", "ladder-v0": "TT3000ILC-v0",
                "rl-tuned": "TT3000DigitalILC-v0", "rl-tuned-family": None}  # fmt: skip


def _section(page: str, name: str) -> str:
    m = re.search(rf"^## `{re.escape(name)}`.*?(?=^## |\Z)", page, flags=re.S | re.M)
    assert m, f"no part {name!r}"
    return m.group(0)


def _cells(row: str) -> list[str]:
    return [c.strip() for c in row.split("|")[1:-1]]


def _triple(cell: str) -> list[float]:
    m = re.fullmatch(r"(-?[\d.]+) \[(-?[\d.]+), (-?[\d.]+)\]", cell)
    assert m, cell
    return [float(x) for x in m.groups()]


@pytest.mark.parametrize(("name", "task"), LADDER_PARTS.items())
def test_the_committed_index_scores_each_ladder_iqm_as_ladder_md_does(name, task):
    """STUDY.md's ladder tables, as ``index`` writes them from the committed folders: a
    score column after each budget's IQM, the normalized score of that IQM, the same cell
    as in the folder's ladder.md (no score column where the task has no references)."""
    page = (RESULTS / "STUDY.md").read_text()
    section = _section(page, name)
    assert section == _section(study.index(RESULTS), name)  # regenerated
    folder = RESULTS / study.PARTS[name].folder
    summary = json.loads((folder / "ladder.json").read_text())["summary"]
    if not any(summary["per_budget"].values()):  # no run of the folder could be judged
        assert "No run could be judged on the test set" in section
        assert "No run could be judged on the test set" in (folder / "ladder.md").read_text()
        assert not any(summary["per_budget"].values())
        return
    md = {}  # (method, budget) -> ladder.md's score cell
    for row in (folder / "ladder.md").read_text().splitlines():
        c = _cells(row)
        if len(c) == 8 and c[1].isdigit():
            md[(c[0], c[1])] = c[7]
    rows = [_cells(r) for r in section.splitlines() if r.startswith("| ")]
    head, body = rows[0], rows[1:]  # the |---| line does not start with "| "
    budgets = [str(b) for b in summary["budgets"]]
    if task is None:
        assert "score" not in head and not md and "No score column" in section
        assert head[1:-2] == [f"{b} trials" for b in budgets]
        return
    assert scores.task_key(json.loads((folder / "command.json").read_text())["env_kwargs"]) \
        == task  # fmt: skip
    assert ladder.score_note(task) in section and f"version {scores.SCORES_VERSION}" in section
    assert head[1:-2] == [h for b in budgets for h in (f"{b} trials", "score")]
    checked = 0
    for r in body:
        per = summary["per_budget"][r[0]]
        for i, b in enumerate(budgets):
            ret, score = r[1 + 2 * i], r[2 + 2 * i]
            if b not in per:
                assert ret == score == "-"
                continue
            iqm = per[b]["IQM"]
            assert _triple(ret) == pytest.approx(iqm, abs=0.05 + 1e-9)
            want = [scores.normalized_score(task, x) for x in iqm]
            assert _triple(score) == pytest.approx(want, abs=0.005 + 1e-9)
            assert score == md[(r[0], b)]  # the same cell as ladder.md's
            checked += 1
    assert checked == len(md) > 0
