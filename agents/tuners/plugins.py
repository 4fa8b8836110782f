"""The refereed task every tuner plays, the referee, and ``--method`` specs of outside tuners.

A method is named in one of three ways (``--method`` of ``tune``, ``compare``,
``ladder`` and ``headroom``, and :func:`agents.tuners.methods.run_tuner`):

- a built-in id (:data:`agents.tuners.methods.METHODS`), which wins over the others;
- ``module.path:Name``, an attribute of an importable module;
- the name of an entry point in the group ``ilc_gym.tuners`` of an installed package
  (``[project.entry-points."ilc_gym.tuners"]`` in its ``pyproject.toml``).

A spec whose import fails, raises or calls ``sys.exit`` is a ``ValueError`` of one line
naming the spec (the CLI: exit status 2). A spec is code you chose to run; what a file
names is not: the gain policies stored in files are rebuilt only from built-in kinds,
classes already imported, or installed entry points of ``ilc_gym.policies``
(:func:`agents.tuners.policies.policy_from_dict`).

The object found is a class (instantiated with no arguments) or an instance, with a
``search(task)`` method (the protocol :class:`agents.tuners.protocol.Tuner`), as every
built-in tuner is (:class:`SearchTuner`; so a subclass of a built-in tuner is a tuner
too). A learner trains on the task's charged vector env (:meth:`Task.vector_env`),
selects on its validation episodes (:meth:`Task.validate`) and answers with a
closed-loop episode (:meth:`Task.rollout`), as the RL agents do. A tuner never builds an
env itself: the referee (:func:`referee`) builds the task, a :class:`Task`, and the
tuner plays episodes of constant gains through :meth:`Task.evaluate`,
:meth:`Task.evaluate_gains` or :meth:`Task.run`, or of gain policies (gains from the
trial index and the observation, :mod:`agents.tuners.policies`) through
:meth:`Task.play`, each of which charges each episode ``horizon`` trials on the env's
own batched path (:class:`agents.tuners.budget.BudgetedEnv`, episode k reset with
``episode_seed(seed, k)``). A batch that does not fit in what is left, of gains or of
policies alike, runs the episodes that fit (in the batch's order), then stops the tuner
(:class:`BudgetSpent`) and charges it the whole budget, whatever it does next; the
episodes that ran count towards the result like any other. The result is what ``search``
returns (gains (4,) or a gain policy: the tuner's answer, e.g. the candidate with the
best mean over its training seeds; or an :class:`Answer`, which can also name the
episode that played it and carry the tuner's notes), or if it returns None the
best-scoring episode it played (ties: the earlier); its ``trials_spent`` is the
referee's count. The referee's evaluation afterwards is not charged.

The rules the referee enforces: the budget, through the task (its attributes are
read-only and it holds no handle to the env); the held-out seeds (``play(seeds=...)``
refuses any seed outside [0, 2**32), where the validation and test seeds of
:mod:`ilc_gym.envs.splits` start); and trials simulated outside the task (an env or a
simulator the tuner builds itself) are counted by the process's trial ledger
(:mod:`ilc_gym.sim.ledger`) and reported as ``extra["unrefereed_trials"]``, which
``ilc-gym leaderboard`` refuses. A tuner that starts another process, or patches the
referee's code, is beyond these checks: run untrusted tuners in a container.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from types import MappingProxyType
from typing import Any

import numpy as np

from agents.tuners.budget import BudgetedEnv, Episodes, training_seed
from agents.tuners.evaluate import rollout_episodes, validation_sets
from agents.tuners.protocol import INTERFACE_KEYS, BudgetExceeded, EnvConfig, Tuner, TuningResult
from ilc_gym.envs.splits import HELD_OUT_START
from ilc_gym.sim import ledger

__all__ = [
    "ENTRY_POINT_GROUP",
    "REFEREE_EXTRA",
    "Answer",
    "BudgetSpent",
    "SearchTuner",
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


#: the tuner protocol (:class:`agents.tuners.protocol.Tuner`), by its older name
TaskTuner = Tuner


#: the keys of a result's ``extra`` that only the referee writes
REFEREE_EXTRA = ("episode_seed", "env_kwargs", "stopped", "tuner", "unrefereed_trials")


@dataclass(frozen=True)
class Answer:
    """What ``search`` may return in place of bare gains, a gain policy or None.

    ``value``: the answer (gains (4,), a gain policy or its dict; None: the best-scoring
    episode played, or with ``episode`` that episode's own gains or policy).
    ``episode``: the ``"episode"`` number (in ``task.history``) of the episode that
    played the answer, whose e_l^max history the result then shows (without it, the
    result shows the best-scoring episode that played the answer if that is the best
    episode of the run). ``extra``: the tuner's notes, kept in ``result.extra``; the
    keys of ``REFEREE_EXTRA`` (episode_seed, env_kwargs, stopped, tuner,
    unrefereed_trials) are the referee's and refused.
    """

    value: object | None = None
    episode: int | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)


class SearchTuner:
    """Base of the built-in tuners: a ``name`` and ``search(task)``, like any tuner.

    :meth:`tune` gives the result of :func:`agents.tuners.methods.run_tuner` of the tuner
    itself: the referee builds the task, runs ``search`` and counts the trials. A
    subclass is a tuner of its own (``--method module.path:Name``)."""

    name: str = "tuner"

    def search(self, task: Task) -> object | None:
        raise NotImplementedError

    def tune(self, budget: int, seed: int, env_kwargs: dict[str, Any] | None) -> TuningResult:
        """The referee's run of this tuner within ``budget`` (:func:`referee`), the env
        kwargs recorded in ``extra``: ``run_tuner(self, budget, seed, env_kwargs)``."""
        res = referee(self, budget, seed, self.take_interface(env_kwargs), self.name)
        res.extra["env_kwargs"] = dict(env_kwargs or {})
        return res

    def take_interface(self, env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
        """The task's env kwargs of ``env_kwargs``: all of them. A tuner that acts through
        an interface of its own (the RL agents: ``action_mode``, ``base_gains``,
        ``residual_decades``) takes those out here and keeps them."""
        return dict(env_kwargs or {})


def _play_seed(seed: object) -> int:
    """``seed`` as a reset seed a tuner may play: an integer in [0, 2**32). A validation
    or test seed (:mod:`ilc_gym.envs.splits`, from ``2**32`` on) or anything else is
    refused with a ``ValueError`` naming it."""
    ok = not isinstance(seed, bool) and isinstance(seed, (int, np.integer))
    if not ok or not 0 <= int(seed) < HELD_OUT_START:  # type: ignore[arg-type]
        raise ValueError(
            f"seed {seed!r} refused: a tuner plays reset seeds that are integers in "
            f"[0, 2**32) (e.g. task.training_seeds(n)); validation and test seeds (from "
            f"2**32 on) are held out from tuners"
        )
    return int(seed)  # type: ignore[arg-type]


def _task_ops(benv: BudgetedEnv) -> MappingProxyType:
    """What a :class:`Task` does, as closures over the referee's budgeted env: the task
    holds these, not the env, and the referee reads ``stopped`` from them."""
    budget, horizon = benv.budget, benv.horizon
    stopped = False

    def stop(asked: int, fit: int) -> None:
        """Stop the tuner and charge it the whole budget (it asked for ``asked`` episodes
        where ``fit`` fitted)."""
        nonlocal stopped
        stopped = True
        benv.spent = budget
        raise BudgetSpent(
            f"{asked} episode(s) of {horizon} trials asked for, {fit} fit in the "
            f"budget of {budget}: stopped and charged the whole budget"
        )

    def refuse_if_stopped() -> None:
        if stopped:
            raise BudgetSpent(f"the budget of {budget} trials is spent")

    def max_episodes() -> int:
        return benv.remaining // horizon

    def run(gains: object) -> tuple[Episodes, list[dict[str, Any]]]:
        g = np.atleast_2d(np.asarray(gains, dtype=np.float64))
        refuse_if_stopped()
        fit = min(len(g), max_episodes())
        if fit < len(g):  # the tuner overspends: what fits runs, then it is stopped
            if fit:
                benv.evaluate(g[:fit])
            stop(len(g), fit)
        ep, entries = benv.evaluate(g)
        return copy.deepcopy(ep), copy.deepcopy(entries)

    def note(episode: int, fields: dict[str, Any]) -> None:
        found = [e for e in benv.log if e.get("episode") == episode]
        if isinstance(episode, bool) or not found:
            raise ValueError(f"note: no episode {episode!r} in the history")
        entry = found[-1]
        taken = sorted(k for k in fields if k in entry)
        if taken:
            raise ValueError(f"note: {', '.join(map(repr, taken))} already in episode "
                             f"{episode}'s entry (the referee's record)")  # fmt: skip
        entry.update(copy.deepcopy(fields))

    def replay(entry: dict[str, Any], e_max: object) -> None:
        refuse_if_stopped()
        if max_episodes() < 1:
            stop(1, 0)
        benv.charge_replayed(copy.deepcopy(dict(entry)), np.asarray(e_max, dtype=np.float64))

    def charge_lost() -> None:
        refuse_if_stopped()
        if max_episodes() < 1:
            stop(1, 0)
        benv.charge_lost()

    def play(policies: list[object], seeds: list[int] | None) -> np.ndarray:
        chosen = None if seeds is None else [_play_seed(x) for x in seeds]
        refuse_if_stopped()
        pols = list(policies)
        n_each = 1 if chosen is None else len(chosen)
        asked, fit = len(pols) * n_each, max_episodes()
        if fit < asked:  # the tuner overspends: what fits runs (in order), then it is stopped
            if fit and chosen is None:
                benv.evaluate_policies(pols[:fit])
            elif fit:  # policy i's episodes are i * n_each ... (i + 1) * n_each - 1
                head = [list(chosen) for _ in range(fit // n_each)]
                rest = [list(chosen[: fit % n_each])] if fit % n_each else []
                benv.evaluate_policies(pols[: len(head) + len(rest)], head + rest)
            stop(asked, fit)
        per = None if chosen is None else [list(chosen) for _ in pols]
        ep, _ = benv.evaluate_policies(pols, per)
        return ep.returns if chosen is None else ep.returns.reshape(len(pols), n_each)

    def stop_trials(asked: int) -> None:
        nonlocal stopped
        left = benv.remaining
        stopped = True
        benv.spent = budget
        raise BudgetSpent(f"{asked} trials asked for, {left} left in the budget of {budget}: "
                          "stopped and charged the whole budget")  # fmt: skip

    def charge_step(n: int) -> None:
        refuse_if_stopped()
        if n > benv.remaining:
            stop_trials(n)
        benv.charge_simulated(n)

    interfaces: dict[str, EnvConfig] = {}

    def interface_cfg(interface: dict[str, Any]) -> EnvConfig:
        bad = sorted(k for k in interface if k not in INTERFACE_KEYS)
        if bad:
            raise ValueError(f"{', '.join(map(repr, bad))}: a tuner chooses only how it acts "
                             f"({', '.join(INTERFACE_KEYS)}); the task's env kwargs are the "
                             "referee's")  # fmt: skip
        key = repr(sorted((k, repr(v)) for k, v in interface.items()))
        if key not in interfaces:
            interfaces[key] = EnvConfig.from_env_kwargs(
                {**benv.cfg.env_kwargs, "env_id": benv.cfg.env_id, **copy.deepcopy(interface)}
            )
        return interfaces[key]

    vecs: list[Any] = []

    def vector_env(n: int, interface: dict[str, Any]) -> Any:
        from agents.sb3_vec import ChargedVecEnv, make_sb3_vec_env

        refuse_if_stopped()
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 4096:
            raise ValueError(f"vector_env: n must be an integer in [1, 4096], got {n!r}")
        cfg = interface_cfg(interface)
        raw = make_sb3_vec_env(int(n), seed=benv.seed, env_id=cfg.env_id, **cfg.env_kwargs)
        vec = ChargedVecEnv(raw, charge_step, benv.log_training)
        vecs.append(vec)
        return vec

    def validation_size(n: int | None) -> int:
        return sum(len(seeds) for _, seeds in validation_sets(benv.cfg, n))

    def validate(predictor: Any, n: int | None, interface: dict[str, Any]) -> np.ndarray:
        refuse_if_stopped()
        sets = validation_sets(interface_cfg(interface), n)
        n_eps = sum(len(seeds) for _, seeds in sets)
        if n_eps > max_episodes():
            stop(n_eps, max_episodes())
        returns = []
        for cfg, seeds in sets:
            ep = rollout_episodes(predictor, cfg, seeds)
            steps = horizon if (ep.end < 0).any() else int(ep.end.max()) + 1
            benv.charge_simulated(len(seeds) * steps)  # what the batch simulated
            returns.extend(float(x) for x in ep.returns)
        return np.asarray(returns)

    def rollout(predictor: Any, seed: object, interface: dict[str, Any]) -> int:
        s = _play_seed(seed)
        refuse_if_stopped()
        if max_episodes() < 1:
            stop(1, 0)
        ep = rollout_episodes(predictor, interface_cfg(interface), [s])
        end = ep.ended_at(0)
        benv.charge_simulated(horizon if end is None else end + 1, horizon)
        return benv.log_closed_loop(ep, 0, s)["episode"]

    def close() -> None:
        for v in vecs:
            v.close()
        vecs.clear()
        benv.close()

    constants = {"budget": budget, "seed": benv.seed, "horizon": horizon,
                 "gain_space": benv.gain_space, "env_id": benv.cfg.env_id,
                 "e_floor": benv.e_floor}  # fmt: skip
    return MappingProxyType({
        "constant": constants.__getitem__, "spent": lambda: benv.spent,
        "remaining": lambda: benv.remaining, "max_episodes": max_episodes,
        "history": lambda: copy.deepcopy(benv.log), "stopped": lambda: stopped,
        "env_kwargs": lambda: copy.deepcopy(benv.cfg.env_kwargs), "run": run, "note": note,
        "replay": replay, "charge_lost": charge_lost, "play": play, "close": close,
        "vector_env": vector_env, "validation_size": validation_size, "validate": validate,
        "rollout": rollout,
    })  # fmt: skip


class Task:
    """What a refereed tuner sees of the task: the env, within a budget of trials.

    Attributes a tuner may read (all read-only): ``budget``, ``seed`` (seed its own RNG
    with it), ``horizon`` (trials per episode, the cost of one episode), ``spent``,
    ``remaining``, ``max_episodes`` (episodes that still fit), ``gain_space`` (the
    env's map between actions in [-1, 1]^4 and gains (Kp, Kv, Lp, Lv)), ``env_id``,
    ``e_floor``, ``stopped`` and ``history`` (a copy: one dict per episode played:
    gains, return ``score``, cumulative ``trials_spent``, e_l^max summary).

    The task holds no handle to the budgeted env it plays on, only the referee's
    closures over it; setting or deleting an attribute raises ``AttributeError``.
    """

    __slots__ = ("_ops",)

    def __init__(self, env_kwargs: dict[str, Any] | None, budget: int, seed: int = 0) -> None:
        object.__setattr__(self, "_ops", _task_ops(BudgetedEnv(env_kwargs, budget, seed)))

    @classmethod
    def _over(cls, ops: MappingProxyType) -> Task:
        """The task of the referee's closures ``ops`` (:func:`_task_ops`)."""
        task = object.__new__(cls)
        object.__setattr__(task, "_ops", ops)
        return task

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Task.{name} cannot be set: a tuner plays the task, it does not "
                             "edit it")  # fmt: skip

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"Task.{name} cannot be deleted")

    @property
    def budget(self) -> int:
        return self._ops["constant"]("budget")

    @property
    def seed(self) -> int:
        return self._ops["constant"]("seed")

    @property
    def horizon(self) -> int:
        return self._ops["constant"]("horizon")

    @property
    def gain_space(self) -> Any:
        return self._ops["constant"]("gain_space")

    @property
    def env_id(self) -> str:
        return self._ops["constant"]("env_id")

    @property
    def e_floor(self) -> float:
        """[rad] the env's error floor (one encoder count on the digital task): the scale
        of a switch rule's threshold."""
        return self._ops["constant"]("e_floor")

    @property
    def stopped(self) -> bool:
        """True once the tuner was stopped for asking more than was left."""
        return self._ops["stopped"]()

    @property
    def spent(self) -> int:
        return self._ops["spent"]()

    @property
    def remaining(self) -> int:
        return self._ops["remaining"]()

    @property
    def max_episodes(self) -> int:
        return self._ops["max_episodes"]()

    @property
    def history(self) -> list[dict[str, Any]]:
        return self._ops["history"]()

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """A copy of the task's env kwargs (the env's registered defaults merged under the
        given ones, without ``env_id``): what defines the task, e.g. to name a stored
        search after it."""
        return self._ops["env_kwargs"]()

    def evaluate(self, actions: object) -> np.ndarray:
        """Returns (B,) of B constant-action episodes, actions (B, 4) or (4,) in [-1, 1]
        (the env's absolute action mode; clipped to the box). Costs B * horizon trials."""
        a = np.asarray(actions, dtype=np.float64)
        one = a.ndim == 1
        a = np.atleast_2d(a)
        if a.ndim != 2 or a.shape[1] != 4 or not np.isfinite(a).all():
            raise ValueError(f"actions must be finite, of shape (B, 4) or (4,), got {a.shape}")
        space = self.gain_space
        g = np.stack([space.to_gains(row) for row in a])
        r = self.evaluate_gains(np.minimum(g, space.g_max))
        return r[0:1] if one else r

    def evaluate_gains(self, gains: object) -> np.ndarray:
        """Returns (B,) of B constant-gain episodes, gains (B, 4) (Kp, Kv, Lp, Lv) in the
        env's box [0, g_max]. Costs B * horizon trials; see the module docstring for a
        batch that does not fit."""
        return self.run(gains)[0].returns

    def run(self, gains: object) -> tuple[Episodes, list[dict[str, Any]]]:
        """:meth:`evaluate_gains` in full: the episodes as the env reported them
        (:class:`~agents.tuners.budget.Episodes`: returns, e_l^max histories, applied
        gains, saturation and early ends) and their history entries (copies). Costs
        and stops as :meth:`evaluate_gains` does."""
        return self._ops["run"](gains)

    def note(self, episode: int, **fields: Any) -> None:
        """Add the tuner's own fields (e.g. the stage of a staged procedure) to the
        history entry of an episode it played (its ``"episode"`` number); a field the
        entry already has is the referee's record and is refused (``ValueError``)."""
        self._ops["note"](episode, fields)

    def replay(self, entry: dict[str, Any], e_max: object) -> None:
        """Charge and log an episode that this same search played in an earlier,
        interrupted run (a resumed study), without running it again: ``entry`` is the
        history entry it had and ``e_max`` its e_l^max history. It costs ``horizon``
        trials like a played episode, and the next fresh episode gets the seed it would
        have had in an uninterrupted run."""
        self._ops["replay"](entry, e_max)

    def charge_lost(self) -> None:
        """Charge an episode of an earlier, interrupted run that left no result
        (``horizon`` trials; the episode counter advances)."""
        self._ops["charge_lost"]()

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
        (P, len(seeds)). Costs the number of episodes times ``horizon``. A batch that
        does not fit is treated as :meth:`evaluate_gains` treats one: the episodes that
        fit run, in order (policy 0 on each of its seeds, then policy 1, ...), and are
        in ``history``; then the tuner is stopped (:class:`BudgetSpent`) and charged the
        whole budget.
        A seed that is not an integer in [0, 2**32) (the validation and test seeds of
        :mod:`ilc_gym.envs.splits` start at ``2**32``) is refused with a ``ValueError``
        before anything runs or is charged.
        """
        return self._ops["play"](policies, seeds)

    # -- closed-loop learners (RL agents) -----------------------------------------------
    def vector_env(self, n: int, **interface: Any) -> Any:
        """An SB3 ``VecEnv`` of ``n`` sub-envs of the task for an RL agent to train on:
        every step costs ``n`` trials (one per sub-env), charged before it runs; a step
        that does not fit stops the tuner (:class:`BudgetSpent`) and charges it the whole
        budget, as for episodes. Sub-env i is seeded ``seed + i`` (SB3's convention; the
        agent's own ``seed`` may reseed them), and every finished training episode is in
        ``history`` (``"kind": "training"``). ``interface`` picks how the agent acts, and
        only that (:data:`~agents.tuners.protocol.INTERFACE_KEYS`: ``action_mode``,
        ``base_gains``, ``residual_decades``); any other key is refused
        (``ValueError``). Closed with the task."""
        return self._ops["vector_env"](n, interface)

    def validation_size(self, n: int | None = None) -> int:
        """The number of episodes one :meth:`validate` call plays (``n`` seeds asked for;
        a deterministic task has one, the robot family one per validation draw)."""
        return self._ops["validation_size"](n)

    def validate(self, predictor: Any, n: int | None = None, **interface: Any) -> np.ndarray:
        """Returns of a predictor (SB3's ``predict(obs, deterministic=True)``) played
        closed loop on the task's validation episodes
        (``agents.tuners.evaluate.validation_sets``: ``n`` validation seeds, or on
        the robot family its validation draws), for model selection. The seeds are held
        out from training and disjoint from the test set. Charged the trials the batch
        simulated; refused as :meth:`play` refuses a batch that does not fit."""
        return self._ops["validate"](predictor, n, interface)

    def rollout(self, predictor: Any, seed: int = 0, **interface: Any) -> int:
        """One deterministic closed-loop episode of a predictor on the task, reset with
        ``seed`` (an integer in [0, 2**32)); costs ``horizon`` trials. Its entry in
        ``history`` (``"kind": "closed_loop"``) keeps its e_l^max history and the gains
        it applied; returns its ``"episode"`` number, for ``Answer(episode=...)``."""
        return self._ops["rollout"](predictor, seed, interface)

    def close(self) -> None:
        self._ops["close"]()


def plugin_names() -> list[str]:
    """The names of the installed tuners (entry points of :data:`ENTRY_POINT_GROUP`)."""
    return sorted({ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})


def _failure(exc: BaseException) -> str:
    """A plug-in's own failure in a few words: ``sys.exit(0)`` is named as such."""
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _load_object(spec: str) -> Any:
    """The object ``spec`` names; any failure of the plug-in's import (an error it raises,
    ``sys.exit``) is a one-line ``ValueError`` naming ``spec``. Ctrl-C propagates."""
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        if not module_name or not attr:
            raise ValueError(f"{spec!r} is not of the form module.path:Name")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"{spec!r}: cannot import {module_name!r} ({exc})") from None
        except (Exception, SystemExit) as exc:  # the module itself fails or exits
            raise ValueError(f"{spec!r}: importing {module_name!r} failed "
                             f"({_failure(exc)})") from None  # fmt: skip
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
    except (Exception, SystemExit) as exc:  # the plugin's own import error, named
        raise ValueError(f"{spec!r}: entry point {eps[0].value!r} fails to load "
                         f"({_failure(exc)})") from None  # fmt: skip


def load_tuner(spec: object) -> TaskTuner:
    """The tuner of ``spec``: a ``module.path:Name`` or entry-point name, a class (built
    with no arguments) or an instance. ``ValueError`` names what is wrong."""
    obj = _load_object(spec) if isinstance(spec, str) else spec
    if inspect.isclass(obj):
        try:
            obj = obj()
        except TypeError as exc:
            raise ValueError(f"{spec!r}: a tuner class must take no arguments ({exc})") from None
        except (Exception, SystemExit) as exc:  # its constructor fails or exits
            raise ValueError(f"{spec!r}: building the tuner failed ({_failure(exc)})") from None
    if not callable(getattr(obj, "search", None)):
        raise ValueError(f"{spec!r}: a tuner needs a search(task) method ({type(obj).__name__})")
    return obj


def referee(
    tuner: object, budget: int, seed: int, env_kwargs: dict[str, Any] | None, method: str
) -> TuningResult:
    """Run ``tuner.search(task)`` on a fresh :class:`Task`; the best episode it played.

    The result's ``extra`` holds ``stopped`` (the tuner asked for more than was left and
    was charged the whole budget) and ``unrefereed_trials``: the trials the process's
    simulators ran while ``search`` ran (:func:`ilc_gym.sim.ledger.trials_run`) beyond
    those of the task's own episodes (at most the budget), 0 for a tuner that simulates
    only through its task. A ``ValueError`` of the task (a held-out seed, a bad shape)
    propagates. Raises :class:`~agents.tuners.protocol.BudgetExceeded` if it played none
    (a budget below one episode, or a tuner that asked for nothing it could afford)."""
    t0 = time.perf_counter()
    benv = BudgetedEnv(env_kwargs, budget, seed)
    ops = _task_ops(benv)
    answer = None
    start = ledger.trials_run()
    try:
        answer = tuner.search(Task._over(ops))  # type: ignore[attr-defined]
    except BudgetSpent:
        pass  # stopped by the referee: what it played stands, charged the whole budget
    finally:
        simulated = ledger.trials_run() - start
        ops["close"]()  # the task's envs, and any training env it handed out
    episode = None
    notes: dict[str, Any] = {}
    if isinstance(answer, Answer):
        answer, episode, notes = answer.value, answer.episode, dict(answer.extra)
        taken = sorted(k for k in notes if k in REFEREE_EXTRA)
        if taken:
            raise ValueError(f"{method}: the answer's extra may not set {', '.join(taken)} "
                             "(the referee's)")  # fmt: skip
    extra = {
        **notes,
        "tuner": getattr(tuner, "name", type(tuner).__name__), "stopped": ops["stopped"](),
        "unrefereed_trials": simulated - min(benv.trials_run, int(budget)),
    }  # fmt: skip
    wall = time.perf_counter() - t0
    if episode is not None:  # the answer and the episode that played it
        return benv.episode_result(answer, episode, method, wall, extra=extra)
    if answer is not None:  # the tuner's own answer: gains or a policy
        return benv.answer_result(answer, method, wall, extra=extra)
    return benv.result(method, wall, extra=extra)
