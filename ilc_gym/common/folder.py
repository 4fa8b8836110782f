"""Output folders that are never shared by accident, and files written whole.

- :func:`lock_folder` takes the one lock of an output folder: ``fcntl.flock`` on
  ``<folder>/.ilc-gym.lock`` (the kernel releases it when the process ends, however it
  ends) and, inside that file, a JSON record of the holder (pid, host, command) for the
  message. A second process on the same folder is refused at once
  (:class:`FolderBusy`, a :class:`~ilc_gym.common.cli.UsageError`: one line, exit 2);
  a lock file left by a killed process is not held by anyone, so it is simply taken
  over (with one line saying so when the old pid is gone from this host). Locks are
  held until the command ends (:func:`ilc_gym.common.cli.guarded` releases them) or
  :func:`release_locks`; taking a lock the process already holds is a no-op.
- :func:`owner_of` and :func:`check_not_owned`: a folder belongs to the command named
  in its ``command.json`` (or is busy while locked); other commands refuse to write
  into it unless ``--overwrite``.
- :func:`atomic_write_text` writes a file whole or not at all (temporary file in the
  same folder, ``os.replace``), with the mode a plain ``open`` would give (0666 minus
  the umask); a full disk or a read-only folder becomes one line naming the file and
  the option (:class:`OutputError`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ilc_gym.common.errors import UsageError

__all__ = [
    "LOCK_NAME",
    "MANIFEST",
    "FolderBusy",
    "OutputError",
    "atomic_write_text",
    "check_not_owned",
    "claim_folder",
    "command_locks",
    "file_mode",
    "held_locks",
    "lock_folder",
    "os_error_message",
    "owner_of",
    "release_locks",
]

LOCK_NAME = ".ilc-gym.lock"
MANIFEST = "command.json"

#: resolved lock file -> the open file descriptor holding its flock
_HELD: dict[Path, int] = {}


class FolderBusy(UsageError):
    """The folder is locked by another live process."""


class OutputError(UsageError):
    """A file could not be written (full disk, read-only folder, no permission)."""


def _host() -> str:
    return socket.gethostname()


def _read_holder(path: Path) -> dict[str, Any]:
    try:
        d = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        return {}
    return d if isinstance(d, dict) else {}


def _pid_alive(pid: object) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def held_locks() -> set[Path]:
    """The lock files this process holds."""
    return set(_HELD)


def lock_folder(
    folder: str | Path,
    option: str = "--out",
    *,
    command: str = "",
    shared: bool = False,
    name: str = LOCK_NAME,
) -> Path:
    """Hold the lock of ``folder`` (made if missing) until :func:`release_locks`.

    Raises :class:`FolderBusy` naming the holder's pid and host if another process
    holds it. ``shared``: a lock several cooperating processes may hold at once (the
    shards of one ``ilc-gym ladder``), still refused while an exclusive holder runs.
    ``name``: another lock file in the folder (a shard's own). Returns the resolved
    folder.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(option, os_error_message(exc, folder, option)) from None
    path = folder.resolve() / name
    if path in _HELD:
        return path.parent
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, file_mode())
    except OSError as exc:
        raise OutputError(option, os_error_message(exc, path, option)) from None
    try:
        fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            raise OutputError(option, os_error_message(exc, path, option)) from None
        h = _read_holder(path)
        who = f"pid {h.get('pid', '?')} on {h.get('host', '?')}"
        what = f" ({h['command']})" if h.get("command") else ""
        raise FolderBusy(
            option,
            f"{folder} is in use by {who}{what}; wait for it to finish, or choose another {option}",
        ) from None
    old = _read_holder(path)
    if old.get("host") == _host() and old.get("pid") not in (None, os.getpid()):
        if not _pid_alive(old["pid"]):
            print(f"{folder}: taking over the stale lock of pid {old['pid']} (no longer "
                  "running)", file=sys.stderr)  # fmt: skip
    record = {"pid": os.getpid(), "host": _host(), "command": command}
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(record) + "\n").encode(), 0)
    except OSError:
        pass  # the flock alone is the lock; the record only names the holder
    _HELD[path] = fd
    return path.parent


@contextlib.contextmanager
def command_locks() -> Iterator[None]:
    """Release, on leaving, the locks taken inside (those held before are kept)."""
    held = held_locks()
    try:
        yield
    finally:
        release_locks(keep=held)


def release_locks(keep: set[Path] | None = None) -> None:
    """Release every lock this process holds except those in ``keep``."""
    for key in list(_HELD):
        if keep is not None and key in keep:
            continue
        fd = _HELD.pop(key)
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def is_locked_by_other(folder: str | Path) -> bool:
    """True if another process holds the lock of ``folder`` right now."""
    folder = Path(folder)
    path = folder / LOCK_NAME
    if not path.is_file() or path.resolve() in _HELD:
        return False
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def owner_of(folder: str | Path) -> str | None:
    """The command that owns ``folder`` (its ``command.json``), ``"damaged"`` if that
    file is unreadable, ``None`` if it has none."""
    manifest = Path(folder) / MANIFEST
    if not manifest.is_file():
        return None
    try:
        d = json.loads(manifest.read_text())
    except (OSError, ValueError):
        return "damaged"
    cmd = d.get("command") if isinstance(d, dict) else None
    return cmd if isinstance(cmd, str) else "damaged"


def check_not_owned(
    path: str | Path, option: str, command: str, *, overwrite: bool = False, file: bool = False
) -> None:
    """Refuse ``path`` (a folder, or with ``file`` a file) that another command owns.

    A folder is another command's if its ``command.json`` names another command; a file
    is if its folder has a ``command.json`` or a lock (the results of a study command).
    A folder locked by a live process is refused even with ``overwrite``.
    """
    p = Path(path)
    folder = p.parent if file else p
    if is_locked_by_other(folder):
        h = _read_holder(folder / LOCK_NAME)
        raise FolderBusy(
            option,
            f"{folder} is in use by pid {h.get('pid', '?')} on {h.get('host', '?')}; "
            f"choose another {option}",
        )
    if overwrite:
        return
    owner = owner_of(folder)
    if file and (owner is not None or (folder / LOCK_NAME).exists()):
        raise UsageError(
            option,
            f"{p} is in {folder}, the results folder of ilc-gym {owner or 'a study command'}; "
            f"choose another {option}, or pass --overwrite",
        )
    if not file and owner is not None and owner != command:
        raise UsageError(
            option,
            f"{folder} holds the results of ilc-gym {owner} (see {MANIFEST}); choose "
            f"another {option}, or pass --overwrite",
        )


_UMASK: int | None = None


def file_mode() -> int:
    """The mode ``open(path, "w")`` gives a new file: 0o666 minus the umask."""
    global _UMASK
    if _UMASK is None:
        _UMASK = os.umask(0o022)
        os.umask(_UMASK)
    return 0o666 & ~_UMASK


def os_error_message(exc: OSError, path: str | Path, option: str = "--out") -> str:
    """One line for an OSError on ``path``: what happened and the fix."""
    if exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", -1)):
        return (f"cannot write {path}: no space left on device; free space and rerun the "
                f"same command (finished work is kept), or choose another {option}")  # fmt: skip
    if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        why = "read-only file system" if exc.errno == errno.EROFS else "permission denied"
        return f"cannot write {path}: {why}; choose another {option}"
    return f"cannot write {path}: {exc.strerror or exc}; check {option}"


def atomic_write_text(path: str | Path, text: str, option: str = "--out") -> Path:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            os.fchmod(fh.fileno(), file_mode())
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise OutputError(option, os_error_message(exc, path, option)) from exc
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise
    return path


def claim_folder(folder: str | Path, option: str, command: str, *, overwrite: bool) -> Path:
    """For a command without a manifest of its own (sensitivity, reproduce): refuse a
    folder another command owns (:func:`check_not_owned`) and hold its lock."""
    check_not_owned(folder, option, command, overwrite=overwrite)
    return lock_folder(folder, option, command=command)
