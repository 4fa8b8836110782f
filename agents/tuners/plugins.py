"""Tuners from outside the package: ``--method`` specs and the refereed task they play.

A method is named in one of three ways (``--method`` of ``tune``, ``compare``,
``ladder`` and ``headroom``, and :func:`agents.tuners.methods.run_tuner`):

- a built-in id (:data:`agents.tuners.methods.METHODS`), which wins over the others;
- ``module.path:Name``, an attribute of an importable module;
- the name of an entry point in the group ``ilc_gym.tuners`` of an installed package
  (``[project.entry-points."ilc_gym.tuners"]`` in its ``pyproject.toml``).

The object found is a class (instantiated with no arguments) or an instance, with a
``search(task)`` method (:class:`TaskTuner`). It never builds an env itself: the
referee (:func:`referee`) builds the task, a :class:`Task`, and the tuner plays
episodes of constant gains through :meth:`Task.evaluate`, or of gain policies (gains
from the trial index and the observation, :mod:`agents.tuners.policies`) through
:meth:`Task.play`, each of which charges each episode
``horizon`` trials on the env's own batched path
(:class:`agents.tuners.budget.BudgetedEnv`, the path of the built-in heuristic, grid and
Optuna tuners, episode k reset with ``episode_seed(seed, k)``). A batch that does not
fit in what is left runs the episodes that fit, then stops the tuner
(:class:`BudgetSpent`) and charges it the whole budget, whatever it does next. The
result is what ``search`` returns (gains (4,) or a gain policy: the tuner's answer,
e.g. the candidate with the best mean over its training seeds), or if it returns
None the best-scoring episode it played (ties: the earlier), as for the built-in
black-box tuners; the referee's evaluation afterwards is not charged.
"""

from __future__ import annotations

import importlib
import inspect
import time
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

import numpy as np

from agents.tuners.budget import BudgetedEnv, training_seed
from agents.tuners.protocol import BudgetExceeded, TuningResult

__all__ = [
    "ENTRY_POINT_GROUP",
    "BudgetSpent",
    "Task",
    "TaskTuner",
    "load_tuner",
    "plugin_names",
    "referee",
]

#: the entry-point group installed tuner packages declare their tuners in
ENTRY_POINT_GROUP = "ilc_gym.tuners"


class BudgetSpent(BudgetExceeded):
    """The tuner asked for more trials than were left: it is stopped and charged the
    whole budget (raised by :meth:`Task.evaluate`, caught by the referee,
    :func:`agents.tuners.plugins.referee`)."""


@runtime_checkable
class TaskTuner(Protocol):
    """A tuner from outside the package: plays episodes on ``task`` within its budget."""

    name: str

    def search(self, task: Task) -> object | None: ...


class Task:
    """What a refereed tuner sees of the task: the env, within a budget of trials.

    Attributes a tuner may read: ``budget``, ``seed`` (seed its own RNG with it),
    ``horizon`` (trials per episode, the cost of one episode), ``spent``,
    ``remaining``, ``max_episodes`` (episodes that still fit), ``gain_space`` (the
    env's map between actions in [-1, 1]^4 and gains (Kp, Kv, Lp, Lv)), ``env_id``
    and ``history`` (one dict per episode played: gains, return ``score``,
    cumulative ``trials_spent``, e_l^max summary).
    """

    def __init__(self, env_kwargs: dict[str, Any] | None, budget: int, seed: int = 0) -> None:
        self._benv = BudgetedEnv(env_kwargs, budget, seed)
        self.budget = self._benv.budget
        self.seed = self._benv.seed
        self.horizon = self._benv.horizon
        self.gain_space = self._benv.gain_space
        self.env_id = self._benv.cfg.env_id
        #: [rad] the env's error floor (one encoder count on the digital task): the scale
        #: of a switch rule's threshold
        self.e_floor = self._benv.e_floor
        self.stopped = False

    @property
    def spent(self) -> int:
        return self._benv.spent

    @property
    def remaining(self) -> int:
        return self._benv.remaining

    @property
    def max_episodes(self) -> int:
        return self.remaining // self.horizon

    @property
    def history(self) -> list[dict[str, Any]]:
        return [dict(e) for e in self._benv.log]

    def evaluate(self, actions: object) -> np.ndarray:
        """Returns (B,) of B constant-action episodes, actions (B, 4) or (4,) in [-1, 1]
        (the env's absolute action mode; clipped to the box). Costs B * horizon trials."""
        a = np.asarray(actions, dtype=np.float64)
        one = a.ndim == 1
        a = np.atleast_2d(a)
        if a.ndim != 2 or a.shape[1] != 4 or not np.isfinite(a).all():
            raise ValueError(f"actions must be finite, of shape (B, 4) or (4,), got {a.shape}")
        g = np.stack([self.gain_space.to_gains(row) for row in a])
        r = self.evaluate_gains(np.minimum(g, self.gain_space.g_max))
        return r[0:1] if one else r

    def evaluate_gains(self, gains: object) -> np.ndarray:
        """Returns (B,) of B constant-gain episodes, gains (B, 4) (Kp, Kv, Lp, Lv) in the
        env's box [0, g_max]. Costs B * horizon trials; see the module docstring for a
        batch that does not fit."""
        g = np.atleast_2d(np.asarray(gains, dtype=np.float64))
        if self.stopped:
            raise BudgetSpent(f"the budget of {self.budget} trials is spent")
        fit = min(len(g), self.max_episodes)
        returns = self._benv.evaluate(g[:fit])[0].returns if fit else np.zeros(0)
        if fit < len(g):  # the tuner overspends: stopped here, charged the whole budget
            self._stop(len(g), fit)
        return returns

    def _stop(self, asked: int, fit: int) -> None:
        """Stop the tuner and charge it the whole budget (it asked for ``asked`` episodes
        where ``fit`` fitted)."""
        self.stopped = True
        self._benv.spent = self.budget
        raise BudgetSpent(
            f"{asked} episode(s) of {self.horizon} trials asked for, {fit} fit in the "
            f"budget of {self.budget}: stopped and charged the whole budget"
        )

    def training_seeds(self, n: int) -> list[int]:
        """``n`` reset seeds to fit a policy on, the same for every candidate (common
        random numbers): :func:`agents.tuners.budget.training_seed` ``(seed, i)``, disjoint
        from the run's fresh episodes and from the referee's evaluation seeds."""
        return [training_seed(self.seed, i) for i in range(int(n))]

    def play(self, policies: list[object], seeds: list[int] | None = None) -> np.ndarray:
        """Returns of gain policies played closed loop (:mod:`agents.tuners.policies`:
        a :class:`~agents.tuners.policies.GainPolicy`, its dict, or constant gains (4,)).

        Without ``seeds``: one fresh episode per policy, returns (P,). With ``seeds``
        (e.g. :meth:`training_seeds`): every policy plays one episode per seed, returns
        (P, len(seeds)). Costs the number of episodes times ``horizon``; a batch that
        does not fit stops the tuner as :meth:`evaluate_gains` does (none of it runs).
        """
        if self.stopped:
            raise BudgetSpent(f"the budget of {self.budget} trials is spent")
        pols = list(policies)
        n_each = 1 if seeds is None else len(seeds)
        if len(pols) * n_each > self.max_episodes:  # none of it runs
            self._stop(len(pols) * n_each, self.max_episodes)
        per = None if seeds is None else [[int(x) for x in seeds] for _ in pols]
        ep, _ = self._benv.evaluate_policies(pols, per)
        return ep.returns if seeds is None else ep.returns.reshape(len(pols), n_each)

    def close(self) -> None:
        self._benv.close()


def plugin_names() -> list[str]:
    """The names of the installed tuners (entry points of :data:`ENTRY_POINT_GROUP`)."""
    return sorted({ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})


def _load_object(spec: str) -> Any:
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        if not module_name or not attr:
            raise ValueError(f"{spec!r} is not of the form module.path:Name")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"{spec!r}: cannot import {module_name!r} ({exc})") from None
        obj: Any = module
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise ValueError(f"{spec!r}: module {module_name!r} has no {attr!r}")
            obj = getattr(obj, part)
        return obj
    eps = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == spec]
    if not eps:
        installed = ", ".join(plugin_names()) or "none"
        raise ValueError(
            f"{spec!r} is neither a built-in method, nor module.path:Name, nor an installed "
            f"tuner (entry points {ENTRY_POINT_GROUP!r}: {installed})"
        )
    try:
        return eps[0].load()
    except Exception as exc:  # the plugin's own import error, named
        raise ValueError(f"{spec!r}: entry point {eps[0].value!r} fails to load ({exc})") from None


def load_tuner(spec: object) -> TaskTuner:
    """The tuner of ``spec``: a ``module.path:Name`` or entry-point name, a class (built
    with no arguments) or an instance. ``ValueError`` names what is wrong."""
    obj = _load_object(spec) if isinstance(spec, str) else spec
    if inspect.isclass(obj):
        try:
            obj = obj()
        except TypeError as exc:
            raise ValueError(f"{spec!r}: a tuner class must take no arguments ({exc})") from None
    if not callable(getattr(obj, "search", None)):
        raise ValueError(f"{spec!r}: a tuner needs a search(task) method ({type(obj).__name__})")
    return obj


def referee(
    tuner: object, budget: int, seed: int, env_kwargs: dict[str, Any] | None, method: str
) -> TuningResult:
    """Run ``tuner.search(task)`` on a fresh :class:`Task`; the best episode it played.

    Raises :class:`~agents.tuners.protocol.BudgetExceeded` if it played none (a budget
    below one episode, or a tuner that asked for nothing it could afford)."""
    t0 = time.perf_counter()
    task = Task(env_kwargs, budget, seed)
    answer = None
    try:
        answer = tuner.search(task)  # type: ignore[attr-defined]
    except BudgetSpent:
        pass  # stopped by the referee: what it played stands, charged the whole budget
    finally:
        task.close()
    extra = {"tuner": getattr(tuner, "name", type(tuner).__name__), "stopped": task.stopped}
    if answer is not None:  # the tuner's own answer: gains or a policy
        return task._benv.answer_result(answer, method, time.perf_counter() - t0, extra=extra)
    return task._benv.result(method, time.perf_counter() - t0, extra=extra)
