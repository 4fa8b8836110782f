"""One error path for every ``ilc-gym`` subcommand.

A user error ends with exactly one line on stderr, ``ilc-gym <cmd>: error: <option>:
<what is wrong and the fix>``, and exit status 2; no traceback unless ``--debug``.

- :class:`Parser` is an ``argparse.ArgumentParser`` whose errors are that one line
  (argparse's own print the usage first) and whose ``--help`` is plain text: the
  module docstrings it shows lose their reStructuredText markup (:func:`plain_text`).
- :class:`UsageError` carries the option it is about; subcommands raise it for
  anything they detect before computing (bad values, unwritable paths, ...).
- :func:`guarded` runs a subcommand's body and turns what escapes into that line:
  ``UsageError``, ``ValueError``/``TypeError`` (a bad setting found deeper down) and
  ``OSError`` (a path) exit 2; ``KeyboardInterrupt`` exits 130; anything else is a
  bug, reported in one line with exit 1 (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import errno
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from ilc_gym.common.errors import UsageError
from ilc_gym.common.folder import held_locks, release_locks

__all__ = [
    "Parser",
    "UsageError",
    "guarded",
    "plain_text",
    "writable_dir",
    "writable_file",
]

#: ``--debug`` anywhere in the arguments, or ILC_GYM_DEBUG=1: show tracebacks.
DEBUG_FLAG = "--debug"


#: :role:`target` or :role:`~pkg.mod.name` (Sphinx cross-references)
_ROLE = re.compile(r":[a-z]+:`(~?)([^`<]*?)(?:\s*<[^`>]*>)?`")
#: **strong** and *emphasis*, only where the stars hug a word (not "B * horizon")
_STRONG = re.compile(r"(?<![\w*])\*\*(\S(?:[^*\n]*\S)?)\*\*(?![\w*])")
_EMPHASIS = re.compile(r"(?<![\w*])\*(\S(?:[^*\n]*\S)?)\*(?![\w*])")


def plain_text(text: str) -> str:
    """``text`` without the reStructuredText of the docstrings, for a terminal.

    ``:mod:`a.b``` -> ``a.b``, ``:func:`~a.b.c``` -> ``c``, double backquotes and
    ``**``/``*`` emphasis dropped; everything else (line breaks too) unchanged.
    """

    def role(m: re.Match[str]) -> str:
        target = m.group(2).strip()
        return target.rpartition(".")[2] if m.group(1) else target

    text = _ROLE.sub(role, text).replace("``", "")
    return _EMPHASIS.sub(r"\1", _STRONG.sub(r"\1", text))


class Parser(argparse.ArgumentParser):
    """``ArgumentParser`` whose error is one line on stderr and exit status 2, and whose
    help is plain text (:func:`plain_text`)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")

    def format_help(self) -> str:
        return plain_text(super().format_help())


def _probe_folder(folder: Path, option: str, what: Path) -> None:
    """Make ``folder`` if needed and create (then remove) a file in it, or UsageError."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".ilc-gym-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(option, f"cannot write {what} ({exc.strerror or exc})") from None


def writable_file(path: object, option: str) -> Path:
    """``path`` as a file path whose folder exists (or is made) and is writable."""
    if path is None or str(path).strip() == "":
        raise UsageError(option, "must name a file (got an empty path)")
    p = Path(path)
    if p.is_dir():
        raise UsageError(option, f"{p} is a folder; give a file name")
    _probe_folder(p.parent, option, p)
    return p


def writable_dir(path: object, option: str) -> Path:
    """``path`` as a writable folder (made if missing)."""
    if path is None or str(path).strip() == "":
        raise UsageError(option, "must name a folder (got an empty path)")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(option, f"{p} exists and is not a folder; choose another {option}")
    _probe_folder(p, option, p)
    return p


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _disk_full(exc: BaseException) -> bool:
    """True if ``exc`` (or what caused it) is a full disk, SQLite's included."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", -1)):
            return True
        if "disk is full" in str(e) or "No space left on device" in str(e):
            return True
        e = e.__cause__ or e.__context__
    return False


def guarded(prog: str, body: Callable[[list[str]], int], argv: list[str]) -> int:
    """Run ``body(argv)`` (``--debug`` removed) with the one error path; the exit status."""
    held = held_locks()  # the output-folder locks the command takes end with it
    try:
        return _guarded(prog, body, argv)
    finally:
        release_locks(keep=held)


def _guarded(prog: str, body: Callable[[list[str]], int], argv: list[str]) -> int:
    debug = DEBUG_FLAG in argv or os.environ.get("ILC_GYM_DEBUG") == "1"
    argv = [a for a in argv if a != DEBUG_FLAG]
    if debug:
        os.environ["ILC_GYM_DEBUG"] = "1"  # nested subcommand mains see it too
        return int(body(argv) or 0)
    try:
        return int(body(argv) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except UsageError as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        what = _one_line(exc.strerror or exc)
        if _disk_full(exc):
            what += "; free space and rerun the same command (finished work is kept)"
        print(f"{prog}: error: cannot use{where}: {what}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not a user error: still one line
        if _disk_full(exc):  # e.g. optuna's StorageInternalError over SQLite's "disk is full"
            print(f"{prog}: error: the disk is full ({type(exc).__name__}: {_one_line(exc)}); "
                  "free space and rerun the same command (finished work is kept), or choose "
                  "another --out / --storage", file=sys.stderr)  # fmt: skip
            return 2
        print(f"{prog}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              f"(rerun with {DEBUG_FLAG} for the traceback)", file=sys.stderr)  # fmt: skip
        return 1
