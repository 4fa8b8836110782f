"""`ilc-gym compare` runs end to end on a reduced budget and writes its table and plots."""

from __future__ import annotations

import csv
import json

import pytest

pytest.importorskip("stable_baselines3")

from agents.study.compare import ALL_METHODS, main

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")


def test_compare_quick_writes_table_csv_json_and_plots(tmp_path):
    out = tmp_path / "cmp"
    argv = [  # (--quick would set --budget and --seeds, both given: refused as a no-op)
        "--budget", "40", "--seeds", "0", "1", "--out", str(out),
        "--rl-net-arch", "16", *V0, "--env-kwargs", '{"n_samples": 201, "budget": 10}',
    ]  # fmt: skip
    assert main(argv) == 0
    for name in ("table.md", "summary.csv", "results.json", "timing.json",
                 "e_max_vs_trial.png", "best_so_far.png", "command.txt"):  # fmt: skip
        assert (out / name).exists(), name
    table = (out / "table.md").read_text()
    for m in ("heuristic", "grid", "optuna-tpe", "optuna-cmaes", "optuna-gp", "ppo",
              "sac-inc", "td3-inc"):  # fmt: skip
        assert f"| {m} |" in table
    rows = list(csv.DictReader((out / "summary.csv").read_text().splitlines()))
    assert len(rows) == len(ALL_METHODS) * 2
    assert all(int(r["trials_spent"]) <= 40 for r in rows)
    results = json.loads((out / "results.json").read_text())
    assert all("wall_time" not in r["result"] for r in results)
