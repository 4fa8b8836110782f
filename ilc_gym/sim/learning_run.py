"""The learning run: the one object that turns gains into trial results.

A :class:`LearningRun` owns the feedforward u_l of ``n_runs`` independent learning
runs, their per-run kernel inputs (controller model, initial state, limits and load,
measurement noise, encoder offsets) and the trial buffers, and runs trial l of all of
them with :meth:`LearningRun.trial`. It sits between the kernels and everything above
them: the single env (one run), the vector env and the batched tuners (B runs) drive
it; a kernel plugs in below it without changing them. Both kernels are behind it:
:mod:`ilc_gym.sim.kernel` (the paper's continuous loop, :class:`ilc_gym.ILCSimulator`)
and :mod:`ilc_gym.sim.digital_kernel` (the sampled-data loop,
:class:`ilc_gym.sim.digital.DigitalSimulator`).

One run calls the kernel's serial ``trial`` on row views; several runs call its
parallel ``trial_batch``. Both run the same compiled ``trial`` per run, so a batch
gives its runs' numbers bit for bit. A digital simulator with ``kernel="simd"`` sends
every trial, one run or many, to :func:`ilc_gym.sim.digital_simd.trial_batch` (the
runs side by side in SIMD lanes, compiled on first use), whose lane code is the same
at every batch size.
"""

from __future__ import annotations

import numpy as np

from ilc_gym.sim import digital_kernel, digital_simd, kernel, ledger
from ilc_gym.sim.simulator import ILCSimulator

__all__ = ["LearningRun", "RunGroup"]


def _rows(v: np.ndarray, nb: int) -> np.ndarray:
    """``nb`` writable, contiguous copies of the vector ``v`` as rows (nb, v.size)."""
    return np.repeat(np.asarray(v, dtype=np.float64).reshape(1, -1), nb, axis=0)


class LearningRun:
    """``n_runs`` learning runs of one simulator configuration, stepped trial by trial.

    Args:
        sim: an :class:`ILCSimulator` (continuous, paper eq. 10) or a
            :class:`~ilc_gym.sim.digital.DigitalSimulator` (sampled-data).
        n_runs: B, the number of independent runs.
        noise: allocate the measurement-noise buffer ``noise`` (B, n, 4); without it
            the kernels see "no noise".
        record: keep each trial's trajectories ``q``, ``y`` and ``tau``. Without it
            they have length 0 and the kernels skip writing them (``stats``, ``u`` and
            ``status`` are the same bit for bit): the tuners read only the stats.

    Per-run inputs (write rows to change one run; they persist across trials):
    ``pt``, ``pe`` (B, 12) plant and model kernel vectors, ``x0`` (B, 4) initial
    state, ``ext`` (B, 8) limits and load, ``noise`` (B, n, 4) or (B, 0, 4), and for
    the digital task ``offset`` (B, 2) encoder zero offsets [rad].

    After :meth:`trial`: ``stats`` (B, N_STATS) (see :func:`ilc_gym.sim.kernel.trial`),
    ``status`` (B,) (0 completed, 1 diverged), ``q`` (B, n, 4) the true sampled state,
    ``y`` (B, n, 2) the measured positions and ``tau`` (B, n, 2) the applied torque
    (digital only), and ``u`` the feedforward
    of the next trial. A diverged run's ``u`` is reset to zero (its buffers would
    hold a partly updated feedforward): the run must be reset before it is used again.
    """

    def __init__(
        self, sim: ILCSimulator, n_runs: int = 1, *, noise: bool = False, record: bool = True
    ) -> None:
        if isinstance(n_runs, bool) or not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
            raise ValueError(f"n_runs must be an integer >= 1, got {n_runs!r}")
        nb, n = int(n_runs), sim.n_samples
        self.sim = sim
        self.n_runs = nb
        self.digital = sim.digital  # which kernel: the simulator says
        #: the batch-inner SIMD kernel of the digital task (kernel="simd")
        self.simd = self.digital and getattr(sim, "kernel", "default") == "simd"
        self.pt = _rows(sim.pt, nb)
        self.pe = _rows(sim.pe, nb)
        self.x0 = _rows(sim.x0, nb)
        self.ext = _rows(sim.ext, nb)
        self.noise = np.zeros((nb, n if noise else 0, 4))
        self.offset = np.zeros((nb, 2))
        self.u = np.zeros((nb, n, 2))
        self.u_next = np.zeros((nb, n, 2))
        # eq. (2)'s current-trial correction (operator="current"); zero otherwise
        m = 0 if self.digital else n
        self.w = np.zeros((nb, m, 2))
        self.w_next = np.zeros((nb, m, 2))
        self.record = bool(record)
        nr = n if self.record else 0
        self.q = np.zeros((nb, nr, 4))
        self.y = np.zeros((nb, nr if self.digital else 0, 2))
        self.tau = np.zeros((nb, nr if self.digital else 0, 2))
        self.stats = np.zeros((nb, kernel.N_STATS))
        self.status = np.zeros(nb, dtype=np.int64)

    def reset(self, i: int | None = None) -> None:
        """u_0 = 0 for run ``i`` (all runs if None); per-run inputs are kept."""
        sl = slice(None) if i is None else i
        self.u[sl] = 0.0
        self.w[sl] = 0.0

    def trial(self, gains: np.ndarray) -> None:
        """Trial l of every run with ``gains`` (B, 4) float64 (validated by the caller).

        Runs eqs. (10)/(3) and forms u_{l+1} by eq. (2) in place (see the class
        docstring for the outputs).
        """
        sim = self.sim
        ledger.add(self.n_runs)
        if self.simd:  # compiled on first use
            digital_simd.trial_batch(
                self.pt, self.pe, sim.traj, sim.ctl, self.x0, self.offset, self.u, gains,
                sim.divergence_bound, self.ext, self.noise, self.y, self.q, self.tau, self.u_next,
                self.stats, self.status,
            )  # fmt: skip
        elif self.n_runs == 1:
            self._trial_one(gains[0])
        elif self.digital:
            digital_kernel.trial_batch(
                self.pt, self.pe, sim.traj, sim.ctl, self.x0, self.offset, self.u, gains,
                sim.divergence_bound, self.ext, self.noise, self.y, self.q, self.tau, self.u_next,
                self.stats, self.status,
            )  # fmt: skip
        else:
            kernel.trial_batch(
                self.pt, self.pe, sim.traj, sim.h, self.x0, self.u, self.w, gains,
                sim.current_operator, sim.divergence_bound, self.ext, self.noise, self.q,
                self.u_next, self.w_next, self.stats, self.status,
            )  # fmt: skip
        self.u, self.u_next = self.u_next, self.u
        self.w, self.w_next = self.w_next, self.w
        if self.status.any():
            bad = self.status != 0
            self.u[bad] = 0.0
            self.w[bad] = 0.0

    def _trial_one(self, g: np.ndarray) -> None:
        sim = self.sim
        if self.digital:
            self.status[0] = digital_kernel.trial(
                self.pt[0], self.pe[0], sim.traj, sim.ctl, self.x0[0], self.offset[0],
                self.u[0], g, sim.divergence_bound, self.ext[0], self.noise[0], self.y[0],
                self.q[0], self.tau[0], self.u_next[0], self.stats[0],
            )  # fmt: skip
        else:
            self.status[0] = kernel.trial(
                self.pt[0], self.pe[0], sim.traj, sim.h, self.x0[0], self.u[0], self.w[0],
                g, sim.current_operator, sim.divergence_bound, self.ext[0], self.noise[0],
                self.q[0], self.u_next[0], self.w_next[0], self.stats[0],
            )  # fmt: skip


class RunGroup:
    """B learning runs, each on its own simulator: the interface of :class:`LearningRun`
    for runs that cannot share one kernel call (robots of :mod:`ilc_gym.physics.family` differ in
    trajectory and, digital task, sample count, delay and encoder).

    Each run is a one-run :class:`LearningRun` whose per-run inputs and outputs are row
    views of this group's arrays ``pt``, ``pe`` (B, 12), ``x0`` (B, 4), ``ext`` (B, 8),
    ``offset`` (B, 2), ``stats`` (B, N_STATS) and ``status`` (B,), so writing a row
    reaches the run. ``noise``, ``q`` are lists (the runs' sample counts differ).
    :meth:`trial` steps the runs one serial kernel call each, the code path of the
    single env, so a group gives its runs' numbers bit for bit.
    """

    _ROWS = ("pt", "pe", "x0", "ext", "offset", "stats", "status")

    def __init__(
        self, sims: list[ILCSimulator], *, noise: bool = False, record: bool = True
    ) -> None:
        if not sims:
            raise ValueError("RunGroup needs at least one simulator")
        nb = len(sims)
        self.n_runs = nb
        self.noise_on = bool(noise)
        self.record = bool(record)
        first = self._new_run(sims[0])
        self.digital = first.digital
        for name in self._ROWS:
            a = getattr(first, name)
            setattr(self, name, np.zeros((nb, *a.shape[1:]), dtype=a.dtype))
        self.runs: list[LearningRun] = [first] * nb
        for i, sim in enumerate(sims):
            self._bind(i, first if i == 0 else self._new_run(sim))

    def _new_run(self, sim: ILCSimulator) -> LearningRun:
        return LearningRun(sim, 1, noise=self.noise_on, record=self.record)

    def set_sim(self, i: int, sim: ILCSimulator) -> None:
        """Run ``i`` becomes a fresh run (u_0 = 0) of ``sim``; its rows take ``sim``'s
        plant, model, initial state and limits (write rows after this, not before)."""
        run = self.runs[i]
        if run.sim is sim:  # the same robot again: keep the buffers, reset the rows
            run.reset(0)
            self.pt[i], self.pe[i] = sim.pt, sim.pe
            self.x0[i], self.ext[i] = sim.x0, sim.ext
            self.offset[i] = 0.0
            return
        self._bind(i, self._new_run(sim))

    def _bind(self, i: int, run: LearningRun) -> None:
        for name in self._ROWS:
            getattr(self, name)[i] = getattr(run, name)[0]
            setattr(run, name, getattr(self, name)[i : i + 1])
        self.runs[i] = run

    @property
    def sims(self) -> list[ILCSimulator]:
        return [r.sim for r in self.runs]

    @property
    def noise(self) -> list[np.ndarray]:
        """Run i's measurement-noise buffer (n_i, 4) (or (0, 4)), as a list."""
        return [r.noise[0] for r in self.runs]

    @property
    def q(self) -> list[np.ndarray]:
        """Run i's true sampled state of the last trial (n_i, 4) (or (0, 4) when not
        recorded), as a list."""
        return [r.q[0] for r in self.runs]

    def reset(self, i: int | None = None) -> None:
        """u_0 = 0 for run ``i`` (all runs if None); per-run inputs are kept."""
        for r in self.runs if i is None else [self.runs[i]]:
            r.reset(0)

    def trial(self, gains: np.ndarray) -> None:
        """Trial l of every run with ``gains`` (B, 4) float64, one kernel call per run."""
        for i, r in enumerate(self.runs):
            r.trial(gains[i : i + 1])
