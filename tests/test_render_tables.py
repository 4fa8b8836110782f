"""experiments/render_tables.py: the committed tables re-rendered from their finished jobs
by the recorded commands, never by running a job."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("optuna")

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
_spec = importlib.util.spec_from_file_location(
    "render_tables", ROOT / "experiments" / "render_tables.py"
)
render_tables = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(render_tables)

FOLDER = "ladder_v0"  # a ladder folder with a normalized-score column (deterministic: fast)
HEADROOM = "headroom_digital"


def _render(folder: Path, *, check: bool) -> tuple[bool, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        ok = render_tables.render(folder, check=check)
    return ok, out.getvalue()


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_the_render_covers_the_ladder_compare_and_headroom_folders():
    names = {p.name for p in render_tables.folders([])}
    assert {"ladder_digital", "ladder_v0", "compare_digital", "compare_digital_quick",
            HEADROOM} <= names  # fmt: skip
    assert "digital" not in names  # a sensitivity folder


def test_a_stale_table_is_re_rendered_from_the_jobs_and_nothing_else_moves(tmp_path):
    folder = tmp_path / FOLDER
    shutil.copytree(RESULTS / FOLDER, folder)
    current = (folder / "ladder.md").read_text()
    assert "score [95 % CI]" in current  # the committed table is today's
    (folder / "ladder.md").write_text("stale\n")
    before = _snapshot(folder)
    ok, report = _render(folder, check=False)
    assert ok, report
    assert f"{FOLDER}: re-rendered ladder.md" in report
    after = _snapshot(folder)
    assert after.pop("ladder.md").decode() == current
    before.pop("ladder.md")
    assert after == before  # jobs, ladder.json, the plot, command.txt: byte-identical


def test_a_folder_with_an_unfinished_job_is_refused_and_left_alone(tmp_path):
    folder = tmp_path / FOLDER
    shutil.copytree(RESULTS / FOLDER, folder)
    (folder / "jobs" / "ppo__b1000__s0.json").unlink()
    (folder / "ladder.md").write_text("stale\n")
    before = _snapshot(folder)
    ok, report = _render(folder, check=False)
    assert not ok
    assert f"{FOLDER}: refused, the command would run jobs (1 jobs are not finished" in report
    assert _snapshot(folder) == before


def test_headroom_is_re_rendered_from_its_pieces_with_its_committed_wall_time(tmp_path):
    folder = tmp_path / HEADROOM
    shutil.copytree(RESULTS / HEADROOM, folder)
    md, js = (folder / "headroom.md").read_text(), (folder / "headroom.json").read_text()
    assert "| score (mean) |" in md and '"score_mean"' in js  # the committed ones are today's
    (folder / "headroom.md").write_text("stale\n")
    old = json.loads(js)
    for key in ("score_task", "scores_version", "score_mean"):
        del old["summary"][key]
    (folder / "headroom.json").write_text(json.dumps(old, indent=1))  # as before the score
    before = _snapshot(folder)
    ok, report = _render(folder, check=False)
    assert ok, report
    assert f"{HEADROOM}: re-rendered headroom.json, headroom.md" in report
    after = _snapshot(folder)
    assert after.pop("headroom.md").decode() == md  # "this last sitting" too: not the render's
    assert after.pop("headroom.json").decode() == js
    del before["headroom.md"], before["headroom.json"]
    assert after == before  # jobs, meta, oracle_gains.json, the plot, command.txt


def test_a_headroom_folder_with_an_unfinished_piece_is_refused_and_left_alone(tmp_path):
    folder = tmp_path / HEADROOM
    shutil.copytree(RESULTS / HEADROOM, folder)
    (folder / "jobs" / "eval__d3.json").unlink()
    (folder / "headroom.md").write_text("stale\n")
    before = _snapshot(folder)
    ok, report = _render(folder, check=False)
    assert not ok
    why = "refused, the command would run jobs (job eval__d3 is not finished)"
    assert f"{HEADROOM}: {why}" in report
    assert _snapshot(folder) == before


def test_a_json_file_is_copied_back_only_if_it_just_gained_keys(tmp_path):
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    old.write_text(json.dumps({"a": 1, "b": [{"c": 2}]}, indent=1))
    new.write_text(json.dumps({"a": 1, "x": 0, "b": [{"c": 2, "y": 3}]}, indent=1))
    assert render_tables.only_added(old, new)
    new.write_text(json.dumps({"b": [{"c": 2}], "a": 1}, indent=1))  # reordered
    assert not render_tables.only_added(old, new)
    new.write_text(json.dumps({"a": 1}, indent=1))  # lost a key
    assert not render_tables.only_added(old, new)
