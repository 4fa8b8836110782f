"""The README's headline figure: best return so far against ILC trials, on both tasks.

Reads the committed budget ladders (``ladder_digital/ladder.json`` for
``TT3000DigitalILC-v0``, ``ladder_v0/ladder.json`` for ``TT3000ILC-v0``) and plots,
for each method, the IQM over seeds of the best return found so far in its
largest-budget runs (lines) and of the final return of its runs at each budget of the
ladder (dots), with the ladder's target (best known return minus its margin).
It runs nothing; the numbers are those of the committed study.

    python experiments/plot_headline.py --out experiments/results/best_so_far.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.stats import trim_mean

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


def best_so_far(records: list[dict], method: str, grid: np.ndarray) -> np.ndarray | None:
    """IQM over seeds of the best-so-far return on ``grid``, from the method's largest runs.

    A run's ``curve`` lists (trials spent, best return so far) at each improvement; the
    IQM is the 25 %-trimmed mean (rliable's definition). Points past the method's
    largest budget, or before every seed has a result, are NaN.
    """
    runs = [r for r in records if r["method"] == method]
    if not runs:
        return None
    top = max(r["budget"] for r in runs)
    curves = []
    for r in (r for r in runs if r["budget"] == top):
        y = np.full(grid.shape, np.nan)
        for trials, score in r["curve"]:
            y[grid >= trials] = score
        y[grid > top] = np.nan
        curves.append(y)
    c = np.stack(curves)
    out = np.full(grid.shape, np.nan)
    ok = np.all(np.isfinite(c), axis=0)
    out[ok] = trim_mean(c[:, ok], 0.25, axis=0)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=RESULTS / "best_so_far.png", help="PNG path")
    args = p.parse_args(argv)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    colors = plt.cm.tab10.colors
    for ax, (title, path) in zip(axes, PANELS, strict=True):
        ladder = json.loads(path.read_text())
        summary, records = ladder["summary"], ladder["records"]
        grid = np.unique(np.geomspace(1, summary["budgets"][-1], 300).astype(int))
        for color, m in zip(colors, METHODS, strict=False):
            y = best_so_far(records, m, grid)
            if y is None:
                continue
            ax.semilogx(grid, y, lw=1.4, color=color, label=m)
            per = summary["per_budget"][m]  # final return of the runs at each budget
            b = sorted(int(k) for k in per)
            ax.plot(b, [per[str(k)]["IQM"][0] for k in b], "o", ms=3.5, color=color)
        ax.axhline(summary["target"], color="k", ls="--", lw=0.8, label="target")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("ILC trials spent")
        ax.set_ylim(-160, -5)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("best episode return so far\n(IQM over seeds)")
    axes[1].legend(fontsize=7, ncol=2, loc="lower right")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
