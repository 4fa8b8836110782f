"""Write ``agents/study/scores.json``: the reference returns of the normalized score.

Score 0 is the centre of the action box (action 0, what an untrained Gaussian policy
plays on average), score 1 the best known policy of the task, both scored as the study
scores them: ``TT3000DigitalILC-v0`` and ``TT3000ILC-v0`` by the referee's episode
(``evaluate``, eval seed 0, as ``ladder`` and ``compare`` score), the robot family as
``headroom`` does (the mean over held-out draws 0-15 and evaluation seeds 9000-9002).
The best known return is the best of the committed results (the ladders, the refined
``TT3000ILC-v0`` optimum and the sequential study's policies, constant or not); the
centre's are computed here with the env. Run: ``python experiments/normalized_score_refs.py``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.study.headroom import _episodes
from agents.tuners.evaluate import evaluate
from agents.tuners.protocol import EnvConfig, task_constants

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
OUT = ROOT / "agents" / "study" / "scores.json"


def centre_gains(env_kwargs: dict) -> np.ndarray:
    space, _, _ = task_constants(EnvConfig.from_env_kwargs(env_kwargs))
    return space.to_gains(np.zeros(4))


def ladder_best(folder: str) -> tuple[float, str]:
    s = json.loads((RESULTS / folder / "ladder.json").read_text())["summary"]
    return float(
        s["best_known"]
    ), f"experiments/results/{folder}/ladder.json: {s['best_known_source']}"


def sequential_best(task: str, scored: str) -> list[tuple[float, str]]:
    """Candidates from the committed sequential study: on the nominal tasks the referee's
    episode (eval seed 0) of each fitted policy, on the family each row's held-out mean."""
    path = RESULTS / "sequential" / "sequential.json"
    if not path.is_file():
        return []
    doc = json.loads(path.read_text())
    rows = doc["results"].get(task, {})
    out = []
    for name, row in rows.items():
        if "policy" not in row or name == "best-constants":
            continue
        src = f"experiments/results/sequential/sequential.json: {task} {name}"
        if scored == "family":
            out.append((float(np.mean(row["returns"])), src + " (held-out mean)"))
        else:
            env = {"env_id": "TT3000DigitalILC-v0" if task == "digital" else "TT3000ILC-v0"}
            ret = evaluate(row["policy"], env, eval_seed=0)["episode_return"]
            out.append((ret, src + " (referee episode, eval seed 0)"))
    return out


def v0_refined() -> list[tuple[float, str]]:
    path = RESULTS / "v0_optimum.json"
    if not path.is_file():
        return []
    p = json.loads(path.read_text())["points"]["refined"]
    return [(float(p["episode_return"]), "experiments/results/v0_optimum.json: refined "
             f"{p['gains']}")]  # fmt: skip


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
        cands = [ladder_best(folder), *(v0_refined() if short == "v0" else []),
                 *sequential_best(short, "nominal")]  # fmt: skip
        best, source = max(cands, key=lambda c: c[0])  # a tie keeps the earlier source
        tasks[task] = {
            "centre": evaluate(g, env, eval_seed=0)["episode_return"],
            "centre_source": f"referee episode (eval seed 0) of the centre gains {g.tolist()}",
            "best": best,
            "best_source": source,
            "scored_as": "one referee episode, eval seed 0 (ilc-gym ladder, compare)",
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
    fam_best = max([(float(np.mean(oracle)), "experiments/results/headroom_digital/"
                     "headroom.json: the per-draw oracles' mean return"),
                    *sequential_best("family", "family")], key=lambda c: c[0])  # fmt: skip
    tasks["TT3000DigitalILC-v0/robot_family"] = {
        "centre": float(np.mean(centre)),
        "centre_source": f"mean over {n} held-out draws x their 3 evaluation seeds of the "
        f"centre gains {g.tolist()}",
        "best": fam_best[0],
        "best_source": fam_best[1],
        "scored_as": "mean over held-out draws 0-15 and eval seeds 9000-9002 (ilc-gym headroom)",
    }
    doc = {
        "version": 2,
        "definition": "score = (return - centre) / (best - centre): 0 for the centre of the "
        "action box (action 0), 1 for the best known policy of the task",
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
        lines.append(f"| `{task}` | {t['centre']:.3f} | {t['best']:.3f} | {t['best_source']} "
                     f"| {t['scored_as']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
