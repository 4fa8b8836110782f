"""``ilc-gym bench`` end to end on tiny settings (a smoke test: which rows it reports,
never how fast they are)."""

import json

from ilc_gym.bench.cli import main


def test_bench_digital_times_the_digital_reference_side_by_side(tmp_path):
    out = tmp_path / "bench.json"
    argv = ["--no-env", "--digital", "--repeats", "1", "--n-trials", "2", "--batch", "2",
            "--n-samples", "101", "--reference-trials", "1", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    res = json.loads(out.read_text())
    dig = res["digital"]
    for key in ("digital_one_trials_per_s", "digital_batch_trials_per_s", "env_overhead",
                "vec_env_overhead", "digital_per_sample_over_continuous_per_step",
                "reference_trials_per_s", "kernel_over_reference"):  # fmt: skip
        assert key in dig, key
    assert dig["kernel_over_reference"] > 1.0  # numba against solve_ivp between samples
    assert res["simulator"]["reference_trials_per_s"] > 0.0


def test_bench_reference_trials_zero_skips_the_reference_rows(tmp_path, capsys):
    out = tmp_path / "bench.json"
    argv = ["--no-env", "--repeats", "1", "--n-trials", "2", "--batch", "2",
            "--n-samples", "101", "--reference-trials", "0", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    sim = json.loads(out.read_text())["simulator"]
    assert "reference_trials_per_s" not in sim and "kernel_single_trials_per_s" in sim
