"""experiments/render_tables.py: the committed tables re-rendered from their finished jobs
by the recorded commands, never by running a job."""

from __future__ import annotations

import contextlib
import importlib.util
import io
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

FOLDER = "rl_tuned_digital"  # the smallest ladder folder with a normalized-score column


def _render(folder: Path, *, check: bool) -> tuple[bool, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        ok = render_tables.render(folder, check=check)
    return ok, out.getvalue()


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_the_render_covers_the_ladder_and_compare_folders():
    names = {p.name for p in render_tables.folders([])}
    assert {"ladder_digital", "ladder_v0", "compare_digital", "compare_digital_quick"} <= names
    assert "headroom_digital" not in names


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
