"""``ilc-gym tune``: run one tuning policy on a task and write its result.

The task is ``--env ID`` (default ``TT3000DigitalILC-v0``, the benchmark;
``TT3000ILC-v0`` is the idealized continuous-time task), a variant of it ``--preset
NAME`` (see :mod:`agents.tuners.presets`) and/or ``--env-kwargs JSON`` (applied on top).
Rerunning the same command into the same ``--out`` resumes it: a finished run is
reported, an unfinished one runs again from its start (with the default SQLite study in
``--out``), so the result equals an uninterrupted run's byte for byte. The result file
is a checked one (``ilc-gym-job/1``: the command's config, the result and a sha256 of
both, :func:`agents.study.jobstore.write_checked`); on a rerun, a file that is damaged,
truncated, edited or of the older layout without a checksum is moved to
``--out/rejected/`` with one line and the run is done again. With
``--storage URL`` the study's finished trials are kept and replayed instead (Optuna's
samplers do not store their state, so the trials after the interruption can differ).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from agents.study.jobstore import (
    atomic_write_text,
    check_out_dir,
    load_checked,
    prepare_out,
    set_aside,
    write_checked,
)
from agents.study.options import (
    add_env_arguments,
    check_budget,
    check_extras,
    check_seed_option,
    check_storage,
    env_kwargs_from_args,
    method_option,
    refuse_unless,
)
from agents.tuners.evaluate import evaluate, judge
from agents.tuners.methods import METHODS, RL_METHODS, file_key, run_tuner
from agents.tuners.policies import TRUST_CODE_HELP, trusting_code
from agents.tuners.protocol import TuningResult
from ilc_gym.common.cli import Parser, UsageError, guarded

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym tune`` (one error path: :mod:`ilc_gym.common.cli`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return guarded("ilc-gym tune", _main, argv)


def _main(argv: list[str]) -> int:
    p = Parser(prog="ilc-gym tune", description=__doc__)
    p.add_argument(
        "--method", required=True, type=method_option(METHODS), metavar="METHOD",
        help=f"a built-in method ({', '.join(METHODS)}), module.path:Name of your own tuner, "
        "or the name of an installed one (entry point group ilc_gym.tuners); see "
        "docs/own_tuner.md",
    )  # fmt: skip
    p.add_argument("--budget", type=int, required=True, help="total ILC trials allowed")
    p.add_argument("--seed", type=int, default=0, help="integer >= 0")
    p.add_argument("--out", type=str, required=True,
                   help="output folder; rerunning the same command there resumes it")  # fmt: skip
    p.add_argument("--overwrite", action="store_true",
                   help="clear an --out that holds another command's results first")  # fmt: skip
    p.add_argument("--action-mode", default="absolute", choices=("absolute", "increment"),
                   help="RL methods: the env's action mode (default absolute)")  # fmt: skip
    p.add_argument("--storage", default=None, help="Optuna RDB URL (default: SQLite in --out)")
    p.add_argument(
        "--tensorboard", type=Path, default=None, metavar="DIR",
        help="RL methods: write TensorBoard event files to DIR/{method}__seed{seed} "
        "(view with: tensorboard --logdir DIR)",
    )  # fmt: skip
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    p.add_argument("--trust-code", action="store_true", help=TRUST_CODE_HELP)
    add_env_arguments(p)
    args = p.parse_args(argv)
    # every check before the folder is claimed: a refused command leaves no trace
    if args.budget < 1:
        raise UsageError("--budget", f"must be >= 1, got {args.budget}")
    check_seed_option(args.seed, "--seed")
    refuse_unless(args.tensorboard is not None, "--tensorboard", args.method in RL_METHODS,
                  "to the RL methods (ppo, sac, td3 and their variants)")  # fmt: skip
    refuse_unless(args.action_mode == "increment", "--action-mode", args.method in RL_METHODS,
                  "to the RL methods (ppo, sac, td3 and their variants; the others set gains "
                  f"absolutely), not {args.method}")  # fmt: skip
    if args.storage is not None and not args.method.startswith("optuna"):
        raise UsageError("--storage", f"only applies to the optuna methods, not {args.method}")
    check_extras([args.method], "--method")
    env_kwargs = env_kwargs_from_args(p, args)
    check_budget([args.method], args.budget, env_kwargs)
    check_storage(args.storage)
    out = check_out_dir(args.out)
    config = {"command": "tune", "method": args.method, "budget": args.budget,
              "seed": args.seed, "action_mode": args.action_mode, "env_kwargs": env_kwargs,
              "storage": args.storage}  # fmt: skip
    resumed = prepare_out(out, config, overwrite=args.overwrite)
    path = out / f"{_result_name(args.method, args.action_mode)}__seed{args.seed}.json"
    # the result file is a checked one (agents.study.jobstore.write_checked, its job the
    # config): a damaged, edited, truncated or older unchecked file is set aside into
    # rejected/ with one line, and the run is done again
    stored, why = load_checked(path, config) if resumed else (None, None)
    if why is not None:
        set_aside(path, why, "result file")
    res = _result(stored, path)
    if res is not None:  # finished before: report it, compute nothing
        res.wall_time = _timing(out)
        print(f"{path} holds this command's result (use --overwrite to recompute)",
              file=sys.stderr)  # fmt: skip
    else:
        if args.method.startswith("optuna") and args.storage is None:
            # an unfinished search restarts from its start (as compare's jobs do): the
            # sampler's state is not in the study, so continuing it would be another
            # search than an uninterrupted run; the folder is locked, so this is ours
            for f in out.glob("optuna.db*"):
                f.unlink()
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
        if args.storage is None and isinstance(res.extra.get("storage"), str):
            # the folder's own study, named relative to it (as compare's jobs do)
            res.extra["storage"] = res.extra["storage"].replace(str(out.resolve()), "<out>")
        # before anything else; no wall time in it (informative, differs run to run; it
        # goes to timing.json), so a resumed run's file equals an uninterrupted run's
        write_checked(path, config, res.to_dict(include_wall_time=False))
        atomic_write_text(out / "timing.json", json.dumps({"wall_time": res.wall_time}) + "\n")
    with trusting_code(args.trust_code):  # a stored policy naming a class: docs/security.md
        ev = evaluate(res, env_kwargs)  # one display episode (reset seed 0)
        v = judge(res, env_kwargs)  # the verdict: the task's test set
    g = ev["gains"] if not res.is_schedule else ev["gains"][-1]
    print(f"{res.method} seed {args.seed}: gains {[round(x, 4) for x in g]}"
          f"{' (last of schedule)' if res.is_schedule else ''}; test-set return "
          f"{v['mean']:.2f} ± {v['se']:.2f} ({v['n']} episode{'s' * (v['n'] > 1)}); at reset "
          f"seed 0: final e_max {ev['final_e_max']:.3e} rad, peak {ev['peak_e_max']:.3e} rad, "
          f"monotone_tol {ev['monotone_tol']}; trials {res.trials_spent}/{args.budget}, wall "
          f"{res.wall_time:.1f} s -> {path}")  # fmt: skip
    return 0


def _result(stored: object, path: Path) -> TuningResult | None:
    """The TuningResult of a checked result file's data (None if there is none, or if
    the data is not a result: a forged file whose checksum holds; it is set aside)."""
    if stored is None:
        return None
    try:
        return TuningResult.from_dict(stored)  # type: ignore[arg-type]
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        set_aside(path, f"is not a tuning result ({type(exc).__name__}: {exc})", "result file")
        return None


def _timing(out: Path) -> float:
    """[s] the wall time in ``out/timing.json`` (NaN if missing or unreadable)."""
    try:
        return float(json.loads((out / "timing.json").read_text())["wall_time"])
    except (OSError, ValueError, KeyError, TypeError):
        return float("nan")


def _result_name(method: str, action_mode: str) -> str:
    rl = method in RL_METHODS
    return f"{method}-inc" if rl and action_mode == "increment" else file_key(method)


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
            if args.method.startswith("optuna") and args.storage else
            "the run restarts from its start")  # fmt: skip
    again = shlex.join(["ilc-gym", "tune", *[a for a in argv if a != "--overwrite"]])
    print(f"ilc-gym tune: interrupted; {kept}; resume with: {again}", file=sys.stderr)
    return 130
