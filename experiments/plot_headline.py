"""The README's headline figure: the test-set return of each method's answers against budget.

Reads the committed budget ladders (``ladder_digital/ladder.json`` for
``TT3000DigitalILC-v0``, ``ladder_v0/ladder.json`` for ``TT3000ILC-v0``) and plots, for
each method, the IQM over seeds of its runs' test-set mean returns at each budget of the
ladder (each run's final answer judged on the task's test set), with its 95 % stratified
bootstrap interval, and the ladder's target (the best known test-set mean minus its
margin). Methods whose runs have no test-set verdict (RL rows whose policies are not
kept) are left out. It runs nothing; the numbers are those of the committed study.

    python experiments/plot_headline.py --out experiments/results/best_so_far.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

RESULTS = Path(__file__).resolve().parent / "results"
PANELS = (
    ("TT3000DigitalILC-v0 (the benchmark)", RESULTS / "ladder_digital" / "ladder.json"),
    ("TT3000ILC-v0 (the paper's idealized task)", RESULTS / "ladder_v0" / "ladder.json"),
)
#: A readable subset of the ladder's methods: the paper's heuristic, the searchers and the
#: best RL variant of each algorithm (every method is in each ladder's own ladder.png).
METHODS = (
    "heuristic",
    "grid",
    "optuna-tpe",
    "optuna-cmaes",
    "optuna-gp",
    "ppo",
    "sac-inc",
    "td3-inc",
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=RESULTS / "best_so_far.png", help="PNG path")
    args = p.parse_args(argv)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.0), sharey=True)
    colors = plt.cm.tab10.colors
    for ax, (title, path) in zip(axes, PANELS, strict=True):
        summary = json.loads(path.read_text())["summary"]
        for color, m in zip(colors, METHODS, strict=False):
            per = summary["per_budget"].get(m) or {}
            if not per:  # not judged on the test set
                continue
            b = sorted(int(k) for k in per)
            q = [per[str(k)]["IQM"] for k in b]
            ax.semilogx(b, [x[0] for x in q], "o-", ms=3.5, lw=1.3, color=color, label=m)
            ax.fill_between(b, [x[1] for x in q], [x[2] for x in q], color=color, alpha=0.12)
        ax.axhline(summary["target"], color="k", ls="--", lw=0.8, label="target")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("trial budget of the run")
        ax.set_ylim(-160, -5)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("test-set mean return of the answer\n(IQM over seeds, 95 % CI)")
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="center right", fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
