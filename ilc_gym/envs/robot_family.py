"""The ``robot_family`` env option: a robot of :mod:`ilc_gym.physics.family` per episode.

:class:`RobotFamily` turns a :class:`~ilc_gym.physics.family.RobotDraw` into what the env runs,
a :class:`RobotTask`: a simulator with the draw's plant (payload and friction, eq. 8),
controller model Â (mismatch), trajectory (eq. 9 scaled in amplitude and speed) and, on
the sampled-data task, its feedback delay, encoder resolution and position noise; every
other setting is the env's. ``"train"`` draws a training robot from the env's seeded
generator at every reset (never a held-out one, :func:`ilc_gym.physics.family.train_draw`);
``"heldout"`` is the fixed held-out draw ``heldout_index`` for the env's life. No
Gymnasium here: :class:`ilc_gym.envs.core.EnvCore` holds one of these.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilc_gym.common.validate import check_choice, is_number
from ilc_gym.physics import family
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.simulator import ILCSimulator

__all__ = ["ROBOT_FAMILY_SPLITS", "RobotFamily", "RobotTask", "check_family"]

#: ``robot_family``: None (the nominal robot), a fresh training draw at every reset, or
#: one fixed held-out draw (``heldout_index``).
ROBOT_FAMILY_SPLITS = ("train", "heldout")
#: training robots' simulators kept for reuse (a draw repeats only by seed replay)
_CACHE_SIZE = 64
#: the env kwargs a draw sets, with the defaults they must keep (digital-only last three)
_SET_BY_DRAW: dict[str, object] = {
    "plant": "standard", "model": "estimated", "trajectory": "paper_eq9",
    "mismatch_spread": 0.0, "mismatch_split": "train",
    "feedback_delay": None, "encoder_counts": None, "measurement_noise": None,
}  # fmt: skip
_DIGITAL_ONLY = ("feedback_delay", "encoder_counts", "measurement_noise")


@dataclass(frozen=True)
class RobotTask:
    """One robot of the family as the env runs it: the draw, its simulator and the std of
    the measurement noise per kernel column (q1, q2, dq1, dq2), or None."""

    draw: family.RobotDraw
    sim: ILCSimulator
    noise_std: np.ndarray | None


def check_family(
    split: object, index: object, given: dict[str, Any], digital: bool
) -> tuple[str | None, int | None]:
    """Validated (``robot_family``, ``heldout_index``); ``given`` holds the env kwargs of
    :data:`_SET_BY_DRAW`, which must keep their defaults when the family is on (v0: the
    delay, encoder and noise are not the draw's, so any value is the user's)."""
    if split is not None:
        check_choice(split, "robot_family", ROBOT_FAMILY_SPLITS)
    if split == "heldout":
        n = family.DEFAULT_FAMILY.n_heldout
        if (
            isinstance(index, bool)
            or not isinstance(index, (int, np.integer))
            or not 0 <= index < n
        ):
            raise ValueError(
                f'heldout_index must be an integer in [0, {n}) with robot_family="heldout", '
                f"got {index!r}"
            )
    elif index is not None:
        raise ValueError(f'heldout_index needs robot_family="heldout" (got {index!r})')
    if split is not None:
        for key, default in _SET_BY_DRAW.items():
            if key in _DIGITAL_ONLY and not digital:
                continue
            v = given[key]
            if default is None:
                same = v is None
            elif isinstance(default, str):
                same = isinstance(v, str) and v == default
            else:
                same = is_number(v) and v == default
            if not same:
                raise ValueError(
                    f"{key} is set by the robot family draw: leave it at its default "
                    f"({default!r}) with robot_family={split!r}, got {v!r}"
                )
    return split, None if index is None else int(index)  # type: ignore[return-value]


class RobotFamily:
    """The robots of one env: built from the env's simulator kwargs, cached by key.

    Args:
        split: ``"train"`` or ``"heldout"``.
        heldout_index: the held-out draw (``"heldout"`` only).
        sim_kw: the env's simulator kwargs (plant, model, trajectory are replaced).
        digital: the sampled-data task (then delay, encoder and noise are the draw's).
        noise_std: the env's own measurement-noise std per kernel column (v0), or None.
    """

    def __init__(
        self, split: str, heldout_index: int | None, sim_kw: dict[str, Any], digital: bool,
        noise_std: np.ndarray | None,
    ) -> None:  # fmt: skip
        self.split = split
        self.heldout_index = heldout_index
        self._sim_kw = dict(sim_kw)
        self._digital = digital
        self._noise_std = noise_std
        self._cache: OrderedDict[int, RobotTask] = OrderedDict()
        #: the held-out robot, fixed for the env's life (None in training)
        self.fixed = None if split == "train" else self.task(family.heldout_draw(heldout_index))

    def task(self, draw: family.RobotDraw) -> RobotTask:
        """The :class:`RobotTask` of ``draw``."""
        if draw.key in self._cache:
            self._cache.move_to_end(draw.key)
            return self._cache[draw.key]
        kw = {
            **self._sim_kw,
            "plant": family.plant_params(draw),  # payload, friction scales (eq. 8)
            "model": family.model_params(draw),  # Â with the draw's mismatch
            "trajectory": family.trajectory(draw),  # eq. (9) scaled in amplitude and speed
        }
        if self._digital:
            dk = family.digital_kwargs(draw)
            kw["feedback_delay"], kw["encoder_counts"] = dk["feedback_delay"], dk["encoder_counts"]
            std_q = float(dk["measurement_noise"][0])  # type: ignore[index]
            sim: ILCSimulator = DigitalSimulator(**kw)
            noise_std: np.ndarray | None = np.array([std_q, std_q, 0.0, 0.0])
        else:
            sim = ILCSimulator(**kw)
            noise_std = self._noise_std
        task = RobotTask(draw, sim, noise_std)
        self._cache[draw.key] = task
        if len(self._cache) > _CACHE_SIZE:
            self._cache.popitem(last=False)
        return task

    def draw(self, rng: np.random.Generator) -> RobotTask:
        """A new episode's robot: a training draw from ``rng``, or the fixed held-out one
        (which draws nothing from ``rng``)."""
        if self.fixed is not None:
            return self.fixed
        return self.task(family.train_draw(rng))

    def info(self, robot: RobotTask | None) -> dict[str, Any]:
        """``info["robot"]`` (the frozen :class:`~ilc_gym.physics.family.RobotDraw`; ``.to_dict()``
        for JSON) and, held-out, ``info["heldout_index"]``."""
        if robot is None:
            return {}
        out: dict[str, Any] = {"robot": robot.draw}
        if self.heldout_index is not None:
            out["heldout_index"] = self.heldout_index
        return out
