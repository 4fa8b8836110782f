"""Reference path: the same learning run on scipy's adaptive ``solve_ivp``.

Independent of the compiled kernel: it evaluates the closed loop of eq. (10) with
the readable numpy terms of :class:`ilc_gym.physics.model.Planar2LinkModel`, integrates with
DOP853 at tight tolerances, samples on the same grid and applies the same update
law, eq. (2). The feedforward is interpolated linearly between grid samples, exactly
as the kernel does, so the two solve the same ODE and differ by integration error
only. Torque saturation and the load torque (``torque_limits``, ``load_torque``) are
applied as in the kernel; limit-violation counts and measurement noise are kernel-only.
It is slow (about a second per trial) and meant for validation.
"""

from __future__ import annotations

import numpy as np

from ilc_gym.common.gains import validate_schedule
from ilc_gym.sim.simulator import ILCResult, ILCSimulator, TrialResult

__all__ = ["reference_run", "reference_trial"]

RTOL = 1e-11
ATOL = 1e-12


def _closed_loop(sim: ILCSimulator, t: float, x: np.ndarray, u: np.ndarray, w: np.ndarray,
                 gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Acceleration of eq. (10) and A_hat(q) at time t, state x = (q, dq)."""
    q, dq = x[:2], x[2:]
    qd, dqd, ddqd = (a[0] for a in sim.trajectory.evaluate(np.array([t])))
    a_hat = sim.model.mass_matrix(q)
    kp, kv = gains[0], gains[1]
    # eq. (3) plus the feedforward u_l (+ A_hat(q) w for the eq. (2) operator reading)
    u_total = u + a_hat @ (w + ddqd + kv * (dqd - dq) + kp * (qd - q)) + sim.model.bias(q, dq)
    # eq. (1): saturation at +-U^max (inf by default); the load torque acts on the joints
    u_max, load = sim.ext[0:2], sim.ext[6:8]
    u_applied = np.minimum(np.maximum(u_total, -u_max), u_max)
    # eq. (6): A(q) ddq + b + D dq + f_c + g = u (+ load)
    ddq = np.linalg.solve(sim.plant.mass_matrix(q), u_applied - sim.plant.bias(q, dq) + load)
    return ddq, a_hat


def reference_trial(
    sim: ILCSimulator, u: np.ndarray, w: np.ndarray, gains: np.ndarray
) -> tuple[TrialResult, np.ndarray, np.ndarray, np.ndarray]:
    """One trial on ``solve_ivp``; same signature and outputs as ``ILCSimulator.trial``."""
    # imported here: scipy.integrate takes about a second to import, and `import
    # ilc_gym` reaches this module (through run_ilc) without needing it
    from scipy.integrate import solve_ivp

    t_grid = sim.t
    h = sim.h

    def interp(arr: np.ndarray, t: float) -> np.ndarray:
        k = min(int(t / h), sim.n_samples - 2)
        s = t / h - k
        return (1.0 - s) * arr[k] + s * arr[k + 1]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        ddq, _ = _closed_loop(sim, t, x, interp(u, t), interp(w, t), gains)
        return np.concatenate([x[2:], ddq])

    def blowup(t: float, x: np.ndarray) -> float:
        qd = sim.trajectory.evaluate(np.array([t]))[0][0]
        return sim.divergence_bound - float(np.linalg.norm(qd - x[:2]))

    blowup.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(
        rhs, (0.0, t_grid[-1]), sim.x0, method="DOP853", t_eval=t_grid, rtol=RTOL,
        atol=ATOL, max_step=h, events=blowup,
    )  # fmt: skip
    n = sim.n_samples
    bound = sim.divergence_bound
    if sol.status != 0 or sol.y.shape[1] != n or not np.all(np.isfinite(sol.y)):
        res = TrialResult(bound, np.full(2, bound), bound, True)
        return res, np.zeros((n, 4)), u.copy(), w.copy()
    x = sol.y.T
    qd, dqd, ddqd = sim.trajectory.evaluate(t_grid)
    u_next = np.empty((n, 2))
    w_next = np.empty((n, 2))
    lp, lv = gains[2], gains[3]
    for k in range(n):
        ddq, a_hat = _closed_loop(sim, t_grid[k], x[k], u[k], w[k], gains)
        c = (ddqd[k] - ddq) + lv * (dqd[k] - x[k, 2:]) + lp * (qd[k] - x[k, :2])  # eq. (2)
        u_applied = u[k] + a_hat @ w[k]
        if sim.current_operator:
            u_next[k], w_next[k] = u_applied, c
        else:
            u_next[k], w_next[k] = u_applied + a_hat @ c, 0.0
    e = qd - x[:, :2]
    en = np.linalg.norm(e, axis=1)
    res = TrialResult(float(en.max()), np.abs(e).max(axis=0), float(np.sqrt(np.mean(en**2))), False)
    return res, x, u_next, w_next


def reference_run(
    sim: ILCSimulator, gains: object, n_trials: int, *, record: bool = False
) -> ILCResult:
    """A learning run on the reference path; same result type as ``ILCSimulator.run``."""
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise ValueError(f"n_trials must be an integer >= 1, got {n_trials!r}")
    schedule = validate_schedule(gains, n_trials)
    n = sim.n_samples
    u, w = np.zeros((n, 2)), np.zeros((n, 2))
    e_out = np.full((n_trials, 4), sim.divergence_bound)
    qs = np.zeros((n_trials, n, 4))
    diverged_at = None
    for ell in range(n_trials):
        res, x, u, w = reference_trial(sim, u, w, schedule[ell])
        if res.diverged:
            diverged_at = ell
            break
        e_out[ell] = [res.e_max, *res.e_max_joint, res.e_rms]
        qs[ell] = x
    return ILCResult(
        e_max=e_out[:, 0].copy(),
        e_max_joint=e_out[:, 1:3].copy(),
        e_rms=e_out[:, 3].copy(),
        diverged=diverged_at is not None,
        diverged_at=diverged_at,
        gains=schedule,
        t=sim.t.copy(),
        q=qs if record else None,
    )
