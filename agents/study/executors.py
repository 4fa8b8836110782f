"""Where the jobs run: (method, seed) jobs on an executor, each result handed back here.

:func:`run_jobs` runs job specs (plain dicts) through :func:`run_job` on an
executor: ``"local"`` (one after the other, in this process), ``"process"`` (a
process pool on this machine) or ``"ray"`` (Ray tasks, ``ray.remote``, on a local
Ray instance or the cluster at ``address``). Each finished job is handed to
``on_done`` in this process the moment it arrives, so the driver writes every
result (to :mod:`agents.study.jobstore`), wherever the job ran. A job's result does
not depend on where it ran.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterable
from typing import Any

from agents.tuners.evaluate import evaluate, judge
from agents.tuners.methods import run_tuner
from ilc_gym.common.cli import UsageError

__all__ = ["EXECUTORS", "run_job", "run_jobs"]

EXECUTORS = ("local", "process", "ray")


def run_job(spec: dict[str, Any]) -> dict[str, Any]:
    """One (method, seed) job: tune, then judge on the test set; returns a JSON-ready row
    (``eval``: one display episode at reset seed 0; ``test``: the referee's verdict,
    :func:`agents.tuners.evaluate.judge`).

    ``spec``: method, seed, budget, env_kwargs, rl_overrides, out (absolute path),
    storage (SQLite URL or None), run_dir (RL model folder or None). A pure function
    of ``spec``, so it can run in this process, a pool worker or a Ray task.
    """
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
    task = {k: v for k, v in env_kwargs.items() if k != "action_mode"}
    ev = evaluate(res, task)  # one display episode (reset seed 0): e_l^max, monotone
    return {"method": method, "seed": spec["seed"], "result": res.to_dict(), "eval": ev,
            "test": judge(res, task)}  # the verdict: the test set  # fmt: skip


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
