"""A family of TT3000-like robots and tasks, with a fixed held-out split.

Pure physics and data (no Gymnasium): a :class:`RobotDraw` is one robot and task of
the family, drawn per episode; :func:`plant_params`, :func:`model_params` and
:func:`trajectory` turn it into the plant's :class:`~ilc_gym.physics.params.ArmParams`, the
controller's model Â and the desired trajectory. The envs (``robot_family="train"``
or ``"heldout"`` with ``heldout_index=i``, :mod:`ilc_gym.envs.core`) call
:func:`train_draw` with their seeded RNG in ``reset`` for training, and
:func:`heldout_draw` for held-out draw ``i``.

What a draw varies (ranges in :class:`FamilyConfig`; engineering judgement, not
datasheet values):

- **payload** m_p ~ U(0, 2) kg, a point mass at the tip of link 2. With link lengths
  l1, l2 it adds to the lumped parameters of eq. (8): alpha += m_p (l1^2 + l2^2),
  beta += m_p l1 l2, chi += m_p l2^2 (a point mass at distance l2 from joint 2, with
  s2 -> l2 and I = 0);
- **friction**: the plant's Coulomb (fc1, fc2) and viscous (d1, d2) friction scaled by
  independent factors U(0.5, 1.5);
- **model mismatch** of Â: each of the controller model's parameters (Table 1
  "estimated") scaled by 1 + spread U(-1, 1), spread 0.1, as :mod:`ilc_gym.physics.mismatch`;
  the model does not know the payload (it is the identified robot without load);
- **trajectory**: eq. (9) with amplitude scale a and speed scale s, both U(0.5, 1.5):
  q_d(t) = a q_9(s t) on [0, 2 pi / s], the same path as eq. (9) traversed s times as
  fast, still starting and ending at rest;
- **torque margin**: a draw is kept only if the plant's inverse-dynamics torque along
  its q_d (what a perfect feedforward needs) stays within U_max = (2.5, 1.0) N m, the
  sampled-data task's saturation (eq. 1), on both joints (:func:`peak_torque`); about
  72 % of raw draws pass. So every robot can do its task, and the hard draws are those
  near the limit;
- **digital task** only (ignored by ``TT3000ILC-v0``): feedback delay in controller
  samples (integer, uniform in {1, 2, 3}), encoder resolution 2^b counts/rev with b
  uniform in {16, ..., 20} (2^18, the digital task's default, in the middle), and measurement
  noise, a Gaussian position noise of std U(0, 1) encoder counts.

**Link lengths (an assumption).** The paper gives only lumped parameters. The TT3000's
link lengths are not in it, and no datasheet was found; l1 = 0.4 m and l2 = 0.3 m are
**engineering judgement**, chosen to be consistent with Table 1: with l1 = 0.4 m,
beta = m2 l1 s2 gives m2 s2 = 0.376 kg m, so s2 = 0.15 m (mid-link) means m2 = 2.5 kg
and m2 s2^2 = 0.056 kg m^2 < chi = 0.145 kg m^2, as it must be; the reach, 0.7 m, is that
of a mid-size SCARA. They are fields of :class:`FamilyConfig`, so a measured value
replaces them without code changes.

**Held-out split (a guarantee, not a probability).** Every draw is a pure function of
an integer key (:func:`draw_from_key`, via numpy's ``SeedSequence``, so it is the same
in every process and on every platform). Training keys are even (2 k, k from the env's
RNG), held-out keys odd (2 (heldout_seed + i) + 1), so no training key is ever a
held-out key; :func:`train_draw` also rejects any training draw whose values equal a
held-out draw's, so the held-out robots are never trained on even if two keys gave
the same values.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ilc_gym.physics.params import TT3000_ESTIMATED, TT3000_STANDARD, ArmParams
from ilc_gym.physics.trajectory import DesiredTrajectory

__all__ = [
    "DEFAULT_FAMILY",
    "FamilyConfig",
    "RobotDraw",
    "digital_kwargs",
    "draw_from_key",
    "heldout_draw",
    "heldout_draws",
    "is_heldout_key",
    "model_params",
    "peak_torque",
    "plant_params",
    "robot_draw",
    "train_draw",
    "trajectory",
]

#: mixed into every key's SeedSequence, so that family draws never share a stream with
#: another use of the same integer as a seed
_STREAM_TAG = 0x7473_3030  # "ts30"


@dataclass(frozen=True)
class FamilyConfig:
    """Ranges of the robot family (every interval closed, draws uniform)."""

    payload_max: float = 2.0  # [kg] payload m_p ~ U(0, payload_max) at the tip of link 2
    coulomb_scale: tuple[float, float] = (0.5, 1.5)  # [-] factor on the plant's fc1, fc2
    viscous_scale: tuple[float, float] = (0.5, 1.5)  # [-] factor on the plant's d1, d2
    mismatch_spread: float = 0.1  # [-] each model parameter x (1 + spread U(-1, 1))
    amplitude_scale: tuple[float, float] = (0.5, 1.5)  # [-] factor on eq. (9)'s q_d
    speed_scale: tuple[float, float] = (0.5, 1.5)  # [-] factor on eq. (9)'s time axis
    delay_samples: tuple[int, int] = (1, 3)  # [samples] feedback delay, integer, inclusive
    encoder_bits: tuple[int, int] = (16, 20)  # [bits] counts/rev = 2^b, b integer, inclusive
    noise_counts: tuple[float, float] = (0.0, 1.0)  # [counts] std of position noise
    l1: float = 0.4  # [m] link 1 length: engineering judgement (see module docstring)
    l2: float = 0.3  # [m] link 2 length: engineering judgement (see module docstring)
    heldout_seed: int = 20_261_214  # first held-out key index; held-out keys are odd
    n_heldout: int = 32  # size of the fixed held-out set
    torque_limits: tuple[float, float] | None = (2.5, 1.0)  # [N m] U_max, eq. (1); None: off
    torque_fraction: float = 1.0  # [-] accept a draw if its peak torque <= this x U_max

    def __post_init__(self) -> None:
        for name in ("coulomb_scale", "viscous_scale", "amplitude_scale", "speed_scale",
                     "noise_counts"):  # fmt: skip
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
                raise ValueError(f"FamilyConfig.{name} must be 0 <= lo <= hi, got {(lo, hi)}")
        for name in ("amplitude_scale", "speed_scale"):
            if getattr(self, name)[0] <= 0:
                raise ValueError(f"FamilyConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("delay_samples", "encoder_bits"):
            lo, hi = getattr(self, name)
            if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo <= hi):
                raise ValueError(f"FamilyConfig.{name} must be integers 0 <= lo <= hi")
        if not (0 <= self.payload_max and 0 <= self.mismatch_spread < 1):
            raise ValueError("FamilyConfig: payload_max >= 0 and 0 <= mismatch_spread < 1")
        if not (self.l1 > 0 and self.l2 > 0):
            raise ValueError("FamilyConfig: link lengths l1, l2 must be > 0")
        if self.torque_limits is not None and not (
            len(self.torque_limits) == 2 and min(self.torque_limits) > 0
        ):
            raise ValueError("FamilyConfig.torque_limits must be None or 2 values > 0")
        if not self.torque_fraction > 0:
            raise ValueError("FamilyConfig.torque_fraction must be > 0")
        if not (isinstance(self.n_heldout, int) and self.n_heldout >= 1 and self.heldout_seed >= 0):
            raise ValueError("FamilyConfig: n_heldout >= 1 and heldout_seed >= 0")


DEFAULT_FAMILY = FamilyConfig()


@dataclass(frozen=True)
class RobotDraw:
    """One robot and task of the family; every field is a pure function of ``key``."""

    key: int  # even: a training draw; odd: held-out
    payload: float  # [kg] point mass at the tip of link 2
    coulomb_scale: float  # [-] factor on the plant's fc1, fc2
    viscous_scale: float  # [-] factor on the plant's d1, d2
    model_factors: tuple[float, ...]  # [-] 9 factors on Â's (alpha, ..., g2)
    amplitude_scale: float  # [-] factor on eq. (9)'s q_d
    speed_scale: float  # [-] factor on eq. (9)'s time axis
    delay_samples: int  # [samples] feedback delay (digital task)
    encoder_counts: int  # [counts/rev] encoder resolution (digital task)
    noise_counts: float  # [counts] std of the position measurement noise (digital task)

    @property
    def heldout(self) -> bool:
        return is_heldout_key(self.key)

    def values(self) -> tuple:
        """Every field but the key: what makes two draws the same robot and task."""
        return dataclasses.astuple(self)[1:]

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["model_factors"] = list(self.model_factors)
        return d


def is_heldout_key(key: int) -> bool:
    """Held-out keys are odd, training keys even."""
    return int(key) % 2 == 1


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def draw_from_key(key: int, config: FamilyConfig = DEFAULT_FAMILY) -> RobotDraw:
    """The draw of ``key`` (an integer >= 0): the same in every process.

    A candidate whose Â is not positive definite, or whose plant needs more torque than
    ``torque_fraction * torque_limits`` along its trajectory (:func:`peak_torque`), is
    drawn again from the key's own stream, so the result is still a pure function of
    the key.
    """
    if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or key < 0:
        raise ValueError(f"key must be an integer >= 0, got {key!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(key), _STREAM_TAG]))
    for _ in range(1000):
        d = _draw_once(int(key), rng, config)
        if d is not None and _has_torque_margin(d, config):
            return d
    raise ValueError("FamilyConfig: 1000 draws in a row without torque margin")  # pragma: no cover


def _draw_once(key: int, rng: np.random.Generator, c: FamilyConfig) -> RobotDraw | None:
    """One candidate from the key's stream; None if its Â is not positive definite."""
    payload = float(rng.uniform(0.0, c.payload_max))
    coulomb = _uniform(rng, c.coulomb_scale)
    viscous = _uniform(rng, c.viscous_scale)
    amp = _uniform(rng, c.amplitude_scale)
    speed = _uniform(rng, c.speed_scale)
    delay = int(rng.integers(c.delay_samples[0], c.delay_samples[1] + 1))
    bits = int(rng.integers(c.encoder_bits[0], c.encoder_bits[1] + 1))
    noise = _uniform(rng, c.noise_counts)
    factors = 1.0 + c.mismatch_spread * rng.uniform(-1.0, 1.0, size=9)
    try:
        TT3000_ESTIMATED.scaled(factors)
    except ValueError:  # Â not positive definite for this draw
        return None
    return RobotDraw(
        key=key, payload=payload, coulomb_scale=coulomb, viscous_scale=viscous,
        model_factors=tuple(float(f) for f in factors), amplitude_scale=amp,
        speed_scale=speed, delay_samples=delay, encoder_counts=2**bits, noise_counts=noise,
    )  # fmt: skip


def peak_torque(draw: RobotDraw, config: FamilyConfig = DEFAULT_FAMILY) -> np.ndarray:
    """[N m] (2,): max over t of |u_d(t)|, the plant's inverse-dynamics torque along
    the draw's q_d (eqs. 6-8 on 2001 points; Coulomb as fc sign(dq), its largest form):
    the torque a perfect learned feedforward needs."""
    p = plant_params(draw, TT3000_STANDARD, config)
    traj = trajectory(draw)
    q, dq, ddq = traj.evaluate(np.linspace(0.0, traj.duration, 2001))
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    a11, a12 = p.alpha + 2.0 * p.beta * c2, p.chi + p.beta * c2  # eq. (8)
    b1 = -p.beta * s2 * (2.0 * dq[:, 0] * dq[:, 1] + dq[:, 1] ** 2)  # eq. (7)
    u1 = (a11 * ddq[:, 0] + a12 * ddq[:, 1] + b1
          + p.d1 * dq[:, 0] + p.fc1 * np.sign(dq[:, 0]))  # fmt: skip
    u2 = (a12 * ddq[:, 0] + p.chi * ddq[:, 1] + p.beta * s2 * dq[:, 0] ** 2
          + p.d2 * dq[:, 1] + p.fc2 * np.sign(dq[:, 1]))  # fmt: skip
    return np.array([np.abs(u1).max(), np.abs(u2).max()])


def _has_torque_margin(draw: RobotDraw, config: FamilyConfig) -> bool:
    if config.torque_limits is None:
        return True
    limit = config.torque_fraction * np.asarray(config.torque_limits, dtype=np.float64)
    return bool(np.all(peak_torque(draw, config) <= limit))


@lru_cache(maxsize=16)
def heldout_draws(config: FamilyConfig = DEFAULT_FAMILY) -> tuple[RobotDraw, ...]:
    """The fixed held-out set: keys 2 (heldout_seed + i) + 1, i = 0 .. n_heldout - 1."""
    return tuple(
        draw_from_key(2 * (config.heldout_seed + i) + 1, config) for i in range(config.n_heldout)
    )


def heldout_draw(index: int, config: FamilyConfig = DEFAULT_FAMILY) -> RobotDraw:
    """Held-out draw ``index`` (0 .. n_heldout - 1)."""
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise ValueError(f"held-out index must be an integer, got {index!r}")
    if not 0 <= index < config.n_heldout:
        raise ValueError(f"held-out index must lie in [0, {config.n_heldout}), got {index}")
    return heldout_draws(config)[int(index)]


def train_draw(rng: np.random.Generator, config: FamilyConfig = DEFAULT_FAMILY) -> RobotDraw:
    """A training draw from ``rng`` (the env's seeded RNG): an even key, never a
    held-out robot (a draw equal in value to a held-out one is rejected)."""
    banned = {d.values() for d in heldout_draws(config)}
    for _ in range(1000):
        d = draw_from_key(2 * int(rng.integers(0, 2**62)), config)
        if d.values() not in banned:
            return d
    raise RuntimeError("train_draw: 1000 draws in a row equal to held-out draws")  # unreachable


def robot_draw(
    source: np.random.Generator | int, config: FamilyConfig = DEFAULT_FAMILY
) -> RobotDraw:
    """The envs' entry point: a Generator gives a training draw, an integer the held-out
    draw of that index."""
    if isinstance(source, np.random.Generator):
        return train_draw(source, config)
    return heldout_draw(source, config)


def plant_params(
    draw: RobotDraw, base: ArmParams = TT3000_STANDARD, config: FamilyConfig = DEFAULT_FAMILY
) -> ArmParams:
    """The plant of ``draw``: ``base`` with the tip payload (eq. 8) and friction scales."""
    if base.g1 != 0.0 or base.g2 != 0.0:
        raise ValueError("plant_params: the family is for a horizontal arm (g1 = g2 = 0)")
    m, l1, l2 = draw.payload, config.l1, config.l2
    return dataclasses.replace(
        base,
        alpha=base.alpha + m * (l1**2 + l2**2),  # [kg m^2] eq. (8), point mass at s2 = l2
        beta=base.beta + m * l1 * l2,  # [kg m^2]
        chi=base.chi + m * l2**2,  # [kg m^2]
        d1=base.d1 * draw.viscous_scale,  # [N m s / rad]
        d2=base.d2 * draw.viscous_scale,  # [N m s / rad]
        fc1=base.fc1 * draw.coulomb_scale,  # [N m]
        fc2=base.fc2 * draw.coulomb_scale,  # [N m]
        name=f"{base.name}_family{draw.key}",
    )


def model_params(draw: RobotDraw, base: ArmParams = TT3000_ESTIMATED) -> ArmParams:
    """The controller's model Â of ``draw``: ``base`` scaled by the draw's factors."""
    return base.scaled(np.asarray(draw.model_factors), name=f"{base.name}_family{draw.key}")


def trajectory(draw: RobotDraw) -> DesiredTrajectory:
    """Eq. (9) scaled: q_d(t) = a q_9(s t) on [0, 2 pi / s] (rest to rest)."""
    a, s = draw.amplitude_scale, draw.speed_scale

    def fn(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = s * np.asarray(t, dtype=np.float64)
        # eq. (9): q1d = -0.25 cos 2t + 0.25, q2d = -0.5 cos t + 0.5, chain rule in s
        q = a * np.stack([-0.25 * np.cos(2 * u) + 0.25, -0.5 * np.cos(u) + 0.5], axis=-1)
        dq = a * s * np.stack([0.5 * np.sin(2 * u), 0.5 * np.sin(u)], axis=-1)
        ddq = a * s**2 * np.stack([np.cos(2 * u), 0.5 * np.cos(u)], axis=-1)
        return q, dq, ddq

    return DesiredTrajectory(f"paper_eq9_a{a:.4f}_s{s:.4f}", 2.0 * math.pi / s, fn=fn)


def digital_kwargs(draw: RobotDraw) -> dict[str, object]:
    """The sampled-data task's kwargs of ``draw`` (``TT3000DigitalILC-v0``, JSON-ready):
    ``feedback_delay`` and ``encoder_counts`` of :class:`ilc_gym.sim.digital.DigitalSimulator`
    and the env's ``measurement_noise`` [std_q rad, 0] (noise_counts counts of
    2 pi / encoder_counts rad each; the digital task measures positions only)."""
    count = 2.0 * math.pi / draw.encoder_counts  # [rad] one encoder count
    return {
        "feedback_delay": int(draw.delay_samples),
        "encoder_counts": int(draw.encoder_counts),
        "measurement_noise": [float(draw.noise_counts * count), 0.0],
    }
