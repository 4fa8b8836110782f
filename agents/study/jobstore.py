"""The one job store: output folders that survive faults, and one JSON file per job.

Every resumable command (``ilc-gym tune``, ``compare``, ``ladder``, ``headroom``,
``rl-search``) keeps its results here:

- :func:`prepare_out` guards ``--out``: a folder is recognised by its manifest
  ``command.json`` (the canonical config of the command that writes it). The same
  config resumes; another one is refused (:class:`UsageError`) unless ``overwrite``,
  which clears the folder first, so stale files never mix with new.
- :func:`atomic_write_text` (and :func:`write_json_atomic`) write a file whole or not
  at all (temporary file in the same folder, then ``os.replace``): a job killed by
  SIGKILL leaves either its finished result or nothing.
- :class:`JobStore` holds a long study's independent jobs, one ``<root>/<key>.json``
  per finished job, written atomically; a rerun with the same root skips every job
  whose file exists (:meth:`JobStore.run`).
- :func:`check_tuned_result` refuses a stored result of a ``-tuned`` RL method made
  with other hyperparameters than the committed ones.

Where the jobs run is :mod:`agents.study.executors`.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.tuners.hyperparams import tuned_algo, tuned_hyperparams_sha256
from ilc_gym.common.cli import UsageError, writable_dir

__all__ = [
    "MANIFEST",
    "JobStore",
    "UsageError",
    "atomic_write_text",
    "check_out_dir",
    "check_tuned_result",
    "prepare_out",
    "write_json_atomic",
]

MANIFEST = "command.json"


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def check_out_dir(out: object, option: str = "--out") -> Path:
    """``out`` as a Path to a folder that can be created and written, else UsageError."""
    return writable_dir(out, option)


def _canonical(config: dict[str, Any]) -> str:
    return json.dumps(config, sort_keys=True, indent=1) + "\n"


def prepare_out(out: Path, config: dict[str, Any], *, overwrite: bool) -> bool:
    """Make ``out`` the folder of ``config``; True if it already was (a resume).

    An existing non-empty folder whose manifest holds another config (or that has no
    manifest) is refused unless ``overwrite``, which empties it first.
    """
    out = check_out_dir(out)
    manifest = out / MANIFEST
    text = _canonical(config)
    resume = False
    if out.is_dir() and any(out.iterdir()):
        old = manifest.read_text() if manifest.is_file() else None
        if overwrite:
            for child in out.iterdir():
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        elif old == text:
            resume = True
        else:
            what = "results of another command" if old is not None else "files of unknown origin"
            raise UsageError(
                "--out",
                f"{out} holds {what} (see {manifest.name}); choose another --out, or pass "
                "--overwrite to clear it",
            )
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        atomic_write_text(manifest, text)
    return resume


def check_tuned_result(method: str, sha256: str | None, what: str) -> None:
    """Refuse a stored result of a ``-tuned`` RL method made with other hyperparameters.

    A resume would otherwise mix runs made with an older ``agents/hyperparams/tuned``
    file (from before a new ``ilc-gym rl-search``) into tables labelled with the new
    one. Other methods pass.
    """
    algo = tuned_algo(method)
    if algo is None:
        return
    if sha256 != tuned_hyperparams_sha256(algo):
        raise UsageError(
            "--out",
            f"{what} ({method}) was run with other hyperparameters than "
            f"agents/hyperparams/tuned/{algo}.yml now holds; choose another --out, or pass "
            "--overwrite to run it again",
        )


_KEY = re.compile(r"^[A-Za-z0-9_.+-]+$")


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically (temp file + ``os.replace``)."""
    return atomic_write_text(path, json.dumps(obj, indent=1))


class JobStore:
    """Finished-job results under ``root``, one ``<key>.json`` each.

    Keys are file-name safe strings (letters, digits, ``_.+-``), e.g.
    ``"optuna-gp__b1000__s3"``.
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, key: str) -> Path:
        if not isinstance(key, str) or not _KEY.match(key):
            raise ValueError(f"job key must match {_KEY.pattern}, got {key!r}")
        return self.root / f"{key}.json"

    def done(self, key: str) -> bool:
        return self.path(key).exists()

    def load(self, key: str) -> Any:
        return json.loads(self.path(key).read_text())

    def save(self, key: str, result: Any) -> Path:
        return write_json_atomic(self.path(key), result)

    def run(self, key: str, job: Callable[[], Any]) -> tuple[Any, bool]:
        """``(result, ran)``: the stored result of ``key``, or ``job()`` run and stored."""
        if self.done(key):
            return self.load(key), False
        result = job()
        self.save(key, result)
        return result, True
