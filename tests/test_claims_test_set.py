"""The committed verdicts recompute from the committed per-seed test returns.

Every comparative number of the README and the study page is a test-set mean or a
paired difference over the test set; these tests recompute the committed summaries from
the per-seed returns the job files and ``sequential.json`` hold, so a summary cannot
drift from its data.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.study import ladder
from agents.study.jobstore import read_job_file

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"


def _ladder(folder: str) -> tuple[list[dict], dict, ladder.LadderConfig]:
    doc = json.loads((RESULTS / folder / "ladder.json").read_text())
    cmd = json.loads((RESULTS / folder / "command.json").read_text())
    s = doc["summary"]
    records = [read_job_file(p)[0] for p in sorted((RESULTS / folder / "jobs").glob("*.json"))]
    cfg = ladder.LadderConfig(methods=list(s["per_budget"]), budgets=s["budgets"],
                              margin=s["margin"], env_kwargs=cmd["env_kwargs"])  # fmt: skip
    return records, s, cfg


@pytest.mark.parametrize("folder", ["ladder_digital", "ladder_v0"])
def test_each_ladder_summary_is_that_of_its_jobs_test_verdicts(folder):
    records, committed, cfg = _ladder(folder)
    fresh = json.loads(json.dumps(ladder.summarize(records, cfg)))  # as the file holds it
    assert fresh["judged_on"] == committed["judged_on"] == "test"
    assert fresh["best_known"] == committed["best_known"]
    assert fresh["per_budget"] == committed["per_budget"]
    assert fresh["trials_to_target"] == committed["trials_to_target"]
    assert fresh["unjudged"] == committed["unjudged"]


def _paired(x: list[float], y: list[float]) -> tuple[float, float]:
    d = np.asarray(x) - np.asarray(y)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else 0.0


def test_the_sequential_pairings_recompute_from_their_test_returns():
    doc = json.loads((RESULTS / "sequential" / "sequential.json").read_text())
    for task, rows in doc["results"].items():
        base = rows["best-constants"]["returns"]
        n = {"digital": 128, "v0": 1, "family": 48}[task]
        for name, row in rows.items():
            assert len(row["returns"]) == n, (task, name)
            diff, se = _paired(row["returns"], base)
            s = doc["summary"][task][name]
            assert s["diff"] == pytest.approx(diff, abs=1e-12)
            assert s["diff_se"] == pytest.approx(se, abs=1e-12)
            assert s["mean"] == pytest.approx(np.mean(row["returns"]), abs=1e-12)


def test_the_best_constants_claims_recompute_from_their_test_returns():
    doc = " ".join((ROOT / "docs" / "study.md").read_text().split())
    b = json.loads((RESULTS / "best_constants.json").read_text())
    t, old = b["test"], b["seed0_winner"]["test"]
    diff, se = _paired(t["returns"], old["returns"])
    assert diff == pytest.approx(b["paired_vs_seed0_winner"]["diff"], abs=1e-12)
    assert se == pytest.approx(b["paired_vs_seed0_winner"]["se"], abs=1e-12)
    assert f"{t['mean']:.2f} ± {t['se']:.2f} on the test set" in doc
    assert f"return {old['mean']:.2f} on the test set, {diff:.2f} ± {se:.2f} less" in doc
    assert f"among the {len(b['candidates'])} distinct constant answers" in doc
    # the validation set chose them: the best validation mean of every candidate
    val = [c["validation_mean"] for c in b["candidates"]]
    assert b["selected"]["validation"]["mean"] == max(val)
    r = json.loads((RESULTS / "seed0_vs_test.json").read_text())["ladder_digital"]
    w = r["seed0_winner"]
    assert f"Kendall's tau {r['tau_close']:.2f}" in doc
    assert f"ranks {w['test_rank']}th of {r['close_answers']}" in doc
