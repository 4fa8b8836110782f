"""``ilc-gym compare``: every tuning policy on the same trial budget over several seeds.

Writes to ``--out``:

- ``results.json``: every result (gains, e_l^max history, log, evaluation) without
  wall times, so two runs with the same arguments give identical files;
- ``summary.csv``: one row per (method, seed), the evaluation metrics (no wall time);
- ``timing.json``: wall time per run (informative, never compared);
- ``table.md``: per method, mean ± std over seeds of the gains found, final e^max,
  peak e^max, monotone (fraction of seeds, tolerant to the floor), episode return,
  trials spent and wall time;
- ``e_max_vs_trial.png`` (each method's final run, one line per seed) and
  ``best_so_far.png`` (best score found vs trials spent, mean over seeds);
- ``command.txt``: the exact command; ``command.json``: its canonical config (methods,
  seeds, budget, env kwargs, RL overrides), which marks the folder as this command's;
- ``jobs/<method>__seed<seed>.json``: each job's result, written atomically the moment
  it finishes; ``optuna/<job>.db`` and ``runs/<job>/``: each job's own study and RL run.

Faults: rerunning the same command into the same ``--out`` resumes (finished jobs are
read back, unfinished ones restart from scratch), and gives the same ``results.json``
and ``summary.csv`` byte for byte; Ctrl-C stops with one line saying how many jobs were
kept and the command that resumes. An ``--out`` of another command is refused unless
``--overwrite`` (which clears it). ``--executor local|process|ray`` chooses where the
jobs run (:mod:`agents.study.executors`); the results do not depend on it.

The task: ``--env ID`` (default ``TT3000DigitalILC-v0``, the benchmark), a variant
``--preset NAME`` (:mod:`agents.tuners.presets`) and/or ``--env-kwargs JSON``; they
reach every tuner and the evaluation. Generalization to held-out model mismatch
(:mod:`agents.study.generalize`): ``--generalize`` after the comparison, or
``--generalize-from DIR`` on an existing comparison's ``results.json`` (no tuning, on
the env those results were made on), write ``generalization.{md,csv,json,png}`` to
``--out``.

Method ids: heuristic, grid, optuna-tpe, optuna-cmaes, optuna-gp, ppo, sac, td3, the
increment-mode agents ppo-inc, sac-inc, td3-inc, and ppo-tuned, sac-tuned, td3-tuned
(the hyperparameters ``ilc-gym rl-search`` found, ``agents/hyperparams/tuned/``; only
for the env ids they were searched on, and not part of the default method list).
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import io
import json
import shlex
import shutil
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents.study import scores
from agents.study.executors import EXECUTORS, run_jobs
from agents.study.generalize import (
    DEFAULT_N_DRAWS,
    DEFAULT_SPREADS,
    check_closed_loop,
    generalize_from,
)
from agents.study.jobstore import (
    JobStore,
    atomic_write_text,
    check_out_dir,
    check_tuned_result,
    prepare_out,
)
from agents.study.options import (
    add_env_arguments,
    check_budget,
    check_executor_options,
    check_extras,
    check_int_option,
    check_seed_option,
    env_kwargs_from_args,
    method_option,
    refuse_unless,
)
from agents.tuners.hyperparams import tuned_algo
from agents.tuners.methods import RL_METHODS, SEQUENTIAL_METHODS, file_key
from agents.tuners.protocol import TuningResult
from ilc_gym.common.cli import Parser, UsageError, guarded
from ilc_gym.common.folder import check_no_links, check_not_owned, lock_folder, save_figure
from ilc_gym.common.validate import EPISODES_MAX

__all__ = ["ALL_METHODS", "FULL", "METHOD_CHOICES", "QUICK", "TUNED_METHODS", "main",
           "run_comparison"]  # fmt: skip

ALL_METHODS = (
    "heuristic", "grid", "optuna-tpe", "optuna-cmaes", "optuna-gp",
    "ppo", "ppo-inc", "sac", "sac-inc", "td3", "td3-inc",
)  # fmt: skip
#: RL agents with the hyperparameters of ``ilc-gym rl-search`` (opt-in: not in the defaults)
TUNED_METHODS = ("ppo-tuned", "sac-tuned", "td3-tuned")
#: every method id ``--methods`` accepts (the sequential baselines are opt-in too)
METHOD_CHOICES = ALL_METHODS + TUNED_METHODS + SEQUENTIAL_METHODS
#: presets: trial budget per run and seeds
QUICK = {"budget": 1000, "seeds": [0, 1, 2, 3, 4]}
FULL = {"budget": 20000, "seeds": [0, 1, 2, 3, 4]}


def job_id(method: str, seed: int) -> str:
    """The name of a (method, seed) job: its result file and its run folder."""
    return f"{file_key(method)}__seed{seed}"


def job_specs(
    methods: list[str],
    seeds: list[int],
    budget: int,
    out: Path,
    env_kwargs: dict[str, Any] | None = None,
    rl_overrides: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """The (method, seed) jobs of a comparison as plain dicts
    (:func:`agents.study.executors.run_job`).

    Each Optuna job has its own SQLite file ``optuna/<job>.db`` and each RL job its own
    run folder ``runs/<job>``, so jobs share no file and run in any order or in parallel.
    """
    root = out.resolve()
    specs = []
    for method in methods:
        for seed in seeds:
            name = job_id(method, seed)
            base = method.removesuffix("-inc")
            specs.append({
                "method": method, "seed": seed, "budget": budget,
                "env_kwargs": dict(env_kwargs or {}), "rl_overrides": rl_overrides,
                "out": str(root),
                "storage": f"sqlite:///{root / 'optuna' / (name + '.db')}"
                if base.startswith("optuna") else None,
                "run_dir": str(root / "runs" / name) if base in RL_METHODS else None,
            })  # fmt: skip
    return specs


def _jobs(out: Path, specs: list[dict[str, Any]] | None = None) -> JobStore:
    """The comparison's finished jobs: ``out/jobs/<method>__seed<seed>.json``, each
    checked against its spec (method, seed, budget, env kwargs, RL overrides)."""
    what = {job_id(s["method"], s["seed"]): {k: s[k] for k in _JOB_FIELDS} for s in specs or []}
    return JobStore(out / "jobs", describe=lambda key: what.get(key, {"key": key}))


#: what a comparison's job file records of its job
_JOB_FIELDS = ("method", "seed", "budget", "env_kwargs", "rl_overrides")


def _clear_partial(out: Path, spec: dict[str, Any]) -> None:
    """Remove what an unfinished job may have left (its study, its RL folder)."""
    if spec["storage"]:
        Path(spec["storage"].removeprefix("sqlite:///")).unlink(missing_ok=True)
    if spec["run_dir"]:
        shutil.rmtree(spec["run_dir"], ignore_errors=True)


def run_comparison(
    methods: list[str],
    seeds: list[int],
    budget: int,
    out: Path,
    env_kwargs: dict[str, Any] | None = None,
    rl_overrides: dict[str, Any] | None = None,
    *,
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every (method, seed) with the same budget; return rows with results and metrics.

    Each finished job is written at once, atomically, to ``out/jobs/<job>.json``; jobs
    whose file exists are not run again (a resume), unfinished ones restart from
    scratch. Rows come back in (method, seed) order whatever the executor.
    """
    (out / "jobs").mkdir(parents=True, exist_ok=True)
    (out / "optuna").mkdir(exist_ok=True)
    specs = job_specs(methods, seeds, budget, out, env_kwargs, rl_overrides)
    store = _jobs(out, specs)
    todo = []
    for s in specs:
        key = job_id(s["method"], s["seed"])
        if not store.done(key):
            todo.append(s)
        elif tuned_algo(s["method"]) is not None:  # only those record their YAML's hash
            sha = store.load(key)["result"].get("extra", {}).get("hyperparams_sha256")
            check_tuned_result(s["method"], sha, f"job {key}")
    for spec in todo:
        _clear_partial(out, spec)
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="compare", unit="run",
               file=sys.stderr, disable=not progress)  # fmt: skip

    def on_done(row: dict[str, Any]) -> None:
        store.save(job_id(row["method"], row["seed"]), row)
        bar.update(1)

    try:
        run_jobs(todo, on_done, executor=executor, workers=workers, address=address)
    finally:
        bar.close()
    rows = []
    for spec in specs:
        d = store.load(job_id(spec["method"], spec["seed"]))
        rows.append({"method": d["method"], "seed": d["seed"],
                     "result": TuningResult.from_dict(d["result"]), "eval": d["eval"],
                     "test": d.get("test")})  # fmt: skip
    return rows


def count_finished(out: Path, methods: list[str], seeds: list[int]) -> int:
    """How many of the comparison's jobs have a result file in ``out``."""
    store = _jobs(out)
    return sum(store.exists(job_id(m, s)) for m in methods for s in seeds)


def _fmt(values: list[float], fmt: str = ".3g") -> str:
    a = np.asarray(values, dtype=float)
    std = a.std() if np.ptp(a) > 0 else 0.0  # identical values: exactly 0, not round-off
    return f"{a.mean():{fmt}} ± {std:{fmt}}"


def _final_gains(ev: dict[str, Any]) -> np.ndarray:
    g = np.asarray(ev["gains"], dtype=float)
    return g[-1] if g.ndim == 2 else g


def write_outputs(
    rows: list[dict[str, Any]], out: Path, budget: int, env_kwargs: dict[str, Any] | None = None
) -> str:
    """Write JSON, CSV, markdown table and plots; return the table text. With the env
    kwargs of a task that has normalized-score references, the table has a score column."""
    out.mkdir(parents=True, exist_ok=True)
    det = [
        {"method": r["method"], "seed": r["seed"],
         "result": r["result"].to_dict(include_wall_time=False), "eval": r["eval"],
         **({"test": r["test"]} if r.get("test") is not None else {})}
        for r in rows
    ]  # fmt: skip
    atomic_write_text(out / "results.json", json.dumps(det, indent=1))
    timing = [{"method": r["method"], "seed": r["seed"], "wall_time": r["result"].wall_time}
              for r in rows]  # fmt: skip
    atomic_write_text(out / "timing.json", json.dumps(timing, indent=1))
    keys = ["e0", "final_e_max", "peak_e_max", "monotone", "monotone_tol", "diverged",
            "episode_return"]  # fmt: skip
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "seed", "Kp", "Kv", "Lp", "Lv", "schedule", *keys, "trials_spent",
                "test_mean", "test_se"])  # fmt: skip
    for r in rows:
        g = _final_gains(r["eval"])
        t = r.get("test") or {}
        w.writerow([r["method"], r["seed"], *[f"{x:.6g}" for x in g],
                    r["result"].is_schedule, *[r["eval"][k] for k in keys],
                    r["result"].trials_spent, t.get("mean", ""), t.get("se", "")])  # fmt: skip
    atomic_write_text(out / "summary.csv", buf.getvalue())
    methods = list(dict.fromkeys(r["method"] for r in rows))
    judged = all(r.get("test") is not None for r in rows)
    lines = [
        f"Budget: {budget} ILC trials per run; mean ± std over seeds "
        f"{sorted({r['seed'] for r in rows})}. RL gains: the last trial of the schedule. "
        + (
            "Return: each run's answer judged on the task's test set (its mean return over "
            f"{rows[0]['test']['n']} test episodes, the same for every run); e^max and "
            "monotone: one display episode at reset seed 0."
            if judged
            else "Return: one episode at reset seed 0."
        ),
        "",
        "| method | Kp | Kv | Lp | Lv | final e^max [rad] | peak e^max [rad] | monotone "
        f"| {'test-set return' if judged else 'episode return'} | trials spent "
        "| wall time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    task = scores.task_key(env_kwargs) if env_kwargs is not None else None
    if task is not None:  # the normalized score next to the raw return
        lines[0] += (f" Score: the normalized score (version {scores.SCORES_VERSION}, "
                     "agents/study/scores.json): 0 the centre of the action box, 1 the best "
                     f"known policy of {task}.")  # fmt: skip
        lines[2] = lines[2].replace(" return |", " return | score |")
        lines[3] += "---|"
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        gs = np.stack([_final_gains(r["eval"]) for r in rs])
        ev = [r["eval"] for r in rs]
        ret = [r["test"]["mean"] if judged else r["eval"]["episode_return"] for r in rs]
        cells = [_fmt(gs[:, j].tolist()) for j in range(4)]
        cells += [
            _fmt([e["final_e_max"] for e in ev]),
            _fmt([e["peak_e_max"] for e in ev]),
            f"{np.mean([e['monotone_tol'] for e in ev]):.2f}",
            _fmt(ret, ".4g"),
            *(
                [_fmt([scores.normalized_score(task, x) for x in ret], ".3f")]
                if task is not None
                else []
            ),
            _fmt([r["result"].trials_spent for r in rs], ".4g"),
            _fmt([r["result"].wall_time for r in rs], ".2f"),
        ]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    table = "\n".join(lines) + "\n"
    atomic_write_text(out / "table.md", table)
    _plots(rows, methods, out, budget)
    return table


def _best_so_far(res: TuningResult, grid: np.ndarray) -> np.ndarray:
    pts = sorted((e["trials_spent"], e["score"]) for e in res.log if "score" in e)
    y = np.full(grid.shape, np.nan)
    best = -np.inf
    j = 0
    for i, x in enumerate(grid):
        while j < len(pts) and pts[j][0] <= x:
            best = max(best, pts[j][1])
            j += 1
        if np.isfinite(best):
            y[i] = best
    return y


def _plots(rows: list[dict[str, Any]], methods: list[str], out: Path, budget: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(methods)
    cols = min(n, 4)
    nr = int(np.ceil(n / cols))
    fig, axes = plt.subplots(nr, cols, figsize=(3.6 * cols, 2.8 * nr), squeeze=False, sharey=True)
    for ax, m in zip(axes.flat, methods, strict=False):
        for r in rows:
            if r["method"] == m:
                e = np.asarray(r["eval"]["e_max"])
                ax.semilogy(np.arange(len(e)), e, lw=1, label=f"seed {r['seed']}")
        ax.set_title(m, fontsize=9)
        ax.set_xlabel("trial l")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    axes[0, 0].set_ylabel("e_l^max [rad]")
    fig.tight_layout()
    save_figure(fig, out / "e_max_vs_trial.png", dpi=110)
    plt.close(fig)

    grid = np.linspace(0, budget, 201)
    fig, ax = plt.subplots(figsize=(8.5, 4.2))
    for m in methods:
        ys = np.stack([_best_so_far(r["result"], grid) for r in rows if r["method"] == m])
        with warnings.catch_warnings():  # all-NaN columns before a method's first result
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(ys, axis=0)
        (line,) = ax.plot(grid, mean, label=m, lw=1.3)
        test = [r["test"]["mean"] for r in rows if r["method"] == m and r.get("test")]
        if test:  # the verdict: the answers' test-set means, at the budget
            ax.errorbar([budget], [np.mean(test)], yerr=[[np.mean(test) - min(test)],
                        [max(test) - np.mean(test)]], fmt="o", color=line.get_color(),
                        capsize=3)  # fmt: skip
    ax.set_xlabel("ILC trials spent")
    ax.set_ylabel("return")
    ax.set_title("lines: the tuners' own best episode so far (RL: training episodes), "
                 "mean over seeds; dots: the answers' test-set means (mean, min to max)",
                 fontsize=7)  # fmt: skip
    ax.grid(True, alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="center right", fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0, 0.8, 1))
    save_figure(fig, out / "best_so_far.png", dpi=110)
    plt.close(fig)


def _parser() -> Parser:
    p = Parser(prog="ilc-gym compare", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"quick preset: budget {QUICK['budget']}, seeds {QUICK['seeds']}",
    )
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds (default 0..4)")
    p.add_argument(
        "--budget",
        type=int,
        default=None,
        help=f"ILC trials per run (default {FULL['budget']}, quick {QUICK['budget']})",
    )
    p.add_argument(
        "--methods",
        nargs="+",
        default=None,
        type=method_option(METHOD_CHOICES),
        metavar="METHOD",
        help=f"methods: built-in ({', '.join(METHOD_CHOICES)}), module.path:Name of your own "
        "tuner or an installed one's name (docs/own_tuner.md); default: all built-in but "
        "the -tuned ones; with --generalize-from: all in results.json",
    )
    p.add_argument("--out", type=str, default="runs/compare",
                   help="output folder; rerunning the same command there resumes it")  # fmt: skip
    p.add_argument("--overwrite", action="store_true",
                   help="clear an --out that holds another command's results first")  # fmt: skip
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="where the (method, seed) jobs run: one after the other (local), a "
                   "process pool (process) or Ray tasks (ray, needs the [ray] extra); "
                   "the results are the same bit for bit")  # fmt: skip
    p.add_argument("--workers", type=int, default=None,
                   help="parallel jobs for process/ray (default: the CPU count)")  # fmt: skip
    p.add_argument("--address", default=None,
                   help="Ray cluster address (e.g. ray://head:10001 or auto); default: start "
                   "a local Ray instance")  # fmt: skip
    add_env_arguments(p)
    p.add_argument("--rl-net-arch", type=int, nargs="+", default=None,
                   help="override the RL policies' hidden layers (e.g. for CI)")  # fmt: skip
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    g = p.add_argument_group("generalization to held-out model mismatch")
    g.add_argument(
        "--generalize",
        action="store_true",
        help="after the comparison, replay its results on held-out mismatch draws",
    )
    g.add_argument(
        "--generalize-from",
        type=Path,
        default=None,
        metavar="DIR",
        help="only replay DIR/results.json (no tuning); output to --out",
    )
    g.add_argument(
        "--spreads",
        type=float,
        nargs="+",
        default=None,
        help=f"relative mismatch spreads (default {list(DEFAULT_SPREADS)})",
    )
    g.add_argument(
        "--n-draws",
        type=int,
        default=None,
        help=f"held-out draws per spread (default {DEFAULT_N_DRAWS})",
    )
    g.add_argument(
        "--closed-loop",
        action="store_true",
        help="also roll out the saved RL models closed loop on each draw (slow); a model "
        "is loaded only by its recorded path inside the folder and with its recorded sha256",
    )
    g.add_argument(
        "--trust-code",
        action="store_true",
        help="with --closed-loop: load the saved models (pickles, which can run code) of a "
        "folder this command did not write (--generalize-from DIR), or recorded without a "
        "sha256; only for folders you trust (docs/security.md)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym compare`` (one error path: :mod:`ilc_gym.common.cli`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return guarded("ilc-gym compare", _main, argv)


def _check_args(args: argparse.Namespace) -> None:
    """The checks of the options alone and of their combination (before any folder is
    touched); fills in the defaults of ``--spreads`` and ``--n-draws``."""
    generalizing = args.generalize or args.generalize_from is not None
    for option, value in (("--spreads", args.spreads), ("--n-draws", args.n_draws)):
        refuse_unless(value is not None, option, generalizing,
                      "with --generalize or --generalize-from")  # fmt: skip
    check_int_option(args.n_draws, "--n-draws", 1, EPISODES_MAX,
                     why="held-out draws per spread")  # fmt: skip
    args.spreads = list(DEFAULT_SPREADS) if args.spreads is None else args.spreads
    args.n_draws = DEFAULT_N_DRAWS if args.n_draws is None else args.n_draws
    if any(not (0 < s < 1) for s in args.spreads):
        raise UsageError("--spreads", f"must lie in (0, 1), got {args.spreads}")
    check_executor_options(args)
    refuse_unless(args.closed_loop, "--closed-loop", generalizing,
                  "with --generalize or --generalize-from")  # fmt: skip
    refuse_unless(args.trust_code, "--trust-code", args.closed_loop,
                  "with --closed-loop (the saved models it loads)")  # fmt: skip
    if args.executor == "ray" and importlib.util.find_spec("ray") is None:
        raise UsageError("--executor", "ray needs Ray: pip install 'ilc-gym[ray]'")
    if args.generalize_from is not None:
        if not (args.generalize_from / "results.json").is_file():
            raise UsageError("--generalize-from", f"{args.generalize_from} has no results.json")
        check_no_links(args.generalize_from, "--generalize-from")  # nothing read from elsewhere
        # only DIR/results.json is replayed: the options of a tuning run do nothing
        unused = {"--quick": args.quick, "--budget": args.budget is not None,
                  "--seeds": args.seeds is not None, "--env": args.env is not None,
                  "--preset": args.preset is not None, "--env-kwargs": args.env_kwargs != "{}",
                  "--rl-net-arch": args.rl_net_arch is not None,
                  "--executor": args.executor != "local", "--generalize": args.generalize,
                  "--overwrite": args.overwrite}  # fmt: skip
        for option, used in unused.items():
            refuse_unless(used, option, False, "to a comparison that tunes, not with "
                          "--generalize-from (which replays DIR/results.json)")  # fmt: skip
    elif args.quick and args.budget is not None and args.seeds is not None:
        raise UsageError("--quick", "sets --budget and --seeds, and both are given; drop it")


def _main(argv: list[str]) -> int:
    p = _parser()
    args = p.parse_args(argv)
    _check_args(args)
    if args.generalize_from is not None:
        t0 = time.perf_counter()
        out = check_out_dir(args.out)
        if args.closed_loop:  # the saved models' checks, before the folder is claimed
            try:
                check_closed_loop(args.generalize_from, args.methods, trust_code=args.trust_code)
            except ValueError as exc:
                raise UsageError("--generalize-from", str(exc)) from None
        check_not_owned(out, "--out", "compare")
        lock_folder(out, command="compare --generalize-from")
        atomic_write_text(out / "command.txt", "ilc-gym compare " + shlex.join(argv) + "\n")
        try:
            table = generalize_from(
                args.generalize_from, out, tuple(args.spreads), args.n_draws, args.methods,
                closed_loop=args.closed_loop, trust_code=args.trust_code,
            )  # fmt: skip
        except ValueError as exc:
            raise UsageError("--generalize-from", str(exc)) from None
        print(table)
        print(f"wrote {out}/generalization.{{md,csv,json,png}} in "
              f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
        return 0
    methods = list(dict.fromkeys(args.methods or ALL_METHODS))
    preset = QUICK if args.quick else FULL
    budget = args.budget if args.budget is not None else preset["budget"]
    seeds = list(dict.fromkeys(args.seeds if args.seeds is not None else preset["seeds"]))
    if budget < 1:
        raise UsageError("--budget", f"must be >= 1, got {budget}")
    check_seed_option(seeds, "--seeds")
    rl = [m for m in methods if m.split("-")[0] in ("ppo", "sac", "td3")]
    refuse_unless(args.rl_net_arch is not None, "--rl-net-arch", bool(rl),
                  "to the RL methods (ppo, sac, td3 and their variants), and --methods has "
                  "none")  # fmt: skip
    check_extras(methods, "--methods")
    env_kwargs = env_kwargs_from_args(p, args)
    check_budget(methods, budget, env_kwargs)
    check_int_option(args.rl_net_arch, "--rl-net-arch", 1, 65536)
    overrides = (
        None if args.rl_net_arch is None else {"policy_kwargs": {"net_arch": args.rl_net_arch}}
    )
    out = check_out_dir(args.out)  # the last check: it makes the folder (empty)
    config = {"command": "compare", "methods": methods, "seeds": seeds, "budget": budget,
              "env_kwargs": env_kwargs, "rl_overrides": overrides}  # fmt: skip
    resumed = prepare_out(out, config, overwrite=args.overwrite)
    atomic_write_text(out / "command.txt", "ilc-gym compare " + shlex.join(argv) + "\n")
    n_jobs = len(methods) * len(seeds)
    if resumed:
        print(f"resuming {out}: {count_finished(out, methods, seeds)} of {n_jobs} jobs done",
              file=sys.stderr)  # fmt: skip
    t0 = time.perf_counter()
    try:
        rows = run_comparison(
            methods, seeds, budget, out, env_kwargs, overrides,
            executor=args.executor, workers=args.workers, address=args.address,
        )  # fmt: skip
    except KeyboardInterrupt:
        kept = count_finished(out, methods, seeds)
        resume = shlex.join(["ilc-gym", "compare", *[a for a in argv if a != "--overwrite"]])
        print(f"ilc-gym compare: interrupted; kept {kept} of {n_jobs} jobs in {out}/jobs; "
              f"resume with: {resume}", file=sys.stderr)  # fmt: skip
        return 130
    table = write_outputs(rows, out, budget, env_kwargs)
    print(table)
    if args.generalize:
        print(generalize_from(out, out, tuple(args.spreads), args.n_draws,
                              closed_loop=args.closed_loop, trust_code=args.trust_code,
                              own=True))  # fmt: skip
    print(f"wrote {out}/ (table.md, summary.csv, results.json, plots) in "
          f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
