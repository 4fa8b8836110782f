"""``TT3000ILC-v0`` and ``Vertical2LinkILC-v0``: tuning a PD-P NILC as a Gymnasium environment.

Each ``step`` is one full ILC trial (paper eq. 10 closed loop, then the eq. (2)
learning update). The physics lives in :mod:`ilc_gym.sim.simulator` (this module makes
the kernel call of ``ILCSimulator.trial`` on the simulator's arrays, with buffers
allocated once per env instead of per trial); this module only maps actions to
gains (:class:`ilc_gym.common.gains.GainSpace`), scores trials
(:func:`ilc_gym.envs.reward.trial_reward`) and builds observations. The pieces shared
with the batched form (:mod:`ilc_gym.envs.vector_env`) live in :mod:`ilc_gym.envs.core`,
so both give the same numbers bit for bit.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from ilc_gym.common.validate import real_array
from ilc_gym.envs.core import (
    ACTION_MODES,
    DEFAULT_BUDGET,
    OBS_DIM,
    OBS_HIGH,
    OBS_LOW,
    EnvCore,
    gains_to_action,
)

__all__ = [
    "ACTION_MODES",
    "DEFAULT_BUDGET",
    "OBS_DIM",
    "OBS_HIGH",
    "OBS_LOW",
    "EnvCore",
    "TT3000ILCEnv",
    "gains_to_action",
    "render_frame",
]


class TT3000ILCEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Tuning the model-based PD-P nonlinear iterative learning controller (NILC) of
    the two-link SCARA robot TT3000 (paper "tt3000-monotonic-nilc", eqs. 2, 3, 10).
    An episode is one learning run on the desired trajectory of eq. (9): ``reset``
    sets the feedforward u_0 = 0, and step l runs trial l on u_l with the feedback
    gains (Kp, Kv) chosen by the action, then forms u_{l+1} = u_l + A_hat(q_l) c_l
    with the learning gains (Lp, Lv) of the same action (eq. 2; with
    ``operator="current"`` the correction c_l is applied through A_hat(q_{l+1})
    instead). The goal is a small and monotonically decreasing tracking error
    e_l^max = max_t ||q_d(t) - q_l(t)||_2.
    ``gym.make_vec("TT3000ILC-v0", num_envs=N)`` gives the batched form
    (:class:`ilc_gym.envs.vector_env.TT3000ILCVectorEnv`, same numbers, one kernel call).

    A second manipulator is registered through the same class:
    ``Vertical2LinkILC-v0`` is a vertical 2-link arm with gravity
    (``plant="vertical2link_standard"``, ``model="vertical2link_estimated"``,
    :mod:`ilc_gym.physics.params`): uniform rods of m = 1 kg, l = 1 m, I = m l^2 / 12,
    g0 = 9.81 m/s^2, the two-link planar elbow arm of Spong, Hutchinson &
    Vidyasagar, "Robot Modeling and Control" (2006), sec. 7.4, with viscous
    (0.2 N m s/rad) and Coulomb (0.1 N m) friction added; its controller model
    under-estimates the link-2 mass by 10 % and over-estimates Coulomb friction
    by 30 %. Same spaces, reward, trajectory (eq. 9) and defaults. At the paper's
    gains (1, 8, 2, 8) e_0 = 0.339 rad, e_2 = 0.347 rad (a rise: not monotone) and
    e_39 = 2.8e-6 rad (TT3000: 0.0859 and 4.1e-6 rad), so it is a harder tuning
    problem on the same scale.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``. Each coordinate maps to one gain through the one
    documented mapping :class:`ilc_gym.common.gains.GainSpace` (defaults ``g_max = 20``,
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
    With ``action_mode="residual"`` the action is a bounded log-factor around fixed
    ``base_gains``: the gains are ``min(base_gains * 10**(residual_decades * a), g_max)``
    (``residual_decades`` 1.0: a in [-1, 1] reaches one decade either way), so action 0
    plays the base gains (e.g. the task's best constants) and a policy learns a
    correction to them.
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
    | 9   | 1 if ``info["monotone"]`` (no rise > tol so far)    | 0   | 1   |

    After ``reset`` features 0-3 are 0, 4-7 hold the initial gains' coordinates, 8 is 0
    and 9 is 1.

    ## Rewards

    From :func:`ilc_gym.envs.reward.trial_reward`, for trial l with e_l = e_l^max:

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
    randomness: every episode from the same gains gives the same numbers. The
    random draws, all from ``self.np_random`` (seeded by ``reset(seed=...)``) and
    each off by default, are ``initial_gains="random"`` (the increment mode starts
    at coordinates uniform in [-1, 1]^4), the controller model (``mismatch_*``), and
    per trial the initial-state offset, the load torque and the measurement noise
    (see Arguments), and the training robot of ``robot_family="train"`` (drawn right
    after the initial gains). By default the increment mode starts at the centre of the
    action space (coordinates 0, each gain ~0.61); ``reset(options={"gains": g})``
    sets the initial gains of this episode (absolute mode: only shown in the first
    observation) and ``reset(options={"mismatch_index": k})`` picks member k of the
    held-out model set (``mismatch_split="heldout"`` only).

    ## Episode End

    - ``terminated=True``:
      - the trial diverged (||e(t)||_2 passed ``divergence_bound`` or the state
        stopped being finite). The observation stays finite (errors read as the
        bound); ``info["diverged"]`` is True.
      - or, with ``torque_limits``/``joint_limits`` set and ``terminate_on_limit``
        (default True), the trial broke eq. (1) (a real robot could be damaged):
        a joint sample left [Q^min, Q^max] (``info["limit_violation"] == "joint"``,
        checked first) or a requested torque passed U^max (``"torque"``). The trial
        itself completed (its errors are real, the applied torque was saturated);
        the reward is the divergence penalty ``r_min * (1 + trials left)``.
    - ``truncated=True``: the trial budget is spent (``budget`` trials, 40 by default)
      and the last trial did not terminate: a diverged last trial is
      ``terminated=True, truncated=False``. The env ends its episodes itself; the
      registration sets no ``max_episode_steps``, so ``gym.make(id, budget=80)``
      runs 80 trials. A ``max_episode_steps=T`` given to ``gym.make`` adds
      Gymnasium's ``TimeLimit`` (truncated at step T, even on a terminating step);
      ``make_vec`` applies the same rule to the same argument, so both agree.

    Stepping after either raises ``gymnasium.error.ResetNeeded``, as does stepping
    before the first ``reset``.

    ## Arguments

    All JSON-serialisable (``gym.make(id, **kwargs)``, ``EnvSpec.to_json``); a bad
    value raises ``ValueError`` naming the argument. Every option beyond the paper
    is off by default, and then the numbers are the nominal ones bit for bit.

    - ``action_mode``: "absolute" (default) | "increment" | "residual";
      ``increment_scale`` (0.1), ``base_gains`` ([Kp, Kv, Lp, Lv], residual mode only,
      required there), ``residual_decades`` (1.0, in (0, 3]), ``initial_gains``
      (None | [Kp, Kv, Lp, Lv] | "random").
    - ``budget``: trials per episode (40, at most 1e6); it is the episode length.
    - Every numeric setting is checked against its documented range
      (:data:`ilc_gym.common.validate.ENV_RANGES`: e.g. ``e_floor`` in [1e-12, 1] rad,
      ``divergence_bound`` in (0, 1e4] rad, ``w_mono`` in [0, 1e3], ``rise_cap`` in
      (0, 1e3], ``g_max`` in (0, 1e6], ``decades`` in [0.01, 12]), so no accepted
      setting gives a non-finite reward, observation or info value; booleans are not
      numbers. ``reset(options=...)`` takes None or a dict with the keys ``gains``
      and ``mismatch_index``; any other key raises ``ValueError``.
    - Simulation: ``friction`` ("tanh" | "sign"), ``friction_eps`` (0.01 rad/s),
      ``plant`` ("standard") and ``model`` ("estimated") parameter-set names or
      dicts, ``n_samples`` (1001), ``operator`` ("previous" | "current"),
      ``divergence_bound`` (1e3 rad), ``coulomb_argument`` ("velocity" |
      "position"), see :class:`ilc_gym.ILCSimulator`.
    - ``trajectory``: a name from :data:`ilc_gym.physics.trajectory.TRAJECTORIES`
      ("paper_eq9", default, eq. 9; "point_to_point", a rest-to-rest quintic move
      to (0.5, 1) rad) or a list of sampled joint positions (m >= 4, 2) [rad] on a
      uniform grid over [0, 2 pi] s (clamped cubic spline; q_l(0) = first sample).
    - Reward: ``w_mono`` (1), ``e_floor`` (1e-5 rad, above the RK4 floor), ``rise_cap`` (10);
      ``monotone_tol`` (None: 2 ``e_floor``; else finite >= 0 rad), the tolerance of
      ``info["monotone"]`` and observation feature 9; gain space: ``g_max`` (20), ``decades`` (3).
    - ``mismatch_spread`` (0.0, in [0, 1)): at every reset the controller model is
      drawn around ``model`` with each parameter scaled by 1 + spread U(-1, 1)
      (:func:`ilc_gym.physics.mismatch.draw_model`). ``mismatch_split`` ("train" | "heldout"):
      "heldout" takes instead one of the fixed set
      :func:`ilc_gym.physics.mismatch.heldout_models` of ``mismatch_heldout_n`` (20) draws
      (own seed, never drawn in training), chosen uniformly by ``np_random`` or by
      ``reset(options={"mismatch_index": k})``.
    - ``robot_family`` (None | "train" | "heldout"; :mod:`ilc_gym.physics.family`): a robot
      and task of the TT3000 family per episode: payload, friction scales, model
      mismatch of Â, trajectory amplitude and speed (eq. 9 scaled), and on the digital
      task also feedback delay, encoder resolution and position noise (ignored here).
      "train" draws a training robot from ``np_random`` at every reset, never a held-out
      one; "heldout" with ``heldout_index`` (0 .. 31) is the fixed held-out draw of that
      index for the env's life. The draw sets ``plant``, ``model``, ``trajectory`` (and,
      digital, ``feedback_delay``, ``encoder_counts``, ``measurement_noise``), so those
      must stay at their defaults, as must ``mismatch_spread``; the reward (``e_floor``)
      stays the nominal task's. None (default): the nominal robot, bit for bit.
    - ``torque_limits`` (None | [U1^max, U2^max] N m) and ``joint_limits`` (None |
      [[Q1^min, Q1^max], [Q2^min, Q2^max]] rad): eq. (1). The applied torque is
      saturated at U^max; violations terminate the episode unless
      ``terminate_on_limit=False`` (True), which only counts them.
    - ``measurement_noise`` (None | [std_q rad, std_dq rad/s]): Gaussian noise on
      the (q, dq) the controller sees at every grid point, fresh every trial; it
      enters the feedback and the learning update, e_l^max is that of the true state.
    - ``initial_state_noise`` (None | [std_q rad, std_dq rad/s]): a fresh Gaussian
      offset of the initial state every trial, q_l(0) = q_d(0) + offset.
    - ``load_torque`` (None | [tau1, tau2] N m): a constant external torque on the
      joints, unknown to the model; ``load_torque_noise`` (0 | std N m | [std1,
      std2]): a fresh Gaussian load around it every trial.
    - ``render_mode`` (None | "rgb_array": e_l^max against trial on a log axis next
      to the last trial's q against q_d).

    ``info`` on every step: ``e_max`` (float, rad), ``e_max_joint`` ((2,) rad),
    ``e_rms`` (float, rad), ``gains`` ((4,) physical Kp, Kv, Lp, Lv used), ``trial``
    (l), ``monotone``, ``monotone_strict`` and ``diverged``. ``monotone`` is True while
    no trial-to-trial rise of e_l^max so far exceeded ``monotone_tol`` (default
    2 ``e_floor``: rises at the integration floor, ~1e-6 rad at the paper's gains, are
    wiggle, not a transient; :func:`ilc_gym.common.monotone.is_monotone`), the verdict the report
    and the referee use; ``monotone_strict`` allows no rise at all. A divergence sets
    both False. Only with the option on
    (and then on every step; the mismatch keys also in the reset info):

    | key | option | value |
    |-----|--------|-------|
    | ``model_scale`` | mismatch | (9,) factors model/base of alpha .. g2 (1 where 0) |
    | ``mismatch_index`` | heldout | member of the held-out set |
    | ``robot`` | robot_family | the episode's :class:`ilc_gym.physics.family.RobotDraw` |
    | ``heldout_index`` | robot_family="heldout" | the held-out draw's index |
    | ``limit_violation`` | limits | "joint", "torque" or None, this trial |
    | ``n_torque_violations``, ``n_joint_violations`` | limits | grid samples this trial |
    | ``n_torque_violations_total``, ``n_joint_violations_total`` | limits | this episode |
    | ``u_peak`` | limits | peak requested abs(u_i) [N m] this trial |
    | ``x0`` | initial_state_noise | (4,) initial (q, dq) of this trial |
    | ``load_torque`` | load_torque_noise | (2,) load [N m] of this trial |

    ```python
    import gymnasium as gym
    import ilc_gym
    from ilc_gym.envs.ilc_env import gains_to_action

    env = gym.make("TT3000ILC-v0")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(gains_to_action((1, 8, 2, 8)))
    info["e_max"]  # 0.0859 rad after trial 0
    env = gym.make("TT3000ILC-v0", mismatch_spread=0.1, torque_limits=[5, 5])
    ```

    ## Version History

    - v0 (ilc-gym 0.1.0): initial version (options beyond the paper are all off by default).
    - v0 (ilc-gym 0.2.0): ``info["monotone"]`` and observation feature 9 are tolerant
      (``monotone_tol``, default 2 ``e_floor``); the strict flag is
      ``info["monotone_strict"]``. Rewards and the other observations are unchanged.
      The batched form's default autoreset is next-step (was same-step). See CHANGELOG.md.
    - v0 (unreleased): the ``robot_family`` option (off by default: numbers unchanged).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.core = core = EnvCore(**kwargs)
        self.budget = core.budget
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, (OBS_DIM,), np.float32)
        self._obs = np.zeros(OBS_DIM, np.float32)
        self._le_prev = 0.0
        # the learning run owns the feedforward, the trial buffers and the per-run inputs;
        # the trial's trajectory is kept only for render()
        self.run = core.make_run(1, record=render_mode is not None)
        self._model_scale = np.ones(9)
        self._mismatch_index = -1
        self._robot = core.robot  # the robot of the family (held-out: fixed), or None
        self._n_torque_total = self._n_joint_total = 0
        self._started = False
        self._done = True

    # -- Gymnasium API ---------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        core = self.core
        options = core.check_options(options) or None
        super().reset(seed=seed)
        self._coords = core.start_coords(self.np_random, options)
        info: dict[str, Any] = {}
        run = self.run
        if core.family_train:  # a new training robot: its own simulator
            self._robot = core.draw_robot(self.np_random)
            run.set_sim(0, self._robot.sim)
        info.update(core.robot_info(self._robot))
        if core.mismatch:
            run.pe[0], self._model_scale, self._mismatch_index = core.draw_model(
                self.np_random, options
            )
            info.update(self._mismatch_info())
        elif options and options.get("mismatch_index") is not None:
            raise ValueError('options["mismatch_index"] needs mismatch_split="heldout"')
        core.draw_offset(self.np_random, run.offset[0], self._robot)
        run.reset(0)  # u_0 = 0
        self._trial = 0
        self._e_prev: float | None = None
        self._monotone = True
        self._monotone_strict = True
        self._n_torque_total = self._n_joint_total = 0
        self._done = False
        self._e_hist: list[float] = []
        self._started = True
        self._has_q = False
        core.observe_reset(self._obs[None], self._coords)
        return self._obs.copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise ResetNeeded("call reset() before step() (at the start and after an episode end)")
        a = real_array(action, "action")
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,) (Kp, Kv, Lp, Lv), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        core = self.core
        self._coords = core.next_coords(self._coords, a)
        gains = core.space.to_gains(self._coords)
        run = self.run
        if core.per_trial:  # this trial's disturbances, into the learning run's inputs
            core.draw_trial(self.np_random, run.x0[0], run.ext[0], run.noise[0], self._robot)
        run.trial(gains.reshape(1, 4))  # eqs. (10)/(3), then the eq. (2) update
        st = run.stats[0]
        status = int(run.status[0])
        e_max, e1, e2, e_rms = st[:4].tolist()
        diverged = terminated = status != 0
        if core.limits:  # eq. (1): counted by the kernel (zero after a divergence)
            n_torque, n_joint = int(st[5]), int(st[6])
            reason = core.limit_reason(n_torque, n_joint)
            self._n_torque_total += n_torque
            self._n_joint_total += n_joint
            terminated = diverged or (reason is not None and core.terminate_on_limit)
        ell = self._trial
        reward, mono_step, strict_step = core.score(e_max, self._e_prev, diverged, ell, terminated)
        self._monotone = self._monotone and mono_step
        self._monotone_strict = self._monotone_strict and strict_step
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
            "monotone_strict": self._monotone_strict,
            "diverged": diverged,
        }
        if core.mismatch:
            info.update(self._mismatch_info())
        if self._robot is not None:
            info.update(core.robot_info(self._robot))
        if core.limits:
            info["limit_violation"] = reason
            info["n_torque_violations"] = n_torque
            info["n_joint_violations"] = n_joint
            info["n_torque_violations_total"] = self._n_torque_total
            info["n_joint_violations_total"] = self._n_joint_total
            info["u_peak"] = float(st[4])
        if core.x0_noisy:
            info["x0"] = run.x0[0].copy()
        if core.load_noisy:
            info["load_torque"] = run.ext[0, 6:8].copy()
        return self._obs.copy(), reward, terminated, truncated, info

    def _mismatch_info(self) -> dict[str, Any]:
        info: dict[str, Any] = {"model_scale": self._model_scale.copy()}
        if self.core.heldout:
            info["mismatch_index"] = self._mismatch_index
        return info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        sim = None if self._robot is None else self._robot.sim
        if not self._started:
            return render_frame(self.core, [], None, sim)
        q = self.run.q[0] if self._has_q else None
        return render_frame(self.core, self._e_hist, q, sim)

    def close(self) -> None:
        self._done = True


def render_frame(
    core: EnvCore, e_hist: list[float], q: np.ndarray | None, sim: object | None = None
) -> np.ndarray:
    """An RGB frame (H, W, 3) uint8: e_l^max against trial and q against q_d (of ``sim``,
    the episode's robot of the family, if given; else the env's simulator)."""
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
    sim = core.sim if sim is None else sim
    t, q_d = sim.t, sim.q_grid
    for j, color in enumerate(("C0", "C1")):
        ax_q.plot(t, q_d[:, j], color=color, ls="--", lw=1, label=f"q_d{j + 1}")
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
