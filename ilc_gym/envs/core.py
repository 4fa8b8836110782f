"""Configuration and per-trial arithmetic shared by the single and the batched ILC env.

:class:`EnvCore` is built from the env kwargs (see :class:`ilc_gym.envs.ilc_env.TT3000ILCEnv`,
"Arguments") and holds the simulator, the reward weights, the gain space and the
options beyond the paper (mismatch randomization, eq. (1) limits, noise and
disturbances). Both :class:`ilc_gym.envs.ilc_env.TT3000ILCEnv` and
:class:`ilc_gym.envs.vector_env.TT3000ILCVectorEnv` call the same methods, row by row
where randomness is drawn, so that a batch gives its serial envs' numbers bit for bit.

Random draws, all from the sub-env's own seeded generator and in this order:
at reset the random initial gains (``initial_gains="random"``), then the training
robot (``robot_family="train"``), then the controller model (mismatch), then (digital
task) the encoder zero offsets; at every step, before the trial, the initial-state
offset, the load torque and then the measurement noise. An option that is off draws
nothing.

The robot family (``robot_family``, :mod:`ilc_gym.physics.family`): each episode's robot and
task (plant, model Â, trajectory; on the digital task also feedback delay, encoder
and position noise) is a :class:`~ilc_gym.envs.robot_family.RobotTask`, a simulator built from one
:class:`~ilc_gym.physics.family.RobotDraw`. ``"heldout"`` fixes one held-out draw for the
env's life (so the batched vector env still makes one parallel kernel call);
``"train"`` draws a new training robot at every reset, and since robots differ in
trajectory and sample count, the runs are then stepped one kernel call per run
(:class:`ilc_gym.sim.learning_run.RunGroup`), the same numbers as the single env.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ilc_gym.common.gains import GainSpace, validate_gains
from ilc_gym.common.monotone import monotone_step
from ilc_gym.common.validate import (
    LOAD_STD_MAX,
    NOISE_STD_MAX,
    check_bool,
    check_choice,
    check_mapping_keys,
    check_range,
    check_real,
    finite_array,
    is_number,
)
from ilc_gym.envs.reward import RewardConfig, trial_reward
from ilc_gym.envs.robot_family import ROBOT_FAMILY_SPLITS, RobotFamily, RobotTask, check_family
from ilc_gym.physics.mismatch import draw_model, heldout_models
from ilc_gym.physics.trajectory import TRAJECTORIES, DesiredTrajectory, get_trajectory
from ilc_gym.sim.digital import DigitalSimulator, kernel_choice
from ilc_gym.sim.learning_run import LearningRun, RunGroup
from ilc_gym.sim.simulator import (
    DEFAULT_DIVERGENCE_BOUND,
    DEFAULT_FRICTION,
    DEFAULT_FRICTION_EPS,
    DEFAULT_N_SAMPLES,
    ILCSimulator,
)

__all__ = [
    "ACTION_MODES",
    "CONTROLLERS",
    "DEFAULT_BUDGET",
    "DEFAULT_HELDOUT_N",
    "DIGITAL_DEFAULTS",
    "MISMATCH_SPLITS",
    "OBS_DIM",
    "OBS_HIGH",
    "OBS_LOW",
    "RESET_OPTIONS",
    "ROBOT_FAMILY_SPLITS",
    "EnvCore",
    "RobotTask",
    "gains_to_action",
]

NO_NOISE = np.zeros((0, 4))  # the kernel's "no measurement noise"
#: ``controller``: the paper's continuous loop (eq. 10) or the sampled-data one.
CONTROLLERS = ("continuous", "digital")
#: The sampled-data settings (``controller="digital"`` only), with their defaults; see
#: :class:`ilc_gym.sim.digital.DigitalSimulator` for units and physical reasons.
DIGITAL_DEFAULTS = {
    "sample_rate": 1000.0,
    "feedback_delay": 1,
    "substeps": 1,
    "encoder_counts": 2**18,
    "velocity": "difference",
    "velocity_cutoff": 100.0,
    "q_filter_cutoff": 20.0,
}
#: ``encoder_offset``: the encoders' zero offset, drawn per episode within one count
#: (so that seeds matter, as on a real robot), or zero.
ENCODER_OFFSETS = ("random", "zero")
#: [rad] default reward floor of the continuous task: above the RK4 integration floor
#: of the default grid (e_l^max settles at 4.1e-6 rad at the paper's gains and at the
#: corner of the action box), so that integration error earns (almost) nothing.
CONTINUOUS_E_FLOOR = 1e-5
#: [rad] default reward floor of the digital task with an ideal sensor.
IDEAL_SENSOR_E_FLOOR = 1e-6
#: Trials per episode unless told otherwise (the paper's runs are 20 to 80 trials).
DEFAULT_BUDGET = 40
ACTION_MODES = ("absolute", "increment", "residual")
#: ``mismatch_split``: fresh draws from the env's RNG, or the fixed held-out set.
MISMATCH_SPLITS = ("train", "heldout")
#: The keys ``reset(options=...)`` understands (anything else is a typo and raises).
RESET_OPTIONS = ("gains", "mismatch_index")
#: Size of the held-out mismatch set unless ``mismatch_heldout_n`` says otherwise.
DEFAULT_HELDOUT_N = 20
LOG_E_LOW = -10.0  # [log10 rad] floor of the error features (far below the 1e-6 RK4 floor)
LOG_E_HIGH = 4.0  # [log10 rad] ceiling of the error features (>= log10 of the default bound)
OBS_DIM = 10
OBS_LOW = np.array([LOG_E_LOW] * 3 + [LOG_E_LOW - LOG_E_HIGH] + [-1.0] * 4 + [0.0, 0.0], np.float32)
OBS_HIGH = np.array(
    [LOG_E_HIGH] * 3 + [LOG_E_HIGH - LOG_E_LOW] + [1.0] * 4 + [1.0, 1.0], np.float32
)
_E_LOW = 10.0**LOG_E_LOW  # [rad]


def gains_to_action(gains: object, gain_space: GainSpace | None = None) -> np.ndarray:
    """The absolute-mode action (float32, (4,)) whose gains are ``gains`` (Kp, Kv, Lp, Lv).

    A thin wrapper over :meth:`GainSpace.to_action`; with the default space the
    paper's gains (1, 8, 2, 8) map to about (0.14, 0.74, 0.34, 0.74).
    """
    return (GainSpace() if gain_space is None else gain_space).to_action(gains)


def _std_pair(value: object, name: str, high: float, scalar_ok: bool = False) -> np.ndarray | None:
    """A validated (2,) array of standard deviations in [0, high], or None when off."""
    if value is None:
        return None
    if scalar_ok and is_number(value):
        value = [value, value]
    a = finite_array(value, (2,), name, 0.0, high)
    return a if np.any(a > 0) else None


def _resolve_trajectory(spec: object) -> DesiredTrajectory:
    """A name from :data:`ilc_gym.physics.trajectory.TRAJECTORIES` or sampled positions (m, 2)."""
    if not isinstance(spec, (str, list, tuple, np.ndarray)):
        raise ValueError(
            f"trajectory must be a name in {sorted(TRAJECTORIES)} or positions (m, 2) [rad], "
            f"got {type(spec).__name__}"
        )
    try:
        return get_trajectory(spec)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        raise ValueError(msg if msg.startswith("trajectory") else f"trajectory: {msg}") from None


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
        controller: str = "continuous",
        sample_rate: float | None = None,
        feedback_delay: int | None = None,
        substeps: int | None = None,
        encoder_counts: int | None = None,
        velocity: str | None = None,
        velocity_cutoff: float | None = None,
        q_filter_cutoff: float | None = None,
        kernel: str | None = None,
        encoder_offset: str = "random",
        friction: str = DEFAULT_FRICTION,
        friction_eps: float = DEFAULT_FRICTION_EPS,
        plant: str | dict = "standard",
        model: str | dict = "estimated",
        trajectory: str | list = "paper_eq9",
        n_samples: int = DEFAULT_N_SAMPLES,
        operator: str = "previous",
        divergence_bound: float = DEFAULT_DIVERGENCE_BOUND,
        coulomb_argument: str = "velocity",
        w_mono: float = 1.0,
        e_floor: float | None = None,
        rise_cap: float = 10.0,
        monotone_tol: float | None = None,
        increment_scale: float = 0.1,
        base_gains: list[float] | None = None,
        residual_decades: float = 1.0,
        initial_gains: list[float] | str | None = None,
        g_max: float = 20.0,
        decades: float = 3.0,
        mismatch_spread: float = 0.0,
        mismatch_split: str = "train",
        mismatch_heldout_n: int = DEFAULT_HELDOUT_N,
        torque_limits: list[float] | None = None,
        joint_limits: list[list[float]] | None = None,
        terminate_on_limit: bool = True,
        measurement_noise: list[float] | None = None,
        initial_state_noise: list[float] | None = None,
        load_torque: list[float] | None = None,
        load_torque_noise: float | list[float] = 0.0,
        robot_family: str | None = None,
        heldout_index: int | None = None,
    ) -> None:
        self.action_mode = check_choice(action_mode, "action_mode", ACTION_MODES)
        self.increment = action_mode == "increment"
        self.budget = int(check_range(budget, "budget"))
        self.increment_scale = float(check_range(increment_scale, "increment_scale"))
        self.residual = action_mode == "residual"
        self.residual_decades = float(check_range(residual_decades, "residual_decades"))
        if self.residual and base_gains is None:
            raise ValueError("base_gains: action_mode='residual' needs base_gains [Kp, Kv, Lp, Lv]")
        if base_gains is not None and not self.residual:
            raise ValueError("base_gains needs action_mode='residual'")
        self._base_gains = base_gains
        self.terminate_on_limit = check_bool(terminate_on_limit, "terminate_on_limit")
        self.digital = check_choice(controller, "controller", CONTROLLERS) == "digital"
        digital_kw = {
            "sample_rate": sample_rate, "feedback_delay": feedback_delay, "substeps": substeps,
            "encoder_counts": encoder_counts, "velocity": velocity,
            "velocity_cutoff": velocity_cutoff, "q_filter_cutoff": q_filter_cutoff,
        }  # fmt: skip
        sim_kw = dict(
            friction=friction, friction_eps=friction_eps, plant=plant, model=model,
            trajectory=_resolve_trajectory(trajectory), divergence_bound=divergence_bound,
            coulomb_argument=coulomb_argument, torque_limits=torque_limits,
            joint_limits=joint_limits,
            load_torque=(0.0, 0.0) if load_torque is None else load_torque,
        )  # fmt: skip
        set_by_draw = {"plant": plant, "model": model, "trajectory": trajectory,
                 "mismatch_spread": mismatch_spread, "mismatch_split": mismatch_split,
                 "feedback_delay": feedback_delay, "encoder_counts": encoder_counts,
                 "measurement_noise": measurement_noise}  # fmt: skip
        if self.digital:
            for key in ("n_samples", "operator"):
                given = n_samples if key == "n_samples" else operator
                if given != {"n_samples": DEFAULT_N_SAMPLES, "operator": "previous"}[key]:
                    raise ValueError(f"{key} is not an option of controller='digital'")
            chosen = {k: DIGITAL_DEFAULTS[k] if v is None else v for k, v in digital_kw.items()}
            chosen["kernel"] = kernel_choice(kernel)  # None: $ILC_GYM_KERNEL or "default"
            self.sim = DigitalSimulator(**chosen, **sim_kw)
            self._sim_kw = {**chosen, **sim_kw}
        else:
            for key, v in {**digital_kw, "kernel": kernel}.items():
                if v is not None:
                    raise ValueError(f"{key} needs controller='digital' (got {v!r})")
            self.sim = ILCSimulator(n_samples=n_samples, operator=operator, **sim_kw)
            self._sim_kw = {"n_samples": n_samples, "operator": operator, **sim_kw}
        if encoder_offset not in ENCODER_OFFSETS:
            raise ValueError(
                f"encoder_offset must be one of {ENCODER_OFFSETS}, got {encoder_offset!r}"
            )
        #: the encoders' zero offset is drawn at every reset
        self.random_offset = self.digital and encoder_offset == "random" and self.sim.resolution > 0
        if e_floor is None:
            if self.digital:
                e_floor = self.sim.resolution or IDEAL_SENSOR_E_FLOOR  # one encoder count
            else:
                e_floor = CONTINUOUS_E_FLOOR
        self.reward_cfg = RewardConfig(
            e_floor=e_floor, w_mono=w_mono, rise_cap=rise_cap,
            divergence_bound=self.sim.divergence_bound, monotone_tol=monotone_tol,
        )  # fmt: skip
        #: [rad] tolerance of info["monotone"] (default 2 e_floor, reward.MONOTONE_TOL_FACTOR)
        self.monotone_atol = self.reward_cfg.monotone_atol
        self.space = GainSpace(g_max=g_max, decades=decades)
        if self.residual:  # [1/s^2 or 1/s] checked against the box
            self.base_gains = validate_gains(self._base_gains, parameter="base_gains")
            if np.any(self.base_gains > self.space.g_max) or np.any(self.base_gains <= 0):
                raise ValueError(f"base_gains must be in (0, g_max = {self.space.g_max}], got "
                                 f"{self.base_gains.tolist()}")  # fmt: skip
        self.random_initial = isinstance(initial_gains, str)
        if self.random_initial and initial_gains != "random":
            raise ValueError(
                f"initial_gains must be 4 gains, 'random' or None, got {initial_gains!r}"
            )
        if initial_gains is None:
            self.initial_coords = np.zeros(4)  # the centre of the action space, ~0.61 each
        elif not self.random_initial:
            self.initial_coords = self.coords_of(initial_gains, "initial_gains")
        self._init_mismatch(mismatch_spread, mismatch_split, mismatch_heldout_n)
        # eq. (1) limits: on if either is given (the kernel saturates and counts)
        self.limits = torque_limits is not None or joint_limits is not None
        self._init_noise(measurement_noise, initial_state_noise, load_torque_noise)
        self._init_family(robot_family, heldout_index, set_by_draw)
        self.q_d = np.ascontiguousarray(self.sim.q_grid)  # (n, 2) desired q on the grid

    # -- the robot family --------------------------------------------------------------------
    def _init_family(self, split: object, index: object, given: dict[str, Any]) -> None:
        """``robot_family`` / ``heldout_index`` (:mod:`ilc_gym.envs.robot_family`): validated;
        a held-out env's simulator becomes its fixed robot's."""
        split, index = check_family(split, index, given, self.digital)
        self.robot_family, self.heldout_index = split, index
        self.family_train = split == "train"
        self.family: RobotFamily | None = None
        self.robot: RobotTask | None = None
        if split is None:
            return
        if self.digital:  # every draw has its own position noise (std may be ~0)
            self.noisy = self.per_trial = True
        self.family = RobotFamily(split, index, self._sim_kw, self.digital, self.noise_std)
        self.robot = self.family.fixed
        if self.robot is not None:  # one fixed robot: the batched kernel still applies
            self.sim = self.robot.sim
            self.noise_std = self.robot.noise_std

    @property
    def stochastic(self) -> bool:
        """True if an episode draws anything at random (measurement, initial-state or load
        noise, an encoder offset, a model or robot draw, random initial gains): then its
        return depends on the reset seed. False: every reset seed gives the same bits."""
        return bool(self.per_trial or self.random_offset or self.mismatch
                    or self.random_initial or (self.family is not None and self.robot is None)
                    or self.noisy)  # fmt: skip

    def draw_robot(self, rng: np.random.Generator) -> RobotTask | None:
        """The robot of a new episode: a training draw from ``rng`` (``"train"``), the
        fixed held-out robot (``"heldout"``, draws nothing) or None (no family)."""
        return None if self.family is None else self.family.draw(rng)

    def robot_info(self, robot: RobotTask | None) -> dict[str, Any]:
        """``info["robot"]`` and, held-out, ``info["heldout_index"]`` (empty without)."""
        return {} if self.family is None else self.family.info(robot)

    # -- options beyond the paper -------------------------------------------------------
    def _init_mismatch(self, spread: object, split: object, n_heldout: object) -> None:
        self.mismatch_spread = check_real(spread, "mismatch_spread", 0.0, 1.0, high_open=True)
        self.mismatch_split = check_choice(split, "mismatch_split", MISMATCH_SPLITS)
        self.heldout = split == "heldout"
        self.mismatch_heldout_n = int(check_range(n_heldout, "mismatch_heldout_n"))
        #: a controller model is drawn at every reset
        self.mismatch = self.heldout or self.mismatch_spread > 0.0
        self.base_model = self.sim.model.params
        if self.heldout:
            models = heldout_models(self.base_model, self.mismatch_spread, self.mismatch_heldout_n)
            self.heldout_pe = np.stack([self._kernel_vector(p) for p in models])
            self.heldout_scale = np.stack([self._scale(p) for p in models])

    def _kernel_vector(self, params: object) -> np.ndarray:
        # the simulator's model with other parameters: same friction model and codes
        return dataclasses.replace(self.sim.model, params=params).kernel_params()

    def _scale(self, params: object) -> np.ndarray:
        """The 9 factors drawn/base (1 where the base parameter is 0, e.g. no gravity)."""
        base = self.base_model.as_array()
        return np.divide(params.as_array(), base, out=np.ones(9), where=base != 0)

    def _init_noise(self, measurement: object, initial: object, load: object) -> None:
        m = _std_pair(measurement, "measurement_noise", NOISE_STD_MAX)
        x = _std_pair(initial, "initial_state_noise", NOISE_STD_MAX)
        ld = _std_pair(load, "load_torque_noise", LOAD_STD_MAX, scalar_ok=True)
        if self.digital and m is not None and m[1] != 0.0:
            raise ValueError(
                "measurement_noise: the digital task measures positions only (velocity is "
                f"estimated from them); give [std_q, 0], got {measurement!r}"
            )
        self.noisy = m is not None  # measurement noise on (q, dq)
        self.x0_noisy = x is not None
        self.load_noisy = ld is not None
        # std per kernel column: (q1, q2, dq1, dq2)
        self.noise_std = None if m is None else np.array([m[0], m[0], m[1], m[1]])
        self.x0_std = None if x is None else np.array([x[0], x[0], x[1], x[1]])
        self.load_std = ld
        self.per_trial = self.noisy or self.x0_noisy or self.load_noisy

    def draw_model(
        self, rng: np.random.Generator, options: dict | None
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """The controller model of a new episode: (kernel vector (12,), scale (9,), index).

        ``"train"``: drawn around the base model with :func:`ilc_gym.physics.mismatch.draw_model`
        (index -1). ``"heldout"``: member ``options["mismatch_index"]`` of the fixed
        held-out set, else one drawn uniformly by ``rng``.
        """
        index = None if not options else options.get("mismatch_index")
        if not self.heldout:
            if index is not None:
                raise ValueError('options["mismatch_index"] needs mismatch_split="heldout"')
            drawn = draw_model(self.base_model, self.mismatch_spread, rng)
            return self._kernel_vector(drawn), self._scale(drawn), -1
        if index is None:
            k = int(rng.integers(self.mismatch_heldout_n))
        elif (
            isinstance(index, bool)
            or not isinstance(index, (int, np.integer))
            or not 0 <= index < self.mismatch_heldout_n
        ):
            raise ValueError(
                f'options["mismatch_index"] must be an integer in [0, {self.mismatch_heldout_n}),'
                f" got {index!r}"
            )
        else:
            k = int(index)
        return self.heldout_pe[k].copy(), self.heldout_scale[k].copy(), k

    def draw_trial(
        self,
        rng: np.random.Generator,
        x0: np.ndarray,
        ext: np.ndarray,
        noise: np.ndarray,
        robot: RobotTask | None = None,
    ) -> None:
        """Draw one trial's disturbances into the sub-env's buffers (in place).

        ``x0`` (4,) initial state, ``ext`` (8,) limits/load vector, ``noise`` (n, 4)
        measurement noise; only the options that are on are drawn (in this order).
        ``robot``: the episode's robot of the family (its simulator and noise), if any.
        """
        sim = self.sim if robot is None else robot.sim
        noise_std = self.noise_std if robot is None else robot.noise_std
        if self.x0_noisy:  # a non-repeating initial-state offset: x0 = q_d(0) + offset
            x0[:] = sim.x0 + self.x0_std * rng.standard_normal(4)
        if self.load_noisy:  # trial-to-trial random load torque around load_torque
            ext[6:8] = sim.ext[6:8] + self.load_std * rng.standard_normal(2)
        if self.noisy:  # fresh Gaussian noise on (q, dq) at every grid point
            rng.standard_normal(out=noise)
            noise *= noise_std

    def make_run(self, n_runs: int, *, record: bool = True) -> LearningRun | RunGroup:
        """The learning run(s) of this task: ``n_runs`` runs of the configured simulator
        (``robot_family="train"``: a :class:`RunGroup`, one simulator per run, set at
        reset by ``run.set_sim``). ``record``: keep the trials' trajectories (only
        rendering reads them; the scores come from the stats)."""
        if self.family_train:
            return RunGroup([self.sim] * n_runs, noise=self.noisy, record=record)
        return LearningRun(self.sim, n_runs, noise=self.noisy, record=record)

    def draw_offset(
        self, rng: np.random.Generator, out: np.ndarray, robot: RobotTask | None = None
    ) -> None:
        """The encoders' zero offsets (2,) [rad] of a new episode, in place (digital only).

        Drawn uniformly within one count (of ``robot``'s encoder, if given) when
        ``encoder_offset="random"``; zero otherwise.
        """
        if self.random_offset:
            sim = self.sim if robot is None else robot.sim
            out[:] = rng.uniform(0.0, sim.resolution, size=2)

    def limit_reason(self, n_torque: int, n_joint: int) -> str | None:
        """Why a trial broke eq. (1): "joint" (checked first), "torque", or None."""
        if n_joint:
            return "joint"
        if n_torque:
            return "torque"
        return None

    # -- gains, reward, observation ---------------------------------------------------------
    def coords_of(self, gains: object, parameter: str) -> np.ndarray:
        """Normalized coordinates (float64, (4,)) of physical gains, validated."""
        g = validate_gains(gains, parameter=parameter)
        if np.any(g > self.space.g_max):
            raise ValueError(f"{parameter} must be <= g_max = {self.space.g_max}, got {g.tolist()}")
        return self.space.to_action(g).astype(np.float64)

    @staticmethod
    def check_options(options: object) -> dict:
        """``reset``'s ``options``: None or a dict with keys from :data:`RESET_OPTIONS`."""
        return check_mapping_keys(options, "options", RESET_OPTIONS)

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
        if self.residual:  # gains = base * 10**(residual_decades * a), kept in the box
            g = np.minimum(self.base_gains * 10.0 ** (self.residual_decades * a), self.space.g_max)
            return self.space.coords(g)
        return a

    def score(
        self, e: float, e_prev: float | None, diverged: bool, trial: int, failed: bool = False
    ) -> tuple[float, bool, bool]:
        """(reward, tolerant monotone step, strict monotone step) of trial ``trial``
        with e_l^max = ``e`` (:func:`ilc_gym.common.monotone.monotone_step`; a divergence is
        never monotone).

        ``failed`` (a terminating limit violation) earns the divergence penalty, as a
        divergence does; the monotone flags still follow the trial's errors.
        """
        remaining = self.budget - trial - 1
        reward = trial_reward(e, e_prev, diverged or failed, self.reward_cfg, remaining)
        if diverged:
            return reward, False, False
        return (
            reward,
            monotone_step(e, e_prev, self.monotone_atol),
            monotone_step(e, e_prev),
        )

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
