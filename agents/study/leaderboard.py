"""``ilc-gym leaderboard``: your ladder runs against the archive's baselines, normalized.

Reads ladder folders (``ilc-gym ladder --out DIR``: ``ladder.json``, else the finished
``jobs/*.json`` of a partial one; one run's fields are described in docs/archive.md)
and, unless ``--no-archive``, the archive that ships with the package (the budget
ladders and the sequential baselines; ``--archive FILE`` for another, ``ilc-gym archive
build`` makes one), without rerunning any tuner, and names the archive's version. Every
run is put on the normalized score of its task (version of agents/study/scores.json:
0 the centre of the action box, 1 the best known policy; each table states both, a
score below 0 is worse than not tuning, above 1 better than the best known policy); a
folder whose task has no references (other env kwargs) is skipped, and said so.

**Like with like.** The archive's budgets and seeds are the comparison points
(``ilc-gym ladder --like-archive`` runs exactly these): a run at another budget is shown
at the next archived budget below it, and the notes say so. ``--check DIR`` validates a
ladder folder for submission to the archive (schema, budgets and seeds, refereed, every
verdict judged again) and exits 1 listing the problems.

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
The archive ships with the package (its checksum is verified, its verdicts are replayed by
the project's tests) and is not re-refereed unless ``--recheck-archive``; ``--no-recheck``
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
import itertools
import json
import math
import sys
import time
from collections import defaultdict
from collections.abc import Collection
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from agents.study import scores, stats
from agents.study.archive import (
    OPTIONAL_DEFAULTS,
    RUN_SCHEMA_VERSION,
    NonFinite,
    check_run,
    comparison_points,
    describe_archive,
    read_archive,
)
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

#: the ladder folders of a source checkout the shipped archive holds (the leaderboard reads
#: the archive file, :func:`agents.study.archive.read_archive`, not these)
ARCHIVE = tuple(
    Path(__file__).resolve().parents[2] / "experiments" / "results" / name
    for name in ("ladder_digital", "ladder_v0")
)


def md_escape(text: object) -> str:
    """``text`` safe in a Markdown table cell and in the HTML it renders to: HTML's
    special characters as entities, Markdown's link, code, emphasis and table characters
    backslash-escaped, line breaks as spaces."""
    t = " ".join(str(text).splitlines())
    # quotes stay: in element text (all a table cell or a note is) they are harmless
    t = html.escape(t.replace("\\", "\\\\"), quote=False)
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
        if r.get("no_answer") or r["method"].removesuffix("-inc") in RL_METHODS:
            out.append({**r, "differs": False, "unchecked": True})  # no answer in the record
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
                     "answer, a trained policy, is not in the record; cells marked "
                     f"{UNCHECKED})")  # fmt: skip
    return out


def _refereed(folder: Path, recs: list[dict[str, Any]], notes: list[str]) -> list[dict[str, Any]]:
    """``recs`` without the runs that simulated trials outside their budget, each dropped
    run and each stopped one named in ``notes``."""
    kept = []
    unjudged: dict[tuple[str, str], list[tuple[int, int]]] = {}  # (method, why) -> runs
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
            unjudged.setdefault((r["method"], why), []).append((r["budget"], r["seed"]))
            continue
        if r.get("stopped", OPTIONAL_DEFAULTS["stopped"]):
            notes.append(f"{folder}: {where} was stopped for asking more than its budget "
                         "and is charged the whole budget")  # fmt: skip
        kept.append(r)
    for (method, why), runs in unjudged.items():  # one note per method and reason
        notes.append(f"{folder}: {method}'s {len(runs)} run(s) left out ({_runs_text(runs)}): "
                     f"not judged on the test set ({why})")  # fmt: skip
    return kept


def _runs_text(runs: list[tuple[int, int]]) -> str:
    """(budget, seed) pairs as "budget 200, seeds 0-9; budget 1000, seed 3"."""
    by: dict[int, list[int]] = {}
    for b, sd in runs:
        by.setdefault(b, []).append(sd)
    parts = []
    for b in sorted(by):
        seeds = sorted(set(by[b]))
        spans, lo = [], seeds[0]
        for prev, cur in itertools.pairwise([*seeds, None]):
            if cur is None or cur != prev + 1:
                spans.append(str(lo) if lo == prev else f"{lo}-{prev}")
                lo = cur
        word = "seed" if len(seeds) == 1 else "seeds"
        parts.append(f"budget {b}, {word} {', '.join(spans)}")
    return "; ".join(parts)


def archive_sources(doc: dict[str, Any], notes: list[str]) -> list[dict[str, Any]]:
    """The rankable sources of an archive (:func:`agents.study.archive.read_archive`):
    ``{"name", "env_kwargs", "runs"}``, each run as a ladder record holds it (its answer
    as ``gains`` or ``policy``; ``no_answer`` where the archive has none). A source whose
    task is not judged on a test set (the robot family) is left out, and said so."""
    out = []
    for src in doc["sources"]:
        if scores.task_key(src["env_kwargs"]) is None:
            judged = src.get("judged_on", "another referee")
            notes.append(f"archive {src['name']}: {len(src['runs'])} runs on "
                         f"{src.get('task')} not ranked (judged on {judged})")  # fmt: skip
            continue
        runs = []
        for r in src["runs"]:
            rec = {k: v for k, v in r.items() if k != "answer"}
            if r["answer"] is not None:
                rec.update(r["answer"])  # {"gains": ...} or {"policy": ...}
            runs.append(rec)
        out.append({"name": f"archive {src['name']}", "env_kwargs": src["env_kwargs"],
                    "kind": src.get("kind", "ladder"), "runs": runs})  # fmt: skip
    return out


@cache
def _entry_point_names() -> dict[str, str]:
    """``module.path:Name`` -> the name it is installed under (entry points of
    :data:`agents.tuners.plugins.ENTRY_POINT_GROUP`; read, nothing imported)."""
    from importlib.metadata import entry_points

    return {ep.value: ep.name for ep in entry_points(group="ilc_gym.tuners")}


def method_label(method: str) -> str:
    """One label per method: an outside tuner given by its path (``module.path:Name``,
    ``-inc`` kept) is labelled with the name it is installed under, if it is installed."""
    base, inc = (method[: -len("-inc")], "-inc") if method.endswith("-inc") else (method, "")
    return _entry_point_names().get(base, base) + inc


def collect(
    folders: list[Path],
    *,
    trusted: Collection[Path] = (),
    check: bool = True,
    archive: dict[str, Any] | None = None,
    recheck_archive: bool = False,
) -> tuple[list[dict[str, Any]], list[str]]:
    """The runs of ``folders`` and of ``archive`` (:func:`agents.study.archive.read_archive`)
    with their task, label and normalized scores; the notes on folders skipped, on runs
    dropped (``unrefereed_trials`` > 0, a NaN or an infinity, an answer the referee
    refuses), on runs the referee stopped, on verdicts the re-check refuted and on runs
    shown at another budget. Each run's answer is re-refereed (:func:`recheck`) unless
    ``check`` is False or its folder is in ``trusted`` (the archive's: only with
    ``recheck_archive``); each run says whether it was (``"rechecked"``) and whether its
    record differed (``"differs"``).

    Like with like: a folder's run at a budget the archive does not have is shown at the
    archive's next budget below it (``"budget"``; its own is ``"run_budget"``), and the
    notes say so; one below every archived budget keeps its own column."""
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
        loaded.append((folder.name, task, recs, False))
    for src in archive_sources(archive, notes) if archive is not None else []:
        task = scores.task_key(src["env_kwargs"])
        where = Path(src["name"])
        recs = _refereed(where, src["runs"], notes)
        rechecked = check and recheck_archive
        if rechecked:
            recs = recheck(where, recs, src["env_kwargs"], notes)
        recs = [{**r, "rechecked": rechecked} for r in recs]
        loaded.append((src["name"], task, recs, True))
    for name, task, recs, _ in loaded:
        for r in recs:
            seen[(task, method_label(r["method"]))].add(name)
    points = {t: sorted(comparison_points(archive, t)) for t in {t for _, t, _, _ in loaded}} if (
        archive is not None) else {}  # fmt: skip
    shown: dict[tuple, int] = defaultdict(int)
    for name, task, recs, from_archive in loaded:
        for r in recs:
            m = method_label(r["method"])
            label = m if len(seen[(task, m)]) == 1 else f"{m} ({name})"
            ret = float(r["test"]["mean"])
            b = int(r["budget"])
            at = b
            if not from_archive and points.get(task) and b not in points[task]:
                below = [p for p in points[task] if p <= b]
                if below:
                    at = below[-1]
                shown[(name, task, label, b, at)] += 1
            runs.append({
                "task": task, "method": label, "budget": at, "run_budget": b,
                "seed": int(r["seed"]), "return": ret,
                "score": scores.normalized_score(task, ret),
                "rechecked": r["rechecked"] and not r.get("unchecked", False),
                "differs": bool(r.get("differs", False)),
                "unchecked": r["rechecked"] and bool(r.get("unchecked", False)),
                "archive": from_archive,
            })  # fmt: skip
    for (name, task, label, b, at), n in shown.items():
        if at != b:
            notes.append(f"{name}: {label}'s {n} runs at budget {b} (not an archived "
                         f"budget of {task}) are shown at the archive's next budget below, "
                         f"{at}")  # fmt: skip
        else:
            notes.append(f"{name}: {label}'s {n} runs at budget {b} are below every archived "
                         f"budget of {task} (smallest {points[task][0]}): a column of their "
                         "own, with no baseline in it")  # fmt: skip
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
    least the target on the test set. NaN past the method's largest budget and before its
    smallest (nothing is known there), so a 400-trial run is not drawn out to 20,000."""
    out = {}
    for task, m in dict.fromkeys((r["task"], r["method"]) for r in runs):
        rm = [r for r in runs if r["task"] == task and r["method"] == m]
        own = [r.get("run_budget", r["budget"]) for r in rm]  # the run's own budget
        top, first = max(own), min(own)
        seeds = sorted({r["seed"] for r, b in zip(rm, own, strict=True) if b == top})
        hits = np.zeros(grid.shape)
        for sd in seeds:
            best = np.full(grid.shape, -np.inf)
            for r, b in zip(rm, own, strict=True):
                if r["seed"] == sd:
                    at = grid >= b
                    best[at] = np.maximum(best[at], r["score"])
            hits += (best[None, :] >= targets[:, None]).sum(axis=0)
        y = hits / (len(seeds) * len(targets))
        y[(grid > top) | (grid < first)] = np.nan
        out[(task, m)] = y
    return out


def score_references(task: str) -> str:
    """The line under a task's table stating its score's reference points."""
    ref = scores.references()[task]
    return (f"Score 0: test-set mean return {ref['centre']:.3f} ({ref['centre_source']}); "
            f"score 1: {ref['best']:.3f} ({ref['best_source']}). Below 0: worse than not "
            "tuning at all (the centre of the action box); above 1: better than the best "
            "known policy.")  # fmt: skip


def points_line(archive: dict[str, Any] | None, task: str) -> str | None:
    """The comparison points of ``task`` in ``archive``, as one sentence (None: none)."""
    if archive is None:
        return None
    pts = comparison_points(archive, task)
    if not pts:
        return None
    cells = ", ".join(f"{b} (seeds {_span(s)})" for b, s in pts.items())
    return (f"Comparison points (the archive's ladder budgets and seeds): {cells}. A run at "
            "another budget is shown at the next archived budget below it, and the notes say "
            "so; `ilc-gym ladder --like-archive` runs exactly these.")  # fmt: skip


def _span(seeds: list[int]) -> str:
    return (f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
            and len(seeds) > 1 else ", ".join(map(str, seeds)))  # fmt: skip


def _markdown(
    tab: dict[str, Any], notes: list[str], checked: str, archive: dict[str, Any] | None = None,
    archive_line: str = "",
) -> str:  # fmt: skip
    lines = [f"Normalized score (version {scores.SCORES_VERSION}, agents/study/scores.json: 0 "
             "the centre of the action box, 1 the best known policy) of each run's final "
             "answer, judged on the task's test set: IQM over seeds [95 % stratified "
             "bootstrap interval] (seeds). Below 0: worse than the centre of the box (not "
             "tuning at all); above 1: better than the best known policy.", "",
             archive_line or "Archive: none (--no-archive).", "", checked]  # fmt: skip
    for task, per in tab.items():
        budgets = sorted({int(b) for m in per.values() for b in m})
        lines += ["", f"## {task}", "", score_references(task)]
        if (pts := points_line(archive, task)) is not None:
            lines += ["", pts]
        lines += ["", "| method | " + " | ".join(map(str, budgets)) + " |",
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


#: line styles of the ECDF curves: colour, dash and marker cycle at once (10, 4 and 3
#: long), so the first 60 methods each get a style of their own (COCO, rliable)
COLOURS = "tab10"
DASHES = ("-", (0, (5, 2)), (0, (1, 1.5)), (0, (6, 2, 1, 2)))
MARKERS = ("o", "s", "^")
#: [trials] where the ECDF's x axis starts: one episode of the nominal tasks
X_FROM = 40


def curve_style(i: int) -> dict[str, Any]:
    """The line style of the ``i``-th method of the ECDF (the same in every panel)."""
    import matplotlib.pyplot as plt

    colours = plt.get_cmap(COLOURS).colors
    return {"color": colours[i % len(colours)], "linestyle": DASHES[i % len(DASHES)],
            "marker": MARKERS[i % len(MARKERS)]}  # fmt: skip


def _plot(curves: dict, grid: np.ndarray, n_targets: int, path: Path) -> None:
    """The ECDF per task, read as COCO's and rliable's: one style per method (colour,
    dash and end marker), the legend outside the axes, the x axis from one episode, each
    curve ending (its marker) at its method's largest budget, every label whole."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({t for t, _ in curves})
    methods = list(dict.fromkeys(m for _, m in curves))
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), 4.2), squeeze=False,
                             sharey=True)  # fmt: skip
    handles: dict[str, Any] = {}
    for ax, task in zip(axes[0], tasks, strict=True):
        for (t, m), y in curves.items():
            if t != task:
                continue
            st = curve_style(methods.index(m))
            ok = np.flatnonzero(np.isfinite(y))
            if not ok.size:
                continue
            first, last = ok[0], ok[-1]  # its smallest and largest budget: it ends there
            (line,) = ax.step(
                grid[first : last + 1],
                y[first : last + 1],
                where="post",
                lw=1.4,
                color=st["color"],
                linestyle=st["linestyle"],
                label=m.replace("$", r"\$"),
            )  # fmt: skip  ("$": mathtext)
            line.set(marker=st["marker"], markevery=[last - first], markersize=5,
                     markerfacecolor="white", markeredgewidth=1.2)  # fmt: skip
            handles.setdefault(m, line)
        ax.set_xscale("log")
        ax.set_xlim(float(grid[0]), float(grid[-1]) * 1.15)  # from one episode
        ax.set_ylim(-0.01, 1.01)
        ax.set_xlabel("trial budget (log; 40 trials = one episode)")
        ax.set_title(task, fontsize=10)
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.12)
    axes[0][0].set_ylabel(f"fraction of (seed, target) pairs reached\n({n_targets} targets "
                          "in score 0..1, test-set values)")  # fmt: skip
    fig.legend(list(handles.values()), list(handles), loc="center left",
               bbox_to_anchor=(1.0, 0.5), fontsize=8, frameon=False,
               handlelength=3.2)  # fmt: skip
    fig.tight_layout()
    save_figure(fig, path, "--out", dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym leaderboard`` (one error path: :mod:`ilc_gym.common.cli`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return guarded("ilc-gym leaderboard", _main, argv)


def load_archive(path: Path | None) -> dict[str, Any]:
    """The archive at ``path`` (default: the one shipped in the package), or UsageError
    naming ``--archive``."""
    try:
        return read_archive(path)
    except ValueError as exc:
        raise UsageError("--archive", str(exc)) from None


def check_submission(folder: Path, archive: dict[str, Any]) -> tuple[list[str], str]:
    """(problems, report) of the ladder folder ``folder`` as a contribution to
    ``archive``: every record on the run schema and finite, on a task with references,
    at the archive's budgets and seeds (every archived seed of each budget it has, for
    each method), refereed (a test-set verdict, no trial outside its budget) and with a
    verdict the referee gives again (each answer judged again on the test set)."""
    problems: list[str] = []
    notes: list[str] = []
    cmd = folder / "command.json"
    config = _read_json(cmd) if cmd.is_file() else None
    if not isinstance(config, dict) or config.get("command") != "ladder":
        return [f"{folder} is not an ilc-gym ladder folder (its command.json)"], ""
    env_kwargs = config.get("env_kwargs")
    task = scores.task_key(env_kwargs) if isinstance(env_kwargs, dict) else None
    if task is None:
        return [f"its task {env_kwargs} has no normalized-score references: the archive "
                "compares the nominal tasks only"], ""  # fmt: skip
    try:
        recs = _records(folder, notes)
    except UsageError as exc:
        return [exc.message if hasattr(exc, "message") else str(exc)], ""
    problems += [n for n in notes if "dropped" in n]
    if not recs:
        problems.append("it holds no run")
    pts = comparison_points(archive, task)
    by_method: dict[str, dict[int, set[int]]] = defaultdict(lambda: defaultdict(set))
    for r in recs:
        where = f"{r['method']} at budget {r['budget']}, seed {r['seed']}"
        if r["budget"] not in pts:
            problems.append(f"{where}: {r['budget']} is not an archived budget of {task} "
                            f"({', '.join(map(str, pts))})")  # fmt: skip
        elif r["seed"] not in pts[r["budget"]]:
            problems.append(f"{where}: seed {r['seed']} is not an archived seed at this budget "
                            f"({_span(pts[r['budget']])})")  # fmt: skip
        by_method[r["method"]][r["budget"]].add(r["seed"])
        if r.get("unrefereed_trials", 0) > 0:
            problems.append(f"{where}: it simulated {r['unrefereed_trials']} trials outside its "
                            "budget (unrefereed_trials)")  # fmt: skip
        v = r.get("test")
        if not v or "mean" not in v:
            problems.append(f"{where}: no test-set verdict (not refereed)")
    for m, per in by_method.items():
        for b, seeds in per.items():
            if b in pts and (missing := sorted(set(pts[b]) - seeds)):
                problems.append(f"{m} at budget {b}: seeds {_span(missing)} missing (the "
                                f"archive has {_span(pts[b])})")  # fmt: skip
    judged = [r for r in recs if (r.get("test") or {}).get("mean") is not None]
    fresh = recheck(folder, judged, env_kwargs, notes) if judged else []
    kept = {(r["method"], r["budget"], r["seed"]) for r in fresh}
    for r in judged:
        if (r["method"], r["budget"], r["seed"]) not in kept:
            problems.append(f"{r['method']} at budget {r['budget']}, seed {r['seed']}: its "
                            "answer cannot be judged again")  # fmt: skip
    for r in fresh:
        where = f"{r['method']} at budget {r['budget']}, seed {r['seed']}"
        if r.get("unchecked"):
            problems.append(f"{where}: its answer is not in the record, so its verdict cannot "
                            "be judged again (an RL policy)")  # fmt: skip
        elif r.get("differs"):
            problems.append(f"{where}: its recorded test-set verdict is not the referee's")
    lines = [f"Task {task}; {describe_archive(archive)}.", score_references(task), "",
             "| method | budget | seeds | score IQM (recomputed) |",
             "|---|---|---|---|"]  # fmt: skip
    for m in dict.fromkeys(r["method"] for r in fresh):
        for b in sorted({r["budget"] for r in fresh if r["method"] == m}):
            sc = [scores.normalized_score(task, r["test"]["mean"]) for r in fresh
                  if r["method"] == m and r["budget"] == b and not r.get("unchecked")]  # fmt: skip
            cell = f"{stats.iqm(np.array(sc)):.3f}" if sc else "-"
            lines.append(f"| {md_escape(method_label(m))} | {b} | {len(sc)} | {cell} |")
    return problems, "\n".join(lines) + "\n"


def _main(argv: list[str]) -> int:
    p = Parser(prog="ilc-gym leaderboard", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("runs", nargs="*", type=Path, metavar="RUNS",
                   help="ladder folders (ilc-gym ladder --out DIR)")  # fmt: skip
    p.add_argument("--archive", type=Path, default=None, metavar="FILE",
                   help="the archive to compare against (default: the one shipped in the "
                   "package; ilc-gym archive build makes one)")  # fmt: skip
    p.add_argument("--no-archive", action="store_true", help="leave out the archive's runs")
    p.add_argument("--check", type=Path, default=None, metavar="DIR",
                   help="validate the ladder folder DIR for submission to the archive "
                   "(schema, budgets and seeds, refereed, verdicts judged again); writes "
                   "nothing, exits 1 listing the problems")  # fmt: skip
    p.add_argument("--targets", type=int, default=11,
                   help="ECDF targets, evenly spaced in score 0..1 (default 11)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/leaderboard"))
    p.add_argument("--no-recheck", action="store_true",
                   help="UNSAFE for folders from others: trust the recorded test-set verdicts "
                   "instead of re-refereeing every answer (the outputs say so)")  # fmt: skip
    p.add_argument("--recheck-archive", action="store_true",
                   help="re-referee the archive's answers too (minutes: hundreds of answers "
                   "on 128 test seeds each)")  # fmt: skip
    args = p.parse_args(argv)
    if args.check is not None:
        if args.runs or args.no_archive or args.no_recheck or args.recheck_archive:
            raise UsageError("--check", "takes one folder alone (with --archive at most)")
        if not args.check.is_dir():
            raise UsageError("--check", f"{args.check} is not a folder")
        problems, report = check_submission(args.check, load_archive(args.archive))
        print(report)
        if problems:
            print(f"ilc-gym leaderboard --check: {args.check} is not ready to submit, "
                  f"{len(problems)} problems:\n" + "\n".join(f"- {x}" for x in problems),
                  file=sys.stderr)  # fmt: skip
            return 1
        print(f"{args.check}: ready to submit (every check passed)")
        return 0
    check_int_option(args.targets, "--targets", 2, TARGETS_MAX,
                     why="a score resolution finer than 1e-3 tells no runs apart")  # fmt: skip
    if args.out.exists() and not args.out.is_dir():
        raise UsageError("--out", f"{args.out} exists and is not a folder; choose another --out")
    if args.no_recheck and args.recheck_archive:
        raise UsageError("--recheck-archive", "contradicts --no-recheck; give one of them")
    if args.recheck_archive and args.no_archive:
        raise UsageError("--recheck-archive", "has no effect with --no-archive")
    if args.archive is not None and args.no_archive:
        raise UsageError("--archive", "contradicts --no-archive; give one of them")
    check_no_links(args.out, "--out")  # before anything is written: nothing goes out
    missing = [f for f in args.runs if not f.is_dir()]
    if missing:
        raise UsageError("RUNS", f"{missing[0]} is not a folder")
    if args.no_archive and not args.runs:
        raise UsageError("RUNS", "give ladder folders (--no-archive leaves nothing to rank)")
    archive = None if args.no_archive else load_archive(args.archive)
    where = "the package's" if args.archive is None else str(args.archive)
    archive_line = (
        "" if archive is None else f"Compared against {describe_archive(archive)}: {where}."
    )
    t0 = time.perf_counter()
    runs, notes = collect(list(dict.fromkeys(f.resolve() for f in args.runs)),
                          check=not args.no_recheck, archive=archive,
                          recheck_archive=args.recheck_archive)  # fmt: skip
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
        rest = ("" if args.no_archive else " The archive's re-checked too."
                if args.recheck_archive else " The archive's taken as shipped (its checksum "
                "verified; --recheck-archive to re-check it).")  # fmt: skip
        n_rl = sum(r["unchecked"] for r in runs)
        rl = f"; {n_rl} RL runs could not be (marked {UNCHECKED})" if n_rl else ""
        checked = (f"Re-checked: {n_checked} of {len(runs)} runs' answers judged again on the "
                   f"test set by this command; {n_differ} recorded verdicts differed (marked "
                   f"{DIFFERS}){rl}.{rest}")  # fmt: skip
    tab = table(runs)
    targets = np.linspace(0.0, 1.0, args.targets)
    own = [r["run_budget"] for r in runs]
    start = min(min(own), X_FROM)  # the axis starts at one episode (or a smaller budget)
    grid = np.unique(np.concatenate([np.geomspace(start, max(own), 300).astype(int), own]))
    curves = ecdf(runs, targets, grid)
    out = safe_mkdir(args.out, "--out")
    text = _markdown(tab, notes, checked, archive, archive_line)
    atomic_write_text(out / "leaderboard.md", text, "--out", root=out)
    arch = None if archive is None else {
        k: archive[k] for k in ("format", "version", "sha256", "n_runs", "made_with")}  # fmt: skip
    if arch is not None:
        arch["file"] = where
        arch["comparison_points"] = {
            t: {str(b): sd for b, sd in comparison_points(archive, t).items()} for t in tab
        }
    atomic_write_text(out / "leaderboard.json", json.dumps(allow_nan=False, obj={
        "scores_version": scores.SCORES_VERSION, "run_schema_version": RUN_SCHEMA_VERSION,
        "archive": arch, "folders": [str(f) for f in args.runs],
        "references": {t: scores.references()[t] for t in tab},
        "rechecked": {"runs": n_checked, "of": len(runs), "differs": n_differ,
                      "seconds": round(took, 1), "skipped": bool(args.no_recheck)},
        "differs": [{k: r[k] for k in ("task", "method", "budget", "seed")}
                    for r in runs if r["differs"]],
        "unchecked": [{k: r[k] for k in ("task", "method", "budget", "seed")}
                      for r in runs if r["unchecked"]],
        "table": tab, "targets": targets.tolist(), "notes": notes,
        # past a method's largest budget a curve has no value: null there (JSON has no NaN)
        "ecdf": {f"{t} | {m}": {"trials": grid.tolist(),
                                "fraction": [None if np.isnan(v) else float(v) for v in y]}
                 for (t, m), y in curves.items()},
    }, indent=1), "--out", root=out)  # fmt: skip
    _plot(curves, grid, args.targets, out / "leaderboard_ecdf.png")
    print(text)
    print(f"wrote {args.out}/ (leaderboard.md, leaderboard.json, leaderboard_ecdf.png)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
