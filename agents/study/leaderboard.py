"""``ilc-gym leaderboard``: your ladder runs against the committed baselines, normalized.

Reads ladder folders (``ilc-gym ladder --out DIR``: ``ladder.json``, else the finished
``jobs/*.json`` of a partial one; one run's fields are described in docs/archive.md)
and, unless ``--no-archive``, the committed baseline ladders
(experiments/results/ladder_digital and ladder_v0 of a source checkout), without
rerunning anything. Every run is put on the normalized score of its task (version of
agents/study/scores.json: 0 the centre of the action box, 1 the best known policy); a
folder whose task has no references (other env kwargs) is skipped, and said so.

Writes to --out:

- leaderboard.md / leaderboard.json: per task, method and budget the normalized score
  of each run's final answer as the referee judged it on the task's test set (the
  record's ``test`` mean), IQM with its 95 % stratified bootstrap interval over seeds,
  and the number of seeds. A run without a test-set verdict is left out, and the notes
  say so;
- leaderboard_ecdf.png: COCO-style runtime distributions on test-set values, per task:
  for targets evenly spaced in score from 0 to 1 (--targets), the fraction of (seed,
  target) pairs whose run at some budget up to x scored at least the target on the test
  set, against the trial budget x (log axis), up to each method's largest budget.

A method that appears in more than one folder of the same task is labelled with its
folder name as well. A run that simulated trials outside its budget
(``unrefereed_trials`` > 0: an env or a simulator of the tuner's own) is dropped, and
the notes name it (method, budget, seed); a run the referee stopped for asking more
than was left stays (it is charged its whole budget) and the notes mark it.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from agents.study import scores, stats
from agents.study.archive import OPTIONAL_DEFAULTS, RUN_SCHEMA_VERSION, check_run
from agents.study.jobstore import atomic_write_text, read_job_file, write_json_atomic
from ilc_gym.common.cli import Parser, UsageError, guarded

__all__ = ["ARCHIVE", "collect", "ecdf", "main", "table"]

#: the committed baseline ladders (in a source checkout; absent from an installed wheel)
ARCHIVE = tuple(
    Path(__file__).resolve().parents[2] / "experiments" / "results" / name
    for name in ("ladder_digital", "ladder_v0")
)


def _records(folder: Path) -> list[dict[str, Any]]:
    if (folder / "ladder.json").is_file():
        return json.loads((folder / "ladder.json").read_text())["records"]
    jobs = sorted((folder / "jobs").glob("*.json"))
    if not jobs:
        raise UsageError("RUNS", f"{folder} holds no ladder.json and no jobs/*.json")
    records = []
    for path in jobs:  # bare (the committed baselines) or checked job files
        try:
            record, _ = read_job_file(path)
        except ValueError as exc:
            raise UsageError("RUNS", str(exc)) from None
        try:
            records.append(check_run(record))
        except ValueError as exc:
            raise UsageError("RUNS", f"{path}: {exc}") from None
    return records


def _refereed(folder: Path, recs: list[dict[str, Any]], notes: list[str]) -> list[dict[str, Any]]:
    """``recs`` without the runs that simulated trials outside their budget, each dropped
    run and each stopped one named in ``notes``."""
    kept = []
    for r in recs:
        where = f"{r['method']} at budget {r['budget']}, seed {r['seed']}"
        outside = r.get("unrefereed_trials", OPTIONAL_DEFAULTS["unrefereed_trials"])
        if outside > 0:
            notes.append(f"{folder}: {where} dropped: it simulated {outside} trials outside "
                         "its budget (unrefereed_trials)")  # fmt: skip
            continue
        v = r.get("test")
        if not v or "mean" not in v:
            why = (v or {}).get("unavailable", "it has no test-set verdict (rerun its ladder "
                                               "with this version to judge it)")  # fmt: skip
            notes.append(f"{folder}: {where} left out: not judged on the test set ({why})")
            continue
        if r.get("stopped", OPTIONAL_DEFAULTS["stopped"]):
            notes.append(f"{folder}: {where} was stopped for asking more than its budget "
                         "and is charged the whole budget")  # fmt: skip
        kept.append(r)
    return kept


def collect(folders: list[Path]) -> tuple[list[dict[str, Any]], list[str]]:
    """The runs of ``folders`` with their task, label and normalized scores; the notes
    on folders skipped, on runs dropped (``unrefereed_trials`` > 0) and on runs the
    referee stopped."""
    runs, notes, seen = [], [], defaultdict(set)
    loaded = []
    for folder in folders:
        cmd = folder / "command.json"
        if not cmd.is_file():
            raise UsageError("RUNS", f"{folder} is not a ladder folder (no command.json)")
        config = json.loads(cmd.read_text())
        if config.get("command") != "ladder":
            raise UsageError("RUNS", f"{folder} holds an ilc-gym {config.get('command')} run")
        task = scores.task_key(config.get("env_kwargs"))
        if task is None:
            notes.append(f"{folder}: its env kwargs {config.get('env_kwargs')} have no "
                         "normalized-score references; skipped")  # fmt: skip
            continue
        recs = _refereed(folder, _records(folder), notes)
        loaded.append((folder, task, recs))
        for r in recs:
            seen[(task, r["method"])].add(folder)
    for folder, task, recs in loaded:
        for r in recs:
            m = r["method"]
            label = m if len(seen[(task, m)]) == 1 else f"{m} ({folder.name})"
            ret = float(r["test"]["mean"])
            runs.append({
                "task": task, "method": label, "budget": int(r["budget"]),
                "seed": int(r["seed"]), "return": ret,
                "score": scores.normalized_score(task, ret),
            })  # fmt: skip
    return runs, notes


def table(runs: list[dict[str, Any]], *, reps: int = 2000) -> dict[str, Any]:
    """``{task: {method: {budget: {"n", "IQM": (point, lo, hi)}}}}`` of the scores."""
    out: dict[str, Any] = {}
    for task in sorted({r["task"] for r in runs}):
        rt = [r for r in runs if r["task"] == task]
        out[task] = {}
        for m in dict.fromkeys(r["method"] for r in rt):
            out[task][m] = {}
            for b in sorted({r["budget"] for r in rt if r["method"] == m}):
                s = np.array([r["score"] for r in rt if r["method"] == m and r["budget"] == b])
                ci = stats.stratified_bootstrap_ci(s, stats.iqm, reps=reps)
                out[task][m][str(b)] = {"n": len(s), "IQM": [float(x) for x in ci]}
    return out


def ecdf(
    runs: list[dict[str, Any]], targets: np.ndarray, grid: np.ndarray
) -> dict[tuple[str, str], np.ndarray]:
    """(task, method) -> fraction of (seed, target) pairs reached by each trial count of
    ``grid``, on test-set values (fixed budget, as COCO reads runtime on the noiseless
    value): a seed reaches a target at the smallest budget whose run's answer scores at
    least the target on the test set. NaN past the method's largest budget (nothing is
    known there), so a 400-trial run is not drawn out to 20,000."""
    out = {}
    for task, m in dict.fromkeys((r["task"], r["method"]) for r in runs):
        rm = [r for r in runs if r["task"] == task and r["method"] == m]
        top = max(r["budget"] for r in rm)
        seeds = sorted({r["seed"] for r in rm if r["budget"] == top})
        hits = np.zeros(grid.shape)
        for sd in seeds:
            best = np.full(grid.shape, -np.inf)
            for r in (r for r in rm if r["seed"] == sd):
                at = grid >= r["budget"]
                best[at] = np.maximum(best[at], r["score"])
            hits += (best[None, :] >= targets[:, None]).sum(axis=0)
        y = hits / (len(seeds) * len(targets))
        y[grid > top] = np.nan
        out[(task, m)] = y
    return out


def _markdown(tab: dict[str, Any], notes: list[str]) -> str:
    lines = [f"Normalized score (version {scores.SCORES_VERSION}, agents/study/scores.json: 0 "
             "the centre of the action box, 1 the best known policy) of each run's final "
             "answer, judged on the task's test set: IQM over seeds [95 % stratified "
             "bootstrap interval] (seeds). Below 0: worse than the centre of the box (not "
             "tuning at all); above 1: better than the best known policy."]  # fmt: skip
    for task, per in tab.items():
        budgets = sorted({int(b) for m in per.values() for b in m})
        lines += ["", f"## {task}", "", "| method | " + " | ".join(map(str, budgets)) + " |",
                  "|---|" + "---|" * len(budgets)]  # fmt: skip
        for m, cells in per.items():
            row = []
            for b in budgets:
                c = cells.get(str(b))
                q = c and c["IQM"]
                row.append("-" if c is None else f"{q[0]:.2f} [{q[1]:.2f}, {q[2]:.2f}] ({c['n']})")
            lines.append(f"| {m} | " + " | ".join(row) + " |")
    lines += [""] + [f"Note: {n}" for n in notes]
    return "\n".join(lines).rstrip() + "\n"


def _plot(curves: dict, grid: np.ndarray, n_targets: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({t for t, _ in curves})
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.5 * len(tasks), 4.4), squeeze=False)
    colors = list(plt.cm.tab20.colors[::2]) + list(plt.cm.tab20.colors[1::2])  # 20 distinct
    for ax, task in zip(axes[0], tasks, strict=True):
        ax.set_prop_cycle(color=colors)
        for (t, m), y in curves.items():
            if t == task:
                ax.step(grid, y, where="post", lw=1.3, label=m)
        ax.set_xscale("log")
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("trial budget (log)")
        ax.set_ylabel(f"fraction of (seed, target) pairs reached\n({n_targets} targets in "
                      "score 0..1, test-set values)")  # fmt: skip
        ax.set_title(task, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    for ax in axes[0][1:]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="center right", fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0, 0.8, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym leaderboard`` (one error path: :mod:`ilc_gym.common.cli`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return guarded("ilc-gym leaderboard", _main, argv)


def _main(argv: list[str]) -> int:
    p = Parser(prog="ilc-gym leaderboard", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("runs", nargs="*", type=Path, metavar="RUNS",
                   help="ladder folders (ilc-gym ladder --out DIR)")  # fmt: skip
    p.add_argument("--no-archive", action="store_true", help="leave out the committed ladders")
    p.add_argument("--targets", type=int, default=11,
                   help="ECDF targets, evenly spaced in score 0..1 (default 11)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/leaderboard"))
    args = p.parse_args(argv)
    if args.targets < 2:
        raise UsageError("--targets", f"must be >= 2, got {args.targets}")
    folders = list(args.runs) + ([] if args.no_archive else [a for a in ARCHIVE if a.is_dir()])
    if not folders:
        raise UsageError("RUNS", "give ladder folders (no committed archive here)")
    runs, notes = collect(list(dict.fromkeys(f.resolve() for f in folders)))
    if not runs:
        raise UsageError("RUNS", "no run has a task with normalized-score references")
    tab = table(runs)
    targets = np.linspace(0.0, 1.0, args.targets)
    top = max(r["budget"] for r in runs)
    low = min(r["budget"] for r in runs)
    grid = np.unique(np.geomspace(low, top, 300).astype(int))
    curves = ecdf(runs, targets, grid)
    args.out.mkdir(parents=True, exist_ok=True)
    text = _markdown(tab, notes)
    atomic_write_text(args.out / "leaderboard.md", text)
    write_json_atomic(args.out / "leaderboard.json", {
        "scores_version": scores.SCORES_VERSION, "run_schema_version": RUN_SCHEMA_VERSION,
        "folders": [str(f) for f in folders],
        "table": tab, "targets": targets.tolist(), "notes": notes,
        "ecdf": {f"{t} | {m}": {"trials": grid.tolist(), "fraction": y.tolist()}
                 for (t, m), y in curves.items()},
    })  # fmt: skip
    _plot(curves, grid, args.targets, args.out / "leaderboard_ecdf.png")
    print(text)
    print(f"wrote {args.out}/ (leaderboard.md, leaderboard.json, leaderboard_ecdf.png)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
