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

**Writes stay inside the folder.** A run folder may come from someone else, so nothing
written under it follows a link out of it:

- :func:`check_no_links` refuses a folder that holds a symbolic link anywhere below it
  (:class:`LinkedFolder`, one line, exit 2); :func:`lock_folder` runs it *before* it
  creates the lock, so a folder with a link out is refused without a trace. The folder
  you name may itself be a link (it is resolved once, when it is claimed); nothing below
  it is followed.
- The lock file is opened with ``O_NOFOLLOW`` relative to the folder's descriptor, and
  refused if it is not a plain file with one name (a hard link would be truncated in
  place).
- :func:`atomic_write_text`, :func:`atomic_write_bytes`, :func:`save_figure`,
  :func:`safe_mkdir` and :func:`safe_replace` reach their file from the folder
  (the deepest folder this process holds the lock of that contains it, else the file's
  own folder) one directory at a time, each opened with ``O_NOFOLLOW | O_DIRECTORY``,
  and create, replace or rename relative to those descriptors (``dir_fd``), so a link
  put in place of ``jobs/``, ``jobs/rejected/`` or an output is refused even if it
  appears after the check. :func:`safe_path` is the same check for a caller that only
  needs the path.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import secrets
import socket
import stat
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ilc_gym.common.errors import UsageError

__all__ = [
    "LOCK_NAME",
    "MANIFEST",
    "FolderBusy",
    "LinkedFolder",
    "OutputError",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_no_links",
    "check_not_owned",
    "claim_folder",
    "command_locks",
    "file_mode",
    "held_locks",
    "lock_folder",
    "os_error_message",
    "owner_of",
    "read_text_nofollow",
    "release_locks",
    "safe_mkdir",
    "safe_path",
    "safe_replace",
    "save_figure",
]

LOCK_NAME = ".ilc-gym.lock"
MANIFEST = "command.json"

#: resolved lock file -> the open file descriptor holding its flock
_HELD: dict[Path, int] = {}
#: the folders claimed by :func:`lock_folder`: the path as given (absolute) and resolved,
#: each -> the resolved folder (writes below them are checked from there)
_ROOTS: dict[Path, Path] = {}


class FolderBusy(UsageError):
    """The folder is locked by another live process."""


class OutputError(UsageError):
    """A file could not be written (full disk, read-only folder, no permission)."""


class LinkedFolder(UsageError):
    """A folder holds a symbolic link (or a write would go through one)."""


def check_no_links(folder: str | Path, option: str = "--out") -> None:
    """Refuse (:class:`LinkedFolder`) a folder that holds a symbolic link anywhere below it.

    ``folder`` itself may be a link (the user named it); a missing folder passes. ilc-gym
    writes no links, so one found is someone else's: a link out of the folder would let
    a write land outside it. The message names the first link and its target.
    """
    top = Path(folder)
    if not top.is_dir():
        return
    stack = [top]
    while stack:
        d = stack.pop()
        try:
            entries = sorted(os.scandir(d), key=lambda e: e.name)
        except OSError:
            continue
        for e in entries:
            if e.is_symlink():
                try:
                    target = os.readlink(e.path)
                except OSError:
                    target = "?"
                raise LinkedFolder(
                    option,
                    f"{folder} holds a symbolic link {e.path} -> {target}; ilc-gym writes no "
                    f"links and follows none in a folder: remove it, or choose another {option}",
                )
            if e.is_dir(follow_symlinks=False):
                stack.append(Path(e.path))


def _host() -> str:
    return socket.gethostname()


def _read_holder(path: Path) -> dict[str, Any]:
    try:
        d = json.loads(read_text_nofollow(path) or "{}")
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
    check_no_links(folder, option)  # before anything is made: a refusal leaves no trace
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(option, os_error_message(exc, folder, option)) from None
    root = folder.resolve()
    path = root / name
    if path in _HELD:
        return path.parent
    fd = _open_lock(root, name, option)
    try:
        fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except OSError as exc:
        h = _fd_holder(fd)
        os.close(fd)
        if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            raise OutputError(option, os_error_message(exc, path, option)) from None
        who = f"pid {h.get('pid', '?')} on {h.get('host', '?')}"
        what = f" ({h['command']})" if h.get("command") else ""
        raise FolderBusy(
            option,
            f"{folder} is in use by {who}{what}; wait for it to finish, or choose another {option}",
        ) from None
    old = _fd_holder(fd)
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
    _ROOTS[Path(os.path.abspath(folder))] = root
    _ROOTS[root] = root
    return path.parent


def _open_lock(root: Path, name: str, option: str) -> int:
    """The lock file ``root/name`` opened read-write (made if missing), never through a
    link: ``O_NOFOLLOW`` relative to the folder's descriptor; a file that is not plain or
    has another name (a hard link) is refused."""
    path = root / name
    try:
        dfd = os.open(root, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise OutputError(option, os_error_message(exc, root, option)) from None
    try:
        fd = os.open(name, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, file_mode(), dir_fd=dfd)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _link_error(path, option) from None
        raise OutputError(option, os_error_message(exc, path, option)) from None
    finally:
        os.close(dfd)
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        os.close(fd)
        raise LinkedFolder(
            option,
            f"{path} is not a plain file of its own (a hard link or a device); remove it, or "
            f"choose another {option}",
        )
    return fd


def _fd_holder(fd: int) -> dict[str, Any]:
    """The holder record in the open lock file ``fd`` (``{}`` if none or unreadable)."""
    try:
        d = json.loads(os.pread(fd, 65536, 0).decode() or "{}")
    except (OSError, ValueError):
        return {}
    return d if isinstance(d, dict) else {}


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
        if not any(k.parent == key.parent for k in _HELD):
            for r in [r for r, v in _ROOTS.items() if v == key.parent]:
                del _ROOTS[r]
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
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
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


def _link_error(path: Path, option: str) -> LinkedFolder:
    try:
        target = f" -> {os.readlink(path)}"
    except OSError:
        target = ""
    return LinkedFolder(
        option,
        f"{path} is a symbolic link{target}; ilc-gym writes through no links: remove it, or "
        f"choose another {option}",
    )


def _root_of(path: Path) -> Path | None:
    """The deepest folder this process holds the lock of that holds ``path`` (absolute),
    as resolved when it was claimed; None if there is none."""
    best: tuple[int, Path] | None = None
    for given, root in _ROOTS.items():
        if path != given and given in path.parents:
            if best is None or len(given.parts) > best[0]:
                best = (len(given.parts), root)
    return None if best is None else best[1]


def _split(path: str | Path, root: str | Path | None, option: str) -> tuple[Path, list[str]]:
    """(the folder writes start from, the names from there to ``path``'s last part): the
    deepest folder this process holds the lock of that contains ``path``, else ``root``,
    else ``path``'s own folder."""
    p = Path(os.path.abspath(path))
    held = _root_of(p)
    if root is not None:
        base = Path(os.path.abspath(root))
        if p == base or base not in p.parents:
            raise LinkedFolder(option, f"{path} lies outside {root}; choose another {option}")
        if held is None:  # else the held folder, above ``root`` or at it, is checked from
            return base.resolve(), list(p.relative_to(base).parts)
    if held is not None:
        given = max((g for g, r in _ROOTS.items() if r == held and g in p.parents),
                    key=lambda g: len(g.parts))  # fmt: skip
        return held, list(p.relative_to(given).parts)
    return p.parent, [p.name]  # a file the user named: its own folder is the start


def _open_dirs(base: Path, names: list[str], option: str, *, make: bool = True) -> int:
    """A descriptor of ``base/names...``, each step opened with ``O_NOFOLLOW`` (a link is
    refused, a missing folder made if ``make``). ``base`` must exist unless ``make``."""
    if make:
        try:
            base.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(option, os_error_message(exc, base, option)) from None
    flags = os.O_RDONLY | os.O_DIRECTORY
    try:
        fd = os.open(base, flags)
    except OSError as exc:
        raise OutputError(option, os_error_message(exc, base, option)) from None
    here = base
    try:
        for name in names:
            here = here / name
            if name in ("", ".", ".."):
                raise LinkedFolder(option, f"{here} leaves its folder; choose another {option}")
            if make:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(name, 0o777, dir_fd=fd)
            try:
                nfd = os.open(name, flags | os.O_NOFOLLOW, dir_fd=fd)
            except OSError as exc:
                if exc.errno == errno.ELOOP or (
                    exc.errno == errno.ENOTDIR and os.path.islink(here)
                ):
                    raise _link_error(here, option) from None
                raise OutputError(option, os_error_message(exc, here, option)) from None
            os.close(fd)
            fd = nfd
    except BaseException:
        os.close(fd)
        raise
    return fd


def _check_target(dfd: int, name: str, path: Path, option: str) -> None:
    """Refuse a ``name`` in ``dfd`` that is a link or a folder (a file is written there)."""
    try:
        st = os.stat(name, dir_fd=dfd, follow_symlinks=False)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise _link_error(path, option)
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(option, f"cannot write {path}: it is a folder; choose another {option}")


def safe_path(path: str | Path, option: str = "--out", *, root: str | Path | None = None) -> Path:
    """``path`` if a file may be written there: every folder from ``root`` (default: the
    deepest folder this process holds the lock of that contains ``path``, else
    ``path``'s own folder) down to it is a real folder (made if missing), and ``path``
    is not a link; else :class:`LinkedFolder` (one line naming the link)."""
    base, names = _split(path, root, option)
    dfd = _open_dirs(base, names[:-1], option)
    try:
        _check_target(dfd, names[-1], base.joinpath(*names), option)
    finally:
        os.close(dfd)
    return base.joinpath(*names)


def safe_mkdir(path: str | Path, option: str = "--out", *, root: str | Path | None = None) -> Path:
    """Make the folder ``path`` (and those above it, up to the folder it is checked from,
    as :func:`safe_path`), through no link; returns it."""
    base, names = _split(path, root, option)
    os.close(_open_dirs(base, names, option))
    return base.joinpath(*names)


def atomic_write_bytes(
    path: str | Path, data: bytes, option: str = "--out", *, root: str | Path | None = None
) -> Path:
    """Write ``data`` to ``path`` whole or not at all, through no link.

    The folders down to ``path`` are opened one at a time with ``O_NOFOLLOW``
    (:func:`safe_path` says from where); a temporary file is created next to ``path``
    (``O_EXCL``) and renamed over it, both relative to the folder's descriptor. The mode
    is what a plain ``open`` gives (0666 minus the umask).
    """
    base, names = _split(path, root, option)
    target = base.joinpath(*names)
    dfd = _open_dirs(base, names[:-1], option)
    tmp = None
    try:
        _check_target(dfd, names[-1], target, option)
        while True:
            tmp = f".{names[-1]}.{secrets.token_hex(4)}.tmp"
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW,
                             file_mode(), dir_fd=dfd)  # fmt: skip
                break
            except FileExistsError:
                continue
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), file_mode())
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, names[-1], src_dir_fd=dfd, dst_dir_fd=dfd)
        tmp = None
    except OSError as exc:
        raise OutputError(option, os_error_message(exc, target, option)) from exc
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp, dir_fd=dfd)
        os.close(dfd)
    return target


def atomic_write_text(
    path: str | Path, text: str, option: str = "--out", *, root: str | Path | None = None
) -> Path:
    """Write ``text`` to ``path`` whole or not at all, through no link
    (:func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode(), option, root=root)


def save_figure(
    fig: Any, path: str | Path, option: str = "--out", *, root: str | Path | None = None,
    **kwargs: Any,
) -> Path:  # fmt: skip
    """``fig.savefig`` into memory, then :func:`atomic_write_bytes` (matplotlib's own
    ``savefig(path)`` would follow a link at ``path``)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", **kwargs)
    return atomic_write_bytes(path, buf.getvalue(), option, root=root)


def safe_replace(
    src: str | Path, dst: str | Path, option: str = "--out", *, root: str | Path | None = None
) -> Path:
    """Rename ``src`` to ``dst`` (e.g. a damaged job file into ``jobs/rejected/``), both
    reached through no link (as :func:`safe_path`; ``dst``'s folder is made); a link at
    ``src`` is moved as the link, never followed. Refused if ``dst`` exists."""
    sbase, snames = _split(src, root, option)
    dbase, dnames = _split(dst, root, option)
    sfd = _open_dirs(sbase, snames[:-1], option, make=False)
    try:
        dfd = _open_dirs(dbase, dnames[:-1], option)
        try:
            target = dbase.joinpath(*dnames)
            try:
                os.stat(dnames[-1], dir_fd=dfd, follow_symlinks=False)
            except FileNotFoundError:
                pass
            else:
                raise OutputError(option, f"cannot move {src} to {target}: it exists")
            try:
                os.rename(snames[-1], dnames[-1], src_dir_fd=sfd, dst_dir_fd=dfd)
            except OSError as exc:
                raise OutputError(option, os_error_message(exc, target, option)) from exc
        finally:
            os.close(dfd)
    finally:
        os.close(sfd)
    return target


def read_text_nofollow(path: str | Path, option: str = "--out") -> str:
    """The text of ``path``, refused (:class:`LinkedFolder`) if ``path`` itself is a link
    (``O_NOFOLLOW``): a file read from a folder is never someone else's file elsewhere."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _link_error(Path(path), option) from None
        raise
    with os.fdopen(fd, "rb") as fh:
        return fh.read().decode()


def claim_folder(folder: str | Path, option: str, command: str, *, overwrite: bool) -> Path:
    """For a command without a manifest of its own (sensitivity, reproduce): refuse a
    folder another command owns (:func:`check_not_owned`) and hold its lock."""
    check_not_owned(folder, option, command, overwrite=overwrite)
    return lock_folder(folder, option, command=command)
