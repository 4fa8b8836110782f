"""``ilc-gym rl-search``: Optuna over PPO, SAC and TD3 hyperparameters, rl-zoo3's way.

rl-zoo3 (``rl_zoo3/hyperparams_opt.py``) tunes every agent before it reports a number;
this copies its idea without depending on it (rl-zoo3 brings its own training scripts,
plots and pins; the benchmark's budget accounting lives in :class:`agents.tuners.rl.RLTuner`). Each
Optuna trial samples hyperparameters from rl-zoo3's spaces (:func:`sample_params`),
trains the agent from scratch with the benchmark's own tuner
(:class:`agents.tuners.rl.RLTuner`) with a trial budget of ``--n-timesteps`` env steps (the
budget a tuner gets in ``compare``/``ladder``: training plus its one evaluation
episode) on each **training seed**, and scores the trained policy by its mean
deterministic episode return on separate **evaluation seeds** (the referee,
:func:`agents.tuners.evaluate.evaluate`). With the robot family wired into the envs,
``--env-kwargs '{"robot_family": "train"}'`` searches on the family's training robots
(a new training robot per episode, drawn from the episode's seed); held-out robots are
never used here.

Differences from rl-zoo3, and why:

- no ``activation_fn`` (rl-zoo3 samples tanh/relu): ``agents/tuners/rl.py`` reads
  ``policy_kwargs`` from YAML as plain data and would need a name -> class mapping;
  SB3's default (tanh for PPO, relu for SAC/TD3) is kept;
- TD3's noise is ``normal`` or none (rl-zoo3 also samples Ornstein-Uhlenbeck, which
  ``agents/tuners/rl.py`` does not build);
- no pruning: each trial is short, and a pruner would make the trial count depend on
  timing-free but order-dependent intermediate values;
- the sampler is Optuna's TPE, seeded (rl-zoo3's default too); a combination that
  SB3 refuses (``ValueError``/``AssertionError``) is pruned, as rl-zoo3 does, and its
  ILC trials still count.

Seeds: ``compare`` and ``ladder`` run seeds 0, 1, ... (each RL run's sub-env i resets
with seed + i) and score on reset seed 0, so the defaults here train on seeds 1000 and
1001 and score on 2000-2002: the tuned hyperparameters never saw a seed they are later
compared on.

What the search costs, in ILC trials (env steps; reported in ``search.json`` and the
YAML header): per Optuna trial and training seed, one tuner run of budget
``n_timesteps`` (its training plus its evaluation episode on the first evaluation
seed), plus ``horizon`` per further evaluation seed (:func:`trial_cost`; training may
stop a vector step short of the budget, the count is what was spent).

Writes to ``--out``: ``<algo>.yml`` (the best trial's hyperparameters in the format of
``agents/hyperparams/*.yml``: one entry per env id, loadable with
``agents.tuners.rl.load_hyperparams(algo, env_id, path)``), ``search.json`` (every trial),
``optuna.db`` (the study; a rerun with the same ``--out`` resumes it up to
``--n-trials``), ``command.txt`` and ``command.json`` (the search's settings: another
search is refused in this ``--out`` unless ``--overwrite``). The files are written
atomically; nothing is copied to ``agents/hyperparams/tuned/`` (that is a commit).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.study.jobstore import atomic_write_text, prepare_out
from agents.study.options import (
    add_env_arguments,
    check_budget,
    check_int_option,
    check_seed_option,
    check_total,
    env_kwargs_from_args,
)
from agents.tuners.protocol import EnvConfig
from ilc_gym.common.cli import Parser, UsageError
from ilc_gym.common.folder import command_locks
from ilc_gym.common.validate import BUDGET_MAX, COUNT_MAX, STUDY_TRIALS_MAX

__all__ = [
    "ALGOS",
    "main",
    "sample_params",
    "sample_zoo_params",
    "search",
    "trial_cost",
    "zoo_base",
]

ALGOS = ("ppo", "sac", "td3")

_PPO_NETS = {"tiny": {"pi": [64], "vf": [64]}, "small": {"pi": [64, 64], "vf": [64, 64]},
             "medium": {"pi": [256, 256], "vf": [256, 256]}}  # fmt: skip
_OFF_NETS = {"small": [64, 64], "medium": [256, 256], "big": [400, 300]}


def sample_params(algo: str, trial: Any) -> dict[str, Any]:
    """rl-zoo3's search space for ``algo`` (see module docstring), as YAML-ready data."""
    if algo == "ppo":
        gamma = 1.0 - trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True)
        lam = 1.0 - trial.suggest_float("one_minus_gae_lambda", 1e-4, 0.1, log=True)
        return {
            "batch_size": 2 ** trial.suggest_int("batch_size_pow", 2, 10),
            "n_steps": 2 ** trial.suggest_int("n_steps_pow", 5, 12),
            "gamma": gamma, "gae_lambda": lam,
            "learning_rate": trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True),
            "ent_coef": trial.suggest_float("ent_coef", 1e-8, 0.1, log=True),
            "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3, 0.4]),
            "n_epochs": trial.suggest_categorical("n_epochs", [1, 5, 10, 20]),
            "max_grad_norm": trial.suggest_float("max_grad_norm", 0.3, 2.0),
            "policy_kwargs": {"net_arch": _PPO_NETS[
                trial.suggest_categorical("net_arch", list(_PPO_NETS))]},
        }  # fmt: skip
    if algo not in ("sac", "td3"):
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    train_freq = trial.suggest_int("train_freq", 1, 10)
    out: dict[str, Any] = {
        "gamma": 1.0 - trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True),
        "batch_size": 2 ** trial.suggest_int("batch_size_pow", 2, 11),
        "train_freq": train_freq,
        "gradient_steps": train_freq,  # rl-zoo3: an update-to-data ratio of 1
        "tau": trial.suggest_float("tau", 1e-3, 0.08, log=True),
        "policy_kwargs": {"net_arch": _OFF_NETS[
            trial.suggest_categorical("net_arch", list(_OFF_NETS))]},
    }  # fmt: skip
    if algo == "td3":
        noise = trial.suggest_categorical("noise_type", ["normal", "none"])
        # None (YAML null) overrides the default file's "normal": agents/tuners/rl.py adds no noise
        out["noise_type"] = "normal" if noise == "normal" else None
        out["noise_std"] = trial.suggest_float("noise_std", 0.0, 0.5)
    return out


def sample_zoo_params(algo: str, trial: Any) -> dict[str, Any]:
    """The ``zoo`` setup's search space (``--setup zoo``): the training-loop choices of
    ``agents/hyperparams/zoo`` (the initial exploration std, the normalization, PPO's
    rollout length) with the algorithm's main hyperparameters around them."""
    norm = trial.suggest_categorical("normalize", ["none", "obs", "obs+reward"])
    out: dict[str, Any] = {
        "normalize": None if norm == "none" else {"obs": True, "reward": norm == "obs+reward"},
        "learning_rate": trial.suggest_float("learning_rate", 3e-5, 3e-3, log=True),
        "gamma": 1.0 - trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True),
        "validate_every": 0,  # each trial's final policy is scored on validation seeds
    }
    if algo == "ppo":
        out["n_steps"] = 2 ** trial.suggest_int("n_steps_pow", 4, 8)  # x 16 envs per rollout
        out["batch_size"] = 2 ** trial.suggest_int("batch_size_pow", 6, 9)
        out["n_epochs"] = trial.suggest_categorical("n_epochs", [5, 10, 20])
        out["policy_kwargs"] = {
            "net_arch": [64, 64],
            "log_std_init": trial.suggest_float("log_std_init", -4.0, -1.0),
        }
    elif algo == "sac":
        out["policy_kwargs"] = {
            "net_arch": [64, 64],
            "log_std_init": trial.suggest_float("log_std_init", -4.0, -1.0),
        }
        out["batch_size"] = 2 ** trial.suggest_int("batch_size_pow", 6, 9)
    else:
        out["noise_std"] = trial.suggest_float("noise_std", 0.01, 0.3, log=True)
        out["batch_size"] = 2 ** trial.suggest_int("batch_size_pow", 6, 9)
    return out  # fmt: skip


def zoo_base(env_kwargs: dict[str, Any]) -> list[float]:
    """The residual mode's base gains of the ``zoo`` setup for a task: its best constants
    (:data:`agents.study.sequential.BEST_CONSTANTS`; the robot family's robust gains)."""
    from agents.study.sequential import BEST_CONSTANTS, DIGITAL, V0

    kw = EnvConfig.from_env_kwargs(env_kwargs)
    task = ("family" if kw.env_kwargs.get("robot_family") else
            {DIGITAL: "digital", V0: "v0"}.get(kw.env_id))  # fmt: skip
    if task is None:
        raise ValueError(f"--setup zoo has base gains for {DIGITAL}, {V0} and the robot "
                         f"family only, not {kw.env_id}")  # fmt: skip
    return [float(g) for g in BEST_CONSTANTS[task][0]]


def trial_cost(n_timesteps: int, n_train: int, n_eval: int, horizon: int) -> int:
    """ILC trials one Optuna trial may spend: one tuner run of budget ``n_timesteps``
    (training + its evaluation episode on the first evaluation seed) per training seed,
    plus one episode on each further evaluation seed of each trained model."""
    return n_train * (n_timesteps + horizon * (n_eval - 1))


def _plain(x: Any) -> Any:
    """Numpy scalars and tuples -> YAML-safe Python data."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


class NoTrialCompleted(RuntimeError):
    """Every trial of the search was pruned (SB3 refused each combination)."""


def search(
    algo: str,
    *,
    n_trials: int,
    n_timesteps: int,
    train_seeds: list[int],
    eval_seeds: list[int],
    out: Path,
    env_kwargs: dict[str, Any] | None = None,
    sampler_seed: int = 0,
    setup: str = "default",
) -> dict[str, Any]:
    """Run (or resume) the search; write ``<algo>.yml`` and ``search.json``; return the
    summary (best value and params, trials, ILC trials spent).

    ``setup="zoo"`` searches :func:`sample_zoo_params` around ``agents/hyperparams/zoo``,
    in the residual mode around :func:`zoo_base`, and scores each trained policy on
    ``len(eval_seeds)`` seeds of the task's validation set (:func:`ilc_gym.validation_seeds`)
    instead of ``eval_seeds``."""
    import optuna

    from agents.tuners.evaluate import evaluate
    from agents.tuners.rl import RLTuner, load_hyperparams

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    if set(train_seeds) & set(eval_seeds):
        raise ValueError(f"training and evaluation seeds overlap: {train_seeds}, {eval_seeds}")
    env_kwargs = dict(env_kwargs or {})
    cfg = EnvConfig.from_env_kwargs(env_kwargs)
    if setup not in ("default", "zoo"):
        raise ValueError(f"setup must be 'default' or 'zoo', got {setup!r}")
    base = load_hyperparams(algo, cfg.env_id, setup=setup)
    residual = {"base_gains": zoo_base(env_kwargs)} if setup == "zoo" else {}
    out.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.getLogger("optuna").setLevel(logging.WARNING)
    study = optuna.create_study(
        study_name=f"rl-search__{algo}__{cfg.env_id}", direction="maximize",
        storage=f"sqlite:///{(out / 'optuna.db').resolve()}", load_if_exists=True,
        sampler=optuna.samplers.TPESampler(seed=sampler_seed, n_startup_trials=5),
    )  # fmt: skip

    def one_seed(hp: dict[str, Any], s: int) -> tuple[list[float], int]:
        """(the trained policy's evaluation returns, the ILC trials spent) for seed s."""
        if setup == "zoo":  # scored on validation seeds, each episode charged
            from agents.tuners.evaluate import judge

            tuner = RLTuner(algo, "residual", setup="zoo", hyperparams=hp, torch_threads=1)
            res = tuner.tune(n_timesteps, s, {**env_kwargs, **residual})
            task = {**env_kwargs, **residual, "action_mode": "residual"}
            v = judge(tuner.predictor, task, split="validation", n=len(eval_seeds))
            return v["returns"], res.trials_spent + v["n"] * cfg.horizon
        # the tuner's own (charged) evaluation episode runs on the first eval seed,
        # so no trial of the search touches a seed outside train/eval seeds
        tuner = RLTuner(algo, hyperparams=hp, eval_seed=eval_seeds[0], torch_threads=1)
        res = tuner.tune(n_timesteps, s, env_kwargs)
        # the referee: not the training seeds; eval seed 0's episode is already paid for
        returns = [evaluate(tuner.model, env_kwargs, eval_seed=e)["episode_return"]
                   for e in eval_seeds]  # fmt: skip
        return returns, res.trials_spent + cfg.horizon * (len(eval_seeds) - 1)

    def objective(trial: optuna.Trial) -> float:
        hp = sample_zoo_params(algo, trial) if setup == "zoo" else sample_params(algo, trial)
        trial.set_user_attr("hyperparams", _plain(hp))
        returns: list[float] = []
        spent, t_trial = 0, time.perf_counter()
        try:
            for s in train_seeds:
                r, n = one_seed(hp, s)
                returns.extend(r)
                spent += n
        except (ValueError, AssertionError) as exc:  # a combination SB3 refuses: as rl-zoo3
            trial.set_user_attr("ilc_trials", spent)
            trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
            raise optuna.TrialPruned() from exc
        trial.set_user_attr("ilc_trials", spent)
        trial.set_user_attr("wall_time", time.perf_counter() - t_trial)
        return float(np.mean(returns))

    done = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    t0 = time.perf_counter()
    if n_trials > done:
        # a trial that fails is reported by the CLI in one line (exit 2 or 1), not by
        # Optuna's warning with the trial's traceback (ILC_GYM_DEBUG=1 / --debug keep it)
        quiet = os.environ.get("ILC_GYM_DEBUG") != "1"
        if quiet:
            logging.getLogger("optuna").setLevel(logging.ERROR)
        try:
            study.optimize(objective, n_trials=n_trials - done)
        finally:
            logging.getLogger("optuna").setLevel(logging.WARNING)
    trials = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not trials:
        raise NoTrialCompleted(f"rl-search {algo}: no trial completed (see {out / 'optuna.db'})")
    best = max(trials, key=lambda t: (t.value, -t.number))
    # what the search cost: every trial that ran, the refused ones included
    spent = int(sum(t.user_attrs.get("ilc_trials", 0) for t in study.trials))
    found = dict(best.user_attrs["hyperparams"])
    if setup == "zoo":  # the search scored final policies; the file keeps its selection
        found.pop("validate_every", None)
    entry = {**{k: v for k, v in base.items() if k not in found}, **found}
    summary = {
        "algo": algo, "env_id": cfg.env_id, "n_trials": len(trials),
        "n_timesteps": n_timesteps, "train_seeds": list(train_seeds),
        "eval_seeds": list(eval_seeds), "best_value": float(best.value),
        "best_trial": best.number, "ilc_trials_spent": spent,
        "ilc_trials_per_trial": trial_cost(n_timesteps, len(train_seeds), len(eval_seeds),
                                           cfg.horizon),
        "wall_time_this_call": time.perf_counter() - t0,
        "wall_time_trials": float(sum(t.user_attrs.get("wall_time") or 0.0 for t in trials)),
        "trials": [{"number": t.number, "value": t.value, "params": t.params,
                    "ilc_trials": t.user_attrs["ilc_trials"],
                    "wall_time": t.user_attrs.get("wall_time")} for t in trials],
    }  # fmt: skip
    task = {k: v for k, v in env_kwargs.items() if k != "env_id"}
    if task:
        summary["env_kwargs"] = task
    atomic_write_text(out / "search.json", json.dumps(summary, indent=1))
    header = (
        f"# {algo.upper()} on {cfg.env_id}, tuned by `ilc-gym rl-search` (rl-zoo3's spaces):\n"
        f"# best of {len(trials)} Optuna trials, mean eval return {best.value:.3f} on eval "
        f"seeds {list(eval_seeds)}\n# after a run of budget {n_timesteps} env steps (training + "
        f"its evaluation episode) on each of\n# training seeds {list(train_seeds)}; the search "
        f"spent {spent} ILC trials.\n"
        + (f"# env kwargs of the search: {json.dumps(task, sort_keys=True)}\n" if task else "")
        + "# n_timesteps is capped by the tuner's trial budget, as in the default file.\n"
    )
    text = header + yaml.safe_dump({cfg.env_id: _plain(entry)}, sort_keys=False)
    atomic_write_text(out / f"{algo}.yml", text)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym rl-search``; the output-folder locks it takes end with it."""
    with command_locks():
        return _main(argv)


def _main(argv: list[str] | None = None) -> int:
    """The body of :func:`main`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    p = Parser(prog="ilc-gym rl-search", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--algo", required=True, choices=ALGOS)
    p.add_argument(
        "--n-trials",
        type=int,
        default=20,
        help="completed Optuna trials (total over reruns: resumable)",
    )
    p.add_argument("--n-timesteps", type=int, default=20000,
                   help="trial budget (env steps = ILC trials) of each training run, as "
                   "the ladder's --budgets: training + one evaluation episode")  # fmt: skip
    p.add_argument(
        "--train-seeds",
        type=int,
        nargs="+",
        default=[1000, 1001],
        help="disjoint from compare/ladder's seeds 0, 1, ... (default 1000 1001)",
    )
    p.add_argument("--eval-seeds", type=int, nargs="+", default=[2000, 2001, 2002])
    p.add_argument("--sampler-seed", type=int, default=0)
    p.add_argument("--setup", choices=("default", "zoo"), default="default",
                   help="zoo: search around agents/hyperparams/zoo (residual mode around the "
                   "task's best constants; the exploration std, normalization and rollout "
                   "length are searched too), scored on validation seeds (as many as "
                   "--eval-seeds gives)")  # fmt: skip
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--overwrite", action="store_true", help="clear --out of another search")
    add_env_arguments(p)
    args = p.parse_args(argv)
    # every check before the folder is claimed: a refused command leaves no trace
    check_int_option(args.n_trials, "--n-trials", 1, COUNT_MAX,
                     why="each trains an RL agent; more would run for weeks")  # fmt: skip
    check_int_option(args.n_timesteps, "--n-timesteps", 1, BUDGET_MAX)

    for option in ("--train-seeds", "--eval-seeds", "--sampler-seed"):
        check_seed_option(getattr(args, option[2:].replace("-", "_")), option)
    if set(args.train_seeds) & set(args.eval_seeds):
        p.error("--train-seeds and --eval-seeds must be disjoint")
    env_kwargs = env_kwargs_from_args(p, args)
    check_budget([args.algo], args.n_timesteps, env_kwargs, "--n-timesteps")
    horizon = EnvConfig.from_env_kwargs(env_kwargs).horizon
    cost = trial_cost(args.n_timesteps, len(args.train_seeds), len(args.eval_seeds), horizon)
    check_total(args.n_trials * cost, "--n-trials/--n-timesteps/--train-seeds",
                "the search's trainings and evaluations", STUDY_TRIALS_MAX)  # fmt: skip
    # one search per --out: its Optuna study resumes only with the same settings
    # (--n-trials may grow); another search there is refused unless --overwrite
    config = {"command": "rl-search", "algo": args.algo, "n_timesteps": args.n_timesteps,
              "train_seeds": args.train_seeds, "eval_seeds": args.eval_seeds,
              "sampler_seed": args.sampler_seed, "env_kwargs": env_kwargs}  # fmt: skip
    if args.setup != "default":  # only then: earlier folders resume
        config["setup"] = args.setup
    prepare_out(args.out, config, overwrite=args.overwrite)
    atomic_write_text(args.out / "command.txt", "ilc-gym rl-search " + shlex.join(argv) + "\n")
    try:
        s = search(args.algo, n_trials=args.n_trials, n_timesteps=args.n_timesteps,
               train_seeds=args.train_seeds, eval_seeds=args.eval_seeds, out=args.out,
               env_kwargs=env_kwargs, sampler_seed=args.sampler_seed,
               setup=args.setup)  # fmt: skip
    except NoTrialCompleted as exc:
        raise UsageError("--n-timesteps", f"{exc}; every trial's training was refused (too "
                         "few --n-timesteps for its batch sizes?)") from None  # fmt: skip
    print(f"{args.algo}: best mean eval return {s['best_value']:.3f} (trial {s['best_trial']} "
          f"of {s['n_trials']}), {s['ilc_trials_spent']} ILC trials spent -> "
          f"{args.out / (args.algo + '.yml')}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
