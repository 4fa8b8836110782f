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

**Re-checked, not trusted.** Every record is checked as :func:`agents.load_runs` checks
it (:func:`agents.study.archive.check_run`): a record off the schema (a budget below 1,
a field of another type, ...) refuses its folder with one line; a run holding a NaN or
an infinity is dropped, and the notes name it. A folder's job files are checked ones
(``ilc-gym-job/1``; one of the older layout without a checksum is refused). Because a
checksum without a key cannot stop a forger, every run's final answer (its gains or
its gain policy) is judged again on the task's test set
(:func:`agents.tuners.evaluate.judge`; a few seconds per distinct answer on the digital
task, answers shared by several runs are judged once) and the table uses that verdict:
a run whose recorded verdict differs is marked (``†`` in its cell, ``"differs"`` in
leaderboard.json) and named in the notes, so a table cannot be faked by editing numbers.
The committed archive ships with this checkout (its verdicts are replayed by the
project's tests) and is not re-refereed unless ``--recheck-archive``; ``--no-recheck``
trusts the recorded verdicts of the folders given too, and the outputs say so.
An RL run's answer (its trained policy's schedule) is not in its record, so its verdict
cannot be re-checked: it is kept, marked ``‡`` and counted in the notes. Re-refereeing
checks the answer's score, not how it was found: a forged budget, seed or
trial count cannot be detected without rerunning the tuner. Text from the folders
(method and folder names) is escaped in leaderboard.md (Markdown and the HTML it
renders to) and in the plot's legend. Nothing is written through a link
(:mod:`ilc_gym.common.folder`): an ``--out`` holding one is refused.

A method that appears in more than one folder of the same task is labelled with its
folder name as well. A run that simulated trials outside its budget
(``unrefereed_trials`` > 0: an env or a simulator of the tuner's own) is dropped, and
the notes name it (method, budget, seed); a run the referee stopped for asking more
than was left stays (it is charged its whole budget) and the notes mark it.
"""

from __future__ import annotations

import argparse
import html
import json
import math
import sys
import time
from collections import defaultdict
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from agents.study import scores, stats
from agents.study.archive import OPTIONAL_DEFAULTS, RUN_SCHEMA_VERSION, NonFinite, check_run
from agents.study.jobstore import atomic_write_text, read_job_file
from agents.study.options import check_int_option
from ilc_gym.common.cli import Parser, UsageError, guarded
from ilc_gym.common.folder import check_no_links, read_text_nofollow, safe_mkdir, save_figure
from ilc_gym.common.validate import TARGETS_MAX

__all__ = [
    "ARCHIVE",
    "DIFFERS",
    "UNCHECKED",
    "collect",
    "ecdf",
    "main",
    "md_escape",
    "recheck",
    "table",
]

#: the mark of a table cell holding a run whose recorded verdict the re-check refuted
DIFFERS = "†"
#: the mark of a table cell holding a run whose verdict could not be re-checked (RL)
UNCHECKED = "‡"
#: relative tolerance of the re-check (the referee gives the same bits, so this is slack)
RECHECK_RTOL = 1e-9

#: the committed baseline ladders (in a source checkout; absent from an installed wheel)
ARCHIVE = tuple(
    Path(__file__).resolve().parents[2] / "experiments" / "results" / name
    for name in ("ladder_digital", "ladder_v0")
)


def md_escape(text: object) -> str:
    """``text`` safe in a Markdown table cell and in the HTML it renders to: HTML's
    special characters as entities, Markdown's link, code, emphasis and table characters
    backslash-escaped, line breaks as spaces."""
    t = " ".join(str(text).splitlines())
    t = html.escape(t.replace("\\", "\\\\"), quote=True)
    for ch in "|`*[]":
        t = t.replace(ch, "\\" + ch)
    return t


def _read_json(path: Path) -> Any:
    """The JSON of ``path`` (read through no link), or UsageError naming it."""
    try:
        return json.loads(read_text_nofollow(path, "RUNS"))
    except UsageError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise UsageError("RUNS", f"{path} cannot be read as JSON ({exc})") from None


def _checked(where: str, record: Any, notes: list[str]) -> dict[str, Any] | None:
    """``record`` checked as :func:`agents.load_runs` does; None (and a note) for a run
    holding a NaN or an infinity; UsageError naming ``where`` for one off the schema."""
    try:
        return check_run(record)
    except NonFinite as exc:
        notes.append(f"{where} dropped: {exc}")
        return None
    except ValueError as exc:
        raise UsageError("RUNS", f"{where}: {exc}") from None


def _records(folder: Path, notes: list[str]) -> list[dict[str, Any]]:
    """The checked runs of ``folder``: its ``ladder.json`` records, else its job files."""
    if (folder / "ladder.json").is_file():
        doc = _read_json(folder / "ladder.json")
        recs = doc.get("records") if isinstance(doc, dict) else None
        if not isinstance(recs, list):
            raise UsageError("RUNS", f"{folder}/ladder.json holds no list of records (not what "
                             "ilc-gym ladder writes)")  # fmt: skip
        if not recs:
            notes.append(f"{folder}: its ladder.json holds no runs")
        out = [_checked(f"{folder}/ladder.json record {i}", r, notes) for i, r in enumerate(recs)]
        return [r for r in out if r is not None]
    jobs = sorted((folder / "jobs").glob("*.json"))
    if not jobs:
        raise UsageError("RUNS", f"{folder} holds no ladder.json and no jobs/*.json")
    records = []
    for path in jobs:  # checked job files (an older one without a checksum is refused)
        try:
            record, _ = read_job_file(path)
        except ValueError as exc:
            raise UsageError("RUNS", str(exc)) from None
        if (r := _checked(str(path), record, notes)) is not None:
            records.append(r)
    return records


def _differs(recorded: dict[str, Any], fresh: dict[str, Any]) -> bool:
    """True if the recorded verdict is not the referee's (a count or a value differs)."""
    if recorded.get("n") != fresh["n"] or recorded.get("diverged") != fresh["diverged"]:
        return True
    pairs = [(recorded[k], fresh[k]) for k in ("mean", "se", "iqm")]
    pairs += list(zip(recorded["returns"], fresh["returns"], strict=True))
    return not all(math.isclose(a, b, rel_tol=RECHECK_RTOL, abs_tol=1e-12) for a, b in pairs)


def recheck(
    folder: Path, recs: list[dict[str, Any]], env_kwargs: dict[str, Any], notes: list[str]
) -> list[dict[str, Any]]:
    """``recs`` (each with a test-set verdict), each one's final answer judged again on
    the test set (:func:`agents.tuners.evaluate.judge`): the record keeps the fresh
    verdict, and one whose recorded verdict differs gets ``"differs": True`` and a note.
    A run whose answer cannot be judged (a policy the referee refuses) is dropped, and
    the notes say why."""
    from agents.study.ladder import record_answer
    from agents.tuners.evaluate import judge
    from agents.tuners.methods import RL_METHODS

    if recs:
        print(f"leaderboard: re-refereeing the {len(recs)} answers of {folder} on the test "
              "set (each distinct answer once) ...", file=sys.stderr, flush=True)  # fmt: skip
    out = []
    for r in recs:
        where = f"{folder}: {r['method']} at budget {r['budget']}, seed {r['seed']}"
        if r["method"].removesuffix("-inc") in RL_METHODS:  # its answer is not in the record
            out.append({**r, "differs": False, "unchecked": True})
            continue
        try:
            fresh = judge(record_answer(r), env_kwargs)
        except (ValueError, TypeError, KeyError) as exc:
            notes.append(f"{where} dropped: its answer cannot be re-refereed ({exc})")
            continue
        differs = _differs(r["test"], fresh)
        if differs:
            notes.append(f"{where}: its recorded test-set mean {r['test']['mean']:.6g} is not the "
                         f"referee's {fresh['mean']:.6g}; the table uses the referee's, the "
                         f"cell is marked {DIFFERS}")  # fmt: skip
        out.append({**r, "test": fresh, "differs": differs})
    n_rl = sum(bool(r.get("unchecked")) for r in out)
    if n_rl:
        notes.append(f"{folder}: {n_rl} RL runs' verdicts could not be re-checked (their "
                     "answer, a trained policy's schedule, is not in the record; cells marked "
                     f"{UNCHECKED})")  # fmt: skip
    return out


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


def collect(
    folders: list[Path], *, trusted: Collection[Path] = (), check: bool = True
) -> tuple[list[dict[str, Any]], list[str]]:
    """The runs of ``folders`` with their task, label and normalized scores; the notes
    on folders skipped, on runs dropped (``unrefereed_trials`` > 0, a NaN or an infinity,
    an answer the referee refuses), on runs the referee stopped and on verdicts the
    re-check refuted. Each run's answer is re-refereed (:func:`recheck`) unless ``check``
    is False or its folder is in ``trusted``; each run says whether it was
    (``"rechecked"``) and whether its record differed (``"differs"``)."""
    runs, notes, seen = [], [], defaultdict(set)
    loaded = []
    for folder in folders:
        check_no_links(folder, "RUNS")  # a run is never read from elsewhere, through a link
        cmd = folder / "command.json"
        if not cmd.is_file():
            raise UsageError("RUNS", f"{folder} is not a ladder folder (no command.json)")
        config = _read_json(cmd)
        if not isinstance(config, dict) or config.get("command") != "ladder":
            what = config.get("command") if isinstance(config, dict) else None
            raise UsageError("RUNS", f"{folder} holds an ilc-gym {what} run, not a ladder")
        env_kwargs = config.get("env_kwargs")
        task = scores.task_key(env_kwargs) if isinstance(env_kwargs, dict) else None
        if task is None:
            notes.append(f"{folder}: its env kwargs {env_kwargs} have no "
                         "normalized-score references; skipped")  # fmt: skip
            continue
        recs = _refereed(folder, _records(folder, notes), notes)
        rechecked = check and folder not in trusted
        if rechecked:
            recs = recheck(folder, recs, env_kwargs, notes)
        recs = [{**r, "rechecked": rechecked} for r in recs]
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
                "rechecked": r["rechecked"] and not r.get("unchecked", False),
                "differs": bool(r.get("differs", False)),
                "unchecked": r["rechecked"] and bool(r.get("unchecked", False)),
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
                bad = sum(r["differs"] for r in rt if r["method"] == m and r["budget"] == b)
                if bad:  # runs whose recorded verdict the re-check refuted
                    out[task][m][str(b)]["differs"] = bad
                gone = sum(r["unchecked"] for r in rt if r["method"] == m and r["budget"] == b)
                if gone:  # runs whose verdict could not be re-checked (RL)
                    out[task][m][str(b)]["unchecked"] = gone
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


def _markdown(tab: dict[str, Any], notes: list[str], checked: str) -> str:
    lines = [f"Normalized score (version {scores.SCORES_VERSION}, agents/study/scores.json: 0 "
             "the centre of the action box, 1 the best known policy) of each run's final "
             "answer, judged on the task's test set: IQM over seeds [95 % stratified "
             "bootstrap interval] (seeds). Below 0: worse than the centre of the box (not "
             "tuning at all); above 1: better than the best known policy.", "",
             checked]  # fmt: skip
    for task, per in tab.items():
        budgets = sorted({int(b) for m in per.values() for b in m})
        lines += ["", f"## {task}", "", "| method | " + " | ".join(map(str, budgets)) + " |",
                  "|---|" + "---|" * len(budgets)]  # fmt: skip
        for m, cells in per.items():
            row = []
            for b in budgets:
                c = cells.get(str(b))
                q = c and c["IQM"]
                mark = f" {DIFFERS}" if c and c.get("differs") else ""
                mark += f" {UNCHECKED}" if c and c.get("unchecked") else ""
                row.append("-" if c is None else
                           f"{q[0]:.2f} [{q[1]:.2f}, {q[2]:.2f}] ({c['n']}){mark}")  # fmt: skip
            lines.append(f"| {md_escape(m)} | " + " | ".join(row) + " |")
    lines += [""] + [f"Note: {md_escape(n)}" for n in notes]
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
            if t == task:  # a "$" would start mathtext in the legend
                ax.step(grid, y, where="post", lw=1.3, label=m.replace("$", r"\$"))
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
    save_figure(fig, path, "--out", dpi=110)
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
    p.add_argument("--no-recheck", action="store_true",
                   help="UNSAFE for folders from others: trust the recorded test-set verdicts "
                   "instead of re-refereeing every answer (the outputs say so)")  # fmt: skip
    p.add_argument("--recheck-archive", action="store_true",
                   help="re-referee the committed archive's answers too (minutes: hundreds "
                   "of answers on 128 test seeds each)")  # fmt: skip
    args = p.parse_args(argv)
    check_int_option(args.targets, "--targets", 2, TARGETS_MAX,
                     why="a score resolution finer than 1e-3 tells no runs apart")  # fmt: skip
    if args.out.exists() and not args.out.is_dir():
        raise UsageError("--out", f"{args.out} exists and is not a folder; choose another --out")
    if args.no_recheck and args.recheck_archive:
        raise UsageError("--recheck-archive", "contradicts --no-recheck; give one of them")
    if args.recheck_archive and args.no_archive:
        raise UsageError("--recheck-archive", "has no effect with --no-archive")
    check_no_links(args.out, "--out")  # before anything is written: nothing goes out
    folders = list(args.runs) + ([] if args.no_archive else [a for a in ARCHIVE if a.is_dir()])
    if not folders:
        raise UsageError("RUNS", "give ladder folders (no committed archive here)")
    missing = [f for f in args.runs if not f.is_dir()]
    if missing:
        raise UsageError("RUNS", f"{missing[0]} is not a folder")
    archive = set() if args.recheck_archive else {a.resolve() for a in ARCHIVE}
    t0 = time.perf_counter()
    runs, notes = collect(list(dict.fromkeys(f.resolve() for f in folders)),
                          trusted=archive, check=not args.no_recheck)  # fmt: skip
    took = time.perf_counter() - t0
    if not runs:
        why = "; ".join(notes[:3]) if notes else "none has a task with normalized-score references"
        raise UsageError("RUNS", f"no run to rank: {why}")
    n_checked = sum(r["rechecked"] for r in runs)
    n_differ = sum(r["differs"] for r in runs)
    if args.no_recheck:
        checked = ("**Not re-checked** (--no-recheck): the recorded test-set verdicts are "
                   "used as they are; a folder from someone else may be edited.")  # fmt: skip
    else:
        rest = ("" if args.no_archive else " The committed archive's re-checked too."
                if args.recheck_archive else " The committed archive's taken as committed "
                "(--recheck-archive to re-check it).")  # fmt: skip
        n_rl = sum(r["unchecked"] for r in runs)
        rl = f"; {n_rl} RL runs could not be (marked {UNCHECKED})" if n_rl else ""
        checked = (f"Re-checked: {n_checked} of {len(runs)} runs' answers judged again on the "
                   f"test set by this command; {n_differ} recorded verdicts differed (marked "
                   f"{DIFFERS}){rl}.{rest}")  # fmt: skip
    tab = table(runs)
    targets = np.linspace(0.0, 1.0, args.targets)
    top = max(r["budget"] for r in runs)
    low = min(r["budget"] for r in runs)
    grid = np.unique(np.geomspace(low, top, 300).astype(int))
    curves = ecdf(runs, targets, grid)
    out = safe_mkdir(args.out, "--out")
    text = _markdown(tab, notes, checked)
    atomic_write_text(out / "leaderboard.md", text, "--out", root=out)
    atomic_write_text(out / "leaderboard.json", json.dumps({
        "scores_version": scores.SCORES_VERSION, "run_schema_version": RUN_SCHEMA_VERSION,
        "folders": [str(f) for f in folders],
        "rechecked": {"runs": n_checked, "of": len(runs), "differs": n_differ,
                      "seconds": round(took, 1), "skipped": bool(args.no_recheck)},
        "differs": [{k: r[k] for k in ("task", "method", "budget", "seed")}
                    for r in runs if r["differs"]],
        "unchecked": [{k: r[k] for k in ("task", "method", "budget", "seed")}
                      for r in runs if r["unchecked"]],
        "table": tab, "targets": targets.tolist(), "notes": notes,
        "ecdf": {f"{t} | {m}": {"trials": grid.tolist(), "fraction": y.tolist()}
                 for (t, m), y in curves.items()},
    }, indent=1), "--out", root=out)  # fmt: skip
    _plot(curves, grid, args.targets, out / "leaderboard_ecdf.png")
    print(text)
    print(f"wrote {args.out}/ (leaderboard.md, leaderboard.json, leaderboard_ecdf.png)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
