"""The user error every layer raises: :class:`UsageError` (re-exported by
:mod:`ilc_gym.common.cli`, whose :func:`~ilc_gym.common.cli.guarded` prints it)."""

from __future__ import annotations

__all__ = ["UsageError"]


class UsageError(ValueError):
    """A user error: ``option`` names the command-line option, the message the fix."""

    def __init__(self, option: str, message: str) -> None:
        super().__init__(f"{option}: {message}")
        self.option = option
