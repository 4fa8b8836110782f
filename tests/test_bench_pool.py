"""experiments/bench_digital_runs.py --pool: the medians over the pooled runs of several
series, not the median of the series' medians (a smoke test of the reporting; no timing)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "experiments" / "bench_digital_runs.py"


def _series(path: Path, batched: list[float]) -> Path:
    runs = [{"digital_one_trials_per_s": 900.0, "digital_batch_trials_per_s": b,
             "env_overhead": 0.05, "vec_env_overhead": 0.2} for b in batched]  # fmt: skip
    path.write_text(json.dumps({"config": {}, "runs": runs}))
    return path


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True,
                          text=True, timeout=120, check=False, cwd=ROOT,
                          env={"PYTHONPATH": str(ROOT), "PATH": ""})  # fmt: skip


def test_pool_takes_the_median_over_all_runs_and_counts_the_runs_meeting_each_target(tmp_path):
    # series medians 1,500 and 1,700 (their median 1,600); the 8 runs pooled: 1,550
    a = _series(tmp_path / "a.json", [1400, 1500, 1500, 1650, 1400])
    b = _series(tmp_path / "b.json", [1600, 1700, 1800])
    out = tmp_path / "pool.json"
    res = _run("--pool", str(a), str(b), "--json", str(out))
    assert res.returncode == 0, res.stderr
    pooled = json.loads(out.read_text())["pooled"]
    assert pooled["digital_batch_trials_per_s"] == {"median": 1550.0, "runs": 8, "meeting": 4}
    assert pooled["digital_one_trials_per_s"]["meeting"] == 8
    assert pooled["vec_env_overhead"]["meeting"] == 0  # 20 % > 15 %: an upper bound
    assert "4 of 8 >= 1600" in res.stdout


def test_pool_names_the_parameter_of_a_bad_file(tmp_path):
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"config": {}, "runs": []}))
    for bad in (empty, tmp_path / "missing.json"):
        res = _run("--pool", str(bad))
        assert res.returncode == 2 and "--pool" in res.stderr
