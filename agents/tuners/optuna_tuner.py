"""Black-box tuning with Optuna: TPE, CMA-ES and GP samplers, seeded, with RDB storage.

Search space: the env's normalized action a in [-1, 1]^4 (the same space an
absolute-mode RL agent acts in), mapped to gains by :class:`ilc_gym.common.gains.GainSpace`,
so 0 is reachable and the spacing is logarithmic; the env's own gain space (its
``g_max`` and ``decades``) is used. Objective (maximized): the env's return of one
constant-gain episode of ``horizon`` trials, played through the refereed task
(:class:`agents.tuners.plugins.Task`; Optuna trial k is episode k, reset with
:func:`agents.tuners.budget.episode_seed` (seed, k)). Each Optuna trial costs
``horizon`` env trials, so a budget B allows B // horizon of them; the answer is the
best episode played (the referee's choice).

The ``"gp"`` sampler is Bayesian optimization with a Gaussian process
(``optuna.samplers.GPSampler``, Optuna >= 3.6; needs torch and scipy, which the RL
extra brings): on the normalized action, i.e. on the log gains. Optuna's own GP is
used rather than BoTorch: one dependency fewer, and the same storage, seeding and
resume path as TPE and CMA-ES.

Storage: by default an SQLite file ``<out_dir>/optuna.db`` (in memory without an
``out_dir``); any SQLAlchemy URL (``postgresql://...``) works. Storage never destroys
work:

- the study name holds everything that defines the study (method, seed, budget, the
  sampler's settings and a hash of the env config), so a study is only ever resumed
  by the same search;
- a rerun resumes: trials already in the study are replayed into the result (charged
  by the task, :meth:`~agents.tuners.plugins.Task.replay`, not simulated again) and only
  the rest of the budget is run. Every trial that was
  charged counts: finished ones, and trials left RUNNING by a killed process, which
  are marked FAIL and re-run with the same parameters, within the same budget
  (``budget // horizon`` Optuna trials in all, across every interruption);
- Ctrl-C is deferred while the study is open (from opening the storage to releasing
  the lock): the trial under way finishes and is stored, the study stops, the lock is
  released, and then ``KeyboardInterrupt`` is raised.
  An interrupt that landed inside Optuna's storage layer could leave it half-written
  (SQLAlchemy logs a traceback when it is interrupted while resetting a connection).
  A second Ctrl-C interrupts at once;
- one process at a time runs a study: a lock (a marker study ``<name>:lock`` whose
  creation is atomic in the database) makes a second process refuse with
  :class:`StudyBusy`, naming the owner. A lock left by a dead process on this host
  is taken over; one from another host is taken over once it has not been renewed
  for ``LOCK_STALE_S`` seconds.

To spread *one* search over several machines, run the workers as Optuna's own
distributed optimization on a shared RDB study (see the README, "Sweeps on a
cluster"); ``ilc-gym tune`` keeps one process per study so that its budget holds.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from agents.tuners.plugins import Answer, SearchTuner, Task
from agents.tuners.protocol import BudgetExceeded, EnvConfig
from ilc_gym.common.gains import GAIN_NAMES

__all__ = ["SAMPLERS", "OptunaTuner", "StudyBusy", "config_hash"]

SAMPLERS = ("tpe", "cmaes", "gp")


#: [s] a lock from another host not renewed for this long is taken over
LOCK_STALE_S = 600.0


class StudyBusy(ValueError):
    """Another live process is running this study."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def config_hash(cfg: EnvConfig) -> str:
    """A short hash of the env config a study searches (env id and every env kwarg)."""
    text = json.dumps({"env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs}, sort_keys=True,
                      default=repr)  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()[:12]


class _StudyLock:
    """One process per study: the marker study ``<name>:lock`` (atomic creation)."""

    def __init__(self, storage: Any, name: str) -> None:
        self.storage, self.name = storage, f"{name}:lock"
        self.owner = {"host": socket.gethostname(), "pid": os.getpid()}

    def _stale(self, attrs: dict[str, Any]) -> bool:
        owner = attrs.get("owner")
        if not owner:  # being taken right now (owner not written yet): busy
            return False
        if owner.get("host") == self.owner["host"] and isinstance(owner.get("pid"), int):
            return not _alive(owner["pid"])
        return time.time() - float(attrs.get("heartbeat", 0.0)) > LOCK_STALE_S

    def acquire(self) -> None:
        import optuna

        for _ in range(5):  # another process may take or drop the lock between our calls
            try:
                lock = optuna.create_study(study_name=self.name, storage=self.storage)
            except optuna.exceptions.DuplicatedStudyError:
                try:
                    attrs = optuna.load_study(study_name=self.name, storage=self.storage).user_attrs
                except KeyError:  # released meanwhile: try again
                    continue
                if not self._stale(attrs):
                    o = attrs.get("owner") or {}
                    raise StudyBusy(
                        f"study {self.name.removesuffix(':lock')!r} is being run by pid "
                        f"{o.get('pid')} on {o.get('host')}; wait for it to finish (a rerun "
                        f"then resumes), or delete the study {self.name!r} if no process runs it"
                    ) from None
                try:
                    optuna.delete_study(study_name=self.name, storage=self.storage)
                except KeyError:
                    pass
                continue
            lock.set_user_attr("owner", self.owner)
            lock.set_user_attr("heartbeat", time.time())
            self._study = lock
            return
        raise StudyBusy(f"could not take the lock {self.name!r}; another process holds it")

    def renew(self) -> None:
        self._study.set_user_attr("heartbeat", time.time())

    def release(self) -> None:
        import optuna

        try:
            optuna.delete_study(study_name=self.name, storage=self.storage)
        except KeyError:
            pass


def _open_storage(url: str, attempts: int = 10) -> Any:
    """``RDBStorage(url)``, retried while another process creates the same new schema
    (two processes on a fresh SQLite file race on ``CREATE TABLE``)."""
    import optuna
    from sqlalchemy.exc import DBAPIError

    for i in range(attempts):
        try:
            return optuna.storages.RDBStorage(url)
        except DBAPIError:  # OperationalError, IntegrityError of the schema race
            if i == attempts - 1:
                raise
            time.sleep(0.2 * (i + 1))
    raise AssertionError("unreachable")


class OptunaTuner(SearchTuner):
    """Optuna study over the four gains.

    Args:
        sampler: ``"tpe"``, ``"cmaes"`` or ``"gp"``.
        storage: SQLAlchemy URL; None -> SQLite under ``out_dir`` (or in memory).
        out_dir: folder of the default SQLite file.
        study_name: default ``default_study_name()`` (method, seed, budget,
            sampler settings and env config hash).
        n_startup_trials: random trials before TPE or the GP models the objective.
    """

    def __init__(
        self,
        sampler: str = "tpe",
        *,
        storage: str | None = None,
        out_dir: str | Path | None = None,
        study_name: str | None = None,
        n_startup_trials: int = 10,
    ) -> None:
        if sampler not in SAMPLERS:
            raise ValueError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
        self.sampler = sampler
        self.name = f"optuna-{sampler}"
        self.storage = storage
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.study_name = study_name
        self.n_startup_trials = int(n_startup_trials)

    def default_study_name(self, seed: int, budget: int, cfg: EnvConfig) -> str:
        startup = f"__startup{self.n_startup_trials}" if self.sampler in ("tpe", "gp") else ""
        return f"{self.name}__seed{seed}__budget{budget}{startup}__env{config_hash(cfg)}"

    def _storage_url(self) -> str | None:
        if self.storage is not None:
            return self.storage
        if self.out_dir is None:
            return None
        self.out_dir.mkdir(parents=True, exist_ok=True)
        return f"sqlite:///{(self.out_dir / 'optuna.db').resolve()}"

    def _make_sampler(self, seed: int) -> Any:
        import optuna

        if self.sampler == "tpe":
            return optuna.samplers.TPESampler(seed=seed, n_startup_trials=self.n_startup_trials)
        if self.sampler == "gp":
            # deterministic_objective=False: the GP fits a noise term, as the sampled-data
            # task's per-episode encoder offsets need (on TT3000ILC-v0 it costs nothing)
            return optuna.samplers.GPSampler(seed=seed, n_startup_trials=self.n_startup_trials)
        # optuna's default start: the centre of the space (a = 0, gains ~0.61), sigma = range / 6
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)

    def search(self, task: Task) -> Answer:
        """The study on ``task`` (resumed if stored); the answer is the best episode."""
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        logging.getLogger("optuna").setLevel(logging.WARNING)
        budget, seed = task.budget, task.seed
        n_opt = budget // task.horizon
        if n_opt < 1:
            raise BudgetExceeded(f"{self.name}: budget {budget} < one run of {task.horizon} trials")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0 (Optuna's samplers), got {seed!r}")
        space = task.gain_space
        url = self._storage_url()
        cfg = EnvConfig(env_kwargs=task.env_kwargs, horizon=task.horizon, env_id=task.env_id)
        name = self.study_name or self.default_study_name(seed, budget, cfg)
        # Ctrl-C is deferred from opening the storage to releasing the lock: an interrupt
        # landing inside SQLAlchemy can leave a connection half reset (and it logs a
        # traceback); the trial under way finishes, then KeyboardInterrupt is raised
        with _deferred_sigint() as pending:
            storage = None if url is None else _open_storage(url)
            lock = None if storage is None else _StudyLock(storage, name)
            if lock is not None:
                lock.acquire()
            try:
                study = optuna.create_study(
                    study_name=name, storage=storage, sampler=self._make_sampler(seed),
                    direction="maximize", load_if_exists=True,
                )  # fmt: skip
                n_charged = self._replay(study, task)

                def objective(trial: optuna.Trial) -> float:
                    a = np.array([trial.suggest_float(n, -1.0, 1.0) for n in GAIN_NAMES])
                    ep, (entry,) = task.run(space.to_gains(a)[None])
                    entry["optuna_trial"] = trial.number
                    task.note(entry["episode"], optuna_trial=trial.number)
                    # what a resume replays without simulating again
                    trial.set_user_attr("run", {"entry": entry, "e_max": ep.e_max[0].tolist()})
                    if lock is not None:
                        lock.renew()
                    return entry["score"]

                def stop_if_interrupted(study: optuna.Study, _t: Any) -> None:
                    if pending.is_set():
                        study.stop()

                n_left = max(0, n_opt - n_charged)
                if n_left and not pending.is_set():
                    # ERROR: a second Ctrl-C inside a trial is reported by the CLI in one
                    # line, not by Optuna's trial-failure warning with its traceback (the
                    # trial stays FAIL, charged, and the study resumes after it)
                    logging.getLogger("optuna").setLevel(logging.ERROR)
                    try:
                        study.optimize(objective, n_trials=n_left,
                                       callbacks=[stop_if_interrupted])  # fmt: skip
                    finally:
                        logging.getLogger("optuna").setLevel(logging.WARNING)
            finally:
                if lock is not None:
                    lock.release()
            interrupted = pending.is_set()
        if interrupted:
            raise KeyboardInterrupt
        return Answer(extra={"storage": url, "study_name": name, "n_optuna_trials": n_opt})

    @staticmethod
    def _replay(study: Any, task: Task) -> int:
        """Charge and log the trials already in the study; the number charged.

        Finished trials are replayed from their stored run (no simulation). Trials left
        RUNNING (the lock is ours, so their process is dead) were charged: they are
        marked FAIL, counted, and queued to run again with the same parameters.
        """
        from optuna.trial import TrialState

        n = 0
        for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
            if t.state == TrialState.RUNNING:
                study._storage.set_trial_state_values(t._trial_id, state=TrialState.FAIL)
                if t.params:
                    study.enqueue_trial(t.params, skip_if_exists=False)
                task.charge_lost()
                n += 1
            elif t.state == TrialState.COMPLETE and "run" in t.user_attrs:
                run = t.user_attrs["run"]
                task.replay(run["entry"], np.asarray(run["e_max"]))
                n += 1
            elif t.state in (TrialState.FAIL, TrialState.COMPLETE, TrialState.PRUNED):
                task.charge_lost()  # charged when it ran; nothing to replay
                n += 1
        return n


@contextmanager
def _deferred_sigint() -> Iterator[threading.Event]:
    """Within the block, a first SIGINT only sets the yielded event; a second one raises.

    Off the main thread (where Python cannot install handlers), or where SIGINT is
    ignored (a pool worker of :mod:`agents.study.executors`, whose parent handles Ctrl-C), the
    event never fires and SIGINT keeps its current behaviour.
    """
    pending = threading.Event()
    on_main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if on_main else signal.SIG_IGN
    if previous == signal.SIG_IGN:
        yield pending
        return

    def handler(signum: int, frame: Any) -> None:
        if pending.is_set():
            signal.signal(signal.SIGINT, previous)
            raise KeyboardInterrupt
        pending.set()

    signal.signal(signal.SIGINT, handler)
    try:
        yield pending
    finally:
        signal.signal(signal.SIGINT, previous)
