"""Saved SB3 models in a run folder: written with their sha256, loaded only if it matches.

An SB3 model file (``model.zip``) holds pickles, and unpickling runs whatever code the
pickle names: loading a model from a folder is running code from it. So a model is
saved with :func:`save_model`, which returns its record ``{"path", "sha256"}`` (the
path relative to the folder, the sha256 of the bytes written), and loaded with
:func:`load_model_checked`, which loads it only if

- the record's path is relative and stays inside the folder (no absolute path, no
  ``..``, no link out of it) and names a regular file there; and
- the sha256 of the file's bytes is the one recorded (the bytes hashed are the bytes
  loaded).

A record without a sha256 (a folder written by an older version) is loaded only with
``trust_code=True``. A matching sha256 says the file is the one written with the
record, not who wrote the record: a folder someone else wrote can carry a hostile
model with its own sha256. The commands that read such folders
(``compare --generalize-from DIR --closed-loop``) load models only with ``--trust-code``.
"""

from __future__ import annotations

import hashlib
import hmac
import io
import os
import stat
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

__all__ = ["check_model_record", "load_model_checked", "save_model", "sha256_of"]


def sha256_of(data: bytes) -> str:
    """The sha256 hex digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _relative(relpath: object, what: str) -> PurePosixPath:
    """``relpath`` as a relative path that cannot leave its folder, or ``ValueError``."""
    if not isinstance(relpath, str) or not relpath.strip():
        raise ValueError(f"{what}: the model path must be a non-empty relative path, got "
                         f"{relpath!r}")  # fmt: skip
    posix, win = PurePosixPath(relpath), PureWindowsPath(relpath)
    if posix.is_absolute() or win.is_absolute() or win.drive or relpath.startswith(("/", "\\")):
        raise ValueError(f"{what}: model path {relpath!r} is absolute; a model is loaded only "
                         "from inside its folder, by a path relative to it")  # fmt: skip
    if ".." in posix.parts or ".." in win.parts or "\x00" in relpath:
        raise ValueError(f"{what}: model path {relpath!r} leaves its folder ('..'); a model "
                         "is loaded only from inside its folder")  # fmt: skip
    return posix


def _inside(folder: Path, rel: PurePosixPath, what: str) -> Path:
    """``folder / rel``, checked to resolve inside ``folder`` (links followed, then checked)."""
    root = Path(folder).resolve()
    target = root.joinpath(*rel.parts)
    resolved = target.resolve()
    if resolved != root and root not in resolved.parents:
        raise ValueError(f"{what}: model path {str(rel)!r} resolves to {resolved}, outside "
                         f"the folder {root} (a link out of it); refused")  # fmt: skip
    return resolved


def _read_regular(path: Path, what: str, rel: str) -> bytes:
    """The bytes of the regular file ``path``, opened without following a final link."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise ValueError(f"{what}: model {rel!r} not found in its folder") from None
    except OSError as exc:
        raise ValueError(f"{what}: cannot open model {rel!r} ({exc.strerror or exc})") from None
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise ValueError(f"{what}: model {rel!r} is not a regular file")
        return f.read()


def _record(record: object, what: str) -> tuple[PurePosixPath, str | None]:
    """The (path, sha256 or None) of a model record, or ``ValueError``."""
    if not isinstance(record, dict) or "path" not in record:
        raise ValueError(f"{what}: a model record is a dict with 'path' and 'sha256', got "
                         f"{type(record).__name__}")  # fmt: skip
    rel = _relative(record["path"], what)
    sha = record.get("sha256")
    if sha is not None and not (
        isinstance(sha, str) and len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)
    ):
        raise ValueError(f"{what}: the sha256 of model {str(rel)!r} must be 64 lowercase hex "
                         f"digits, got {sha!r}")  # fmt: skip
    return rel, sha


def _checked_bytes(
    folder: Path, record: object, *, trust_code: bool, what: str
) -> tuple[Path, bytes]:
    """The path and bytes of the model of ``record``, every check passed."""
    rel, sha = _record(record, what)
    path = _inside(folder, rel, what)
    data = _read_regular(path, what, str(rel))
    if sha is None:
        if not trust_code:
            raise ValueError(
                f"{what}: model {str(rel)!r} has no recorded sha256 (written by an older "
                "version?); a model file is a pickle, which can run code: load it only with "
                "trust_code=True (CLI: --trust-code) if you wrote or trust this folder, or "
                "delete its job file to train it again"
            )
    elif not hmac.compare_digest(sha256_of(data), sha):
        raise ValueError(f"{what}: model {str(rel)!r} does not match its recorded sha256 (the "
                         "file changed after it was written); refused")  # fmt: skip
    return path, data


def check_model_record(
    folder: Path, record: dict[str, Any], *, trust_code: bool = False, file: bool = True
) -> Path:
    """Validate the model ``record`` (``{"path", "sha256"}``) of ``folder``; its file.

    The path must be relative, stay inside ``folder`` (no ``..``, no link out) and name a
    regular file whose sha256 is the recorded one (a record without a sha256 passes
    only with ``trust_code``). Raises a one-line ``ValueError`` otherwise; loads nothing.

    ``file=False``: only the record is checked (a relative path that cannot leave the
    folder, a well-formed sha256 if any); the file is not read and need not exist. For
    a model that will not be loaded (its evaluations are finished): nothing of it runs.
    """
    what = str(folder)
    if not file:
        rel, _ = _record(record, what)
        return Path(folder).joinpath(*rel.parts)
    return _checked_bytes(Path(folder), record, trust_code=trust_code, what=what)[0]


def load_model_checked(
    folder: Path, record: dict[str, Any], algo: str, *, trust_code: bool = False
) -> Any:
    """The SB3 model of ``algo`` (ppo, sac, td3) that ``record`` names in ``folder``, on
    the CPU, loaded from the very bytes :func:`check_model_record` checked.

    Raises a one-line ``ValueError`` if a check fails (nothing is unpickled then).
    """
    from stable_baselines3 import PPO, SAC, TD3  # not agents.tuners.rl: it saves through here

    ALGOS = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in ALGOS:
        raise ValueError(f"{folder}: algo must be one of {sorted(ALGOS)}, got {algo!r}")
    _, data = _checked_bytes(Path(folder), record, trust_code=trust_code, what=str(folder))
    return ALGOS[algo].load(io.BytesIO(data), device="cpu")


def save_model(model: Any, folder: Path, relpath: str, option: str = "--out") -> dict[str, str]:
    """Save the SB3 ``model`` as ``folder/relpath``, atomically and through no link; its
    record.

    ``relpath`` must be relative and stay inside ``folder``. The model is saved into
    memory, then written with :func:`ilc_gym.common.folder.atomic_write_bytes` from the
    locked folder that holds it (else from ``folder``): every folder on the way is opened
    with ``O_NOFOLLOW`` and the file is created next to the target and renamed over it,
    so a link planted in the folder while a model trains is refused, not followed (one
    line naming it, ``option``). Returns ``{"path": relpath, "sha256": hexdigest}`` of
    the very bytes written, the record :func:`load_model_checked` takes.
    """
    from ilc_gym.common.folder import atomic_write_bytes

    rel = _relative(relpath, str(folder))
    buf = io.BytesIO()
    model.save(buf)
    data = buf.getvalue()
    atomic_write_bytes(Path(folder).joinpath(*rel.parts), data, option, root=folder)
    return {"path": str(rel), "sha256": sha256_of(data)}
