"""Output folders that survive faults, and (method, seed) jobs on an executor.

Used by ``ilc-gym compare`` and ``ilc-gym tune``:

- :func:`prepare_out` guards ``--out``: a folder is recognised by its manifest
  ``command.json`` (the canonical config of the command that writes it). The same
  config resumes; another one is refused (:class:`UsageError`) unless
  ``overwrite``, which clears the folder first, so stale files never mix with new.
- :func:`atomic_write_text` writes a file whole or not at all (temporary file in
  the same folder, then ``os.replace``): a job killed by SIGKILL leaves either its
  finished result or nothing.
- :func:`run_jobs` runs job specs (plain dicts) through :func:`run_job` on an
  executor: ``"local"`` (one after the other, in this process), ``"process"`` (a
  process pool on this machine) or ``"ray"`` (Ray tasks, ``ray.remote``, on a local
  Ray instance or the cluster at ``address``). Each finished job is handed to
  ``on_done`` in this process the moment it arrives, so the driver writes every
  result, wherever the job ran. A job's result does not depend on where it ran.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import tempfile
from collections.abc import Callable, Iterable
from importlib import resources
from pathlib import Path
from typing import Any

from ilc_gym.common.cli import UsageError, writable_dir

__all__ = [
    "EXECUTORS",
    "MANIFEST",
    "UsageError",
    "atomic_write_text",
    "check_out_dir",
    "prepare_out",
    "run_job",
    "run_jobs",
]

MANIFEST = "command.json"
EXECUTORS = ("local", "process", "ray")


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


def tuned_hyperparams_sha256(algo: str) -> str:
    """SHA-256 of ``agents/hyperparams/tuned/<algo>.yml``: what a ``<algo>-tuned`` run used."""
    data = resources.files("agents").joinpath("hyperparams", "tuned", f"{algo}.yml").read_bytes()
    return hashlib.sha256(data).hexdigest()


def tuned_algo(method: str) -> str | None:
    """The algorithm of a ``<algo>-tuned[-inc]`` method id, else None."""
    base = method.removesuffix("-inc")
    return base.removesuffix("-tuned") if base.endswith("-tuned") else None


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


# -- jobs ---------------------------------------------------------------------------------
def run_job(spec: dict[str, Any]) -> dict[str, Any]:
    """One (method, seed) job: tune, then evaluate; returns a JSON-ready row.

    ``spec``: method, seed, budget, env_kwargs, rl_overrides, out (absolute path),
    storage (SQLite URL or None), run_dir (RL model folder or None). A pure function
    of ``spec``, so it can run in this process, a pool worker or a Ray task.
    """
    from agents.study.tune import run_tuner
    from agents.tuners.evaluate import evaluate

    method = spec["method"]
    base, mode = (
        (method[: -len("-inc")], "increment") if method.endswith("-inc") else (method, "absolute")
    )
    env_kwargs = dict(spec["env_kwargs"])
    out = spec["out"]
    res = run_tuner(
        base, spec["budget"], spec["seed"], env_kwargs, action_mode=mode,
        out_dir=spec["run_dir"] or out, storage=spec["storage"],
        rl_overrides=spec["rl_overrides"],
    )  # fmt: skip
    res.method = method
    for key in ("storage", "model_path"):  # paths relative to --out: results stay comparable
        if isinstance(res.extra.get(key), str):
            res.extra[key] = res.extra[key].replace(out, "<out>")
    ev = evaluate(res, {k: v for k, v in env_kwargs.items() if k != "action_mode"})
    return {"method": method, "seed": spec["seed"], "result": res.to_dict(), "eval": ev}


def _ignore_sigint() -> None:  # pool workers: the driver alone handles Ctrl-C
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_jobs(
    specs: Iterable[dict[str, Any]],
    on_done: Callable[[dict[str, Any]], None],
    *,
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    job: Callable[[dict[str, Any]], dict[str, Any]] = run_job,
) -> None:
    """Run every spec through ``job``; ``on_done(row)`` as each one finishes.

    ``job`` (default :func:`run_job`) must be a module-level function (pool workers and
    Ray tasks import it by name) and a pure function of its spec.
    ``KeyboardInterrupt`` stops the pool or the Ray tasks and propagates; whatever
    ``on_done`` received before stays written.
    """
    specs = list(specs)
    if not specs:
        return
    if executor == "local":
        for spec in specs:
            on_done(job(spec))
    elif executor == "process":
        _run_process_pool(specs, on_done, workers, job)
    elif executor == "ray":
        _run_ray(specs, on_done, workers, address, job)
    else:
        raise UsageError("--executor", f"must be one of {EXECUTORS}, got {executor!r}")


def _run_process_pool(specs: list, on_done: Callable, workers: int | None, job: Callable) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    n = workers or min(len(specs), os.cpu_count() or 1)
    # spawn: no fork of a process that holds numba / torch threads
    pool = ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=_ignore_sigint)
    try:
        pending = {pool.submit(job, s) for s in specs}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                on_done(fut.result())
    except BaseException:
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()  # unfinished jobs are redone on resume anyway
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _run_ray(
    specs: list, on_done: Callable, workers: int | None, address: str | None, job: Callable
) -> None:
    try:
        import ray
    except ImportError:
        raise UsageError(
            "--executor", "ray needs Ray: pip install 'ilc-gym[ray]' (or use local/process)"
        ) from None
    started = not ray.is_initialized()
    if started:
        kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address:
            kw["address"] = address
        elif workers:
            kw["num_cpus"] = workers
        ray.init(**kw)
    task = ray.remote(num_cpus=1, max_retries=0)(job)
    refs = [task.remote(s) for s in specs]
    try:
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                on_done(ray.get(ref))
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
