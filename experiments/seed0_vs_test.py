"""How one episode at reset seed 0 ranks the committed answers, against the test set.

For each committed budget ladder, every answer that has a test-set verdict is ranked
twice: by its return on one episode at reset seed 0 (``episode_return``, the display
episode) and by its test-set mean (``test``). The script reports Kendall's tau between
the two over all answers and over the 20,000-trial CMA-ES and TPE answers (the close
ones), where the seed-0 winner ranks by the test set, and each budget's method order by
the IQM over seeds under both readings. It runs nothing.

    python experiments/seed0_vs_test.py   # writes experiments/results/seed0_vs_test.{json,md}
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.stats import kendalltau

from agents.study import stats
from agents.study.jobstore import read_job_file, write_json_atomic

RESULTS = Path(__file__).resolve().parent / "results"
FOLDERS = ("ladder_digital", "ladder_v0")
CLOSE = ("optuna-cmaes", "optuna-tpe")


def folder_report(folder: str) -> dict:
    recs = [read_job_file(p)[0] for p in sorted((RESULTS / folder / "jobs").glob("*.json"))]
    judged = [r for r in recs if "mean" in r.get("test", {})]
    s0 = np.array([r["episode_return"] for r in judged])
    t = np.array([r["test"]["mean"] for r in judged])
    close = [i for i, r in enumerate(judged) if r["budget"] == 20000 and r["method"] in CLOSE]
    w = close[int(np.argmax(s0[close]))]
    orders = {}
    for b in sorted({r["budget"] for r in judged}):
        rows = []
        for m in dict.fromkeys(r["method"] for r in judged):
            idx = [i for i, r in enumerate(judged) if r["method"] == m and r["budget"] == b]
            if idx:
                rows.append((m, stats.iqm(s0[idx]), stats.iqm(t[idx])))
        orders[str(b)] = {
            "seed0": [m for m, _, _ in sorted(rows, key=lambda x: -x[1])],
            "test": [m for m, _, _ in sorted(rows, key=lambda x: -x[2])],
            "iqm": {m: {"seed0": a, "test": c} for m, a, c in rows},
        }
    return {
        "answers": len(judged),
        "tau_all": float(kendalltau(s0, t)[0]),
        "close_answers": len(close),
        "tau_close": float(kendalltau(s0[close], t[close])[0]),
        "seed0_winner": {
            "method": judged[w]["method"],
            "seed": judged[w]["seed"],
            "gains": judged[w]["gains"],
            "seed0": float(s0[w]),
            "test": float(t[w]),
            "test_rank": int((t[close] > t[w]).sum()) + 1,
        },
        "orders": orders,
    }


def render(doc: dict) -> str:
    lines = ["# One episode at reset seed 0 against the test set", "",
             "Kendall's tau between the ranking of the committed answers by one episode at "
             "reset seed 0 and by their test-set mean; the 20,000-trial CMA-ES and TPE "
             "answers are the close ones.", "",
             "| ladder | answers | tau, all | tau, 20,000-trial CMA-ES and TPE | the seed-0 "
             "winner among them | its test-set rank |", "|---|---|---|---|---|---|"]  # fmt: skip
    for f, r in doc.items():
        w = r["seed0_winner"]
        lines.append(f"| `{f}` | {r['answers']} | {r['tau_all']:.2f} | {r['tau_close']:.2f} | "
                     f"{w['method']} seed {w['seed']}: {w['seed0']:.3f} at seed 0, "
                     f"{w['test']:.3f} on the test set | {w['test_rank']} of "
                     f"{r['close_answers']} |")  # fmt: skip
    lines += ["", "Method order by the IQM over seeds, at each budget: "
              + "; ".join(f"`{f}` {'the same under both readings' if all(o['seed0'] == o['test'] for o in r['orders'].values()) else 'changes'}"  # noqa: E501
                          for f, r in doc.items()) + "."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=RESULTS / "seed0_vs_test.json")
    args = p.parse_args(argv)
    doc = {f: folder_report(f) for f in FOLDERS}
    write_json_atomic(args.out, doc)
    args.out.with_suffix(".md").write_text(render(doc))
    print(render(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
