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

import hashlib
import json
import re
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.tuners.hyperparams import tuned_algo, tuned_hyperparams_sha256
from ilc_gym.common.cli import UsageError, writable_dir
from ilc_gym.common.folder import (
    LOCK_NAME,
    MANIFEST,
    atomic_write_text,
    lock_folder,
    owner_of,
)

__all__ = [
    "JOB_FORMAT",
    "MANIFEST",
    "JobStore",
    "UsageError",
    "atomic_write_text",
    "check_out_dir",
    "check_tuned_result",
    "prepare_out",
    "read_job_file",
    "write_json_atomic",
]

#: the ``format`` of a checked job file (:class:`JobStore`)
JOB_FORMAT = "ilc-gym-job/1"


def check_out_dir(out: object, option: str = "--out") -> Path:
    """``out`` as a Path to a folder that can be created and written, else UsageError."""
    return writable_dir(out, option)


def _canonical(config: dict[str, Any]) -> str:
    return json.dumps(config, sort_keys=True, indent=1) + "\n"


def _clear(out: Path) -> None:
    """Empty ``out`` (its lock file excepted: this process holds it)."""
    for child in out.iterdir():
        if child.name == LOCK_NAME or child.name.startswith(".ilc-gym.shard"):
            continue
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()


def prepare_out(
    out: Path, config: dict[str, Any], *, overwrite: bool, shard: tuple[int, int] = (0, 1)
) -> bool:
    """Lock ``out`` and make it the folder of ``config``; True if it already was (a resume).

    The lock (:func:`ilc_gym.common.folder.lock_folder`) is taken first and held until
    the command ends, so a second process on ``out`` is refused before it touches a
    file. An existing non-empty folder whose manifest holds another config (or that has
    no manifest, or a damaged one) is refused unless ``overwrite``, which empties it
    (under the lock). ``shard=(k, n)`` with n > 1: the n cooperating processes of one
    sharded command share the folder's lock; each holds its shard's own.
    """
    out = check_out_dir(out)
    command = str(config.get("command", ""))
    k, n = shard
    lock_folder(out, command=command, shared=n > 1)
    if n > 1:
        lock_folder(out, command=f"{command} shard {k}/{n}", name=f".ilc-gym.shard{k}of{n}.lock")
    manifest = out / MANIFEST
    text = _canonical(config)
    resume = False
    contents = [c for c in out.iterdir()
                if c.name != LOCK_NAME and not c.name.startswith(".ilc-gym.")]  # fmt: skip
    if contents:
        old = manifest.read_text() if manifest.is_file() else None
        if overwrite:
            _clear(out)
        elif old == text:
            resume = True
        else:
            owner = owner_of(out)
            if owner == "damaged":
                what = f"a damaged {MANIFEST} (not the JSON ilc-gym writes)"
                fix = (f"restore {manifest}, or pass --overwrite to clear the folder "
                       "(its finished jobs are lost)")  # fmt: skip
            else:
                what = (f"results of another command (ilc-gym {owner}; see {MANIFEST})"
                        if old is not None else "files of unknown origin")  # fmt: skip
                fix = "choose another --out, or pass --overwrite to clear it"
            raise UsageError("--out", f"{out} holds {what}; {fix}")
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


def _sha256(job: dict[str, Any], data: Any) -> str:
    blob = json.dumps({"job": job, "data": data}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def read_job_file(path: str | Path) -> tuple[Any, dict[str, Any] | None]:
    """``(result, job)`` of one job file, whichever of its two layouts it has.

    A checked file (``format`` :data:`JOB_FORMAT`) gives its ``data`` and ``job`` after
    its checksum is verified; a file from before job files were checked (the bare
    result, no ``format``) gives itself and None. Raises ValueError for a file that
    does not parse, has another ``format`` or fails its checksum. Reading moves nothing
    (:class:`JobStore` is what sets a bad file aside).
    """
    text = Path(path).read_text()
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"{path} does not parse ({exc})") from None
    if not (isinstance(d, dict) and "format" in d):
        return d, None
    if d["format"] != JOB_FORMAT or not {"job", "data", "sha256"} <= set(d):
        raise ValueError(f"{path} is not a job file of format {JOB_FORMAT}")
    if d["sha256"] != _sha256(d["job"], d["data"]):
        raise ValueError(f"{path} fails its checksum (edited or damaged)")
    return d["data"], d["job"]


def _version() -> str:
    import ilc_gym

    return str(getattr(ilc_gym, "__version__", "unknown"))


class JobStore:
    """Finished-job results under ``root``, one checked ``<key>.json`` each.

    Keys are file-name safe strings (letters, digits, ``_.+-``), e.g.
    ``"optuna-gp__b1000__s3"``. ``describe(key)`` (optional) gives what the job is
    (method, seed, budget, the canonical env config, ...): every file records it, the
    project version and a sha256 of both and the result::

        {"format": "ilc-gym-job/1", "job": {...}, "version": "...", "sha256": "...",
         "data": <the result>}

    On load, a file that does not parse, is not of this job or fails its checksum is
    moved to ``<root>/rejected/`` with one line on stderr naming it, and the job counts
    as not done (it is rerun). A file written before job files were checked (the bare
    result, no ``format``) is accepted if ``legacy(key, data)`` (default: its
    ``method``/``seed``/``budget`` fields, where present, agree with ``describe(key)``),
    so committed results folders still resume; it is not rewritten.
    """

    def __init__(
        self,
        root: str | Path,
        describe: Callable[[str], dict[str, Any]] | None = None,
        legacy: Callable[[str, Any], bool] | None = None,
    ) -> None:
        self.root = Path(root)
        describe = describe or (lambda key: {"key": key})
        self.describe = lambda key: json.loads(json.dumps(describe(key)))
        self.legacy = legacy or self._legacy_ok
        self._cache: dict[str, Any] = {}

    def path(self, key: str) -> Path:
        if not isinstance(key, str) or not _KEY.match(key):
            raise ValueError(f"job key must match {_KEY.pattern}, got {key!r}")
        return self.root / f"{key}.json"

    def _legacy_ok(self, key: str, data: Any) -> bool:
        if not isinstance(data, dict) or not data:
            return False
        job = self.describe(key)
        return all(data[f] == job[f] for f in ("method", "seed", "budget")
                   if f in data and f in job)  # fmt: skip

    def _check(self, key: str, text: str) -> tuple[Any, str | None]:
        """(result, None) if the file text is this job's, else (None, why not)."""
        try:
            d = json.loads(text)
        except ValueError as exc:
            return None, f"does not parse ({exc})"
        if isinstance(d, dict) and "format" in d:
            if d.get("format") != JOB_FORMAT or not {"job", "data", "sha256"} <= set(d):
                return None, "is not a job file of this version"
            if d["sha256"] != _sha256(d["job"], d["data"]):
                return None, "fails its checksum (edited or damaged)"
            if d["job"] != self.describe(key):
                return None, f"is another job's ({d['job']})"
            return d["data"], None
        if not self.legacy(key, d):
            return None, "is not this job's result"
        return d, None

    def _reject(self, key: str, why: str) -> None:
        src = self.path(key)
        dst_dir = self.root / "rejected"
        dst_dir.mkdir(parents=True, exist_ok=True)
        dst = dst_dir / src.name
        i = 1
        while dst.exists():
            dst = dst_dir / f"{src.stem}.{i}.json"
            i += 1
        src.replace(dst)
        print(f"warning: job file {src} {why}; moved it to {dst}, the job runs again",
              file=sys.stderr)  # fmt: skip

    def exists(self, key: str) -> bool:
        """True if ``key`` has a file (not checked: for counting, e.g. after Ctrl-C)."""
        return self.path(key).exists()

    def done(self, key: str) -> bool:
        """True if ``key`` has a valid file (one that is not is moved aside first)."""
        if key in self._cache:
            return True
        path = self.path(key)
        if not path.exists():
            return False
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            self._reject(key, f"cannot be read ({exc})")
            return False
        data, why = self._check(key, text)
        if why is not None:
            self._reject(key, why)
            return False
        self._cache[key] = data
        return True

    def load(self, key: str) -> Any:
        if not self.done(key):
            raise FileNotFoundError(f"no valid job file {self.path(key)}")
        return self._cache[key]

    def save(self, key: str, result: Any) -> Path:
        data = json.loads(json.dumps(result))  # as it will be read back
        job = self.describe(key)
        self._cache[key] = data
        return write_json_atomic(self.path(key), {
            "format": JOB_FORMAT, "job": job, "version": _version(),
            "sha256": _sha256(job, data), "data": data,
        })  # fmt: skip

    def run(self, key: str, job: Callable[[], Any]) -> tuple[Any, bool]:
        """``(result, ran)``: the stored result of ``key``, or ``job()`` run and stored."""
        if self.done(key):
            return self.load(key), False
        result = job()
        self.save(key, result)
        return result, True
