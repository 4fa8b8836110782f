"""``TT3000ILC-v0``: tuning the PD-P NILC of the TT3000 as a Gymnasium environment.

Each ``step`` is one full ILC trial (paper eq. 10 closed loop, then the eq. (2)
learning update). The physics lives in :mod:`ilc_gym.simulator` (this module makes
the kernel call of ``ILCSimulator.trial`` on the simulator's arrays, with buffers
allocated once per env instead of per trial); this module only maps actions to
gains (:class:`ilc_gym.gains.GainSpace`), scores trials
(:func:`ilc_gym.reward.trial_reward`) and builds observations. The pieces shared
with the batched form (:mod:`ilc_gym.vector_env`) are the module-level helpers
below, so both give the same numbers bit for bit.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from ilc_gym import kernel
from ilc_gym.gains import GainSpace, validate_gains
from ilc_gym.reward import RewardConfig, trial_reward
from ilc_gym.simulator import (
    DEFAULT_DIVERGENCE_BOUND,
    DEFAULT_FRICTION,
    DEFAULT_FRICTION_EPS,
    DEFAULT_N_SAMPLES,
    ILCSimulator,
)

__all__ = [
    "ACTION_MODES",
    "DEFAULT_BUDGET",
    "OBS_HIGH",
    "OBS_LOW",
    "EnvCore",
    "TT3000ILCEnv",
    "gains_to_action",
]

_NO_NOISE = np.zeros((0, 4))  # the kernel's "no measurement noise"
#: Trials per episode unless told otherwise (the paper's runs are 20 to 80 trials).
DEFAULT_BUDGET = 40
ACTION_MODES = ("absolute", "increment")
LOG_E_LOW = -10.0  # [log10 rad] floor of the error features (far below the 1e-6 RK4 floor)
LOG_E_HIGH = 4.0  # [log10 rad] ceiling of the error features (>= log10 of the default bound)
OBS_DIM = 10
OBS_LOW = np.array([LOG_E_LOW] * 3 + [LOG_E_LOW - LOG_E_HIGH] + [-1.0] * 4 + [0.0, 0.0], np.float32)
OBS_HIGH = np.array(
    [LOG_E_HIGH] * 3 + [LOG_E_HIGH - LOG_E_LOW] + [1.0] * 4 + [1.0, 1.0], np.float32
)


def gains_to_action(gains: object, gain_space: GainSpace | None = None) -> np.ndarray:
    """The absolute-mode action (float32, (4,)) whose gains are ``gains`` (Kp, Kv, Lp, Lv).

    A thin wrapper over :meth:`GainSpace.to_action`; with the default space the
    paper's gains (1, 8, 2, 8) map to about (0.14, 0.74, 0.34, 0.74).
    """
    return (GainSpace() if gain_space is None else gain_space).to_action(gains)


_E_LOW = 10.0**LOG_E_LOW  # [rad]


def _check_positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


class EnvCore:
    """Configuration and per-trial arithmetic shared by the single and the vector env.

    Holds the simulator, reward weights and gain space built from the env kwargs, and
    the scalar helpers that turn (state, action) into gains and a finished trial into
    (reward, observation). Everything returned is a fresh object.
    """

    def __init__(
        self,
        *,
        action_mode: str = "absolute",
        budget: int = DEFAULT_BUDGET,
        friction: str = DEFAULT_FRICTION,
        friction_eps: float = DEFAULT_FRICTION_EPS,
        plant: str | dict = "standard",
        model: str | dict = "estimated",
        trajectory: str = "paper_eq9",
        n_samples: int = DEFAULT_N_SAMPLES,
        operator: str = "previous",
        divergence_bound: float = DEFAULT_DIVERGENCE_BOUND,
        coulomb_argument: str = "velocity",
        w_mono: float = 1.0,
        e_floor: float = 1e-6,
        rise_cap: float = 10.0,
        increment_scale: float = 0.1,
        initial_gains: list[float] | str | None = None,
        g_max: float = 20.0,
        decades: float = 3.0,
    ) -> None:
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
        self.action_mode = action_mode
        self.increment = action_mode == "increment"
        self.budget = _check_positive_int(budget, "budget")
        if not (isinstance(increment_scale, (int, float)) and 0 < increment_scale <= 2):
            raise ValueError(f"increment_scale must be in (0, 2], got {increment_scale!r}")
        self.increment_scale = float(increment_scale)
        self.sim = ILCSimulator(
            friction=friction, friction_eps=friction_eps, plant=plant, model=model,
            trajectory=trajectory, n_samples=n_samples, operator=operator,
            divergence_bound=divergence_bound, coulomb_argument=coulomb_argument,
        )  # fmt: skip
        self.reward_cfg = RewardConfig(
            e_floor=e_floor, w_mono=w_mono, rise_cap=rise_cap,
            divergence_bound=self.sim.divergence_bound,
        )  # fmt: skip
        self.space = GainSpace(g_max=g_max, decades=decades)
        self.random_initial = isinstance(initial_gains, str)
        if self.random_initial and initial_gains != "random":
            raise ValueError(
                f"initial_gains must be 4 gains, 'random' or None, got {initial_gains!r}"
            )
        if initial_gains is None:
            self.initial_coords = np.zeros(4)  # the centre of the action space, ~0.61 each
        elif not self.random_initial:
            self.initial_coords = self.coords_of(initial_gains, "initial_gains")
        self.q_d = np.ascontiguousarray(self.sim.traj[::2, 0, :])  # (n, 2) desired q on the grid

    def coords_of(self, gains: object, parameter: str) -> np.ndarray:
        """Normalized coordinates (float64, (4,)) of physical gains, validated."""
        g = validate_gains(gains, parameter=parameter)
        if np.any(g > self.space.g_max):
            raise ValueError(f"{parameter} must be <= g_max = {self.space.g_max}, got {g.tolist()}")
        return self.space.to_action(g).astype(np.float64)

    def start_coords(self, rng: np.random.Generator, options: dict | None) -> np.ndarray:
        """Gain coordinates at reset: options["gains"], else the configured initial gains."""
        if options and options.get("gains") is not None:
            return self.coords_of(options["gains"], 'options["gains"]')
        if self.random_initial:
            return rng.uniform(-1.0, 1.0, size=4)
        return self.initial_coords.copy()

    def next_coords(self, coords: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Gain coordinates of the coming trial from a validated (finite) float64 action.

        Works row-wise on (4,) or (N, 4): every operation is elementwise and correctly
        rounded, so a batch gives the same bits as its rows one by one.
        """
        a = np.maximum(np.minimum(action, 1.0), -1.0)  # clip; faster than np.clip
        if self.increment:
            return np.maximum(np.minimum(coords + self.increment_scale * a, 1.0), -1.0)
        return a

    def score(
        self, e: float, e_prev: float | None, diverged: bool, trial: int
    ) -> tuple[float, bool]:
        """(reward, monotone step) of trial ``trial`` with e_l^max = ``e``."""
        remaining = self.budget - trial - 1
        reward = trial_reward(e, e_prev, diverged, self.reward_cfg, remaining)
        return reward, (not diverged) and (e_prev is None or e <= e_prev)

    def observe_one(
        self,
        out: np.ndarray,
        e3: np.ndarray,
        le_prev: float,
        has_prev: bool,
        coords: np.ndarray,
        trials_done: int,
        monotone: bool,
    ) -> float:
        """:meth:`observe` for one trial (``out`` (10,), ``e3`` (3,)), on the single env's
        hot path: the same operations in the same order, so the same bits. Returns the
        clipped log10 e_l^max."""
        le = np.minimum(np.log10(np.maximum(e3, _E_LOW)), LOG_E_HIGH).tolist()
        d = le[0] - le_prev if has_prev else 0.0
        c = coords.tolist()
        frac = min(trials_done / self.budget, 1.0)
        out[:] = (le[0], le[1], le[2], d, c[0], c[1], c[2], c[3], frac, 1.0 if monotone else 0.0)
        return le[0]

    def observe_reset(self, out: np.ndarray, coords: np.ndarray) -> None:
        """Observation before the first trial, written into float32 rows ``out`` (B, 10)."""
        out[:, 0:4] = 0.0
        out[:, 4:8] = coords
        out[:, 8] = 0.0
        out[:, 9] = 1.0

    def observe(
        self,
        out: np.ndarray,
        e3: np.ndarray,
        le_prev: np.ndarray,
        has_prev: np.ndarray,
        coords: np.ndarray,
        trials_done: np.ndarray,
        monotone: np.ndarray,
    ) -> np.ndarray:
        """Write the observations (see the env docstring) of B finished trials into ``out``.

        ``e3`` (B, 3) holds e_l^max and the two joint maxima, ``le_prev`` (B,) the
        clipped log10 e_{l-1}^max (used where ``has_prev``). Returns the clipped logs
        (B, 3). Only elementwise numpy operations, so a batch gives its rows' bits.
        """
        le = np.log10(np.maximum(e3, _E_LOW))  # contiguous input: one code path for any B
        le = np.minimum(le, LOG_E_HIGH)
        out[:, 0:3] = le
        out[:, 3] = np.where(has_prev, le[:, 0] - le_prev, 0.0)
        out[:, 4:8] = coords
        out[:, 8] = np.minimum(trials_done / self.budget, 1.0)
        out[:, 9] = monotone
        return le


class TT3000ILCEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Tuning the model-based PD-P nonlinear iterative learning controller (NILC) of
    the two-link SCARA robot TT3000 (paper "tt3000-monotonic-nilc", eqs. 2, 3, 10).
    An episode is one learning run on the desired trajectory of eq. (9): ``reset``
    sets the feedforward u_0 = 0, and step l runs trial l on u_l with the feedback
    gains (Kp, Kv) chosen by the action, then forms u_{l+1} = u_l + A_hat(q_l) c_l
    with the learning gains (Lp, Lv) of the same action (eq. 2). The goal is a small
    and monotonically decreasing tracking error e_l^max = max_t ||q_d(t) - q_l(t)||_2.
    ``gym.make_vec("TT3000ILC-v0", num_envs=N)`` gives the batched form
    (:class:`ilc_gym.vector_env.TT3000ILCVectorEnv`, same numbers, one kernel call).

    ## Action Space

    ``Box(-1, 1, (4,), float32)``. Each coordinate maps to one gain through the one
    documented mapping :class:`ilc_gym.gains.GainSpace` (defaults ``g_max = 20``,
    3 decades): ``gain = g_max (10^(3 x) - 1) / (10^3 - 1)`` with ``x = (a + 1) / 2``,
    so a = -1 is exactly 0, a = 1 is 20, and the paper's values 0.3, 1, 2, 8 sit at
    a = -0.20, 0.14, 0.34, 0.74. Use :func:`gains_to_action` for the action of given gains.

    | Num | Action                          | Min | Max | gain range |
    |-----|---------------------------------|-----|-----|------------|
    | 0   | Kp, position feedback, eq. (3)  | -1  | 1   | [0, 20] 1/s^2 |
    | 1   | Kv, velocity feedback, eq. (3)  | -1  | 1   | [0, 20] 1/s |
    | 2   | Lp, position learning, eq. (2)  | -1  | 1   | [0, 20] 1/s^2 |
    | 3   | Lv, velocity learning, eq. (2)  | -1  | 1   | [0, 20] 1/s |

    With ``action_mode="absolute"`` (default) the action is the gains' coordinates.
    With ``action_mode="increment"`` the coordinates become
    ``clip(c + increment_scale * a, -1, 1)`` from the current coordinates ``c``.
    A finite action outside [-1, 1] is clipped to [-1, 1] (no error). A NaN or inf
    entry, or a shape other than (4,), raises ``ValueError``.

    ## Observation Space

    ``Box(float32, (10,))`` with finite bounds; e values in rad, logs base 10, each
    log clipped to [-10, 4].

    | Num | Observation                                         | Min | Max |
    |-----|-----------------------------------------------------|-----|-----|
    | 0   | log10 e_l^max of the last trial                     | -10 | 4   |
    | 1   | log10 max_t abs(e_1(t)), joint 1                    | -10 | 4   |
    | 2   | log10 max_t abs(e_2(t)), joint 2                    | -10 | 4   |
    | 3   | obs[0] - (same for trial l - 1); 0 at l = 0         | -14 | 14  |
    | 4-7 | gain coordinates of the last trial (action space)   | -1  | 1   |
    | 8   | trials done / budget                                | 0   | 1   |
    | 9   | 1 if e^max has not risen so far (monotone), else 0  | 0   | 1   |

    After ``reset`` features 0-3 are 0, 4-7 hold the initial gains' coordinates, 8 is 0
    and 9 is 1.

    ## Rewards

    From :func:`ilc_gym.reward.trial_reward`, for trial l with e_l = e_l^max:

        r_l = -log10(1 + e_l / e_floor)
              - w_mono * min(rise_cap, max(0, e_l - e_{l-1}) / (e_{l-1} + e_floor))

    (the rise term only for l >= 1). It strictly decreases in e_l, charges a rise by
    its relative size (scale-free, so wiggles below e_floor cost almost nothing) and
    lies in [r_min, 0] with ``r_min = -log10(1 + divergence_bound / e_floor) -
    w_mono * rise_cap`` (about -19 with the defaults). A diverged trial earns
    ``r_min * (1 + trials left in the budget)`` and ends the episode, so the return
    is bounded below by ``budget * r_min``.

    ## Starting State

    u_0 = 0, q_l(0) = q_d(0) for every trial. The nominal environment has no
    randomness: every episode from the same gains gives the same numbers. The only
    random draw is ``initial_gains="random"``, which starts the increment mode at
    coordinates uniform in [-1, 1]^4 drawn from ``self.np_random`` (seeded by
    ``reset(seed=...)``). By default the increment mode starts at the centre of the
    action space (coordinates 0, each gain ~0.61); ``reset(options={"gains": g})``
    sets the initial gains of this episode (absolute mode: only shown in the first
    observation).

    ## Episode End

    - ``terminated=True``: the trial diverged (||e(t)||_2 passed ``divergence_bound``
      or the state stopped being finite). The observation stays finite (errors read
      as the bound).
    - ``truncated=True``: the trial budget is spent (``budget`` trials; the
      registration's ``max_episode_steps`` is the same default, 40).

    Stepping after either raises ``gymnasium.error.ResetNeeded``, as does stepping
    before the first ``reset``.

    ## Arguments

    All JSON-serialisable: ``action_mode`` ("absolute" | "increment"), ``budget``
    (40; change ``max_episode_steps`` with it: ``gym.make(id, budget=80,
    max_episode_steps=80)``), ``friction`` ("tanh" | "sign"), ``friction_eps``
    (0.01 rad/s), ``plant`` ("standard") and ``model`` ("estimated") parameter-set
    names or dicts, ``trajectory`` ("paper_eq9" | "point_to_point"), ``n_samples``
    (1001), ``operator`` ("previous" | "current"), ``divergence_bound`` (1e3 rad),
    ``coulomb_argument`` ("velocity" | "position", see :class:`ilc_gym.ILCSimulator`),
    ``w_mono`` (1), ``e_floor`` (1e-6 rad), ``rise_cap`` (10), ``increment_scale``
    (0.1), ``initial_gains`` (None | [Kp, Kv, Lp, Lv] | "random"), ``g_max`` (20),
    ``decades`` (3), ``render_mode`` (None | "rgb_array": e_l^max against trial on
    a log axis next to the last trial's q against q_d).

    ``info`` on every step: ``e_max`` (float, rad), ``e_max_joint`` ((2,) rad),
    ``e_rms`` (float, rad), ``gains`` ((4,) physical Kp, Kv, Lp, Lv used), ``trial``
    (l), ``monotone`` (no rise so far) and ``diverged``.

    ```python
    import gymnasium as gym
    import ilc_gym
    from ilc_gym.env import gains_to_action

    env = gym.make("TT3000ILC-v0")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(gains_to_action((1, 8, 2, 8)))
    info["e_max"]  # 0.0859 rad after trial 0
    ```

    ## Version History

    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.core = EnvCore(**kwargs)
        self.budget = self.core.budget
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, (OBS_DIM,), np.float32)
        self._obs = np.zeros(OBS_DIM, np.float32)
        self._le_prev = 0.0
        # trial buffers, allocated once: feedforward (u, w) and its next value ping-pong
        n = self.core.sim.n_samples
        self._u, self._u_nx = np.zeros((n, 2)), np.zeros((n, 2))
        self._w, self._w_nx = np.zeros((n, 2)), np.zeros((n, 2))
        self._q = np.zeros((n, 4))
        self._stats = np.zeros(kernel.N_STATS)
        self._started = False
        self._done = True

    # -- Gymnasium API ---------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._coords = self.core.start_coords(self.np_random, options)
        self._u[:] = 0.0  # u_0 = 0
        self._w[:] = 0.0
        self._trial = 0
        self._e_prev: float | None = None
        self._monotone = True
        self._done = False
        self._e_hist: list[float] = []
        self._started = True
        self._has_q = False
        self.core.observe_reset(self._obs[None], self._coords)
        return self._obs.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise ResetNeeded("call reset() before step() (at the start and after an episode end)")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,) (Kp, Kv, Lp, Lv), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        core = self.core
        self._coords = core.next_coords(self._coords, a)
        gains = core.space.to_gains(self._coords)
        # eqs. (10), (2): the kernel call of ILCSimulator.trial on preallocated buffers;
        # its checks are redundant here (gains from GainSpace, (u, w) from the kernel,
        # which stops a trial before anything turns non-finite)
        sim, st = core.sim, self._stats
        status = kernel.trial(
            sim.pt, sim.pe, sim.traj, sim.h, sim.x0, self._u, self._w, gains,
            sim.current_operator, sim.divergence_bound, sim.ext, _NO_NOISE, self._q,
            self._u_nx, self._w_nx, st,
        )  # fmt: skip
        self._u, self._u_nx = self._u_nx, self._u
        self._w, self._w_nx = self._w_nx, self._w
        e_max, e1, e2, e_rms = st[:4].tolist()
        terminated = status != 0
        ell = self._trial
        reward, mono_step = core.score(e_max, self._e_prev, terminated, ell)
        self._monotone = self._monotone and mono_step
        self._le_prev = core.observe_one(
            self._obs, st[:3], self._le_prev, self._e_prev is not None, self._coords, ell + 1,
            self._monotone,
        )  # fmt: skip
        truncated = (not terminated) and ell + 1 >= self.budget
        self._done = terminated or truncated
        self._trial = ell + 1
        self._e_prev = e_max
        if self.render_mode is not None:
            self._e_hist.append(e_max)
            self._has_q = True
        info = {
            "e_max": e_max,
            "e_max_joint": np.array([e1, e2]),
            "e_rms": e_rms,
            "gains": gains,
            "trial": ell,
            "monotone": self._monotone,
            "diverged": terminated,
        }
        return self._obs.copy(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        if not self._started:
            return render_frame(self.core, [], None)
        return render_frame(self.core, self._e_hist, self._q if self._has_q else None)

    def close(self) -> None:
        self._done = True


def render_frame(core: EnvCore, e_hist: list[float], q: np.ndarray | None) -> np.ndarray:
    """An RGB frame (H, W, 3) uint8: e_l^max against trial and q against q_d."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax_e, ax_q = fig.subplots(1, 2)
    if e_hist:
        ax_e.semilogy(np.arange(len(e_hist)), e_hist, "o-", ms=3)
    ax_e.set_xlim(-0.5, core.budget - 0.5)
    ax_e.set_xlabel("trial l")
    ax_e.set_ylabel("e_l^max [rad]")
    ax_e.grid(True, which="both", alpha=0.3)
    t = core.sim.t
    for j, color in enumerate(("C0", "C1")):
        ax_q.plot(t, core.q_d[:, j], color=color, ls="--", lw=1, label=f"q_d{j + 1}")
        if q is not None:
            ax_q.plot(t, q[:, j], color=color, lw=1, label=f"q{j + 1}")
    if e_hist:
        ax_q.set_title(f"trial {len(e_hist) - 1}: e^max = {e_hist[-1]:.3g} rad", fontsize=9)
    ax_q.set_xlabel("t [s]")
    ax_q.set_ylabel("q [rad]")
    ax_q.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
