"""The env benchmark runs end to end (a smoke test; its numbers are never asserted)."""

import subprocess
import sys
from pathlib import Path

from ilc_gym.bench.env import bench_env

ROOT = Path(__file__).resolve().parents[1]


def test_bench_env_reports_every_rate_and_overhead_on_a_tiny_grid():
    res = bench_env(repeats=1, budget=2, num_envs=(2,))
    expected = {
        "kernel_trials_per_s", "simulator_trials_per_s", "env_steps_per_s",
        "env_make_steps_per_s", "env_overhead_pct", "env_make_overhead_pct",
        "kernel_batch2_trials_per_s", "vector2_steps_per_s", "vector2_overhead_pct",
    }  # fmt: skip
    assert set(res) == expected
    assert all(isinstance(v, float) for v in res.values())
    assert all(res[k] > 0 for k in expected if k.endswith("_per_s"))


def test_bench_env_script_has_help():
    out = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "bench_env.py"), "--help"],
        capture_output=True, text=True, timeout=120, check=False, cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": ""},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "--num-envs" in out.stdout
