"""``ilc-gym tune``: run one tuning policy on TT3000ILC-v0 (or a variant) and write its result.

Variants: ``--preset NAME`` (see :mod:`agents.tuners.presets`) and/or ``--env-kwargs JSON``
(applied on top); ``"env_id"`` in them selects another registered env.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from agents.study.executors import atomic_write_text, check_out_dir, prepare_out
from agents.tuners.protocol import Tuner, TuningResult
from ilc_gym.common.cli import Parser, UsageError, guarded, writable_file

__all__ = [
    "METHODS",
    "RL_METHODS",
    "add_env_arguments",
    "check_budget",
    "check_storage",
    "env_kwargs_from_args",
    "main",
    "make_tuner",
    "run_tuner",
]

METHODS = (
    "heuristic", "grid", "optuna-tpe", "optuna-cmaes", "optuna-gp", "ppo", "sac", "td3",
    "ppo-tuned", "sac-tuned", "td3-tuned",
)  # fmt: skip
#: RL method ids: the default hyperparameters, and those ``ilc-gym rl-search`` tuned
RL_METHODS = ("ppo", "sac", "td3", "ppo-tuned", "sac-tuned", "td3-tuned")


def make_tuner(
    method: str,
    *,
    action_mode: str = "absolute",
    out_dir: str | Path | None = None,
    storage: str | None = None,
    rl_overrides: dict[str, Any] | None = None,
    tensorboard: str | Path | None = None,
) -> Tuner:
    """The tuner for ``method`` (RL methods in ``action_mode`` and logging to TensorBoard
    in ``tensorboard``; others ignore both). ``<algo>-tuned`` is the RL agent with the
    hyperparameters of ``agents/hyperparams/tuned/<algo>.yml`` (``ilc-gym rl-search``)."""
    if method == "heuristic":
        from agents.tuners.heuristic import HeuristicTuner

        return HeuristicTuner()
    if method == "grid":
        from agents.tuners.grid import GridTuner

        return GridTuner()
    if method in ("optuna-tpe", "optuna-cmaes", "optuna-gp"):
        from agents.tuners.optuna_tuner import OptunaTuner

        return OptunaTuner(method.split("-")[1], storage=storage, out_dir=out_dir)
    if method in RL_METHODS:
        from agents.tuners.rl import RLTuner

        return RLTuner(
            method.removesuffix("-tuned"), action_mode, hyperparams=rl_overrides,
            out_dir=out_dir, tensorboard=tensorboard, tuned=method.endswith("-tuned"),
            # the tuned methods run as their search did (rl_search: 1 thread for all)
            **({"torch_threads": 1} if method.endswith("-tuned") else {}),
        )  # fmt: skip
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def run_tuner(
    method: str,
    budget: int,
    seed: int,
    env_kwargs: dict[str, Any],
    *,
    action_mode: str = "absolute",
    out_dir: str | Path | None = None,
    storage: str | None = None,
    rl_overrides: dict[str, Any] | None = None,
    tensorboard: str | Path | None = None,
) -> TuningResult:
    """Build the tuner, run it and check it kept to its budget."""
    tuner = make_tuner(
        method, action_mode=action_mode, out_dir=out_dir, storage=storage,
        rl_overrides=rl_overrides, tensorboard=tensorboard,
    )  # fmt: skip
    res = tuner.tune(budget, seed, env_kwargs)
    if res.trials_spent > budget:
        raise RuntimeError(f"{method} spent {res.trials_spent} > budget {budget}")
    res.extra["env_kwargs"] = dict(env_kwargs)
    return res


def add_env_arguments(p: argparse.ArgumentParser) -> None:
    """``--preset`` and ``--env-kwargs``, shared by ``tune`` and ``compare``."""
    from agents.tuners.presets import PRESETS

    p.add_argument(
        "--preset",
        default=None,
        choices=sorted(PRESETS),
        help="named env variant (agents/tuners/presets.py); --env-kwargs apply on top",
    )
    p.add_argument(
        "--env-kwargs", default="{}",
        help='JSON object of env kwargs, e.g. \'{"friction": "sign"}\'; "env_id" picks the env',
    )  # fmt: skip


def env_kwargs_from_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """The env kwargs of ``--preset`` + ``--env-kwargs``, checked by building the env once.

    Unknown keys, bad values and env ids that are not ilc_gym's raise
    :class:`~ilc_gym.common.cli.UsageError` naming ``--env-kwargs`` (or ``--preset``),
    before any computation.
    """
    from agents.tuners.presets import check_env_kwargs, resolve_env_kwargs

    try:
        kw = resolve_env_kwargs(args.preset, args.env_kwargs)
    except ValueError as exc:
        option = "--preset" if str(exc).startswith("preset") else "--env-kwargs"
        raise UsageError(option, str(exc)) from None
    try:
        check_env_kwargs(kw)
    except (ValueError, TypeError) as exc:
        raise UsageError("--env-kwargs", str(exc)) from None
    return kw


def check_budget(methods: list[str], budget: int, env_kwargs: dict[str, Any]) -> None:
    """Refuse a budget below one learning run (one episode) for a method that needs one."""
    from agents.tuners.protocol import EnvConfig

    horizon = EnvConfig.from_env_kwargs(env_kwargs).horizon
    runs = [m for m in methods if m.removesuffix("-inc") in ("heuristic", "grid")
            or m.startswith("optuna")]  # fmt: skip
    if runs and budget < horizon:
        raise UsageError(
            "--budget",
            f"{budget} is below one learning run of {horizon} trials (the env's budget), "
            f"which {', '.join(runs)} need; give --budget >= {horizon}",
        )


def check_storage(url: str | None) -> None:
    """Refuse a malformed SQLAlchemy URL or one whose database driver is missing."""
    if url is None:
        return
    try:
        import sqlalchemy
        from sqlalchemy.engine import make_url

        parsed = make_url(url)
        sqlalchemy.create_engine(parsed)  # loads the driver, connects to nothing
    except ImportError as exc:
        raise UsageError("--storage", f"the database driver is missing ({exc}); install it "
                         "or use sqlite:///FILE") from None  # fmt: skip
    except Exception as exc:  # ArgumentError, NoSuchModuleError, ...
        msg = f"not a valid database URL {url!r} ({exc}); e.g. sqlite:///runs/optuna.db"
        raise UsageError("--storage", msg) from None
    if parsed.drivername.startswith("sqlite") and parsed.database:
        try:
            writable_file(parsed.database, "--storage")
        except UsageError as exc:
            raise UsageError("--storage", f"SQLite file: {exc}") from None


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym tune`` (one error path: :mod:`ilc_gym.common.cli`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return guarded("ilc-gym tune", _main, argv)


def _main(argv: list[str]) -> int:
    p = Parser(prog="ilc-gym tune", description=__doc__)
    p.add_argument("--method", required=True, choices=METHODS)
    p.add_argument("--budget", type=int, required=True, help="total ILC trials allowed")
    p.add_argument("--seed", type=int, default=0, help="integer >= 0")
    p.add_argument("--out", type=str, required=True,
                   help="output folder; rerunning the same command there resumes it")  # fmt: skip
    p.add_argument("--overwrite", action="store_true",
                   help="clear an --out that holds another command's results first")  # fmt: skip
    p.add_argument("--action-mode", default="absolute", choices=("absolute", "increment"))
    p.add_argument("--storage", default=None, help="Optuna RDB URL (default: SQLite in --out)")
    p.add_argument(
        "--tensorboard", type=Path, default=None, metavar="DIR",
        help="RL methods: write TensorBoard event files to DIR/{method}__seed{seed} "
        "(view with: tensorboard --logdir DIR)",
    )  # fmt: skip
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    add_env_arguments(p)
    args = p.parse_args(argv)
    if args.budget < 1:
        raise UsageError("--budget", f"must be >= 1, got {args.budget}")
    if args.seed < 0:
        raise UsageError("--seed", f"must be an integer >= 0, got {args.seed}")
    if args.storage is not None and not args.method.startswith("optuna"):
        raise UsageError("--storage", f"only applies to the optuna methods, not {args.method}")
    env_kwargs = env_kwargs_from_args(p, args)
    check_budget([args.method], args.budget, env_kwargs)
    check_storage(args.storage)
    out = check_out_dir(args.out)
    config = {"command": "tune", "method": args.method, "budget": args.budget,
              "seed": args.seed, "action_mode": args.action_mode, "env_kwargs": env_kwargs,
              "storage": args.storage}  # fmt: skip
    resumed = prepare_out(out, config, overwrite=args.overwrite)
    from agents.tuners.evaluate import evaluate

    path = out / f"{_result_name(args.method, args.action_mode)}__seed{args.seed}.json"
    if resumed and path.is_file():  # finished before: report it, compute nothing
        res = TuningResult.load(path)
        print(f"{path} holds this command's result (use --overwrite to recompute)",
              file=sys.stderr)  # fmt: skip
    else:
        try:
            res = run_tuner(
                args.method, args.budget, args.seed, env_kwargs, action_mode=args.action_mode,
                out_dir=out, storage=args.storage, tensorboard=args.tensorboard,
            )  # fmt: skip
        except Exception as exc:
            # Ctrl-C can land inside Optuna's own trial bookkeeping, which then fails with
            # another error (seen: UnboundLocalError in _run_trial) raised *during* the
            # KeyboardInterrupt; that is still the user's interrupt
            if not _interrupted(exc):
                raise
            return _interrupt_message(args, argv)
        except KeyboardInterrupt:
            return _interrupt_message(args, argv)
        atomic_write_text(path, json.dumps(res.to_dict(), indent=1))  # before anything else
    ev = evaluate(res, env_kwargs)
    g = ev["gains"] if not res.is_schedule else ev["gains"][-1]
    print(f"{res.method} seed {args.seed}: gains {[round(x, 4) for x in g]}"
          f"{' (last of schedule)' if res.is_schedule else ''}, final e_max "
          f"{ev['final_e_max']:.3e} rad, peak {ev['peak_e_max']:.3e} rad, monotone_tol "
          f"{ev['monotone_tol']}, return {ev['episode_return']:.2f}, trials {res.trials_spent}"
          f"/{args.budget}, wall {res.wall_time:.1f} s -> {path}")  # fmt: skip
    return 0


def _result_name(method: str, action_mode: str) -> str:
    rl = method in RL_METHODS
    return f"{method}-inc" if rl and action_mode == "increment" else method


def _interrupted(exc: BaseException) -> bool:
    """True if ``exc`` was raised while a KeyboardInterrupt was being handled."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__context__
    return False


def _interrupt_message(args: argparse.Namespace, argv: list[str]) -> int:
    kept = ("its Optuna study keeps every finished trial"
            if args.method.startswith("optuna") else "nothing was kept")  # fmt: skip
    again = shlex.join(["ilc-gym", "tune", *[a for a in argv if a != "--overwrite"]])
    print(f"ilc-gym tune: interrupted; {kept}; resume with: {again}", file=sys.stderr)
    return 130
