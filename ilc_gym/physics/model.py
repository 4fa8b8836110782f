"""Manipulator models: eqs. (1), (6)-(8) of the paper, in plain numpy.

The compiled trial kernel (:mod:`ilc_gym.sim.kernel`) evaluates the same terms for the
planar 2-link family from the parameter vector returned by
:meth:`ManipulatorModel.kernel_params`; the methods here are the readable reference
used by the scipy solver, by the tests and by anyone adding a new arm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ilc_gym.common.validate import check_range
from ilc_gym.physics.params import ArmParams, get_params

__all__ = [
    "COULOMB_ARGUMENTS",
    "FRICTION_MODELS",
    "ManipulatorModel",
    "Planar2LinkModel",
    "convergence_condition",
    "make_model",
]

#: Coulomb friction models: the paper's ``sign(dq)`` with sign(0) = 0, and a smooth
#: ``tanh(dq / friction_eps)``.
FRICTION_MODELS = ("sign", "tanh")
_FRICTION_CODE = {"sign": 0.0, "tanh": 1.0}
#: What the Coulomb term's sign is taken of: the joint velocity (eq. 7, the default) or,
#: as eq. (10)'s definition of Delta f = f(q1, q2, fc1, fc2) - f_hat(q1, q2, ...) reads
#: literally, the joint position (an alternative reading, see the reproduction report).
COULOMB_ARGUMENTS = ("velocity", "position")

#: Length of :meth:`Planar2LinkModel.kernel_params`: 9 parameters, friction code, eps,
#: Coulomb argument code.
N_KERNEL_PARAMS = 12


@runtime_checkable
class ManipulatorModel(Protocol):
    """The terms of eq. (1): ``A(q) ddq + b(q, dq) + D dq + g(q) + f(dq) = u``.

    A second arm implements these five methods (each for one state, 1-D arrays of
    length ``n_dof``) and :meth:`kernel_params`, the flat float64 vector the
    compiled kernel reads. The kernel covers the planar 2-link family (eq. 8 plus
    gravity); a model outside it can still run on :func:`ilc_gym.sim.reference` paths.
    """

    n_dof: int

    def mass_matrix(self, q: np.ndarray) -> np.ndarray: ...

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray: ...

    def viscous(self, dq: np.ndarray) -> np.ndarray: ...

    def coulomb(self, dq: np.ndarray) -> np.ndarray: ...

    def gravity(self, q: np.ndarray) -> np.ndarray: ...

    def kernel_params(self) -> np.ndarray: ...


def check_kernel_params(vectors: np.ndarray, name: str) -> None:
    """Refuse kernel parameter vectors (rows of :data:`N_KERNEL_PARAMS`) that no
    :class:`Planar2LinkModel` gives: lumped parameters that are not a valid
    :class:`~ilc_gym.physics.params.ArmParams`, a friction code other than 0 (sign) or 1
    (tanh), a tanh width out of range, a Coulomb-argument flag other than 0 or 1."""
    for i, row in enumerate(np.asarray(vectors, dtype=np.float64).reshape(-1, N_KERNEL_PARAMS)):
        try:
            ArmParams(*row[:9].tolist())
            if row[9] not in (0.0, 1.0) or row[11] not in (0.0, 1.0):
                raise ValueError("entries 9 (friction: 0 sign, 1 tanh) and 11 (Coulomb "
                                 "argument: 0 velocity, 1 position) must be 0 or 1")  # fmt: skip
            if row[9] == 1.0:
                check_range(float(row[10]), "friction_eps")
        except ValueError as exc:
            raise ValueError(f"{name}[{i}]: not the parameters of an arm model ({exc})") from None


@dataclass(frozen=True)
class Planar2LinkModel:
    """A planar 2-link arm (TT3000 SCARA when gravity is zero), eqs. (6)-(8).

    Args:
        params: the lumped parameters.
        friction: ``"sign"`` (the paper's eq. 7, sign(0) = 0) or ``"tanh"``.
        friction_eps: width [rad/s] of the ``tanh`` model; unused for ``"sign"``.
        coulomb_argument: ``"velocity"`` (eq. 7) or ``"position"`` (eq. 10 read
            literally: f(q1, q2, fc1, fc2)).
    """

    params: ArmParams
    friction: str = "sign"
    friction_eps: float = 1e-2  # [rad/s]
    coulomb_argument: str = "velocity"
    n_dof: int = 2

    def __post_init__(self) -> None:
        if self.friction not in FRICTION_MODELS:
            raise ValueError(f"friction must be one of {FRICTION_MODELS}, got {self.friction!r}")
        check_range(self.friction_eps, "friction_eps")
        if self.coulomb_argument not in COULOMB_ARGUMENTS:
            raise ValueError(
                f"coulomb_argument must be one of {COULOMB_ARGUMENTS}, "
                f"got {self.coulomb_argument!r}"
            )

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Eq. (8): symmetric positive-definite inertia matrix A(q)."""
        p = self.params
        c2 = np.cos(q[1])
        a11 = p.alpha + 2.0 * p.beta * c2
        a12 = p.chi + p.beta * c2
        return np.array([[a11, a12], [a12, p.chi]])

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Eq. (7): Coriolis and centrifugal torques b(q, dq)."""
        p = self.params
        s2 = np.sin(q[1])
        return np.array(
            [-p.beta * s2 * (2.0 * dq[0] * dq[1] + dq[1] ** 2), p.beta * dq[0] ** 2 * s2]
        )

    def viscous(self, dq: np.ndarray) -> np.ndarray:
        """Eq. (7): D dq with D = diag(d1, d2)."""
        return np.array([self.params.d1 * dq[0], self.params.d2 * dq[1]])

    def coulomb(self, dq: np.ndarray) -> np.ndarray:
        """Eq. (7): f_c = [fc1 sign(dq1), fc2 sign(dq2)] (or its tanh smoothing)."""
        fc = np.array([self.params.fc1, self.params.fc2])
        if self.friction == "sign":
            return fc * np.sign(dq)
        return fc * np.tanh(np.asarray(dq) / self.friction_eps)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques g(q); zero for the horizontal TT3000."""
        p = self.params
        c12 = np.cos(q[0] + q[1])
        return np.array([p.g1 * np.cos(q[0]) + p.g2 * c12, p.g2 * c12])

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Everything but the inertial term: b + D dq + g + f."""
        fc_arg = q if self.coulomb_argument == "position" else dq
        return self.coriolis(q, dq) + self.viscous(dq) + self.gravity(q) + self.coulomb(fc_arg)

    def kernel_params(self) -> np.ndarray:
        """Flat float64 vector read by the compiled kernel."""
        return np.concatenate(
            [
                self.params.as_array(),
                [
                    _FRICTION_CODE[self.friction],
                    float(self.friction_eps),
                    float(self.coulomb_argument == "position"),
                ],
            ]
        )


def make_model(
    params: str | ArmParams | dict,
    friction: str = "sign",
    friction_eps: float = 1e-2,
    coulomb_argument: str = "velocity",
    *,
    parameter: str = "params",
) -> Planar2LinkModel:
    """Build a :class:`Planar2LinkModel` from a parameter-set name, object or dict."""
    return Planar2LinkModel(
        get_params(params, parameter=parameter), friction, friction_eps, coulomb_argument
    )


def convergence_condition(
    true: ArmParams, estimated: ArmParams, z: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (11) / Fig. 4: ``||I - A_hat(z) A^-1(z)||_2`` for ``z = cos q2``.

    The inertia matrix depends on q only through ``cos q2``, so ``z`` in [-1, 1]
    covers every configuration. Returns ``(z, norm)``; the sufficient condition for
    convergence with ``L = A_hat`` (eq. 5) holds when every value is below 1.
    """
    if z is None:
        z = np.linspace(-1.0, 1.0, 401)
    z = np.asarray(z, dtype=np.float64)
    if np.any(np.abs(z) > 1.0) or not np.all(np.isfinite(z)):
        raise ValueError("z must be finite values in [-1, 1]")

    def inertia(p: ArmParams) -> np.ndarray:
        a = np.empty((*z.shape, 2, 2))
        a[..., 0, 0] = p.alpha + 2.0 * p.beta * z
        a[..., 0, 1] = a[..., 1, 0] = p.chi + p.beta * z
        a[..., 1, 1] = p.chi
        return a

    m = np.eye(2) - inertia(estimated) @ np.linalg.inv(inertia(true))
    return z, np.linalg.norm(m, ord=2, axis=(-2, -1))
