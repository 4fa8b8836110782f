"""``ilc-gym ladder``: every tuner at several trial budgets, and its trials-to-target.

Each (method, budget, seed) is one independent tuner run with that budget, scored by
the referee (:func:`agents.tuners.evaluate.evaluate`). The budgets default to 200, 1,000,
5,000 and 20,000 ILC trials, with 10 seeds at budgets up to 1,000 and 5 above
(``--seeds``, ``--seeds-large``, ``--small-max``). Every finished run is written at
once, atomically, to ``<out>/jobs/<method>__b<budget>__s<seed>.json``
(:class:`agents.study.jobstore.JobStore`); a rerun with the same ``--out`` skips the
finished runs, so a ladder stopped at any point resumes where it was. ``--shard K/N``
lets N processes (e.g. one per core) share one ``--out``.

**Judged on the test set.** Each run's final answer (its gains, or its gain policy) is
judged by the referee on the task's test set (:func:`agents.tuners.evaluate.judge`:
every test seed of :mod:`ilc_gym.envs.splits`, the same for every run), and the tables
aggregate those test-set means; the record keeps the verdict (``"test"``: mean,
standard error, IQM and the per-seed returns). The tuner's own best episode
(``curve``) is kept for reference and judges nothing.

**Best known and target.** The best known return is the normalized score's best known
policy of the task (:mod:`agents.study.scores`, a test-set mean), or a run's verdict if
it does better (or the task has no references). The target is that minus ``--margin``
(default 1.0 return unit, about 8 % of either task's best return, about -12).

**Trials to target**, on test-set values (a fixed-budget reading, as COCO's runtime on
the noiseless value of each point): per seed, the smallest ladder budget whose run's
answer is at target (the median over seeds, given when more than half reach it), and
the smallest budget at which at least half the seeds' runs are at target.

Outputs in ``--out``: ``jobs/`` (one checked JSON per run), ``timing.json`` (wall
times, informative), ``ladder.json`` (every record
without wall times, the aggregates), ``ladder.md`` (tables: IQM and mean of the
final return with 95 % stratified bootstrap intervals per method and budget, trials
spent, trials-to-target), ``ladder.png`` (the test-set IQM of the answers against the
budget, and the performance profile at the largest budget) and ``command.txt``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.study import scores, stats
from agents.study.compare import ALL_METHODS, METHOD_CHOICES
from agents.study.executors import EXECUTORS, run_jobs
from agents.study.jobstore import (
    JobStore,
    check_out_dir,
    check_tuned_result,
    prepare_out,
    write_json_atomic,
)
from agents.study.options import (
    add_env_arguments,
    check_budget,
    check_executor_options,
    check_extras,
    check_int_option,
    check_real_option,
    check_total,
    env_kwargs_from_args,
    method_option,
)
from agents.tuners.evaluate import evaluate, judge
from agents.tuners.methods import file_key, run_tuner
from ilc_gym.common.cli import Parser, UsageError
from ilc_gym.common.folder import atomic_write_text, command_locks, save_figure
from ilc_gym.common.validate import BUDGET_MAX, EPISODES_MAX, STUDY_TRIALS_MAX

__all__ = [
    "DEFAULT_BUDGETS",
    "DEFAULT_MARGIN",
    "LADDER_RL_UNAVAILABLE",
    "LadderConfig",
    "LadderFailed",
    "best_known",
    "failures_text",
    "job_key",
    "main",
    "record_answer",
    "run_job",
    "run_ladder",
    "score_cell",
    "score_note",
    "score_of_iqm",
    "summarize",
]

DEFAULT_BUDGETS = (200, 1000, 5000, 20000)
#: method -> largest budget it runs at. Optuna's GP sampler refits its Gaussian process
#: on every finished trial before each ask (cost ~ n^3 in the n trials so far): a
#: 5,000-trial run (125 candidates) takes about a minute on this machine, a 20,000-trial
#: one would take an estimated 10-20 (and BO is the tool for *few* expensive trials).
DEFAULT_MAX_BUDGET: dict[str, int] = {"optuna-gp": 5000}
#: [return units] a run is "at target" within this of the best known return
DEFAULT_MARGIN = 1.0


@dataclass
class LadderConfig:
    """What the ladder runs."""

    methods: list[str]
    """method ids (as ``ilc-gym compare``: ``-inc`` selects increment mode)"""
    budgets: list[int] = field(default_factory=lambda: list(DEFAULT_BUDGETS))
    """ILC trials per run"""
    seeds: int = 10
    """seeds 0 .. seeds-1 at budgets <= small_max"""
    seeds_large: int = 5
    """seeds 0 .. seeds_large-1 at budgets > small_max"""
    small_max: int = 1000
    """largest budget that gets ``seeds`` seeds"""
    margin: float = DEFAULT_MARGIN
    """[return units] distance to the best known return that counts as at target"""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """env kwargs of every run and of the referee"""
    rl_overrides: dict[str, Any] | None = None
    """overrides of the RL hyperparameters (e.g. a small net for CI)"""
    max_budget: dict[str, int] = field(default_factory=lambda: dict(DEFAULT_MAX_BUDGET))
    """method -> largest budget it runs at (budgets above are skipped for it)"""
    seeds_at: dict[int, int] | None = None
    """budget -> seeds 0 .. n-1 at it, instead of ``seeds``/``seeds_large`` (``--like-archive``)"""

    def budgets_of(self, method: str) -> list[int]:
        """The ladder budgets that ``method`` runs at, ascending."""
        cap = self.max_budget.get(method)
        return [b for b in sorted(self.budgets) if cap is None or b <= cap]

    def jobs(self) -> list[tuple[str, int, int]]:
        """(method, budget, seed) of every run, smallest budgets first."""
        out = []
        for b in sorted(self.budgets):
            n = self.seeds if b <= self.small_max else self.seeds_large
            if self.seeds_at is not None and b in self.seeds_at:
                n = self.seeds_at[b]
            out += [(m, b, s) for m in self.methods if b in self.budgets_of(m) for s in range(n)]
        return out


#: the test verdict of a ladder RL row whose policy is gone: its record keeps only the
#: last trial's gains of the schedule the policy played, so it cannot be judged again
LADDER_RL_UNAVAILABLE: dict[str, Any] = {
    "split": "test",
    "unavailable": "an RL row keeps only its schedule's last gains; its policy is not kept",
}


def record_answer(rec: dict[str, Any]) -> Any:
    """A ladder record's final answer: its gain policy's dict, else its gains (4,)."""
    return rec["policy"] if "policy" in rec else rec["gains"]


def test_mean(rec: dict[str, Any]) -> float | None:
    """A record's test-set mean return, or None if it has no verdict."""
    v = rec.get("test")
    return None if not v or "mean" not in v else float(v["mean"])


def job_key(method: str, budget: int, seed: int) -> str:
    return f"{file_key(method)}__b{budget}__s{seed}"


def _curve(log: list[dict[str, Any]]) -> list[list[float]]:
    """Best-so-far score vs trials spent, at its improvements: [[trials, score], ...]."""
    pts = sorted((int(e["trials_spent"]), float(e["score"])) for e in log if "score" in e)
    out: list[list[float]] = []
    for t, s in pts:
        if not out or s > out[-1][1]:
            out.append([t, s])
    return out


def run_job(
    method: str,
    budget: int,
    seed: int,
    env_kwargs: dict[str, Any],
    run_dir: Path,
    rl_overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One tuner run and its referee score, as a JSON-friendly record."""
    base, mode = (method[: -len("-inc")], "increment") if method.endswith("-inc") else (
        method, "absolute")  # fmt: skip
    t0 = time.perf_counter()
    res = run_tuner(base, budget, seed, env_kwargs, action_mode=mode, out_dir=run_dir,
                    rl_overrides=rl_overrides)  # fmt: skip
    ev = evaluate(res, {k: v for k, v in env_kwargs.items() if k != "action_mode"})
    g = np.asarray(ev["gains"], dtype=float)
    return {
        "method": method, "budget": int(budget), "seed": int(seed),
        "trials_spent": int(res.trials_spent), "budget_of_result": int(res.budget),
        "episode_return": float(ev["episode_return"]), "final_e_max": ev["final_e_max"],
        "peak_e_max": ev["peak_e_max"], "monotone_tol": ev["monotone_tol"],
        "gains": (g[-1] if g.ndim == 2 else g).tolist(), "curve": _curve(res.log),
        "wall_time": time.perf_counter() - t0,
        # a sequential tuner's answer (others: no key, so their records keep their bytes)
        **({"policy": res.policy} if res.policy is not None else {}),
        # a -tuned method's hyperparameter file (checked on resume; others: no key)
        **({"hyperparams_sha256": res.extra["hyperparams_sha256"]}
           if "hyperparams_sha256" in res.extra else {}),
        # a stop for overspending, trials simulated outside the task (honest runs: no keys)
        **({"stopped": True} if res.extra.get("stopped") else {}),
        **({"unrefereed_trials": n} if (n := res.extra.get("unrefereed_trials", 0)) else {}),
        # the referee's verdict on the test set (last: a re-scored record has it there too)
        "test": judge(res, {k: v for k, v in env_kwargs.items() if k != "action_mode"}),
    }  # fmt: skip


def run_spec(spec: dict[str, Any]) -> dict[str, Any]:
    """:func:`run_job` of a plain-dict spec (what a pool worker or a Ray task is sent).

    A job that raises (a plug-in that answers NaN, a tuner that crashes) gives a failure
    row instead, ``{"failed": True, "method", "budget", "seed", "reason"}``, so that one
    bad job does not stop the others; Ctrl-C (``KeyboardInterrupt``) still stops them."""
    try:
        return run_job(spec["method"], spec["budget"], spec["seed"], spec["env_kwargs"],
                       Path(spec["run_dir"]), spec["rl_overrides"])  # fmt: skip
    except Exception as exc:
        reason = " ".join(f"{type(exc).__name__}: {exc}".split())
        return {"failed": True, "method": spec["method"], "budget": int(spec["budget"]),
                "seed": int(spec["seed"]), "reason": reason[:2000]}  # fmt: skip


class LadderFailed(RuntimeError):
    """Some jobs of a ladder failed (the others ran and are written); ``failures`` lists
    them: method, budget, seed and reason of each."""

    def __init__(self, failures: list[dict[str, Any]]):
        self.failures = failures
        super().__init__(failures_text(failures))


def failures_text(failures: list[dict[str, Any]]) -> str:
    """One line per failed job: ``method at budget B, seed S: reason``."""
    return "\n".join(f"{f['method']} at budget {f['budget']}, seed {f['seed']}: {f['reason']}"
                     for f in failures)  # fmt: skip


def job_store(cfg: LadderConfig, out: Path) -> JobStore:
    """The ladder's checked job files ``out/jobs/<key>.json``: each records its method,
    budget, seed, env kwargs and RL overrides (:class:`agents.study.jobstore.JobStore`)."""
    what = {job_key(m, b, s): {"method": m, "budget": b, "seed": s, "env_kwargs": cfg.env_kwargs,
                               "rl_overrides": cfg.rl_overrides}
            for m, b, s in cfg.jobs()}  # fmt: skip
    return JobStore(out / "jobs", describe=lambda key: what.get(key, {"key": key}))


def run_ladder(
    cfg: LadderConfig,
    out: Path,
    *,
    progress: bool = True,
    shard: tuple[int, int] = (0, 1),
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    failures: list[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) the jobs of ``cfg`` under ``out``; return their records.

    A job that fails is one failed row: the other jobs run on, and the failure (method,
    budget, seed, reason) is appended to ``failures``; without a ``failures`` list,
    :class:`LadderFailed` is raised once every job has run. A failed job writes no job
    file, so a rerun of the ladder tries it again.

    Finished jobs (their files under ``out/jobs``) are skipped. The others run on
    ``executor`` (:func:`agents.study.executors.run_jobs`: ``"local"``, a ``"process"`` pool of
    ``workers``, or ``"ray"`` tasks, on the cluster at ``address`` if given); each
    result is written by this process the moment it arrives, and a result does not
    depend on where its job ran. ``shard=(k, n)`` keeps only every n-th job from the
    k-th on, so that n independent processes can share one ``out``.
    """
    k, n = shard
    if not (isinstance(k, int) and isinstance(n, int) and 0 <= k < n):
        raise ValueError(f"shard must be (k, n) with 0 <= k < n, got {shard!r}")
    store = job_store(cfg, out)
    jobs = cfg.jobs()
    mine = [(i, job_key(m, b, s), (m, b, s)) for i, (m, b, s) in enumerate(jobs) if i % n == k]
    records: dict[str, dict[str, Any]] = {}
    for i, key, (m, _, _) in mine:
        if store.done(key):
            records[key] = store.load(key)
            check_tuned_result(m, records[key].get("hyperparams_sha256"), f"job {key}")
            if progress:
                print(f"[{i + 1}/{len(jobs)}] {key}: done before, skipped", file=sys.stderr)
    todo = [{"method": m, "budget": b, "seed": s, "env_kwargs": cfg.env_kwargs,
             "run_dir": str((out / "runs" / key).resolve()), "rl_overrides": cfg.rl_overrides,
             "key": key, "index": i}
            for i, key, (m, b, s) in mine if key not in records]  # fmt: skip
    index = {spec["key"]: spec["index"] for spec in todo}

    failed: list[dict[str, Any]] = []

    def on_done(rec: dict[str, Any]) -> None:
        key = job_key(rec["method"], rec["budget"], rec["seed"])
        if rec.get("failed"):
            failed.append({k: rec[k] for k in ("method", "budget", "seed", "reason")})
            if progress:
                print(f"[{index[key] + 1}/{len(jobs)}] {key}: FAILED ({rec['reason']}); "
                      "the other jobs go on", file=sys.stderr)  # fmt: skip
            return
        store.save(key, rec)
        records[key] = rec
        if progress:
            print(f"[{index[key] + 1}/{len(jobs)}] {key}: return {rec['episode_return']:.2f}, "
                  f"trials {rec['trials_spent']}/{rec['budget']} ({rec['wall_time']:.1f} s)",
                  file=sys.stderr)  # fmt: skip

    run_jobs(todo, on_done, executor=executor, workers=workers, address=address, job=run_spec)
    if failures is not None:
        failures.extend(failed)
    elif failed:
        raise LadderFailed(failed)
    return [records[key] for _, key, _ in mine if key in records]


def best_known(records: list[dict[str, Any]], env_kwargs: dict[str, Any]) -> tuple[float, str]:
    """(best known test-set mean return, its source): the normalized score's best policy
    of the task (:mod:`agents.study.scores`, a test-set mean), or a ladder run's verdict if
    it does better or the task has no references."""
    cands: list[tuple[float, str]] = []
    task = scores.task_key(env_kwargs)
    if task is not None:
        ref = scores.references()[task]
        cands.append((float(ref["best"]), f"normalized score's best known: {ref['best_source']}"))
    cands += [(m, f"{r['method']} budget {r['budget']} seed {r['seed']}")
              for r in records if (m := test_mean(r)) is not None]  # fmt: skip
    if not cands:
        raise ValueError("no record has a test-set verdict, and the task has no references")
    value, source = max(cands, key=lambda c: c[0])
    return float(value), source


def summarize(records: list[dict[str, Any]], cfg: LadderConfig, *, reps: int = 2000) -> dict:
    """Aggregates of the runs' test-set verdicts: per method and budget the IQM and mean
    over seeds of each run's test-set mean return, with 95 % CIs, trials spent and the
    fraction at target; per method the trials to target (a fixed-budget reading: the
    smallest ladder budget at which a seed's run is at target, and the smallest at which
    half the seeds are). A record without a verdict (an RL row whose policy is gone) is
    counted in ``unjudged`` and in no aggregate."""
    try:
        best, source = best_known(records, cfg.env_kwargs)
        target = best - cfg.margin
    except ValueError as exc:  # nothing judged (every run an RL row whose policy is gone)
        best, source, target = None, str(exc), None
    budgets = sorted(cfg.budgets)
    per: dict[str, dict[str, Any]] = {}
    ttt: dict[str, dict[str, Any]] = {}
    unjudged: dict[str, int] = {}
    for m in cfg.methods:
        per[m] = {}
        mine = [r for r in records if r["method"] == m]
        if n_un := sum(test_mean(r) is None for r in mine):
            unjudged[m] = n_un
        for b in budgets:
            rs = [r for r in mine if r["budget"] == b and test_mean(r) is not None]
            if not rs:
                continue
            ret = np.array([test_mean(r) for r in rs])
            agg = stats.aggregate_table({m: ret}, {"IQM": stats.iqm, "mean": stats.mean},
                                        reps=reps)[m]  # fmt: skip
            per[m][str(b)] = {
                "n_seeds": len(rs), "IQM": agg["IQM"], "mean": agg["mean"],
                "trials_spent": [int(r["trials_spent"]) for r in rs],
                "at_target": None if target is None else float(np.mean(ret >= target)),
            }  # fmt: skip
        # the seeds that ran at every budget up to the method's largest one
        top = cfg.budgets_of(m)[-1]
        seeds = sorted({int(r["seed"]) for r in mine
                        if r["budget"] == top and test_mean(r) is not None})  # fmt: skip
        firsts = [next((int(r["budget"]) for r in sorted(mine, key=lambda r: r["budget"])
                        if r["seed"] == sd and (v := test_mean(r)) is not None and v >= target),
                       None) for sd in seeds] if target is not None else []  # fmt: skip
        reached = [f for f in firsts if f is not None]
        med = float(np.median(reached)) if len(reached) * 2 > len(firsts) else None
        aware = next((b for b in budgets if (per[m].get(str(b), {}).get("at_target") or 0)
                      >= 0.5), None)  # fmt: skip
        ttt[m] = {"median_budget": med, "reached": len(reached), "n_seeds": len(firsts),
                  "per_seed": firsts, "largest_budget": top,
                  "budget_aware": aware}  # fmt: skip
    done = {job_key(r["method"], r["budget"], r["seed"]) for r in records}
    missing = [job_key(*j) for j in cfg.jobs() if job_key(*j) not in done]
    task = scores.task_key(cfg.env_kwargs)  # the normalized score, where it has references
    if task is not None:
        for per_m in per.values():
            for p in per_m.values():
                p["score_IQM"] = score_of_iqm(task, p["IQM"])
    return {"best_known": best, "best_known_source": source, "margin": cfg.margin,
            "score_task": task, "scores_version": scores.SCORES_VERSION,
            "judged_on": "test", "target": target, "budgets": budgets, "per_budget": per,
            "trials_to_target": ttt, "unjudged": unjudged,
            "n_jobs": len(cfg.jobs()), "missing_jobs": missing}  # fmt: skip


def total_wall_time(records: list[dict[str, Any]]) -> float:
    """[s] the summed wall time of ``records`` (written to ``timing.json``)."""
    return float(sum(r.get("wall_time", 0.0) for r in records))


def _ci(t: list[float] | tuple[float, float, float]) -> str:
    return f"{t[0]:.2f} [{t[1]:.2f}, {t[2]:.2f}]"


def score_of_iqm(task: str, iqm: list[float]) -> list[float]:
    """The normalized score of an ``[IQM, low, high]`` return triple of ``task``: the score
    is affine and increasing in the return, so its IQM and CI are those of the return."""
    return [scores.normalized_score(task, x) for x in iqm]


def score_cell(score_iqm: list[float]) -> str:
    """The ``score [95 % CI]`` cell of :func:`score_of_iqm`'s triple, as the ladder tables
    show it (``ladder.md`` and the ladder sections of the study's index)."""
    return _ci(score_iqm)


def score_note(task: str, version: int = scores.SCORES_VERSION) -> str:
    """The line under a ladder table's score column saying what the score means."""
    return (f"Score: the normalized score (version {version}, agents/study/scores.json) of "
            "the IQM: 0 the centre of the action box, 1 the best known policy of "
            f"{task}.")  # fmt: skip


def write_outputs(
    records: list[dict[str, Any]], summary: dict, cfg: LadderConfig, out: Path,
    failures: list[dict[str, Any]] | None = None,
):  # fmt: skip
    """``ladder.json``, ``ladder.md`` and ``ladder.png``; returns the markdown. The jobs
    that failed (``failures``: method, budget, seed, reason) are listed in both."""
    det = [{k: v for k, v in r.items() if k != "wall_time"} for r in records]
    doc = {"summary": summary, "records": det}
    if failures:  # a ladder without failures keeps the bytes it had
        doc["failures"] = list(failures)
    write_json_atomic(out / "ladder.json", doc)
    # wall times are informative and differ run to run: their own file, never compared
    timing = [{"method": r["method"], "budget": r["budget"], "seed": r["seed"],
               "wall_time": r.get("wall_time")} for r in records]  # fmt: skip
    write_json_atomic(out / "timing.json", {"total_wall_time": total_wall_time(records),
                                            "records": timing})  # fmt: skip
    s = summary
    lines = []
    if failures:
        lines += [f"**Failed: {len(failures)} jobs** (each one row; the others ran, and a "
                  "rerun of the command tries these again):", ""]  # fmt: skip
        lines += [f"- {md_line(f['method'])} at budget {f['budget']}, seed {f['seed']}: "
                  f"{md_line(f['reason'])}" for f in failures] + [""]  # fmt: skip
    if s.get("missing_jobs"):
        lines += [f"**Partial: {s['n_jobs'] - len(s['missing_jobs'])} of {s['n_jobs']} runs "
                  "finished** (the ladder is resumable: rerun its command to finish it). "
                  f"Missing: {', '.join(s['missing_jobs'])}.", ""]  # fmt: skip
    if s["best_known"] is None or not any(s["per_budget"].values()):
        lines += ["No run could be judged on the test set, so there is no table (the "
                  "trained policies are not kept)."]  # fmt: skip
    else:
        lines += [
            f"Best known test-set mean return {s['best_known']:.3f} "
            f"({s['best_known_source']}); target = best known - {s['margin']} = "
            f"{s['target']:.3f}. Each run's final answer is judged by the referee on the "
            "task's test set (its mean return over the test episodes, every run on the same "
            "seeds); IQM and mean over seeds of those means with 95 % stratified bootstrap "
            "intervals.",
        ]
    if s.get("unjudged"):
        lines += ["", "Not judged (their trained policy is not kept, so the referee cannot "
                  "play it on the test set): " + ", ".join(
                      f"{m} ({n} runs)" for m, n in s["unjudged"].items()) + "."]  # fmt: skip
    if any(s["per_budget"].values()) and s["best_known"] is not None:
        scored = s.get("score_task") is not None
        if scored:
            lines += ["", score_note(s["score_task"], s["scores_version"])]
        lines += [
            "",
            "| method | budget | seeds | IQM [95 % CI] | mean [95 % CI] | trials spent "
            "| at target |" + (" score [95 % CI] |" if scored else ""),
            "|---|---|---|---|---|---|---|" + ("---|" if scored else ""),
        ]
        for m, per in s["per_budget"].items():
            for b, p in per.items():
                sp = p["trials_spent"]
                spent = str(sp[0]) if min(sp) == max(sp) else f"{min(sp)}-{max(sp)}"
                score = f" {score_cell(p['score_IQM'])} |" if "score_IQM" in p else ""
                lines.append(f"| {m} | {b} | {p['n_seeds']} | {_ci(p['IQM'])} | {_ci(p['mean'])} "
                             f"| {spent} | {p['at_target']:.2f} |{score}")  # fmt: skip
        lines += ["", "Trials to target, on test-set values: per seed, the smallest ladder budget "
                  "whose run's final answer is at target (median over the seeds that reach it, "
                  "given when more than half do); budget-aware: the smallest budget at which at "
                  "least half the seeds' runs are at target.", "",
                  "| method | largest budget | median budget to target | seeds reaching it "
                  "| budget-aware |", "|---|---|---|---|---|"]  # fmt: skip
        for m, t in s["trials_to_target"].items():
            if not t["n_seeds"]:
                continue
            top = t["largest_budget"]
            med = f"{t['median_budget']:.0f}" if t["median_budget"] is not None else f"> {top}"
            aware = t["budget_aware"] if t["budget_aware"] is not None else f"> {top}"
            lines.append(f"| {m} | {top} | {med} | {t['reached']}/{t['n_seeds']} | {aware} |")
    text = "\n".join(lines) + "\n"
    atomic_write_text(out / "ladder.md", text)  # through no link (ilc_gym.common.folder)
    _plot(records, s, cfg, out)
    return text


def md_line(text: object) -> str:
    """``text`` on one line, safe in Markdown and the HTML it renders to (as
    :func:`agents.study.leaderboard.md_escape`, which imports this module)."""
    import html

    t = html.escape(" ".join(str(text).splitlines()).replace("\\", "\\\\"), quote=True)
    for ch in "|`*[]":
        t = t.replace(ch, "\\" + ch)
    return t


def _plot(records: list[dict[str, Any]], s: dict, cfg: LadderConfig, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    top = s["budgets"][-1]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
    colors = list(plt.cm.tab20.colors[::2]) + list(plt.cm.tab20.colors[1::2])  # 20 distinct
    ax.set_prop_cycle(color=colors)
    ax2.set_prop_cycle(color=colors)
    for m in cfg.methods:
        per = s["per_budget"].get(m, {})
        if not per:
            continue
        b = [int(k) for k in per]
        iqm = np.array([per[str(k)]["IQM"] for k in b])
        (line,) = ax.semilogx(b, iqm[:, 0], "o-", ms=3, lw=1.3, label=m)
        ax.fill_between(b, iqm[:, 1], iqm[:, 2], color=line.get_color(), alpha=0.12)
        ret = np.array([v for r in records if r["method"] == m and r["budget"] == top
                        and (v := test_mean(r)) is not None])  # fmt: skip
        if ret.size == 0:  # capped below the largest budget: not in the profile
            continue
        taus = np.linspace(s["target"] - 60, s["best_known"], 121)
        prof, lo, hi = stats.performance_profile(ret, taus, reps=500)
        ax2.plot(taus, prof, color=line.get_color(), lw=1.3, label=m)
        ax2.fill_between(taus, lo, hi, color=line.get_color(), alpha=0.15)
    if s["target"] is not None:
        ax.axhline(s["target"], color="k", ls="--", lw=0.8, label="target")
    ax.set_xlabel("trial budget of the run (log)")
    ax.set_ylabel("test-set mean return of the answer\n(IQM over seeds, 95 % CI)")
    ax.grid(True, which="both", alpha=0.3)
    ax2.set_xlabel("return threshold tau")
    ax2.set_ylabel(f"fraction of runs above tau\n(test-set means, budget {top})")
    ax2.grid(True, alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    save_figure(fig, out / "ladder.png", dpi=110)
    plt.close(fig)


def _archive_points(p: Parser, args: argparse.Namespace, argv: list[str]) -> dict[int, int]:
    """``--like-archive``: budget -> number of seeds (0 .. n-1) of the archive's ladder runs
    on the task of ``args``, restricted to ``--budgets`` if given; UsageError if the task
    has none or an option contradicts it."""
    from agents.study.archive import comparison_points, read_archive

    given = [a.split("=")[0] for a in argv]
    for opt in ("--seeds", "--seeds-large", "--small-max"):
        if opt in given:
            raise UsageError(opt, "contradicts --like-archive (the archive sets the seeds)")
    task = scores.task_key(env_kwargs_from_args(p, args))
    points = comparison_points(read_archive(), task) if task is not None else {}
    if not points:
        raise UsageError("--like-archive", "the archive has no ladder runs on this task "
                         "(it has the nominal tasks: --env TT3000DigitalILC-v0 or "
                         "TT3000ILC-v0, no other env kwargs)")  # fmt: skip
    for b, seeds in points.items():
        if seeds != list(range(len(seeds))):  # the ladder runs seeds 0 .. n-1
            raise UsageError("--like-archive", f"the archive's seeds at budget {b} are not "
                             f"0 .. n-1: {seeds}")  # fmt: skip
    for b in args.budgets or []:
        if b not in points:
            raise UsageError("--budgets", f"{b} is not an archived budget of {task} (with "
                             f"--like-archive: some of {sorted(points)})")  # fmt: skip
    return {b: len(s) for b, s in points.items()}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym ladder``; the output-folder locks it takes end with it."""
    with command_locks():
        return _main(argv)


def _main(argv: list[str] | None = None) -> int:
    """The body of :func:`main`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    p = Parser(prog="ilc-gym ladder", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument(
        "--methods", nargs="+", default=list(ALL_METHODS), metavar="METHOD",
        type=method_option(METHOD_CHOICES),
        help=f"built-in ({', '.join(METHOD_CHOICES)}), module.path:Name of your own tuner or "
        "an installed one's name (docs/own_tuner.md); default: all built-in but the -tuned",
    )  # fmt: skip
    p.add_argument("--budgets", type=int, nargs="+", default=None,
                   help=f"ILC trials per run (default {list(DEFAULT_BUDGETS)}; with "
                   "--like-archive: some of the archive's)")  # fmt: skip
    p.add_argument("--like-archive", action="store_true",
                   help="run at exactly the archive's budgets and seeds for the task (its "
                   "comparison points: ilc-gym archive show), so that ilc-gym leaderboard "
                   "compares like with like; --budgets picks some of them")  # fmt: skip
    p.add_argument("--seeds", type=int, default=10, help="seeds at budgets <= --small-max")
    p.add_argument("--seeds-large", type=int, default=5, help="seeds at larger budgets")
    p.add_argument("--small-max", type=int, default=1000)
    p.add_argument(
        "--margin",
        type=float,
        default=DEFAULT_MARGIN,
        help="return units below the best known return that count as at target",
    )
    p.add_argument(
        "--max-budget",
        nargs="*",
        default=None,
        metavar="METHOD=N",
        help="largest budget per method (default: "
        + ", ".join(f"{k}={v}" for k, v in DEFAULT_MAX_BUDGET.items())
        + "); give none to lift every cap",
    )
    p.add_argument("--out", type=Path, default=Path("runs/ladder"))
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="clear --out first if it holds another task's results (refused otherwise)",
    )
    p.add_argument("--rl-net-arch", type=int, nargs="+", default=None,
                   help="override the RL policies' hidden layers (e.g. for CI)")  # fmt: skip
    p.add_argument(
        "--no-run",
        action="store_true",
        help="run nothing: write the tables from the runs finished so far (marked partial)",
    )
    p.add_argument(
        "--executor",
        default="local",
        choices=EXECUTORS,
        help="where the jobs run: one after the other here, a process pool, or Ray tasks",
    )
    p.add_argument("--workers", type=int, default=None, help="process-pool or Ray workers")
    p.add_argument("--address", default=None, help="Ray cluster address (e.g. auto)")
    p.add_argument(
        "--shard",
        default="0/1",
        metavar="K/N",
        help="run only jobs i with i %% N == K (N processes can share --out); "
        "a later run without --shard skips them all and writes the tables",
    )
    add_env_arguments(p)
    args = p.parse_args(argv)
    try:
        shard = tuple(int(x) for x in args.shard.split("/"))
        if len(shard) != 2 or not 0 <= shard[0] < shard[1]:
            raise ValueError
    except ValueError:
        p.error(f"--shard must be K/N with 0 <= K < N, got {args.shard!r}")
    # every check before the folder is claimed: a refused command leaves no trace
    seeds_at = None
    if args.like_archive:
        seeds_at = _archive_points(p, args, argv)
        args.budgets = args.budgets or sorted(seeds_at)
    args.budgets = args.budgets or list(DEFAULT_BUDGETS)
    check_int_option(args.budgets, "--budgets", 1, BUDGET_MAX, why="trials per run")
    check_int_option(args.seeds, "--seeds", 1, EPISODES_MAX)
    check_int_option(args.seeds_large, "--seeds-large", 1, EPISODES_MAX)
    check_int_option(args.small_max, "--small-max", 1, BUDGET_MAX)
    check_real_option(args.margin, "--margin", 0.0)
    check_int_option(args.rl_net_arch, "--rl-net-arch", 1, 65536)
    check_executor_options(args)
    caps = dict(DEFAULT_MAX_BUDGET)
    cfg_methods = (*METHOD_CHOICES, *args.methods)
    if args.max_budget is not None:
        caps = {}
        for item in args.max_budget:
            name, _, n = item.partition("=")
            if name not in cfg_methods or not n.isdigit() or not 1 <= int(n) <= BUDGET_MAX:
                p.error(f"--max-budget takes METHOD=N with a method id and N in [1, "
                        f"{BUDGET_MAX}], got {item!r}")  # fmt: skip
            caps[name] = int(n)
    for m in dict.fromkeys(args.methods):
        if m in caps and caps[m] < min(args.budgets):
            raise UsageError("--max-budget", f"{m}={caps[m]} is below every --budgets value "
                             f"(smallest {min(args.budgets)}): {m} would run nothing; raise "
                             "it or drop the method")  # fmt: skip
    cfg = LadderConfig(
        methods=list(dict.fromkeys(args.methods)), budgets=sorted(set(args.budgets)),
        seeds=args.seeds, seeds_large=args.seeds_large, small_max=args.small_max,
        margin=args.margin, env_kwargs=env_kwargs_from_args(p, args),
        rl_overrides=None if args.rl_net_arch is None
        else {"policy_kwargs": {"net_arch": args.rl_net_arch}}, max_budget=caps,
        seeds_at=seeds_at,
    )  # fmt: skip
    for m in cfg.methods:  # every budget a method runs at must hold one learning run
        check_budget([m], min(cfg.budgets_of(m)), cfg.env_kwargs, "--budgets")
    check_extras(cfg.methods, "--methods")
    total = sum(b for m, b, _ in cfg.jobs())
    check_total(total, "--budgets/--seeds/--seeds-large", "the ladder's runs",
                STUDY_TRIALS_MAX)  # fmt: skip
    check_out_dir(args.out)  # the last check: it makes the folder (empty)
    # the folder belongs to one task (env kwargs, RL overrides): methods, budgets and seeds
    # may grow on a rerun, but results of another task are never mixed in
    prepare_out(args.out, {"command": "ladder", "env_kwargs": cfg.env_kwargs,
                           "rl_overrides": cfg.rl_overrides}, overwrite=args.overwrite,
                shard=shard)  # fmt: skip
    if not args.no_run and shard == (0, 1):  # the command that runs (or finishes) every job
        atomic_write_text(args.out / "command.txt", "ilc-gym ladder " + shlex.join(argv) + "\n")
    t0 = time.perf_counter()
    failures: list[dict[str, Any]] = []
    if args.no_run:
        store = job_store(cfg, args.out)
        keys = [job_key(*j) for j in cfg.jobs()]
        records = [store.load(k) for k in keys if store.done(k)]
    else:
        records = run_ladder(cfg, args.out, shard=shard, executor=args.executor,
                             workers=args.workers, address=args.address,
                             failures=failures)  # fmt: skip
    if shard[1] > 1:
        print(
            f"shard {args.shard}: {len(records)} jobs done in {time.perf_counter() - t0:.1f} s;"
            " run again without --shard for the tables"
        )
    else:
        summary = summarize(records, cfg)
        print(write_outputs(records, summary, cfg, args.out, failures))
        print(
            f"wrote {args.out}/ (ladder.md, ladder.json, timing.json, ladder.png, jobs/) in "
            f"{time.perf_counter() - t0:.1f} s; job wall time {total_wall_time(records):.1f} s"
        )
    if failures:
        print(f"ilc-gym ladder: {len(failures)} of {len(cfg.jobs())} jobs failed (the others "
              "ran; rerun the command to try these again):\n" + failures_text(failures),
              file=sys.stderr)  # fmt: skip
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
