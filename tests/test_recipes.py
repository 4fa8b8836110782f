"""The docs' recipes (docs/recipes.md, "Using ilc-gym from other tools") run as written.

Each runs in a subprocess.
"""

from __future__ import annotations

import csv
import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def recipe(prefix: str) -> list[str]:
    """The recipes page's command that starts with ``prefix``, as argv."""
    text = (ROOT / "docs" / "recipes.md").read_text()
    section = text.split("## Using ilc-gym from other tools", 1)[1].split("\n## ", 1)[0]
    lines = [
        ln.strip()
        for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S)
        for ln in block.splitlines()
        if ln.strip().startswith(prefix)
    ]
    assert len(lines) == 1, f"docs/recipes.md has {len(lines)} recipes starting with {prefix!r}"
    argv = shlex.split(lines[0])
    assert argv[0] == "python"
    return [sys.executable, *argv[1:]]


def test_the_recipes_name_the_module_prefixed_env_id():
    assert "ilc_gym:TT3000ILC-v0" in recipe("python experiments/cleanrl_ppo.py")
    zoo = recipe("python -m rl_zoo3.train")  # rl-zoo3 wants the plain id and the package
    assert "TT3000ILC-v0" in zoo and zoo[zoo.index("--gym-packages") + 1] == "ilc_gym"


def test_cleanrl_style_recipe_trains_and_logs_episode_returns(tmp_path):
    pytest.importorskip("torch")
    cmd = [*recipe("python experiments/cleanrl_ppo.py"), "--out", str(tmp_path)]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    (log,) = tmp_path.glob("ilc_gym_TT3000ILC-v0__cleanrl_ppo__1__*/episodes.csv")
    with log.open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows, "no episode ended"  # RecordEpisodeStatistics saw next-step episode ends
    for row in rows:  # every return is a sum of per-trial rewards <= 0, at most 40 trials
        assert float(row["return"]) < 0 and 1 <= int(row["length"]) <= 40
    assert "512 steps" in out.stdout


@pytest.mark.skipif(
    importlib.util.find_spec("rl_zoo3") is None,
    reason="rl_zoo3 is not installed (it is in the dev extra)",
)
def test_rl_zoo3_recipe_trains_a_few_hundred_steps(tmp_path):
    cmd = [*recipe("python -m rl_zoo3.train"), "-n", "256", "-f", str(tmp_path)]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert list(tmp_path.glob("ppo/*"))
