"""``TT3000DigitalILC-v0``: the PD-P NILC tuning task on a sampled-data controller."""

from __future__ import annotations

from typing import Any

from ilc_gym.envs.ilc_env import TT3000ILCEnv

__all__ = ["DIGITAL_ENV_DEFAULTS", "TT3000DigitalILCEnv"]

#: The digital task's registered defaults (beyond those of ``TT3000ILC-v0``).
DIGITAL_ENV_DEFAULTS: dict[str, Any] = {
    "controller": "digital",
    "g_max": 1.0e5,
    "decades": 6.0,
    "torque_limits": [2.5, 1.0],
    "terminate_on_limit": False,
}


class TT3000DigitalILCEnv(TT3000ILCEnv):
    """
    ## Description

    The tuning task of ``TT3000ILC-v0`` (the paper's PD-P NILC of the TT3000 SCARA
    robot: eq. (3) feedback, eq. (2) learning update with L = A_hat, trajectory of
    eq. (9), Table 1 plant and model) run by a **digital controller**, as on a real
    robot (:mod:`ilc_gym.sim.digital`, kernel :mod:`ilc_gym.sim.digital_kernel`):

    - 1 kHz control with zero-order hold and a one-sample feedback delay;
    - an 18-bit encoder (2.4e-5 rad per count) with a zero offset drawn per episode
      within one count, velocity by backward difference through a 100 Hz low-pass;
    - the learning update computed after each trial from the measured positions
      (e'' and e' by central differences) through a zero-phase 20 Hz Q-filter;
    - torque saturation at U^max = (2.5, 1.0) N m (eq. 1), about twice the peaks the
      paper's gains need; saturation is counted, it does not end the episode.

    Why a second task: on ``TT3000ILC-v0`` the closed loop is continuous, with exact
    state and acceleration, so the return rises with every gain up to the edge of the
    box and the best Kv follows the integrator (Kv h = 0.5). Here the sample rate,
    the delay, the sensor and the actuator bound the gains, and the best constant
    gains are interior: a ridge Kp = Lp of about 1e3 to 1e4 s^-2 with Kv of 80 to
    160 s^-1 (mean return about -11.7 over 8 encoder offsets, against -19 at
    Kp = Lp = 3e4 and -85 at 1e5; see the README's sensitivity table). This is the
    meaningful benchmark; ``TT3000ILC-v0`` stays the paper's idealized task for the reproduction.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``, the gains (Kp, Kv, Lp, Lv) through
    :class:`ilc_gym.common.gains.GainSpace` with ``g_max = 1e5`` and 6 decades:
    ``gain = 1e5 (10^(6 x) - 1) / (10^6 - 1)``, ``x = (a + 1) / 2``. a = -1 is exactly
    0, the paper's gains 1, 2, 8 sit at a = -0.65, -0.56, -0.36, and the best gains
    (Kp ~ 3e3 at a = 0.49, Kv ~ 80 at a = -0.03): the range holds both, with 30x
    margin above the best Kp (the ridge ends near 1e4, a = 0.67) and a Kv range that
    reaches far into instability (Kv Ts > 1).

    | Num | Action | Min | Max | gain range |
    |-----|--------|-----|-----|------------|
    | 0   | Kp, position feedback, eq. (3) | -1 | 1 | [0, 1e5] 1/s^2 |
    | 1   | Kv, velocity feedback, eq. (3) | -1 | 1 | [0, 1e5] 1/s |
    | 2   | Lp, position learning, eq. (2) | -1 | 1 | [0, 1e5] 1/s^2 |
    | 3   | Lv, velocity learning, eq. (2) | -1 | 1 | [0, 1e5] 1/s |

    ``action_mode="increment"`` works as on ``TT3000ILC-v0``.

    ## Observation Space

    That of ``TT3000ILC-v0`` (10 features: log10 e_l^max and its joint maxima, their
    change, the gain coordinates, the trial fraction and the monotone flag). e_l^max is
    the error of the *true* joint positions at the samples.

    ## Rewards

    The formula of ``TT3000ILC-v0`` with ``e_floor`` = one encoder count
    (2 pi / ``encoder_counts``; 1e-6 rad with an ideal sensor), so that differences
    below the sensor's resolution earn almost nothing:
    ``r_l = -log10(1 + e_l / e_floor) - w_mono min(rise_cap, max(0, e_l - e_{l-1}) /
    (e_{l-1} + e_floor))``.

    ## Starting State

    u_0 = 0 and q_l(0) = q_d(0) for every trial; the encoders' zero offsets are drawn
    at every reset from ``np_random`` uniformly within one count
    (``encoder_offset="zero"`` turns this off), so the same gains score differently
    on different seeds, as on a real robot.

    ## Episode End

    ``terminated`` on divergence (||e|| beyond ``divergence_bound`` or a non-finite
    state), or on a joint-limit violation if ``joint_limits`` are set (saturation is
    only counted: ``terminate_on_limit=False`` by default here); ``truncated`` when the
    ``budget`` (40) trials are spent.

    ## Arguments

    Every argument of ``TT3000ILC-v0`` except ``n_samples`` and ``operator``, plus the
    sampled-data settings of :class:`ilc_gym.sim.digital.DigitalSimulator` (each with its
    physical reason there, each can be switched off): ``sample_rate`` (1000 Hz),
    ``feedback_delay`` (1 sample), ``substeps`` (1 RK4 step per sample),
    ``encoder_counts`` (2**18; 0 = ideal), ``velocity`` ("difference" | "ideal"),
    ``velocity_cutoff`` (100 Hz; 0 = raw), ``q_filter_cutoff`` (20 Hz; 0 = none),
    ``encoder_offset`` ("random" | "zero"), and ``kernel`` ("default" | "simd"; unset:
    ``$ILC_GYM_KERNEL`` or "default"), the compiled kernel: "simd" runs a batch's runs
    side by side in SIMD lanes, several times faster, the same bits at every batch size,
    within about 1e-9 of the default kernel (docs/performance.md). ``measurement_noise`` takes
    ``[std_q, 0]`` (position noise before quantization). ``robot_family`` ("train" |
    "heldout" with ``heldout_index``) draws the robot per episode as on ``TT3000ILC-v0``,
    here with its feedback delay, encoder resolution and position noise too
    (:mod:`ilc_gym.physics.family`). ``info`` also holds the
    torque counts of eq. (1) (``u_peak``, ``n_torque_violations``, ...).

    ```python
    import gymnasium as gym
    import ilc_gym

    env = gym.make("TT3000DigitalILC-v0")
    space = env.unwrapped.core.space
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(space.to_action((1, 8, 2, 8)))
    ```

    ## Version History

    - v0: initial version (ilc-gym 0.2.0).
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(render_mode=render_mode, **{**DIGITAL_ENV_DEFAULTS, **kwargs})
