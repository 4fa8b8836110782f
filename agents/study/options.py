"""The command-line options the study commands share: the env (``--env``, ``--preset``,
``--env-kwargs``) and the checks made before any work (budget, Optuna storage).

Every check here runs before a command takes its ``--out`` lock or writes anything, so
a refused command leaves nothing that would block the corrected one. The upper bounds
of the counts are those of :mod:`ilc_gym.common.validate` (``TRIALS_MAX`` and the rest,
each with its reason); :func:`method_option` is the ``--method(s)``/``--tuners`` type
that loads a plug-in once, in one line whatever its import does.
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import json
import math
from collections.abc import Callable, Sequence
from typing import Any

from agents.tuners.presets import PRESETS, check_env_kwargs, resolve_env_kwargs
from agents.tuners.protocol import ENV_ID, EnvConfig
from ilc_gym.cli.options import DEFAULT_ENV_ID, add_env_option
from ilc_gym.common.cli import UsageError, writable_file
from ilc_gym.common.validate import BUDGET_MAX, SEED_MAX

__all__ = [
    "add_env_arguments",
    "check_budget",
    "check_executor_options",
    "check_extras",
    "check_gains_option",
    "check_int_option",
    "check_real_option",
    "check_seed_option",
    "check_storage",
    "check_total",
    "env_kwargs_from_args",
    "method_option",
    "refuse_unless",
]


def add_env_arguments(p: argparse.ArgumentParser) -> None:
    """``--env``, ``--preset`` and ``--env-kwargs``, shared by the study commands."""
    add_env_option(p, default=None)
    p.add_argument(
        "--preset",
        default=None,
        choices=sorted(PRESETS),
        help="named variant of the env (agents/tuners/presets.py); --env-kwargs apply on "
        "top. The presets digital and vertical name their env (as --env does)",
    )
    p.add_argument(
        "--env-kwargs", default="{}", metavar="JSON",
        help='JSON object of env kwargs, e.g. \'{"friction": "sign"}\' (the env itself is '
        "--env)",
    )  # fmt: skip


def _json_object(text: str) -> dict[str, Any]:
    try:
        extra = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError("--env-kwargs", f"not valid JSON ({exc})") from None
    except RecursionError:
        raise UsageError("--env-kwargs", "nested too deeply") from None
    if not isinstance(extra, dict):
        raise UsageError("--env-kwargs", f"must be a JSON object, got {type(extra).__name__}")
    if "env_id" in extra:
        raise UsageError(
            "--env-kwargs",
            f'"env_id" is not an env kwarg: give the env with --env {extra["env_id"]}',
        )
    return extra


def env_kwargs_from_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """The env kwargs of ``--env`` + ``--preset`` + ``--env-kwargs``, checked by building
    the env once, before any computation.

    The env is ``--env``, else the preset's (``digital``, ``vertical``), else
    :data:`~ilc_gym.cli.options.DEFAULT_ENV_ID`; a preset of another env than ``--env``
    is refused. The result is the tuners' ``env_kwargs``: ``env_id`` first, the preset's
    kwargs, then ``--env-kwargs``; ``env_id`` is left out for ``TT3000ILC-v0``, the
    tuners' own default, so that a command on the idealized task writes the same
    ``command.json`` and results as before ``--env`` existed. Bad JSON, ``"env_id"``
    inside ``--env-kwargs``, unknown keys and bad values raise
    :class:`~ilc_gym.common.cli.UsageError` naming the option.
    """
    extra = _json_object(args.env_kwargs)
    preset = copy.deepcopy(PRESETS[args.preset]) if args.preset else {}
    preset_env = preset.pop("env_id", None)
    if args.env is not None and preset_env is not None and args.env != preset_env:
        raise UsageError(
            "--preset",
            f"{args.preset} is a variant of {preset_env}, not of --env {args.env}; drop one",
        )
    env = args.env or preset_env or DEFAULT_ENV_ID
    kw = {"env_id": env, **preset, **extra}
    if env == ENV_ID:  # the tuners' default env id: not written (as before --env)
        del kw["env_id"]
    try:
        kw = resolve_env_kwargs(None, kw)
        check_env_kwargs(kw)
    except (ValueError, TypeError, ArithmeticError, RecursionError) as exc:
        option = "--preset" if args.preset and not extra else "--env-kwargs"
        raise UsageError(option, f"on {env}: {exc}") from None
    return kw


def check_budget(
    methods: list[str], budget: int, env_kwargs: dict[str, Any], option: str = "--budget"
) -> None:
    """Refuse a budget above :data:`~ilc_gym.common.validate.BUDGET_MAX` trials, one below
    one learning run (one episode) for a method that needs one, and one that leaves an RL
    method no training step besides its evaluation episode."""
    check_int_option(budget, option, 1, BUDGET_MAX, why="trials; more would run for days")
    horizon = EnvConfig.from_env_kwargs(env_kwargs).horizon
    from agents.tuners.methods import METHODS  # outside tuners play whole episodes too

    runs = [m for m in methods if m.removesuffix("-inc") in ("heuristic", "grid")
            or m.startswith("optuna") or m.removesuffix("-inc") not in METHODS]  # fmt: skip
    if runs and budget < horizon:
        raise UsageError(
            option,
            f"{budget} is below one learning run of {horizon} trials (the env's budget), "
            f"which {', '.join(runs)} need; give {option} >= {horizon}",
        )
    rl = [m for m in methods if m.split("-")[0] in ("ppo", "sac", "td3")]
    if rl and budget <= horizon:
        raise UsageError(
            option,
            f"{budget} leaves {', '.join(rl)} no training step besides the {horizon}-trial "
            f"evaluation episode; give {option} > {horizon}",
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


def check_int_option(
    value: int | None, option: str, low: int | None = None, high: int | None = None,
    *, why: str = "",
) -> None:  # fmt: skip
    """Refuse an integer option outside [low, high] (None: no bound), naming it."""
    if value is None:
        return
    values = value if isinstance(value, list) else [value]
    for v in values:
        if (low is not None and v < low) or (high is not None and v > high):
            rng = (f">= {low}" if high is None else f"<= {high}" if low is None
                   else f"in [{low}, {high}]")  # fmt: skip
            raise UsageError(option, f"must be {rng}{f' ({why})' if why else ''}, got {v}")


def check_seed_option(value: int | list[int] | None, option: str = "--seed") -> None:
    """Refuse a seed below 0 or above 2**32 - 1 (numpy's and Optuna's seeds)."""
    check_int_option(value, option, 0, SEED_MAX, why="seeds are unsigned 32-bit integers")


def check_real_option(
    value: float | list[float] | None, option: str, low: float = -math.inf,
    high: float = math.inf, *, low_open: bool = False,
) -> None:  # fmt: skip
    """Refuse a real option that is not finite or outside [low, high], naming it."""
    if value is None:
        return
    for v in value if isinstance(value, list) else [value]:
        bad = not math.isfinite(v) or v > high or (v <= low if low_open else v < low)
        if bad:
            lo = "(" if low_open else "["
            raise UsageError(option, f"must be a finite number in {lo}{low:g}, {high:g}], got {v}")


def check_gains_option(gains: list[float], option: str, g_max: float) -> None:
    """Refuse gains that are not finite or leave the env's gain box [0, g_max]."""
    for g in gains:
        if not math.isfinite(g) or not 0 <= g <= g_max:
            raise UsageError(option, f"gains must be finite and in [0, {g_max:g}] (the env's "
                             f"g_max), got {gains}")  # fmt: skip


def refuse_unless(given: bool, option: str, condition: bool, needs: str) -> None:
    """Refuse ``option`` when it was given but would be ignored (``condition`` False)."""
    if given and not condition:
        raise UsageError(option, f"only applies {needs}; drop it")


def check_executor_options(args: argparse.Namespace) -> None:
    """``--workers`` (>= 1, process or ray only) and ``--address`` (ray only)."""
    check_int_option(args.workers, "--workers", 1, 4096)
    refuse_unless(args.workers is not None, "--workers", args.executor != "local",
                  "with --executor process or ray (local runs one job at a time)")  # fmt: skip
    refuse_unless(args.address is not None, "--address", args.executor == "ray",
                  "with --executor ray")  # fmt: skip


def check_total(total: int, options: str, what: str, high: int = BUDGET_MAX) -> None:
    """Refuse a product of counts (``total`` ILC trials of ``what``) above ``high``,
    naming the ``options`` whose product it is."""
    if total > high:
        raise UsageError(options, f"{what} come to {total:,} ILC trials, above the bound of "
                         f"{high:,} (ilc_gym.common.validate: days of computing); give "
                         "smaller values")  # fmt: skip


#: the extra each family of methods needs: (method prefixes, module, extra)
_EXTRAS = (
    (("optuna",), "optuna", "tune"),
    (("ppo", "sac", "td3"), "stable_baselines3", "rl"),
)


def check_extras(methods: Sequence[str], option: str) -> None:
    """Refuse methods whose extra (Optuna, Stable-Baselines3) is not installed, before any
    work, naming the extra to install."""
    for prefixes, module, extra in _EXTRAS:
        need = [m for m in methods if m.split("-")[0] in prefixes]
        if need and importlib.util.find_spec(module) is None:
            raise UsageError(option, f"{', '.join(need)} need {module}: pip install "
                             f"'ilc-gym[{extra}]'")  # fmt: skip


def method_option(builtin: tuple[str, ...]) -> Callable[[str], str]:
    """An argparse ``type`` for a method id: a built-in one, or a plug-in
    (``module.path:Name`` or an installed entry point) loaded once to check it.

    Whatever the plug-in's import does (raises any exception, calls ``sys.exit``) is
    reported as one line naming the spec (``argument --method: ...``, exit status 2),
    before the command takes its folder; ``KeyboardInterrupt`` is the user's.
    """
    from agents.tuners.methods import check_method

    def method(text: str) -> str:
        try:
            return check_method(text, builtin)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        except KeyboardInterrupt:
            raise
        except SystemExit as exc:
            raise argparse.ArgumentTypeError(
                f"{text!r}: loading the plug-in called sys.exit({exc.code!r})"
            ) from None
        except BaseException as exc:
            msg = " ".join(str(exc).split())[:200]
            raise argparse.ArgumentTypeError(
                f"{text!r}: loading the plug-in raised {type(exc).__name__}: {msg}"
            ) from None

    method.__name__ = "method"  # argparse names the type in its messages
    return method
