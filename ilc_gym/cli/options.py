"""``--env ID``, the option of every command that runs a task: any registered ilc-gym env
id, checked when the arguments are parsed, and by default the benchmark,
``TT3000DigitalILC-v0`` (the sampled-data task, whose best gains are interior)."""

from __future__ import annotations

import argparse

from ilc_gym.envs.registration import DIGITAL_ENV_ID, ilc_env_ids

__all__ = ["DEFAULT_ENV_ID", "add_env_option", "env_id"]

#: The task every command runs unless ``--env`` names another: the benchmark.
DEFAULT_ENV_ID = DIGITAL_ENV_ID


def env_id(text: str) -> str:
    """``text`` if it is a registered ilc-gym env id (an argparse ``type``), else the
    one-line error argparse reports as ``argument --env: ...`` (exit status 2)."""
    ids = ilc_env_ids()
    if text not in ids:
        raise argparse.ArgumentTypeError(
            f"unknown env {text!r}; ilc-gym registers {', '.join(ids)}"
        )
    return text


def add_env_option(
    parser: argparse.ArgumentParser, default: str | None = DEFAULT_ENV_ID, what: str = ""
) -> None:
    """Add ``--env ID`` to ``parser``. ``default=None`` leaves the choice to the caller
    (a preset may name the env); the help states :data:`DEFAULT_ENV_ID` either way."""
    ids = ilc_env_ids()
    parser.add_argument(
        "--env",
        type=env_id,
        default=default,
        metavar="ID",
        help=f"the task{what}: a registered ilc-gym env id ({', '.join(ids)}); default "
        f"{DEFAULT_ENV_ID}, the benchmark",
    )
