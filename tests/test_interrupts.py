"""Resume equals an uninterrupted run: ``tune`` (TPE, CMA-ES, GP), ``compare`` and
``ladder``, stopped by SIGINT and by SIGKILL at three points each, then rerun, write the
same bytes.

The three points are a quarter, a half and three quarters of the wall time of the same
command run alone, so that they fall before the first result, between results and
near the end. Slow (about 70 subprocess runs): ``pytest -m slow``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ENV = ["--env", "TT3000ILC-v0", "--env-kwargs", json.dumps({"n_samples": 201, "budget": 10})]
POINTS = (0.25, 0.5, 0.75)
SIGNALS = {"SIGINT": signal.SIGINT, "SIGKILL": signal.SIGKILL}
COMMANDS = {
    "tune-optuna-tpe": ["tune", "--method", "optuna-tpe", "--budget", "100", "--seed", "3"],
    "tune-optuna-cmaes": ["tune", "--method", "optuna-cmaes", "--budget", "100", "--seed", "3"],
    "tune-optuna-gp": ["tune", "--method", "optuna-gp", "--budget", "100", "--seed", "3"],
    "compare": [
        "compare",
        "--methods",
        "heuristic",
        "grid",
        "optuna-tpe",
        "--seeds",
        "0",
        "1",
        "--budget",
        "100",
    ],
    "ladder": [
        "ladder",
        "--methods",
        "heuristic",
        "grid",
        "optuna-tpe",
        "--budgets",
        "20",
        "40",
        "--seeds",
        "2",
    ],
}
#: the files compared byte for byte: everything but wall times and logs
COMPARED = {
    "tune-optuna-tpe": ("optuna-tpe__seed3.json",),
    "tune-optuna-cmaes": ("optuna-cmaes__seed3.json",),
    "tune-optuna-gp": ("optuna-gp__seed3.json",),
    "compare": ("results.json", "summary.csv"),
    "ladder": ("ladder.json",),
}


def _cmd(name: str, out: Path) -> list[str]:
    return [sys.executable, "-m", "ilc_gym.cli", *COMMANDS[name], *ENV, "--out", str(out)]


@pytest.fixture(scope="module")
def alone(tmp_path_factory) -> dict[str, tuple[Path, float]]:
    """Each command run alone: its folder and its wall time."""
    runs = {}
    for name in COMMANDS:
        out = tmp_path_factory.mktemp(name) / "alone"
        t0 = time.monotonic()
        done = subprocess.run(_cmd(name, out), capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        runs[name] = (out, time.monotonic() - t0)
    return runs


@pytest.mark.parametrize("point", POINTS)
@pytest.mark.parametrize("sig", SIGNALS)
@pytest.mark.parametrize("name", COMMANDS)
def test_an_interrupted_command_resumes_to_the_bytes_of_a_run_alone(
    name, sig, point, alone, tmp_path
):
    ref, wall = alone[name]
    out = tmp_path / "out"
    proc = subprocess.Popen(_cmd(name, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(point * wall)
    proc.send_signal(SIGNALS[sig])
    _, err = proc.communicate(timeout=120)
    finished = all((out / f).is_file() for f in COMPARED[name])
    # 130: stopped with its one line; -9: killed. -2 (Python's own SIGINT exit) only if the
    # signal came after the command's last write, while the interpreter shut down.
    ok = proc.returncode in (0, 130, -signal.SIGKILL) or (
        proc.returncode == -signal.SIGINT and finished
    )
    assert ok, f"interrupted {name} exited {proc.returncode}: {err.decode()[-2000:]}"
    resumed = subprocess.run(_cmd(name, out), capture_output=True, text=True, check=False)
    assert resumed.returncode == 0, resumed.stderr
    for f in COMPARED[name]:
        assert (out / f).read_bytes() == (ref / f).read_bytes(), (name, sig, point, f)
    assert not list(out.rglob("*.tmp"))
