"""The command-line options the study commands share: the env (``--env``, ``--preset``,
``--env-kwargs``) and the checks made before any work (budget, Optuna storage).
"""

from __future__ import annotations

import argparse
from typing import Any

from ilc_gym.common.cli import UsageError, writable_file

__all__ = ["add_env_arguments", "check_budget", "check_storage", "env_kwargs_from_args"]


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
