"""Write ``agents/study/scores.json``: the reference returns of the normalized score.

Score 0 is the centre of the action box (action 0, what an untrained Gaussian policy
plays on average), score 1 the best known policy of the task, both as the referee
judges every answer: ``TT3000DigitalILC-v0`` and ``TT3000ILC-v0`` by the mean return on
the task's test set (:func:`agents.tuners.evaluate.judge`: 128 test seeds, one episode
for the deterministic task), the robot family as ``headroom`` does (the mean over
held-out draws 0-15 and evaluation seeds 9000-9002). Each reference keeps its standard
error. The best known policy is the best test-set mean among the committed answers (the
ladders' runs, the best constants, the ``TT3000ILC-v0`` re-check and the sequential
study's policies, constant or not), so it scores 1 by construction. The centre's
verdict is computed here with the env. Run: ``python experiments/normalized_score_refs.py``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.study.headroom import _episodes
from agents.study.jobstore import read_job_file
from agents.tuners.evaluate import judge
from agents.tuners.protocol import EnvConfig, task_constants

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
OUT = ROOT / "agents" / "study" / "scores.json"


def centre_gains(env_kwargs: dict) -> np.ndarray:
    space, _, _ = task_constants(EnvConfig.from_env_kwargs(env_kwargs))
    return space.to_gains(np.zeros(4))


def _se(x: list[float]) -> float:
    a = np.asarray(x, dtype=float)
    return float(a.std(ddof=1) / np.sqrt(a.size)) if a.size > 1 else 0.0


def ladder_best(folder: str) -> list[tuple[float, float, str]]:
    """The best test-set mean among a committed ladder's runs."""
    out = []
    for p in sorted((RESULTS / folder / "jobs").glob("*.json")):
        rec, _ = read_job_file(p)
        t = rec.get("test") or {}
        if "mean" in t:
            out.append((float(t["mean"]), float(t["se"]), f"experiments/results/{folder}/"
                        f"jobs/{p.name} (test-set mean)"))  # fmt: skip
    return [max(out, key=lambda c: c[0])] if out else []


def sequential_best(task: str) -> list[tuple[float, float, str]]:
    """Every row of the committed sequential study with a policy: its judged mean (the test
    set on the nominal tasks, the held-out draws on the family)."""
    path = RESULTS / "sequential" / "sequential.json"
    if not path.is_file():
        return []
    doc = json.loads(path.read_text())
    out = []
    for name, row in doc["results"].get(task, {}).items():
        if "policy" in row:
            src = f"experiments/results/sequential/sequential.json: {task} {name}"
            out.append((float(np.mean(row["returns"])), _se(row["returns"]), src))
    return out


def json_best(name: str, keys: tuple[str, ...]) -> list[tuple[float, float, str]]:
    """Verdicts of a committed result file: ``doc[key]["test"]`` for each key."""
    path = RESULTS / name
    if not path.is_file():
        return []
    doc = json.loads(path.read_text())
    out = []
    for k in keys:
        t = (doc.get(k) or {}).get("test") if k else doc.get("test")
        if t:
            out.append((float(t["mean"]), float(t["se"]),
                        f"experiments/results/{name}: {k or 'gains'}"))  # fmt: skip
    return out


def v0_recheck() -> list[tuple[float, float, str]]:
    """The best policies of the deterministic task's re-check: one episode each (SE 0)."""
    path = RESULTS / "v0_recheck.json"
    if not path.is_file():
        return []
    doc = json.loads(path.read_text())
    return [(float(doc[k]["return"]), 0.0, f"experiments/results/v0_recheck.json: {k}")
            for k in ("best_constants", "best_schedule", "best_switch_rule")]  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=OUT, help=f"output file (default {OUT})")
    md = RESULTS / "normalized_score_refs.md"
    p.add_argument("--md", type=Path, default=md, help=f"the table for the docs (default {md})")
    args = p.parse_args()
    tasks = {}
    for task, env, folder in (("TT3000DigitalILC-v0", {"env_id": "TT3000DigitalILC-v0"},
                               "ladder_digital"), ("TT3000ILC-v0", {}, "ladder_v0")):  # fmt: skip
        g = centre_gains(env)
        short = "digital" if task == "TT3000DigitalILC-v0" else "v0"
        cands = [*ladder_best(folder), *sequential_best(short),
                 *(json_best("best_constants.json", ("",)) if short == "digital" else
                   v0_recheck())]  # fmt: skip
        best, best_se, source = max(cands, key=lambda c: c[0])  # a tie keeps the earlier
        centre = judge(g, env)
        tasks[task] = {
            "centre": centre["mean"],
            "centre_se": centre["se"],
            "centre_source": f"the centre gains {g.tolist()}",
            "best": best,
            "best_se": best_se,
            "best_source": source,
            "scored_as": f"the mean return over the task's test set ({centre['n']} "
            f"episode{'s' * (centre['n'] > 1)}, agents.tuners.evaluate.judge: ilc-gym "
            "ladder, compare, sequential)",
        }
    h = json.loads((RESULTS / "headroom_digital" / "headroom.json").read_text())
    fam = {"env_id": "TT3000DigitalILC-v0", "robot_family": "heldout"}
    g = centre_gains({**fam, "heldout_index": 0})  # one gain space for every draw
    centre = []
    for ev in h["evals"]:
        kw = {**fam, "heldout_index": ev["heldout_index"]}
        seeds = ev["eval_seeds"]
        centre += _episodes(kw, np.tile(g, (len(seeds), 1)), seeds).returns.tolist()
    oracle = [r for ev in h["evals"] for r in ev["returns"]["oracle"]]
    n = len(h["evals"])
    fam_best = max([(float(np.mean(oracle)), _se(oracle), "experiments/results/"
                     "headroom_digital/headroom.json: the per-draw oracles' mean return"),
                    *sequential_best("family")], key=lambda c: c[0])  # fmt: skip
    tasks["TT3000DigitalILC-v0/robot_family"] = {
        "centre": float(np.mean(centre)),
        "centre_se": _se(centre),
        "centre_source": f"mean over {n} held-out draws x their 3 evaluation seeds of the "
        f"centre gains {g.tolist()}",
        "best": fam_best[0],
        "best_se": fam_best[1],
        "best_source": fam_best[2],
        "scored_as": "mean over held-out draws 0-15 and eval seeds 9000-9002 (ilc-gym headroom)",
    }
    doc = {
        "version": 3,
        "definition": "score = (return - centre) / (best - centre): 0 for the centre of the "
        "action box (action 0), 1 for the best known policy of the task, both their mean "
        "returns on the task's test set",
        "made_by": "experiments/normalized_score_refs.py",
        "tasks": tasks,
    }
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    if args.md is not None:
        args.md.write_text(render_md(doc))
    print(json.dumps(doc, indent=1))


def render_md(doc: dict) -> str:
    """The references as the docs show them (``experiments/results/normalized_score_refs.md``)."""
    lines = [f"Normalized score, version {doc['version']}: {doc['definition']}.", "",
             "| task | 0: centre of the box | 1: best known | best known policy | scored as |",
             "|---|---|---|---|---|"]  # fmt: skip
    for task, t in doc["tasks"].items():
        lines.append(f"| `{task}` | {t['centre']:.3f} ± {t['centre_se']:.3f} | {t['best']:.3f} "
                     f"± {t['best_se']:.3f} | {t['best_source']} | {t['scored_as']} |")  # fmt: skip
    lines += ["", "Returns: mean ± standard error. A score below 0 does worse than the "
              "centre of the box (not tuning at all); above 1, better than the best known "
              "policy. One return unit is 1/(best - centre) in score: a small range on the "
              "digital task, so compare scores as paired differences of returns."]  # fmt: skip
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
