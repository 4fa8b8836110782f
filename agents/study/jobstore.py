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
  whose file exists and passes its checks (:meth:`JobStore.run`).
- Every write goes through :mod:`ilc_gym.common.folder`, which follows no link inside
  the folder (``jobs/``, ``jobs/rejected/``, the outputs, the lock; see
  :func:`ilc_gym.common.folder.check_no_links`).

**Older unchecked job files are refused, and so migrated by re-scoring.** A job file in
the layout from before job files were checked (the bare result, no ``format`` and no
sha256) can be edited without trace, so it is trusted nowhere: :class:`JobStore` sets
it aside into ``rejected/`` with one line, like a damaged file, and the job runs again,
its new result written checked (the migration is the re-scoring, once per file);
:func:`read_job_file` (the readers: :func:`agents.load_runs`, ``ilc-gym leaderboard``)
refuses it with one line naming the file. The committed results folders hold checked
files only. A checksum without a key stops damage, not a forger: the leaderboard
re-referees the answers it ranks (:mod:`agents.study.leaderboard`).
- :func:`check_tuned_result` refuses a stored result of a ``-tuned`` RL method made
  with other hyperparameters than the committed ones.

Where the jobs run is :mod:`agents.study.executors`.
"""

from __future__ import annotations

import hashlib
import json
import os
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
    read_text_nofollow,
    safe_replace,
)

__all__ = [
    "JOB_FORMAT",
    "MANIFEST",
    "JobStore",
    "UsageError",
    "atomic_write_text",
    "check_out_dir",
    "check_text",
    "check_tuned_result",
    "load_checked",
    "prepare_out",
    "read_job_file",
    "set_aside",
    "write_checked",
    "write_json_atomic",
]

#: the ``format`` of a checked job file (:class:`JobStore`)
JOB_FORMAT = "ilc-gym-job/1"
#: why a job file of the older layout (no ``format``, no checksum) is not used
UNCHECKED = ("is in the older layout without a checksum (its numbers could be edited "
             "without trace)")  # fmt: skip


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
        old = read_text_nofollow(manifest) if manifest.is_file() else None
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
    """``(result, job)`` of one checked job file (``format`` :data:`JOB_FORMAT`): its
    ``data`` and ``job`` after its checksum is verified.

    Raises ValueError, naming the file, for a file that is a link, does not parse, is in
    the older layout without a checksum (:data:`UNCHECKED`: refused, see the module's
    docstring), has another ``format`` or fails its checksum. Reading moves nothing
    (:class:`JobStore` is what sets a bad file aside). The job tuple's second item is
    never None (it was, for the older layout).
    """
    try:
        text = read_text_nofollow(path)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} cannot be read ({exc})") from None
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"{path} does not parse ({exc})") from None
    if not (isinstance(d, dict) and "format" in d):
        raise ValueError(f"{path} {UNCHECKED}; rerun the command that wrote it")
    if d["format"] != JOB_FORMAT or not {"job", "data", "sha256"} <= set(d):
        raise ValueError(f"{path} is not a job file of format {JOB_FORMAT}")
    if d["sha256"] != _sha256(d["job"], d["data"]):
        raise ValueError(f"{path} fails its checksum (edited or damaged)")
    return d["data"], d["job"]


def check_text(text: str, job: dict[str, Any]) -> tuple[Any, str | None]:
    """``(data, None)`` if ``text`` is a checked file (:data:`JOB_FORMAT`) of ``job``
    whose checksum holds, else ``(None, why not)``: it does not parse, is of another
    format, fails its checksum, is another job's, or is in the older layout without a
    checksum (:data:`UNCHECKED`)."""
    try:
        d = json.loads(text)
    except ValueError as exc:
        return None, f"does not parse ({exc})"
    if not (isinstance(d, dict) and "format" in d):
        return None, UNCHECKED
    if d.get("format") != JOB_FORMAT or not {"job", "data", "sha256"} <= set(d):
        return None, "is not a job file of this version"
    if d["sha256"] != _sha256(d["job"], d["data"]):
        return None, "fails its checksum (edited or damaged)"
    if d["job"] != job:
        return None, f"is another job's ({d['job']})"
    return d["data"], None


def load_checked(path: str | Path, job: dict[str, Any]) -> tuple[Any, str | None]:
    """``(data, None)`` of the checked file ``path`` of ``job``; ``(None, None)`` if there
    is none; ``(None, why not)`` if it cannot be read (a link is not read: ``O_NOFOLLOW``)
    or fails :func:`check_text`. Moves nothing (:func:`set_aside` does)."""
    if not os.path.lexists(path):
        return None, None
    try:
        text = read_text_nofollow(path)
    except (OSError, UnicodeDecodeError, UsageError) as exc:
        return None, f"cannot be read ({exc})"
    return check_text(text, json.loads(json.dumps(job)))


def write_checked(path: str | Path, job: dict[str, Any], data: Any) -> Path:
    """Write ``data`` as the checked file of ``job`` at ``path`` (atomically, through no
    link): ``{"format", "job", "version", "sha256", "data"}``, the sha256 over the job and
    the data (:class:`JobStore`'s layout, also ``ilc-gym tune``'s result file)."""
    job = json.loads(json.dumps(job))
    data = json.loads(json.dumps(data))
    return write_json_atomic(path, {
        "format": JOB_FORMAT, "job": job, "version": _version(),
        "sha256": _sha256(job, data), "data": data,
    })  # fmt: skip


def set_aside(path: str | Path, why: str, what: str = "job file") -> Path:
    """Move ``path`` (a file that failed its checks) into ``rejected/`` next to it, under
    a name not taken yet, through no link (:func:`ilc_gym.common.folder.safe_replace`: a
    link at ``path`` is moved as the link), with one line on stderr; returns where."""
    src = Path(path)
    dst_dir = src.parent / "rejected"
    dst = dst_dir / src.name
    i = 1
    while os.path.lexists(dst):
        dst = dst_dir / f"{src.stem}.{i}{src.suffix}"
        i += 1
    safe_replace(src, dst, root=src.parent)  # through no link: rejected/ is never followed
    print(f"warning: {what} {src} {why}; moved it to {dst}, the job runs again",
          file=sys.stderr)  # fmt: skip
    return dst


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

    On load, a file that is a link, does not parse, is not of this job, fails its
    checksum or is in the older layout without one (:data:`UNCHECKED`) is moved to
    ``<root>/rejected/`` with one line on stderr naming it, and the job counts as not
    done: it runs again and its result is written checked (so an older file is migrated
    by re-scoring it). The move and every write follow no link
    (:func:`ilc_gym.common.folder.safe_replace`, :func:`~ilc_gym.common.folder.
    atomic_write_text`).
    """

    def __init__(
        self,
        root: str | Path,
        describe: Callable[[str], dict[str, Any]] | None = None,
    ) -> None:
        self.root = Path(root)
        describe = describe or (lambda key: {"key": key})
        self.describe = lambda key: json.loads(json.dumps(describe(key)))
        self._cache: dict[str, Any] = {}

    def path(self, key: str) -> Path:
        if not isinstance(key, str) or not _KEY.match(key):
            raise ValueError(f"job key must match {_KEY.pattern}, got {key!r}")
        return self.root / f"{key}.json"

    def _check(self, key: str, text: str) -> tuple[Any, str | None]:
        """(result, None) if the file text is this job's, else (None, why not)."""
        return check_text(text, self.describe(key))

    def _reject(self, key: str, why: str) -> None:
        set_aside(self.path(key), why)

    def exists(self, key: str) -> bool:
        """True if ``key`` has a file (not checked: for counting, e.g. after Ctrl-C)."""
        return os.path.lexists(self.path(key))

    def done(self, key: str) -> bool:
        """True if ``key`` has a valid file (one that is not is moved aside first)."""
        if key in self._cache:
            return True
        path = self.path(key)
        if not os.path.lexists(path):
            return False
        data, why = load_checked(path, self.describe(key))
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
        self._cache[key] = data
        return write_checked(self.path(key), self.describe(key), data)

    def run(self, key: str, job: Callable[[], Any]) -> tuple[Any, bool]:
        """``(result, ran)``: the stored result of ``key``, or ``job()`` run and stored."""
        if self.done(key):
            return self.load(key), False
        result = job()
        self.save(key, result)
        return result, True
