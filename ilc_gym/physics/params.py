"""Physical parameters of planar 2-link arms, as frozen dataclasses with units.

The TT3000 values are the paper's Table 1 (printed there "x 10^-2"; the values
below are already multiplied out). The table prints the inertial parameters'
unit as "[Nm^2]"; dimensionally they are inertias, [kg m^2] = [N m s^2], which is
what eq. (8) defines them as. Table 1 also labels both Coulomb columns "f_c1"; the
second column is read as f_c2 (the only reading consistent with eq. (7)).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ilc_gym.common.validate import ParameterTypeError, is_number

#: bound on |every lumped parameter| (the TT3000's are below 10): keeps A(q)'s
#: determinant and the kernel's arithmetic finite
PARAM_MAX = 1e6

__all__ = [
    "TT3000_ESTIMATED",
    "TT3000_STANDARD",
    "VERTICAL_2LINK_ESTIMATED",
    "VERTICAL_2LINK_STANDARD",
    "ArmParams",
    "get_params",
]


@dataclass(frozen=True)
class ArmParams:
    """Lumped dynamic parameters of a planar 2-link arm, eqs. (6)-(8).

    The inertia matrix is eq. (8),
    ``A = [[alpha + 2 beta cos q2, chi + beta cos q2], [chi + beta cos q2, chi]]``,
    the Coriolis/centrifugal vector is eq. (7),
    ``b = [-beta sin q2 (2 dq1 dq2 + dq2^2), beta dq1^2 sin q2]``.
    Gravity (zero for the horizontal SCARA) is
    ``g = [g1 cos q1 + g2 cos(q1 + q2), g2 cos(q1 + q2)]``.
    """

    alpha: float  # [kg m^2] I1 + m1 s1^2 + I2 + m2 (l1^2 + s2^2), eq. (8)
    beta: float  # [kg m^2] m2 l1 s2, eq. (8)
    chi: float  # [kg m^2] I2 + m2 s2^2, eq. (8)
    d1: float  # [N m s / rad] viscous friction, joint 1
    d2: float  # [N m s / rad] viscous friction, joint 2
    fc1: float  # [N m] Coulomb friction, joint 1
    fc2: float  # [N m] Coulomb friction, joint 2
    g1: float = 0.0  # [N m] (m1 s1 + m2 l1) g0; 0 for a horizontal arm
    g2: float = 0.0  # [N m] m2 s2 g0; 0 for a horizontal arm
    name: str = "custom"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "name":
                continue
            v = getattr(self, f.name)
            if not is_number(v):
                raise ParameterTypeError(f"ArmParams.{f.name} must be a real number (not a "
                                         f"bool or a string), got {v!r}")  # fmt: skip
            if not math.isfinite(v) or abs(v) > PARAM_MAX:
                raise ValueError(f"ArmParams.{f.name} must be finite, |value| <= "
                                 f"{PARAM_MAX:g}, got {v!r}")  # fmt: skip
        for f in ("alpha", "chi"):
            if getattr(self, f) <= 0:
                raise ValueError(f"ArmParams.{f} must be > 0, got {getattr(self, f)}")
        for f in ("d1", "d2", "fc1", "fc2"):
            if getattr(self, f) < 0:
                raise ValueError(f"ArmParams.{f} must be >= 0, got {getattr(self, f)}")
        # det A(q2) = alpha chi - chi^2 - beta^2 cos^2 q2 > 0 for all q2.
        if self.alpha * self.chi - self.chi**2 - self.beta**2 <= 0:
            raise ValueError(
                "ArmParams: alpha*chi - chi^2 - beta^2 must be > 0 so that A(q) is "
                f"positive definite for every q2 (got alpha={self.alpha}, beta={self.beta}, "
                f"chi={self.chi})"
            )

    def as_array(self) -> np.ndarray:
        """The 9 numeric parameters in the kernel's order (alpha .. g2), float64."""
        return np.array(
            [
                self.alpha,
                self.beta,
                self.chi,
                self.d1,
                self.d2,
                self.fc1,
                self.fc2,
                self.g1,
                self.g2,
            ],
            dtype=np.float64,
        )

    def scaled(self, factors: np.ndarray, name: str | None = None) -> ArmParams:
        """A copy with each of the 9 numeric parameters multiplied by ``factors``."""
        factors = np.asarray(factors, dtype=np.float64)
        if factors.shape != (9,):
            raise ValueError(f"factors must have shape (9,), got {factors.shape}")
        vals = self.as_array() * factors
        keys = ("alpha", "beta", "chi", "d1", "d2", "fc1", "fc2", "g1", "g2")
        return dataclasses.replace(
            self, **{k: float(v) for k, v in zip(keys, vals, strict=True)}, name=name or self.name
        )


# Table 1, "standard" (manufacturer's) set: drives the simulated plant (left side of eq. 6).
TT3000_STANDARD = ArmParams(
    alpha=0.65962,  # [kg m^2]
    beta=0.15056,  # [kg m^2]
    chi=0.14534,  # [kg m^2]
    d1=0.1729,  # [N m s / rad]
    d2=0.1249,  # [N m s / rad]
    fc1=0.0646,  # [N m]
    fc2=0.0344,  # [N m]
    name="tt3000_standard",
)

# Table 1, "experimental estimations" (identified in [18]): the controller's model (eqs. 2, 3).
TT3000_ESTIMATED = ArmParams(
    alpha=0.65553,  # [kg m^2]
    beta=0.14718,  # [kg m^2]
    chi=0.18478,  # [kg m^2]
    d1=0.1729,  # [N m s / rad]
    d2=0.1249,  # [N m s / rad]
    fc1=0.0813,  # [N m]
    fc2=0.0551,  # [N m]
    name="tt3000_estimated",
)


def _vertical_arm(
    m1: float, m2: float, l1: float, s1: float, s2: float, i1: float, i2: float, g0: float
) -> dict[str, float]:
    """Lumped parameters (eq. 8 plus gravity) from link masses [kg], lengths [m], inertias."""
    return {
        "alpha": i1 + m1 * s1**2 + i2 + m2 * (l1**2 + s2**2),
        "beta": m2 * l1 * s2,
        "chi": i2 + m2 * s2**2,
        "g1": (m1 * s1 + m2 * l1) * g0,
        "g2": m2 * s2 * g0,
    }


# A vertical 2-link arm with uniform rods (m1 = m2 = 1 kg, l1 = l2 = 1 m, s_i = l_i/2,
# I_i = m_i l_i^2 / 12, g0 = 9.81 m/s^2), the textbook example of Spong, Hutchinson &
# Vidyasagar, "Robot Modeling and Control" (2006), sec. 7.4 (two-link planar elbow arm).
VERTICAL_2LINK_STANDARD = ArmParams(
    **_vertical_arm(1.0, 1.0, 1.0, 0.5, 0.5, 1.0 / 12, 1.0 / 12, 9.81),
    d1=0.2,  # [N m s / rad]
    d2=0.2,  # [N m s / rad]
    fc1=0.1,  # [N m]
    fc2=0.1,  # [N m]
    name="vertical2link_standard",
)

# Its "identified" model: payload mass on link 2 under-estimated by 10 % and the
# friction over-estimated, a mismatch of the same order as Table 1's.
VERTICAL_2LINK_ESTIMATED = ArmParams(
    **_vertical_arm(1.0, 0.9, 1.0, 0.5, 0.5, 1.0 / 12, 0.9 / 12, 9.81),
    d1=0.2,  # [N m s / rad]
    d2=0.2,  # [N m s / rad]
    fc1=0.13,  # [N m]
    fc2=0.13,  # [N m]
    name="vertical2link_estimated",
)

_NAMED: dict[str, ArmParams] = {
    p.name: p
    for p in (TT3000_STANDARD, TT3000_ESTIMATED, VERTICAL_2LINK_STANDARD, VERTICAL_2LINK_ESTIMATED)
}
# Short aliases used in env kwargs (JSON-serialisable names instead of objects).
_NAMED["standard"] = TT3000_STANDARD
_NAMED["estimated"] = TT3000_ESTIMATED


def get_params(spec: str | ArmParams | dict, *, parameter: str = "params") -> ArmParams:
    """Resolve a parameter set from a name, an ``ArmParams`` or a dict of its fields."""
    if isinstance(spec, ArmParams):
        return spec
    if isinstance(spec, str):
        try:
            return _NAMED[spec]
        except KeyError:
            raise ValueError(
                f"{parameter}: unknown parameter set {spec!r}; known: {sorted(_NAMED)}"
            ) from None
    if isinstance(spec, dict):
        try:
            return ArmParams(**spec)
        except TypeError as exc:
            raise ValueError(f"{parameter}: {exc}") from None
    raise ValueError(
        f"{parameter} must be a name, an ArmParams or a dict, got {type(spec).__name__}"
    )
