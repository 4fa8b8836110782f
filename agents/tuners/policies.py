"""Gain policies: gains as a function of the trial index and what the env observes.

A constant-gain tuner answers with one gain vector (Kp, Kv, Lp, Lv) for the whole
episode. A *sequential* tuner answers with a :class:`GainPolicy`, which picks the gains
of every trial from the trial index ``ell`` (0, 1, ...) and the env's observation
after the previous trial (:class:`~ilc_gym.envs.ilc_env.TT3000ILCEnv`, "Observation":
``obs[0]`` is log10 e_{l-1}^max, the error the last trial left). The referee
(:func:`agents.tuners.evaluate.evaluate`) plays a policy closed loop on the env, on the
same path and the same evaluation episode as constant gains, so the two are scored the
same way.

A policy is played on B episodes at once: :meth:`GainPolicy.reset` starts B episodes
and :meth:`GainPolicy.gains` returns the (B, 4) gains of trial ``ell`` from the (B, 10)
observations. It must be JSON-serializable (:meth:`GainPolicy.to_dict`), because a
result is stored as a job file and resumed; :func:`policy_from_dict` rebuilds it. The
built-in kinds:

- :class:`ConstantGains`: the same gains in every trial (a constant-gain result, as a
  policy);
- :class:`PhaseSchedule`: open loop, ``phases[0]`` for trials ``0 .. switch_at[0]-1``,
  then ``phases[1]``, and so on (two phases: the two-phase schedule baseline);
- :class:`SwitchRule`: closed loop, the ``high`` gains until the error the last trial
  left falls below ``threshold`` [rad], then the ``low`` gains for the rest of the
  episode (the switch is latched: it happens once).

A policy of your own subclasses :class:`GainPolicy` and implements ``gains`` (and
``reset`` if it keeps state), ``to_dict`` and a ``from_dict`` classmethod; its dict
holds ``"class": "module.path:Name"`` so that :func:`policy_from_dict` can import it.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, ClassVar

import numpy as np

from ilc_gym.common.gains import validate_gains

__all__ = [
    "ConstantGains",
    "GainPolicy",
    "PhaseSchedule",
    "SwitchRule",
    "as_policy",
    "policy_from_dict",
]


class GainPolicy:
    """Gains of every trial from the trial index and the env's observation.

    Subclasses implement :meth:`gains`, :meth:`to_dict` and ``from_dict``;
    :meth:`reset` is called before every batch of episodes.
    """

    #: the ``kind`` of a built-in policy's dict (outside policies use ``"class"``)
    kind: ClassVar[str] = ""

    def reset(self, n: int) -> None:
        """Start ``n`` episodes (forget any per-episode state)."""

    def gains(self, ell: int, obs: np.ndarray) -> np.ndarray:
        """The (B, 4) gains of trial ``ell`` from the (B, 10) observations."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly description that :func:`policy_from_dict` turns back into it."""
        raise NotImplementedError

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GainPolicy:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.to_dict()})"


def _gains(value: object, name: str) -> np.ndarray:
    return validate_gains(value, parameter=name)


def _row(g: np.ndarray, n: int) -> np.ndarray:
    return np.broadcast_to(g, (n, 4)).copy()


class ConstantGains(GainPolicy):
    """The same gains (Kp, Kv, Lp, Lv) in every trial."""

    kind = "constant"

    def __init__(self, gains: object) -> None:
        self.value = _gains(gains, "gains")

    def gains(self, ell: int, obs: np.ndarray) -> np.ndarray:
        return _row(self.value, len(obs))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "gains": self.value.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ConstantGains:
        return cls(d["gains"])


class PhaseSchedule(GainPolicy):
    """Open loop: ``phases[i]`` from trial ``switch_at[i-1]`` (0 for the first phase).

    ``switch_at`` holds the trials at which the next phase starts, increasing and
    >= 1; ``len(phases) == len(switch_at) + 1``.
    """

    kind = "phase_schedule"

    def __init__(self, phases: list[object], switch_at: list[int]) -> None:
        self.phases = [_gains(p, f"phases[{i}]") for i, p in enumerate(phases)]
        self.switch_at = [int(s) for s in switch_at]
        if len(self.phases) != len(self.switch_at) + 1:
            raise ValueError(f"phases: {len(self.phases)} phases need {len(self.phases) - 1} "
                             f"switch trials, got switch_at={self.switch_at}")  # fmt: skip
        if any(s < 1 for s in self.switch_at) or self.switch_at != sorted(set(self.switch_at)):
            raise ValueError(f"switch_at must be increasing trials >= 1, got {self.switch_at}")

    def phase(self, ell: int) -> int:
        """The phase trial ``ell`` plays."""
        return sum(ell >= s for s in self.switch_at)

    def gains(self, ell: int, obs: np.ndarray) -> np.ndarray:
        return _row(self.phases[self.phase(ell)], len(obs))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "phases": [p.tolist() for p in self.phases],
                "switch_at": list(self.switch_at)}  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PhaseSchedule:
        return cls(d["phases"], d["switch_at"])


class SwitchRule(GainPolicy):
    """Closed loop: ``high`` until the last trial's e_l^max is below ``threshold`` [rad],
    then ``low`` for the rest of the episode (latched).

    The first trial always plays ``high`` (nothing is observed yet). The comparison is
    on the observation's log10 e_l^max (float32): ``obs[0] < log10(threshold)``.
    """

    kind = "switch_rule"

    def __init__(self, high: object, low: object, threshold: float) -> None:
        self.high = _gains(high, "high")
        self.low = _gains(low, "low")
        t = float(threshold)
        if not (math.isfinite(t) and t > 0):
            raise ValueError(f"threshold must be a finite error > 0 [rad], got {threshold!r}")
        self.threshold = t
        self._log_t = np.float32(math.log10(t))
        self._switched = np.zeros(0, dtype=bool)

    def reset(self, n: int) -> None:
        self._switched = np.zeros(n, dtype=bool)

    def gains(self, ell: int, obs: np.ndarray) -> np.ndarray:
        if len(self._switched) != len(obs):
            self.reset(len(obs))
        if ell > 0:
            self._switched |= np.asarray(obs)[:, 0] < self._log_t
        return np.where(self._switched[:, None], self.low, self.high)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "high": self.high.tolist(), "low": self.low.tolist(),
                "threshold": self.threshold}  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SwitchRule:
        return cls(d["high"], d["low"], d["threshold"])


_KINDS: dict[str, type[GainPolicy]] = {
    c.kind: c for c in (ConstantGains, PhaseSchedule, SwitchRule)
}


def policy_from_dict(d: dict[str, Any]) -> GainPolicy:
    """The policy a :meth:`GainPolicy.to_dict` described: a built-in ``kind`` or an
    outside ``"class": "module.path:Name"`` (imported, then its ``from_dict``)."""
    if not isinstance(d, dict):
        raise ValueError(f"a policy is described by a dict, got {type(d).__name__}")
    if "kind" in d:
        if d["kind"] not in _KINDS:
            raise ValueError(f"policy kind {d['kind']!r} is not one of {sorted(_KINDS)}")
        return _KINDS[d["kind"]].from_dict(d)
    spec = d.get("class")
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError("a policy dict needs a built-in 'kind' or 'class': 'module.path:Name'")
    module, _, name = spec.partition(":")
    cls = getattr(importlib.import_module(module), name)
    if not (isinstance(cls, type) and issubclass(cls, GainPolicy)):
        raise ValueError(f"{spec!r} is not a GainPolicy subclass")
    return cls.from_dict(d)


def as_policy(obj: object) -> GainPolicy:
    """``obj`` as a policy: a policy, its dict, or constant gains (4,)."""
    if isinstance(obj, GainPolicy):
        return obj
    if isinstance(obj, dict):
        return policy_from_dict(obj)
    return ConstantGains(obj)
