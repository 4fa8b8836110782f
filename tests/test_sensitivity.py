"""The digital task's best gains are a real optimum: the sensitivity table's claims."""

import json
from pathlib import Path

import numpy as np
import pytest

from agents.study.sensitivity import constant_gain_returns, sensitivity_table

RESULTS = Path(__file__).resolve().parents[1] / "experiments" / "results" / "digital"


def test_constant_gain_returns_use_the_same_seeds_for_every_row():
    # the paper's gains twice: identical rows (same draws), and seeds give different draws
    r = constant_gain_returns("TT3000DigitalILC-v0", np.array([[1, 8, 2, 8]] * 2), [0, 1],
                              {"budget": 3})  # fmt: skip
    np.testing.assert_array_equal(r[0], r[1])
    assert r[0, 0] != r[0, 1]


@pytest.mark.slow
def test_moving_any_committed_best_gain_by_four_lowers_the_mean_return():
    # From the committed best gains, each gain x 4 or / 4 loses by more than twice the
    # paired standard error of the difference over 64 seeds; the corner loses too. The
    # smallest loss is Lv / 4: Lv's optimum is a shallow plateau (measured at 64 seeds in
    # experiments/results/digital/sensitivity.md), the other moves lose 5 to 90 units.
    best = json.loads((RESULTS / "sensitivity.json").read_text())["rows"][0]["gains"]
    rows = {
        r["setting"]: r for r in sensitivity_table("TT3000DigitalILC-v0", best, list(range(64)))
    }
    for name in ("Kp", "Kv", "Lp", "Lv"):
        for f in ("0.25", "4"):
            row = rows[f"{name} x {f}"]
            assert row["delta_in_sem"] < -2.0, (name, f, row)
    assert rows["corner (all g_max)"]["delta_in_sem"] < -2.0


def test_a_deterministic_env_gives_no_standard_error_ratio_instead_of_inf():
    # TT3000ILC-v0 is deterministic: every seed returns the same, so Δ/σ is undefined
    rows = sensitivity_table("TT3000ILC-v0", (1, 8, 2, 8), [0, 1], {"budget": 2})
    assert all(r["sem"] == 0.0 for r in rows)
    assert all(r["delta_in_sem"] is None for r in rows[1:])
    assert all(np.isfinite(r["mean"]) and np.isfinite(r["delta"]) for r in rows)


def test_cli_scores_an_env_variant_and_records_it(tmp_path):
    # --env-kwargs reaches the env: the tachometer variant's returns differ from the
    # default task's on the same seeds, and both files name the variant
    from agents.study.sensitivity import main

    variant = {"velocity": "ideal"}
    gains = ["3700", "107", "4000", "43"]
    assert main(["--gains", *gains, "--seeds", "2", "--env-kwargs", json.dumps(variant),
                 "--out", str(tmp_path / "v")]) == 0  # fmt: skip
    assert main(["--gains", *gains, "--seeds", "2", "--out", str(tmp_path / "d")]) == 0
    v = json.loads((tmp_path / "v" / "sensitivity.json").read_text())
    d = json.loads((tmp_path / "d" / "sensitivity.json").read_text())
    assert v["env_kwargs"] == variant and d["env_kwargs"] == {}
    assert v["rows"][0]["mean"] != d["rows"][0]["mean"]
    assert '{"velocity": "ideal"}' in (tmp_path / "v" / "sensitivity.md").read_text()


@pytest.mark.slow  # 64 paired seeds x 2 tasks: the statistical claim of the physics page
def test_with_a_tachometer_doubling_kv_pays_where_on_the_default_task_it_costs():
    # Why the digital task keeps its differenced-encoder velocity (README): that noise is
    # what bounds Kv. At the committed best gains, over 64 seeds (paired, the same encoder
    # offsets), Kv x 2 loses on the default task (measured -4.3, -12.5 sigma) and gains
    # with a tachometer (measured +1.55, +5.0 sigma).
    best = json.loads((RESULTS / "sensitivity.json").read_text())["rows"][0]["gains"]
    rows = np.array([best, [best[0], 2 * best[1], best[2], best[3]]], dtype=np.float64)
    seeds = list(range(64))
    for kwargs, sign in (({}, -1.0), ({"velocity": "ideal"}, 1.0)):
        r = constant_gain_returns("TT3000DigitalILC-v0", rows, seeds, kwargs)
        d = r[1] - r[0]
        z = d.mean() / (d.std(ddof=1) / np.sqrt(d.size))
        assert sign * z > 2.0, (kwargs, z)
