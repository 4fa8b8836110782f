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
holds ``"class": "module.path:Name"``.

A policy dict is data, often read from a file someone else wrote, so it never decides
what code is imported. :func:`policy_from_dict` rebuilds a ``"class"`` only if it is

- a class already defined in this process (imported by your own code, e.g. the tuner
  you named with ``--method``), which imports nothing new; or
- the value of an installed entry point of the group ``ilc_gym.policies``
  (:data:`POLICY_ENTRY_POINT_GROUP`), or a class of the module of an installed tuner
  (group ``ilc_gym.tuners``): installed packages, which you chose to install.

Anything else is refused with a ``ValueError`` naming the class, before anything is
imported, unless you opt in: ``policy_from_dict(d, trust_code=True)``, or in a block
``with trusting_code(): ...`` (the CLI's ``--trust-code``), for data you trust.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from importlib.metadata import entry_points
from typing import Any, ClassVar

import numpy as np

from ilc_gym.common.gains import validate_gains
from ilc_gym.common.validate import ParameterTypeError, check_int, is_number

__all__ = [
    "POLICY_ENTRY_POINT_GROUP",
    "TRUST_CODE_HELP",
    "ConstantGains",
    "GainPolicy",
    "PhaseSchedule",
    "SwitchRule",
    "as_policy",
    "code_trusted",
    "policy_from_dict",
    "trusting_code",
]

#: the entry-point group installed packages declare their gain policies in
#: (``[project.entry-points."ilc_gym.policies"]``, value ``"module.path:Name"``)
POLICY_ENTRY_POINT_GROUP = "ilc_gym.policies"
#: the entry-point group of installed tuners (:data:`agents.tuners.plugins.ENTRY_POINT_GROUP`)
_TUNER_GROUP = "ilc_gym.tuners"
#: the help of the CLI's ``--trust-code`` flag (the commands that read folders)
TRUST_CODE_HELP = (
    "trust the code the folder names: import policy classes its files name and load saved "
    "models (pickles) it holds without a recorded sha256; only for folders you wrote or "
    "trust (docs/security.md)"
)

#: policy classes defined in this process, by "module:qualname" (GainPolicy.__init_subclass__)
_LOADED: dict[str, type[GainPolicy]] = {}
#: the opt-in of :func:`trusting_code` (per thread and task: a new thread starts untrusted)
_TRUST: ContextVar[bool] = ContextVar("ilc_gym_trust_code", default=False)


@contextmanager
def trusting_code(enabled: bool = True) -> Iterator[None]:
    """Within the block, trust the code that data names (``enabled`` False: do not).

    :func:`policy_from_dict` then imports any ``"class": "module.path:Name"`` a policy
    dict names, and the commands that read folders load saved models recorded without
    a sha256. Use it only for files you wrote or trust: importing a module runs it.
    """
    token = _TRUST.set(bool(enabled))
    try:
        yield
    finally:
        _TRUST.reset(token)


def code_trusted() -> bool:
    """True inside a :func:`trusting_code` block (the CLI's ``--trust-code``)."""
    return _TRUST.get()


class GainPolicy:
    """Gains of every trial from the trial index and the env's observation.

    Subclasses implement :meth:`gains`, :meth:`to_dict` and ``from_dict``;
    :meth:`reset` is called before every batch of episodes.
    """

    #: the ``kind`` of a built-in policy's dict (outside policies use ``"class"``)
    kind: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Remember the class: a dict may name it without importing anything."""
        super().__init_subclass__(**kwargs)
        _LOADED[f"{cls.__module__}:{cls.__qualname__}"] = cls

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
        if not isinstance(switch_at, (list, tuple)):
            raise ParameterTypeError(f"switch_at must be a list of trials, got {switch_at!r}")
        self.switch_at = [check_int(s, f"switch_at[{i}]") for i, s in enumerate(switch_at)]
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
        if not is_number(threshold):
            raise ParameterTypeError(f"threshold must be a number [rad], got {threshold!r}")
        t = float(threshold)  # type: ignore[arg-type]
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


def _installed(spec: str) -> bool:
    """True if ``spec`` (``module.path:Name``) is declared by an installed package: the
    value of a ``ilc_gym.policies`` entry point, or in the module of an ``ilc_gym.tuners``
    one. Reads the installed metadata only; imports nothing."""
    module = spec.partition(":")[0]
    for ep in entry_points(group=POLICY_ENTRY_POINT_GROUP):
        if ep.value.replace(" ", "") == spec:
            return True
    return any(ep.module == module for ep in entry_points(group=_TUNER_GROUP))


def _import_class(spec: str) -> object:
    """The attribute ``Name`` of module ``module.path`` of ``spec``; a failing import
    (an error, or ``sys.exit``) is a ``ValueError`` naming ``spec``."""
    module, _, name = spec.partition(":")
    try:
        obj: object = importlib.import_module(module)
    except (Exception, SystemExit) as exc:  # the module's own failure, named
        raise ValueError(f"policy class {spec!r}: importing {module!r} failed "
                         f"({type(exc).__name__}: {exc})") from None  # fmt: skip
    for part in name.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"policy class {spec!r}: module {module!r} has no {name!r}")
        obj = getattr(obj, part)
    return obj


def _policy_class(spec: object, trust_code: bool) -> type[GainPolicy]:
    """The class a policy dict's ``"class"`` names, if it may be used (module docstring)."""
    if not isinstance(spec, str) or spec.count(":") != 1 or "" in spec.split(":"):
        raise ValueError(f"a policy dict needs a built-in 'kind' ({', '.join(sorted(_KINDS))}) "
                         f"or 'class': 'module.path:Name', got class {spec!r}")  # fmt: skip
    cls = _LOADED.get(spec)
    if cls is None:
        if not (trust_code or _installed(spec)):
            raise ValueError(
                f"policy class {spec!r} refused: a policy read from data may name only a "
                f"built-in kind ({', '.join(sorted(_KINDS))}), a class already imported by "
                f"your code, or an installed entry point of {POLICY_ENTRY_POINT_GROUP!r}; "
                f"to import module {spec.partition(':')[0]!r} anyway, pass trust_code=True "
                "(CLI: --trust-code), only if you trust the file it came from"
            )
        cls = _import_class(spec)  # type: ignore[assignment]
    if not (isinstance(cls, type) and issubclass(cls, GainPolicy)):
        raise ValueError(f"policy class {spec!r} is not a GainPolicy subclass")
    return cls


def policy_from_dict(d: dict[str, Any], *, trust_code: bool | None = None) -> GainPolicy:
    """The policy a :meth:`GainPolicy.to_dict` described: a built-in ``kind``, or an
    outside ``"class": "module.path:Name"`` (then that class's ``from_dict``).

    An outside class must already be defined in this process or be declared by an
    installed package (entry points ``ilc_gym.policies``, or the module of an
    ``ilc_gym.tuners`` one); any other is refused with a ``ValueError`` before anything
    is imported, unless ``trust_code`` is True. ``trust_code`` None: the setting of the
    enclosing ``trusting_code()`` block (CLI: ``--trust-code``), else False.
    """
    if not isinstance(d, dict):
        raise ValueError(f"a policy is described by a dict, got {type(d).__name__}")
    if "kind" in d:
        if d["kind"] not in _KINDS:
            raise ValueError(f"policy kind {d['kind']!r} is not one of {sorted(_KINDS)}")
        try:
            return _KINDS[d["kind"]].from_dict(d)
        except KeyError as exc:  # a field of the kind is missing
            raise ValueError(f"a {d['kind']} policy needs {exc}, got keys {sorted(d)}") from None
    trust = code_trusted() if trust_code is None else bool(trust_code)
    return _policy_class(d.get("class"), trust).from_dict(d)


def as_policy(obj: object) -> GainPolicy:
    """``obj`` as a policy: a policy, its dict, or constant gains (4,)."""
    if isinstance(obj, GainPolicy):
        return obj
    if isinstance(obj, dict):
        return policy_from_dict(obj)
    return ConstantGains(obj)
