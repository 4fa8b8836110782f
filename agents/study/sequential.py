"""``ilc-gym sequential``: does changing the gains during learning beat the best constants?

On each task (``--tasks``: the digital benchmark, the paper's idealized task
``TT3000ILC-v0``, and the digital task's robot family), the study fits three policies
with the same CMA-ES and the same budget on *training* episodes
(:mod:`agents.tuners.sequential`, warm-started at :data:`WARM_START`, step
``--sigma0``):

- ``cmaes-constant``: constant gains (the control: what the same search finds
  without sequencing);
- ``cmaes-schedule``: a two-phase open-loop schedule (two gain vectors and the switch
  trial);
- ``cmaes-switch``: the closed-loop switch rule (the ``high`` gains until the error
  falls below a fitted threshold, then the ``low`` gains);

and, with ``--rl``, RL agents in the env's **residual** action mode (the action is a
log-factor within ``--residual-decades`` of the warm start, so an untrained policy
plays about those gains) trained for ``--rl-timesteps`` env steps.

Everything is then judged on episodes none of them was fitted on, paired with the
task's best constant gains :data:`BEST_CONSTANTS` on the same episodes (selected on the
validation set: ``experiments/best_constants.py``, ``experiments/v0_recheck.py``): the
digital task on its test set (128 reset seeds of :mod:`ilc_gym.envs.splits`);
``TT3000ILC-v0`` (deterministic) on its one test episode; the robot family on its
held-out draws 0 .. 15, each with reset seeds 9000 .. 9002 (the ``ilc-gym headroom``
scoring), after fitting on the training split's robots. Training episodes are the
tuner's :meth:`~agents.tuners.plugins.Task.training_seeds`, disjoint from these.

Per task and row: mean, IQM with a 95 % stratified bootstrap interval, the normalized
score of the mean (:mod:`agents.study.scores`), and the paired difference from the best
constants (mean, standard error, z). Outputs in ``--out``: ``sequential.md``,
``sequential.json`` (every held-out return and policy), ``sequential.png`` (per task,
the mean e_l^max against trial of each row on the held-out episodes), ``command.txt``,
``timing.json`` (wall time of every piece, informative) and ``jobs/`` (each finished
fit or evaluation, atomic and checked: a rerun of the same command resumes).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.study import scores, stats
from agents.study.jobstore import JobStore, check_out_dir, prepare_out, write_json_atomic
from agents.study.options import (
    check_int_option,
    check_real_option,
    check_seed_option,
    check_total,
    refuse_unless,
)
from agents.tuners.budget import Episodes
from agents.tuners.evaluate import policy_episodes, rollout_episodes, split_seeds
from agents.tuners.policies import ConstantGains, policy_from_dict
from agents.tuners.protocol import EnvConfig
from ilc_gym.common.cli import Parser, UsageError
from ilc_gym.common.folder import atomic_write_text, command_locks, save_figure
from ilc_gym.common.validate import (
    BUDGET_MAX,
    COUNT_MAX,
    EPISODES_MAX,
    GENERATIONS_MAX,
    POPSIZE_MAX,
    STUDY_TRIALS_MAX,
)
from ilc_gym.envs.splits import FAMILY_TEST_DRAWS, FAMILY_TEST_SEEDS

__all__ = ["BEST_CONSTANTS", "TASKS", "WARM_START", "SequentialConfig", "main", "run_study"]

DIGITAL, V0 = "TT3000DigitalILC-v0", "TT3000ILC-v0"
#: the best constants of the digital task (experiments/results/best_constants.json)
BEST_DIGITAL = (4577.043583807399, 106.2716967046864, 5297.256525271286, 35.77575464195349)
#: the best constants of TT3000ILC-v0 (experiments/results/v0_recheck.json)
BEST_V0 = (19.451679693374118, 20.0, 20.0, 19.28677670177836)
#: task -> (the gains every fit and every residual RL run starts from, where they come
#: from): the constants the study was first built around (on the nominal tasks the best
#: single episode of a committed run; a start only, never a baseline)
WARM_START: dict[str, tuple[tuple[float, ...], str]] = {
    "digital": (
        (3528.342200436486, 105.05556097171699, 3428.0676446224734, 51.13116065492406),
        "experiments/results/ladder_digital: optuna-tpe budget 20000 seed 4 (the best "
        "single episode at reset seed 0)",
    ),
    "v0": (
        (19.9782592, 20.0, 20.0, 19.075),
        "experiments/results/v0_optimum: the ladder's best, refined by a coordinate search",
    ),
    "family": (
        (5509.407713336438, 143.90109043195318, 2427.6708139308307, 34.94800130846756),
        "experiments/results/headroom_digital: the robust gains (CMA-ES on 8 training robots)",
    ),
}
#: task -> (its best constant gains (Kp, Kv, Lp, Lv), where they come from): the
#: baseline every row is paired with
BEST_CONSTANTS: dict[str, tuple[tuple[float, ...], str]] = {
    "digital": (
        BEST_DIGITAL,
        "experiments/results/best_constants.json: the best validation mean of every "
        "committed constant answer, polished on training episodes",
    ),
    "v0": (
        BEST_V0,
        "experiments/results/v0_recheck.json: the best constants, polished by a "
        "multi-start local search from the committed ones",
    ),
    "family": WARM_START["family"],
}
TASKS = tuple(BEST_CONSTANTS)
#: what the evaluation pieces are judged on (recorded in their job files)
JUDGED_ON = "test set (ilc_gym.envs.splits); robot family: held-out draws 0-15 x seeds 9000-9002"
FITS = ("cmaes-constant", "cmaes-schedule", "cmaes-switch")
RL_ALGOS = ("ppo", "sac", "td3")
#: a line under a task's heading
NOTES = {
    "v0": "The fits start at the warm start and answer it. A multi-start search over "
    "the whole range of the switch trial finds better policies of this task: "
    "`experiments/results/v0_recheck.md`."
}
#: the robot family's test set (:mod:`ilc_gym.envs.splits`): held-out draws x seeds
EVAL_SEED = FAMILY_TEST_SEEDS[0]
FAMILY_DRAWS, FAMILY_EVAL_SEEDS = FAMILY_TEST_DRAWS, len(FAMILY_TEST_SEEDS)


@dataclass(frozen=True)
class SequentialConfig:
    """The study's settings (``--help`` of ``ilc-gym sequential``)."""

    tasks: tuple[str, ...] = TASKS
    generations: int = 40
    popsize: int = 10
    sigma0: float = 0.15
    n_train_digital: int = 16
    n_train_family: int = 8
    rl: tuple[str, ...] = ()
    rl_tasks: tuple[str, ...] = ("digital",)
    rl_timesteps: int = 20_000
    rl_seeds: int = 2
    residual_decades: float = 1.0
    seed: int = 0

    def n_train(self, task: str) -> int:
        return {"digital": self.n_train_digital, "v0": 1, "family": self.n_train_family}[task]

    def fit_kwargs(self, task: str) -> dict[str, Any]:
        """The env the policies are fitted on."""
        if task == "family":
            return {"env_id": DIGITAL, "robot_family": "train"}
        return {"env_id": DIGITAL if task == "digital" else V0}

    def eval_sets(self, task: str) -> list[tuple[dict[str, Any], list[int]]]:
        """(env kwargs, reset seeds) of the held-out episodes, in the table's order."""
        if task == "family":
            seeds = list(range(EVAL_SEED, EVAL_SEED + FAMILY_EVAL_SEEDS))
            return [({"env_id": DIGITAL, "robot_family": "heldout", "heldout_index": i}, seeds)
                    for i in range(FAMILY_DRAWS)]  # fmt: skip
        kw = {"env_id": V0 if task == "v0" else DIGITAL}
        return [(kw, split_seeds(kw, "test"))]  # the task's test set

    def budget(self, task: str, method: str) -> int:
        """Trials of one fit: every generation plays popsize x n_train episodes, the first
        also the start's n_train."""
        horizon = EnvConfig.from_env_kwargs(self.fit_kwargs(task), check=False).horizon
        pop = self.popsize if method != "cmaes-constant" else max(4, self.popsize - 2)
        return (self.generations * pop + 1) * self.n_train(task) * horizon  # + the start


def _score_key(task: str) -> str:
    return {"digital": DIGITAL, "v0": V0, "family": scores.FAMILY}[task]


# -- pieces ----------------------------------------------------------------------------
def fit_piece(cfg: SequentialConfig, task: str, method: str) -> dict[str, Any]:
    """One CMA-ES fit on the task's training episodes; the policy it answers with."""
    from agents.tuners.methods import run_tuner
    from agents.tuners.sequential import SequentialConfig as FitConfig
    from agents.tuners.sequential import SequentialTuner

    kind = method.removeprefix("cmaes-")
    pop = cfg.popsize if kind != "constant" else max(4, cfg.popsize - 2)
    tuner = SequentialTuner(kind, FitConfig(
        n_train=cfg.n_train(task), popsize=pop, sigma0=cfg.sigma0,
        start=WARM_START[task][0], max_generations=cfg.generations))  # fmt: skip
    res = run_tuner(tuner, cfg.budget(task, method), cfg.seed, cfg.fit_kwargs(task))
    policy = res.policy or ConstantGains(res.gains).to_dict()
    n = cfg.n_train(task)
    log = res.log
    means = [float(np.mean([e["score"] for e in log[i : i + n]])) for i in range(0, len(log), n)]
    return {"task": task, "method": method, "policy": policy, "trials_spent": res.trials_spent,
            "budget": res.budget, "training_mean": max(means), "n_train": n,
            "candidates": len(means)}  # fmt: skip


def _episodes_of(policy: dict[str, Any], kw: dict[str, Any], seeds: list[int]) -> Episodes:
    return policy_episodes(policy_from_dict(policy), EnvConfig.from_env_kwargs(kw), seeds)


def _record(eps: list[Episodes]) -> dict[str, Any]:
    return {"returns": [float(x) for ep in eps for x in ep.returns],
            "mean_e_max": np.mean(np.concatenate([ep.e_max for ep in eps]), axis=0).tolist(),
            "diverged": int(sum(int(ep.diverged.sum()) for ep in eps))}  # fmt: skip


def eval_piece(cfg: SequentialConfig, task: str, policy: dict[str, Any]) -> dict[str, Any]:
    """The policy's held-out episodes (returns in :meth:`SequentialConfig.eval_sets` order)."""
    return _record([_episodes_of(policy, kw, seeds) for kw, seeds in cfg.eval_sets(task)])


def rl_piece(cfg: SequentialConfig, task: str, algo: str, seed: int, out: Path) -> dict[str, Any]:
    """Train ``algo`` in the residual mode around the best constants, then its held-out
    episodes (deterministic policy, closed loop). The model is saved through no link
    (:func:`agents.tuners.model_files.save_model`), its path and sha256 recorded."""
    from agents.tuners.model_files import save_model
    from agents.tuners.rl import RLTuner

    base = list(WARM_START[task][0])
    res_kw = {"action_mode": "residual", "base_gains": base,
              "residual_decades": cfg.residual_decades}  # fmt: skip
    tuner = RLTuner(algo, "residual", hyperparams={"n_timesteps": cfg.rl_timesteps},
                    torch_threads=1)  # fmt: skip
    fit_kw = {**cfg.fit_kwargs(task), **res_kw}
    res = tuner.tune(cfg.rl_timesteps + 40, seed, {k: v for k, v in fit_kw.items()
                                                   if k != "action_mode"})  # fmt: skip
    eps = [rollout_episodes(tuner.model, EnvConfig.from_env_kwargs({**kw, **res_kw}), seeds)
           for kw, seeds in cfg.eval_sets(task)]  # fmt: skip
    model = save_model(tuner.model, out, f"models/{task}__{algo}-res__s{seed}.zip")
    first = np.concatenate([ep.gains[:, 0] for ep in eps])
    last = np.concatenate([ep.gains[:, -1] for ep in eps])
    return {**_record(eps), "trials_spent": res.trials_spent, "model": model["path"],
            "model_sha256": model["sha256"],
            "mean_log10_factor_first": np.mean(np.log10(first / base), axis=0).tolist(),
            "mean_log10_factor_last": np.mean(np.log10(last / base), axis=0).tolist()}  # fmt: skip


# -- the study ---------------------------------------------------------------------------
def run_study(cfg: SequentialConfig, out: Path, *, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) every piece under ``out/jobs``; return every record by task."""
    # a fit is a fit wherever it is judged; the pieces that judge say on what
    store = JobStore(out / "jobs", describe=lambda key: {"key": key} if key.startswith("fit__")
                     else {"key": key, "judged_on": JUDGED_ON})  # fmt: skip
    walls: dict[str, float] = {}
    t_start = time.perf_counter()
    n_rl = len(cfg.rl) * cfg.rl_seeds
    n_pieces = sum(1 + 2 * len(FITS) + (n_rl if t in cfg.rl_tasks else 0) for t in cfg.tasks)
    done = [0]

    def piece(key: str, job: Any) -> Any:
        t0 = time.perf_counter()
        res, ran = store.run(key, job)
        done[0] += 1
        if ran:
            walls[key] = time.perf_counter() - t0
        if progress:
            state = f"{time.perf_counter() - t0:.1f} s" if ran else "done before, skipped"
            total = time.perf_counter() - t_start
            print(f"[{done[0]}/{n_pieces}] {key} ({state}; total {total:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip
        return res

    results: dict[str, Any] = {}
    for task in cfg.tasks:
        best = ConstantGains(BEST_CONSTANTS[task][0]).to_dict()
        rows: dict[str, Any] = {"best-constants": {
            "policy": best, **piece(f"eval__{task}__best-constants",
                                    lambda t=task, b=best: eval_piece(cfg, t, b))}}  # fmt: skip
        for m in FITS:
            fit = piece(f"fit__{task}__{m}", lambda t=task, m=m: fit_piece(cfg, t, m))
            ev = piece(f"eval__{task}__{m}", lambda t=task, f=fit: eval_piece(cfg, t, f["policy"]))
            rows[m] = {**fit, **ev}
        if task in cfg.rl_tasks:
            for algo in cfg.rl:
                runs = [piece(f"rl__{task}__{algo}-res__s{s}",
                              lambda t=task, a=algo, s=s: rl_piece(cfg, t, a, s, out))
                        for s in range(cfg.rl_seeds)]  # fmt: skip
                for s, r in enumerate(runs):
                    rows[f"{algo}-res s{s}"] = r
        results[task] = rows
    old = out / "timing.json"
    if walls:
        import json

        prev = json.loads(old.read_text()) if old.is_file() else {}
        write_json_atomic(old, {**prev, **walls})
    return results


def summarize(results: dict[str, Any], cfg: SequentialConfig) -> dict[str, Any]:
    """Per task and row: mean, IQM [95 % CI], normalized score, paired difference."""
    out: dict[str, Any] = {}
    for task, rows in results.items():
        n_sets = len(cfg.eval_sets(task))
        base = np.asarray(rows["best-constants"]["returns"])
        seq = max(("cmaes-schedule", "cmaes-switch"), key=lambda m: np.mean(rows[m]["returns"]))
        ref = np.asarray(rows[seq]["returns"])
        table = {}
        for name, r in rows.items():
            x = np.asarray(r["returns"])
            # one column per held-out draw (the bootstrap's strata), one row per seed
            grid = x.reshape(n_sets, -1).T
            point, lo, hi = stats.stratified_bootstrap_ci(grid, stats.iqm, reps=2000, seed=0)
            table[name] = {
                "mean": float(x.mean()), "iqm": [point, lo, hi],
                "score": scores.normalized_score(_score_key(task), float(x.mean())),
                **_paired(x - base, ""),
                "n": len(x), "diverged": r.get("diverged", 0),
                "vs_sequential": seq, **_paired(x - ref, "seq_"),
            }  # fmt: skip
        out[task] = table
    return out


def _paired(d: np.ndarray, prefix: str) -> dict[str, Any]:
    se = float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else 0.0
    return {f"{prefix}diff": float(d.mean()), f"{prefix}diff_se": se,
            f"{prefix}z": float(d.mean() / se) if se > 0 else None}  # fmt: skip


def _fmt_policy(p: dict[str, Any]) -> str:
    g = lambda v: "(" + ", ".join(f"{x:.3g}" for x in v) + ")"  # noqa: E731
    if p["kind"] == "constant":
        return g(p["gains"])
    if p["kind"] == "phase_schedule":
        return f"{g(p['phases'][0])} for trials 0-{p['switch_at'][0] - 1}, then {g(p['phases'][1])}"
    return f"{g(p['high'])} until e < {p['threshold']:.3g} rad, then {g(p['low'])}"


def render(results: dict[str, Any], summary: dict[str, Any], cfg: SequentialConfig) -> str:
    n_test = len(cfg.eval_sets("digital")[0][1])
    names = {"digital": f"{DIGITAL} ({n_test} test seeds)",
             "v0": f"{V0} (deterministic: one episode)",
             "family": f"robot family ({FAMILY_DRAWS} held-out draws x {FAMILY_EVAL_SEEDS} "
                       "seeds)"}  # fmt: skip
    lines = ["# Sequential tuning against the best constant gains", "",
             "Returns on episodes no fit has seen (the digital task and TT3000ILC-v0: their "
             "test sets; the robot family: its held-out draws); `score` is the normalized "
             "score of the mean (0: the centre "
             "of the action box, 1: the best known policy, `agents/study/scores.json`); "
             "`paired diff` is the mean difference from the best constants on the same "
             "episodes, with its standard error and z; `vs sequential` the same against "
             "the better of the schedule and the switch rule.", ""]  # fmt: skip
    for task, table in summary.items():
        lines += [f"## {names[task]}", "", *([NOTES[task], ""] if task in NOTES else []),
                  "| policy | mean | IQM [95 % CI] | score | paired diff ± SE | z "
                  "| vs sequential ± SE | fit trials |",
                  "|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for name, s in table.items():
            r = results[task][name]
            z = "" if s["z"] is None else f"{s['z']:.1f}"
            lo, hi = s["iqm"][1:]
            diff = "" if name == "best-constants" else f"{s['diff']:+.3f} ± {s['diff_se']:.3f}"
            vs = ("" if name == s["vs_sequential"]
                  else f"{s['seq_diff']:+.3f} ± {s['seq_diff_se']:.3f}")  # fmt: skip
            lines.append(f"| {name} | {s['mean']:.3f} | {s['iqm'][0]:.3f} [{lo:.3f}, {hi:.3f}] "
                         f"| {s['score']:.3f} | {diff} | {z} | {vs} | "
                         f"{r.get('trials_spent', '')} |")  # fmt: skip
        lines += ["", "Policies:", ""]
        for name, r in results[task].items():
            if "policy" in r:
                lines.append(f"- {name}: {_fmt_policy(r['policy'])}")
        lines.append("")
    return "\n".join(lines)


def plot(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 3.8), squeeze=False)
    for ax, (task, rows) in zip(axes[0], results.items(), strict=True):
        for name, r in rows.items():
            if "-res s" in name and not name.endswith("s0"):
                continue
            ax.semilogy(np.arange(1, len(r["mean_e_max"]) + 1), r["mean_e_max"], label=name)
        ax.set_title(task)
        ax.set_xlabel("trial")
        ax.set_ylabel("mean e_l^max [rad], held out")
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)  # through no link
    plt.close(fig)


def _config(a: argparse.Namespace, d: SequentialConfig) -> SequentialConfig:
    """The study's settings from the parsed options, every one checked (bounds, and
    options that would do nothing) before anything touches ``--out``."""
    tasks = tuple(dict.fromkeys(a.tasks))
    rl = tuple(dict.fromkeys(a.rl))
    for name in ("rl_timesteps", "rl_seeds", "rl_tasks", "residual_decades"):
        option = f"--{name.replace('_', '-')}"
        refuse_unless(getattr(a, name) is not None, option, bool(rl),
                      "with --rl (the residual RL runs)")  # fmt: skip
    rl_tasks = tuple(dict.fromkeys(a.rl_tasks or d.rl_tasks))
    if rl and not set(rl_tasks) <= set(tasks):
        outside = sorted(set(rl_tasks) - set(tasks))
        raise UsageError("--rl-tasks", f"{', '.join(outside)} not among --tasks "
                         f"({' '.join(tasks)}): no RL run would be made there; add it to "
                         "--tasks or drop it")  # fmt: skip
    for name, task in (("n_train_digital", "digital"), ("n_train_family", "family")):
        if getattr(a, name) != getattr(d, name) and task not in tasks:
            raise UsageError(f"--{name.replace('_', '-')}", f"only applies with the task "
                             f"{task} in --tasks; drop it")  # fmt: skip
    for name, high in (("generations", GENERATIONS_MAX), ("n_train_digital", EPISODES_MAX),
                       ("n_train_family", EPISODES_MAX), ("rl_seeds", COUNT_MAX)):  # fmt: skip
        check_int_option(getattr(a, name), f"--{name.replace('_', '-')}", 1, high)
    check_int_option(a.popsize, "--popsize", 4, POPSIZE_MAX)
    check_real_option(a.sigma0, "--sigma0", 0.0, 1.0, low_open=True)
    check_int_option(a.rl_timesteps, "--rl-timesteps", 100, BUDGET_MAX, why="env steps")
    check_real_option(a.residual_decades, "--residual-decades", 0.0, 3.0, low_open=True)
    check_seed_option(a.seed, "--seed")
    check_seed_option(None if a.rl_seeds is None else a.rl_seeds - 1, "--rl-seeds")
    cfg = SequentialConfig(
        tasks=tasks, generations=a.generations, popsize=a.popsize, sigma0=a.sigma0,
        n_train_digital=a.n_train_digital, n_train_family=a.n_train_family, rl=rl,
        rl_tasks=rl_tasks,
        rl_timesteps=d.rl_timesteps if a.rl_timesteps is None else a.rl_timesteps,
        rl_seeds=d.rl_seeds if a.rl_seeds is None else a.rl_seeds,
        residual_decades=d.residual_decades if a.residual_decades is None
        else a.residual_decades, seed=a.seed,
    )  # fmt: skip
    fits = sum(cfg.budget(t, m) for t in cfg.tasks for m in FITS)
    rl_trials = len(cfg.rl) * cfg.rl_seeds * cfg.rl_timesteps * len(cfg.rl_tasks)
    check_total(fits + rl_trials, "--generations/--popsize/--n-train-*/--rl-timesteps",
                "the study's fits and RL runs", STUDY_TRIALS_MAX)  # fmt: skip
    return cfg


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym sequential``; its folder lock ends with it."""
    with command_locks():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = Parser(prog="ilc-gym sequential", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    d = SequentialConfig()
    p.add_argument("--tasks", nargs="+", choices=TASKS, default=list(d.tasks),
                   help=f"tasks (default: {' '.join(d.tasks)})")  # fmt: skip
    #: options of the residual RL runs: None unless given (they need --rl)
    rl_only = ("rl_timesteps", "rl_seeds", "rl_tasks", "residual_decades")
    for name, what in (("generations", "CMA-ES generations per fit"),
                       ("popsize", "candidates per generation (constant gains: 2 fewer)"),
                       ("n_train_digital", "training episodes per candidate, digital task"),
                       ("n_train_family", "training robots per candidate, robot family"),
                       ("rl_timesteps", "env steps of each residual RL run (with --rl)"),
                       ("rl_seeds", "seeds of each residual RL agent (with --rl)"),
                       ("seed", "seed of the fits")):  # fmt: skip
        p.add_argument(f"--{name.replace('_', '-')}", type=int,
                       default=None if name in rl_only else getattr(d, name),
                       help=f"{what} (default {getattr(d, name)})")  # fmt: skip
    p.add_argument(
        "--sigma0",
        type=float,
        default=d.sigma0,
        help=f"CMA-ES initial step, action coordinates (default {d.sigma0})",
    )
    p.add_argument(
        "--rl",
        nargs="*",
        choices=RL_ALGOS,
        default=list(d.rl),
        help="RL agents trained in the residual action mode (default: none)",
    )
    p.add_argument(
        "--rl-tasks",
        nargs="+",
        choices=TASKS,
        default=None,
        help="tasks of the residual RL runs, among --tasks (with --rl; default: digital)",
    )
    p.add_argument("--residual-decades", type=float, default=None,
                   help="reach of the residual action around the best constants, decades "
                   f"(with --rl; default {d.residual_decades})")  # fmt: skip
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/sequential"),
        help="output folder (default runs/sequential)",
    )
    p.add_argument("--overwrite", action="store_true", help="clear --out of another command")
    a = p.parse_args(argv)
    cfg = _config(a, d)
    out = check_out_dir(a.out)
    # the RL agents and their tasks may grow on a rerun (each run is a piece of its own);
    # the rest defines every number, so another value is another study
    manifest = {k: v for k, v in asdict(cfg).items() if k not in ("rl", "rl_tasks")}
    prepare_out(out, {"command": "sequential", **manifest}, overwrite=a.overwrite)
    atomic_write_text(out / "command.txt", "ilc-gym sequential " + shlex.join(argv) + "\n")
    t0 = time.perf_counter()
    results = run_study(cfg, out)
    summary = summarize(results, cfg)
    text = render(results, summary, cfg)
    atomic_write_text(out / "sequential.md", text)
    write_json_atomic(out / "sequential.json", {
        "config": asdict(cfg), "best_constants": {t: BEST_CONSTANTS[t][1] for t in cfg.tasks},
        "warm_start": {t: WARM_START[t][1] for t in cfg.tasks},
        "summary": summary, "results": results})  # fmt: skip
    plot(results, out / "sequential.png")
    print(text)
    print(f"wrote {out}/ (sequential.md, sequential.json, sequential.png, jobs/) in "
          f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
