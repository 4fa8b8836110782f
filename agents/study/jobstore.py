"""Resumable job results: one JSON file per finished job, written atomically.

A long study is a list of independent jobs (one tuner run each). :class:`JobStore`
writes each job's result as it finishes, to ``<root>/<key>.json`` via a temporary file
in the same folder and :func:`os.replace`, so a file either holds a whole result or
does not exist: a run killed at any moment leaves no half-written result. A rerun with
the same root skips every job whose file exists (:meth:`JobStore.run`).

This is deliberately small and independent of what the jobs are, so that
``ilc-gym ladder`` and ``ilc-gym compare``'s resume can share one mechanism.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.study.executors import atomic_write_text

__all__ = ["JobStore", "write_json_atomic"]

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
