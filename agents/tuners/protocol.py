"""The one tuner protocol: result type, ``Tuner`` protocol and the task's env kwargs.

A tuner has a ``name`` and a method ``search(task)``; built-in and outside tuners alike
are run by one referee (:func:`agents.tuners.plugins.referee`, called by
:func:`agents.tuners.methods.run_tuner`), which builds the task
(:class:`agents.tuners.plugins.Task`), calls ``search`` and returns a
:class:`TuningResult` whose ``trials_spent`` is the referee's count. The budget is the
total number of env trials (env steps) the tuner may spend: a constant-gain episode of
``horizon`` trials costs ``horizon``. The task plays episodes on the env's batched path
(:class:`agents.tuners.budget.BudgetedEnv`) and stops a tuner that asks for more than is
left. The built-in tuners' ``tune(budget, seed, env_kwargs)`` is a shortcut for
``run_tuner`` of the tuner itself. The RL agents (:mod:`agents.tuners.rl`) are tuners
of the same kind: they train on the vector env the task hands out, where a step of each
sub-env costs 1 (:meth:`agents.tuners.plugins.Task.vector_env`), and their validation
and evaluation episodes are charged too.

Scoring a result afterwards (:func:`agents.tuners.evaluate.evaluate`) is not charged: it
is the referee, the same for every method, and runs the same env path
(:func:`agents.tuners.budget.play`).

Env kwargs (:class:`EnvConfig`) are passed to the env unchanged, with two reserved
readings: ``env_id`` (default ``TT3000ILC-v0``) names the registered env, whose
registered kwargs (e.g. the vertical arm's plant and model) are the defaults, and
``budget`` (the env's trials per episode, default 40) is the horizon of every
episode a tuner runs. Everything else (physics, reward, limits, noise, mismatch) is
the env's business: an unknown key or bad value raises ``ValueError`` from the env.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ilc_gym.common.gains import GainSpace

__all__ = [
    "DEFAULT_HORIZON",
    "ENV_ID",
    "INTERFACE_KEYS",
    "BudgetExceeded",
    "EnvConfig",
    "Tuner",
    "TuningResult",
    "registered_kwargs",
    "task_constants",
]

ENV_ID = "TT3000ILC-v0"
#: Trials per episode = the env's ``budget`` kwarg (its default, 40).
DEFAULT_HORIZON = 40
#: env kwargs that choose how a tuner acts on the task, not the task itself: the action
#: mode and the residual mode's base and range. An RL agent picks them for its own envs
#: (:meth:`agents.tuners.plugins.Task.vector_env`); the referee judges on the task.
INTERFACE_KEYS = ("action_mode", "base_gains", "residual_decades")


class BudgetExceeded(RuntimeError):
    """A tuner asked for more env trials than its budget allows."""


@dataclass(frozen=True)
class EnvConfig:
    """The task: ``env_id``, the kwargs for ``gym.make(env_id, ...)`` (the env's
    registered defaults merged under the given ones, ``env_id`` removed) and the
    horizon (trials per episode, the ``budget`` kwarg)."""

    env_kwargs: dict[str, Any]
    horizon: int
    env_id: str = ENV_ID

    @classmethod
    def from_env_kwargs(cls, env_kwargs: dict[str, Any] | None, *, check: bool = True) -> EnvConfig:
        """Parse env kwargs; with ``check`` the env is built once, so that an unknown key
        or a bad value raises ``ValueError`` (naming it) before any run."""
        given = dict(env_kwargs or {})
        env_id = given.pop("env_id", ENV_ID)
        kw = {**registered_kwargs(env_id), **given}
        horizon = kw.get("budget", DEFAULT_HORIZON)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"env_kwargs['budget'] must be an integer >= 1, got {horizon!r}")
        cfg = cls(env_kwargs=kw, horizon=int(horizon), env_id=env_id)
        if check:
            cfg.make().close()
        return cfg

    @property
    def floor_tol(self) -> float:
        """[rad] the env's monotone tolerance: that of its tolerant ``info["monotone"]``
        (``monotone_tol`` kwarg, default 2 ``e_floor``), used by every ``monotone_tol``
        verdict of the tuners and the referee."""
        return task_constants(self)[1]

    def make(self, **overrides: Any) -> Any:
        """``gym.make`` of the task, episodes of the whole horizon; TypeError -> ValueError."""
        import gymnasium as gym

        kw = {**self.env_kwargs, "max_episode_steps": self.horizon, **overrides}
        try:
            return gym.make(self.env_id, **kw)
        except TypeError as exc:  # an unknown keyword: the env's own message names it
            raise ValueError(f"env_kwargs: {exc}") from None


def task_constants(cfg: EnvConfig) -> tuple[GainSpace, float, float]:
    """The env's own (gain space, monotone tolerance [rad], divergence bound [rad]).

    The tolerance is that of the env's tolerant ``info["monotone"]`` (its
    ``monotone_tol`` kwarg, default 2 ``e_floor``), so every ``monotone_tol`` verdict
    of the tuners and the referee is the env's."""
    env = cfg.make()
    try:
        core = env.unwrapped.core
        rc = core.reward_cfg
        return core.space, float(rc.monotone_atol), float(rc.divergence_bound)
    finally:
        env.close()


def registered_kwargs(env_id: str) -> dict[str, Any]:
    """The kwargs ``env_id`` is registered with (its defaults); ValueError if unknown."""
    import gymnasium as gym

    import ilc_gym  # noqa: F401  (registers the env ids)

    if not isinstance(env_id, str) or env_id not in gym.registry:
        ilc_ids = sorted(k for k, s in gym.registry.items() if str(s.entry_point).startswith("ilc"))
        raise ValueError(f"env_id: unknown env {env_id!r}; ilc_gym registers {ilc_ids}")
    return dict(gym.registry[env_id].kwargs)


@dataclass
class TuningResult:
    """What every tuner returns.

    ``gains`` is (Kp, Kv, Lp, Lv), shape (4,), or for an RL policy or a gain policy
    (``policy``) the gain schedule it applied over the horizon, shape (n_trials, 4).
    ``e_max`` is the e_l^max history of the final learning run with those gains. ``log`` lists what
    the tuner tried (one dict per run or RL episode, with cumulative
    ``trials_spent`` and ``score``). ``wall_time`` [s] is informative only: it is
    never part of any determinism comparison.
    """

    method: str
    seed: int
    gains: np.ndarray
    e_max: np.ndarray
    trials_spent: int
    budget: int
    wall_time: float
    log: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    diverged_at: int | None = None
    #: a sequential tuner's answer: the dict of a gain policy
    #: (:func:`agents.tuners.policies.policy_from_dict`), played closed loop by the
    #: referee; then ``gains`` is the schedule it applied in ``e_max``'s episode
    policy: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.policy is not None and not isinstance(self.policy, dict):
            self.policy = self.policy.to_dict()  # a GainPolicy object

    @property
    def is_schedule(self) -> bool:
        return np.asarray(self.gains).ndim == 2

    def to_dict(self, *, include_wall_time: bool = True) -> dict[str, Any]:
        d = {
            "method": self.method,
            "seed": int(self.seed),
            "gains": np.asarray(self.gains, dtype=float).tolist(),
            "e_max": np.asarray(self.e_max, dtype=float).tolist(),
            "diverged_at": self.diverged_at,
            "trials_spent": int(self.trials_spent),
            "budget": int(self.budget),
            "log": self.log,
            "extra": self.extra,
        }
        if self.policy is not None:  # only then: constant-gain results keep their bytes
            d["policy"] = self.policy
        if include_wall_time:
            d["wall_time"] = float(self.wall_time)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TuningResult:
        return cls(
            method=d["method"],
            seed=int(d["seed"]),
            gains=np.asarray(d["gains"], dtype=np.float64),
            e_max=np.asarray(d["e_max"], dtype=np.float64),
            trials_spent=int(d["trials_spent"]),
            budget=int(d["budget"]),
            wall_time=float(d.get("wall_time", math.nan)),
            log=list(d.get("log", [])),
            extra=dict(d.get("extra", {})),
            diverged_at=d.get("diverged_at"),
            policy=d.get("policy"),
        )

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> TuningResult:
        return cls.from_dict(json.loads(Path(path).read_text()))


@runtime_checkable
class Tuner(Protocol):
    """A tuner: plays episodes on ``task`` (:class:`agents.tuners.plugins.Task`) within its
    budget and answers (gains (4,), a gain policy, an
    :class:`~agents.tuners.plugins.Answer`, or None: the best episode it played)."""

    name: str

    def search(self, task: Any) -> object | None: ...  # task: a plugins.Task
