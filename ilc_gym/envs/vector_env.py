"""The batched form of ``TT3000ILC-v0``: N learning runs, one parallel kernel call per step.

``gym.make_vec("TT3000ILC-v0", num_envs=N)`` builds :class:`TT3000ILCVectorEnv`
through the registered ``vector_entry_point``. Each ``step`` runs the N sub-envs'
trials in a single :func:`ilc_gym.sim.kernel.trial_batch` call (numba ``prange`` over
the runs) and returns the same numbers, bit for bit, as N serial
:class:`ilc_gym.envs.ilc_env.TT3000ILCEnv` (the per-env arithmetic is shared through
:class:`ilc_gym.envs.core.EnvCore`, whose random draws are made per sub-env from
its own generator, in the single env's order), and the same obs, rewards, flags and
infos as ``gym.make_vec(..., vectorization_mode="sync",
vector_kwargs={"autoreset_mode": mode})`` in each of Gymnasium's three autoreset modes
(``tests/test_vector_env.py`` checks all three).

Autoreset (``autoreset_mode=`` kwarg of ``make_vec``, reported in the instance's
``metadata["autoreset_mode"]``), as in Gymnasium (https://farama.org/Vector-Autoreset-Mode):

- **next-step** (``AutoresetMode.NEXT_STEP``, the default, as Gymnasium's own sync and
  async vector envs): the step in which a sub-env's episode ends returns its final
  observation and info; the *next* step resets it, ignores its action, and returns its
  reset observation with reward 0, ``terminated = truncated = False`` and its reset info
  (its step-info entries masked out). That sub-env's row of the batched kernel call in
  the reset step is computed and discarded, so an episode of B trials takes B + 1 steps.
  Gymnasium's vector observation wrappers (``NormalizeObservation``,
  ``FlattenObservation``, ``TransformObservation``), ``RecordEpisodeStatistics`` and
  CleanRL's Gymnasium-1.x scripts expect this mode.
- **same-step** (``AutoresetMode.SAME_STEP``; stable-baselines3's convention, used by
  :mod:`agents.sb3_vec`): a sub-env whose episode ends in a step is reset in that same
  step: the returned observation is its reset observation, the final observation and
  info are in ``info["final_obs"]`` and ``info["final_info"]`` (masks
  ``info["_final_obs"]``, ``info["_final_info"]``), and its entries of the top-level info
  keys are masked out, except the keys of its reset info (``model_scale`` with mismatch
  randomization), which hold the new episode's values, as ``SyncVectorEnv`` lays them out.
  Every step runs a trial in every sub-env.
- **disabled** (``AutoresetMode.DISABLED``): nothing is reset automatically; reset the
  sub-envs that ended with ``reset(options={"reset_mask": mask})`` (a bool array (N,))
  before the next step, which otherwise raises ``ResetNeeded``.

``reset(options={"reset_mask": mask})`` resets only the masked sub-envs in every mode.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ilc_gym.common.validate import check_int, real_array
from ilc_gym.envs.core import OBS_DIM, OBS_HIGH, OBS_LOW, EnvCore
from ilc_gym.envs.ilc_env import render_frame

__all__ = ["TT3000ILCVectorEnv", "autoreset_mode_of"]


def autoreset_mode_of(value: AutoresetMode | str) -> AutoresetMode:
    """An :class:`AutoresetMode` from itself, its value ("NextStep") or its name
    ("NEXT_STEP", "next_step"; case and underscores ignored)."""
    if isinstance(value, AutoresetMode):
        return value
    if isinstance(value, str):
        key = value.replace("_", "").replace("-", "").lower()
        for mode in AutoresetMode:
            if key == mode.value.lower():
                return mode
    names = ", ".join(f"{m.value!r}" for m in AutoresetMode)
    raise ValueError(f"autoreset_mode must be an AutoresetMode or one of {names}, got {value!r}")


def _fill(v: np.ndarray) -> object:
    """What ``SyncVectorEnv`` leaves in a masked-out info entry: 0, or None for objects."""
    return None if v.dtype == object else 0


class TT3000ILCVectorEnv(VectorEnv):
    """``num_envs`` copies of ``TT3000ILC-v0`` stepped by one batched kernel call.

    Args:
        num_envs: number of sub-environments N.
        max_episode_steps: None (the registration's: episodes end at ``budget``,
            like the single env) or a time limit T as ``gym.make(...,
            max_episode_steps=T)`` gives it to the single env through ``TimeLimit``:
            truncated at trial T even when that trial also terminated. -1: None.
        render_mode: None or ``"rgb_array"`` (one frame per sub-env).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default, Gymnasium's convention),
            ``SAME_STEP`` or ``DISABLED``, or its string (``"NextStep"``, ``"next_step"``,
            ...); see the module docstring. Reported in ``self.metadata["autoreset_mode"]``.
        **env_kwargs: the keyword arguments of :class:`ilc_gym.envs.ilc_env.TT3000ILCEnv`.

    Spaces, reward, observation and the per-env info keys are those of the single
    env. Gymnasium refuses ``wrappers=`` and ``vector_kwargs=`` for a custom vector env,
    so pass ``autoreset_mode`` as a keyword of ``make_vec`` and wrap the returned env::

        venv = gym.make_vec("TT3000ILC-v0", num_envs=8)  # next-step autoreset
        venv = gym.wrappers.vector.NormalizeObservation(venv)

    ``reset(seed=s)`` seeds sub-env i with ``s + i`` (a list gives one seed each),
    ``reset(options={"gains": g})`` takes (4,) for all or (N, 4) per sub-env, and
    ``options={"mismatch_index": k}`` an int for all or N ints. Every option of the
    single env works per sub-env: each has its own controller model (``pe`` (N, 12)),
    initial state, load (``ext`` (N, 8)) and measurement noise (``(N, n, 4)``,
    allocated only when ``measurement_noise`` is on).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.NEXT_STEP,  # the default; instances report their own
    }

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.autoreset_mode = autoreset_mode_of(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.core = core = EnvCore(**env_kwargs)
        self.budget = core.budget
        if max_episode_steps is None or max_episode_steps == -1:
            self.time_limit = None
        else:  # gym.make(..., max_episode_steps=T) wraps the single env in TimeLimit(T)
            self.time_limit = check_int(max_episode_steps, "max_episode_steps", 1)
        #: the last trial of an episode: the budget, or an earlier TimeLimit
        self.limit = core.budget if self.time_limit is None else min(core.budget, self.time_limit)
        self.single_action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.single_observation_space = spaces.Box(OBS_LOW, OBS_HIGH, (OBS_DIM,), np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

        nb = self.num_envs
        # the N learning runs: feedforward, trial buffers and per-run kernel inputs; the
        # trials' trajectories are kept only for render()
        self.run = core.make_run(nb, record=render_mode is not None)
        self._gains = np.zeros((nb, 4))
        self._coords = np.zeros((nb, 4))
        self._obs = np.zeros((nb, OBS_DIM), np.float32)
        self._trial = np.zeros(nb, dtype=np.int64)
        self._le_prev = np.zeros(nb)
        self._e_prev: list[float | None] = [None] * nb
        self._monotone = [True] * nb
        self._monotone_strict = [True] * nb
        self._e_hist: list[list[float]] = [[] for _ in range(nb)]
        self._has_q = np.zeros(nb, dtype=bool)
        self._rngs: list[np.random.Generator | None] = [None] * nb
        self._model_scale = np.ones((nb, 9))
        self._mismatch_index = np.full(nb, -1, dtype=np.int64)
        #: each sub-env's robot of the family (held-out: the same fixed one), or None
        self._robots = [core.robot] * nb
        self._n_torque_total = np.zeros(nb, dtype=np.int64)
        self._n_joint_total = np.zeros(nb, dtype=np.int64)
        #: sub-envs that must be reset before the next step (all before the first reset;
        #: with autoreset disabled, those whose episode ended)
        self._needs_reset = np.ones(nb, dtype=np.bool_)
        #: next-step mode: sub-envs whose episode ended in the last step (reset in this one)
        self._autoreset = np.zeros(nb, dtype=np.bool_)

    # -- reset -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        nb = self.num_envs
        mask = np.ones(nb, dtype=np.bool_)
        if options and "reset_mask" in options:  # as SyncVectorEnv checks it
            options = dict(options)
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
                raise TypeError(f'options["reset_mask"] must be a bool numpy array, got {mask!r}')
            if mask.shape != (nb,) or not mask.any():
                raise ValueError(
                    f'options["reset_mask"] must have shape ({nb},) and a True entry, got {mask}'
                )
            mask = mask.copy()
        options = self.core.check_options(options) or None
        if seed is None:
            seeds: list[int | None] = [None] * nb
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(nb)]
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        else:
            seeds = list(seed)
            if len(seeds) != nb:
                raise ValueError(f"seed must be an int or a list of {nb} seeds, got {len(seeds)}")
        gains = None if not options else options.get("gains")
        if gains is not None:
            g = np.asarray(gains, dtype=np.float64)
            per_env = g.ndim == 2
            if per_env and g.shape[0] != nb:
                raise ValueError(
                    f'options["gains"] must have shape (4,) or ({nb}, 4), got {g.shape}'
                )
        index = None if not options else options.get("mismatch_index")
        if isinstance(index, (list, tuple, np.ndarray)):
            if len(index) != nb:
                raise ValueError(
                    f'options["mismatch_index"] must be an int or {nb} ints, got {len(index)}'
                )
            indices = list(index)
        else:
            indices = [index] * nb
        for i in np.flatnonzero(mask).tolist():
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            opt: dict[str, Any] = {}
            if gains is not None:
                opt["gains"] = g[i] if per_env else g
            if indices[i] is not None:
                opt["mismatch_index"] = indices[i]
            self._reset_one(i, opt or None)
        self._needs_reset[mask] = False
        self._autoreset[mask] = False
        return self._obs.copy(), self._reset_info(mask)

    def _reset_one(self, i: int, options: dict | None) -> None:
        core = self.core
        self._coords[i] = core.start_coords(self._rngs[i], options)
        run = self.run
        if core.family_train:  # a new training robot: its own simulator
            self._robots[i] = core.draw_robot(self._rngs[i])
            run.set_sim(i, self._robots[i].sim)
        if core.mismatch:
            run.pe[i], self._model_scale[i], self._mismatch_index[i] = core.draw_model(
                self._rngs[i], options
            )
        elif options and options.get("mismatch_index") is not None:
            raise ValueError('options["mismatch_index"] needs mismatch_split="heldout"')
        core.draw_offset(self._rngs[i], run.offset[i], self._robots[i])
        run.reset(i)  # u_0 = 0
        self._trial[i] = 0
        self._e_prev[i] = None
        self._monotone[i] = True
        self._monotone_strict[i] = True
        self._n_torque_total[i] = 0
        self._n_joint_total[i] = 0
        self._e_hist[i] = []
        self._has_q[i] = False
        core.observe_reset(self._obs[i : i + 1], self._coords[i])

    def _reset_info(self, mask: np.ndarray) -> dict[str, Any]:
        """The reset info keys of the sub-envs in ``mask`` (empty unless mismatch or the
        robot family is on)."""
        values: dict[str, np.ndarray] = {}
        if self.core.mismatch:
            values["model_scale"] = self._model_scale.copy()
            if self.core.heldout:
                values["mismatch_index"] = self._mismatch_index.copy()
        values.update(self._robot_values())
        info: dict[str, Any] = {}
        for key, v in values.items():
            v[~mask] = _fill(v)
            info[key] = v
            info[f"_{key}"] = mask.copy()
        return info

    # -- step ------------------------------------------------------------------------
    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._needs_reset.any():
            bad = np.flatnonzero(self._needs_reset).tolist()
            raise ResetNeeded(
                f"sub-envs {bad} need a reset before step(): call reset() (with autoreset "
                'disabled, reset(options={"reset_mask": mask}) after an episode end)'
            )
        nb, core = self.num_envs, self.core
        # next-step mode: the sub-envs whose episode ended in the last step are reset in
        # this one (their action is ignored; their kernel row below is discarded)
        resetting = self._autoreset if self.autoreset_mode is AutoresetMode.NEXT_STEP else None
        if resetting is not None and not resetting.any():
            resetting = None
        a = real_array(actions, "actions")
        if a.shape != (nb, 4):
            raise ValueError(f"actions must have shape ({nb}, 4), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (no NaN or inf)")
        # elementwise on the whole batch: the same bits as the single env row by row
        # (tests/test_vector_env.py checks it, including GainSpace's expm1)
        self._coords = core.next_coords(self._coords, a)
        self._gains = core.space.to_gains(self._coords)
        run = self.run
        if core.per_trial:  # each sub-env's disturbances from its own generator
            for i in range(nb):
                if resetting is None or not resetting[i]:  # a reset draws no disturbance
                    core.draw_trial(
                        self._rngs[i], run.x0[i], run.ext[i], run.noise[i], self._robots[i]
                    )
        run.trial(self._gains)  # eqs. (10)/(3) and (2) for every run at once
        stats = run.stats

        rewards = np.zeros(nb)
        diverged = run.status != 0
        terminated = diverged
        if core.limits:  # eq. (1): counted by the kernel (zero after a divergence)
            n_torque = stats[:, 5].astype(np.int64)
            n_joint = stats[:, 6].astype(np.int64)
            self._n_torque_total += n_torque
            self._n_joint_total += n_joint
            if core.terminate_on_limit:
                terminated = diverged | (n_torque > 0) | (n_joint > 0)
        e_list = stats[:, 0].tolist()
        div_list = diverged.tolist()
        term_list = terminated.tolist()
        trials = self._trial.tolist()
        e_prev, mono, strict = self._e_prev, self._monotone, self._monotone_strict
        for i in range(nb):
            e = e_list[i]
            r, mono_step, strict_step = core.score(
                e, e_prev[i], div_list[i], trials[i], term_list[i]
            )
            rewards[i] = r
            mono[i] = mono[i] and mono_step
            strict[i] = strict[i] and strict_step
            e_prev[i] = e
        if self.render_mode is not None:
            for i in range(nb):
                self._e_hist[i].append(e_list[i])
            self._has_q[:] = True
        self._trial += 1
        monotone = np.array(mono, dtype=np.bool_)
        monotone_strict = np.array(strict, dtype=np.bool_)
        le = core.observe(
            self._obs, stats[:, 0:3], self._le_prev, self._trial > 1, self._coords,
            self._trial, monotone,
        )  # fmt: skip
        self._le_prev = le[:, 0]
        truncated = ~terminated & (self._trial >= self.budget)
        if self.time_limit is not None:  # TimeLimit's rule: truncated at T, even if terminated
            truncated |= self._trial >= self.time_limit
        values = self._step_values(monotone, monotone_strict, diverged)
        if resetting is not None:  # next-step reset: reward 0, not done, the reset info
            for i in np.flatnonzero(resetting).tolist():
                self._reset_one(i, None)
            rewards[resetting] = 0.0
            terminated = terminated & ~resetting
            truncated = truncated & ~resetting
        done = terminated | truncated
        mode = self.autoreset_mode
        if mode is AutoresetMode.NEXT_STEP:
            self._autoreset = done
        elif mode is AutoresetMode.DISABLED:  # the user resets them (reset_mask)
            self._needs_reset |= done
        if resetting is not None:
            info = self._infos(values, resetting, final=False)
        elif mode is AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(nb, None, dtype=object)
            for i in np.flatnonzero(done).tolist():
                final_obs[i] = self._obs[i].copy()
                self._reset_one(i, None)
            info = self._infos(values, done)
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
        else:  # the common case: no sub-env is reset in this step
            info = {}
            mask = np.ones(nb, dtype=np.bool_)
            for key, v in values.items():
                info[key] = v
                info[f"_{key}"] = mask.copy()
        return self._obs.copy(), rewards, terminated, truncated, info

    def _step_values(
        self, monotone: np.ndarray, monotone_strict: np.ndarray, diverged: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Per-key (N, ...) arrays of the step infos, dtypes as ``SyncVectorEnv`` builds them."""
        st, core = self.run.stats, self.core
        values = {
            "e_max": st[:, 0].copy(),
            "e_max_joint": st[:, 1:3].copy(),
            "e_rms": st[:, 3].copy(),
            "gains": self._gains.copy(),
            "trial": self._trial - 1,
            "monotone": monotone,
            "monotone_strict": monotone_strict,
            "diverged": diverged.copy(),
        }
        if core.mismatch:
            values["model_scale"] = self._model_scale.copy()
            if core.heldout:
                values["mismatch_index"] = self._mismatch_index.copy()
        values.update(self._robot_values())
        if core.limits:
            n_torque = st[:, 5].astype(np.int64)
            n_joint = st[:, 6].astype(np.int64)
            reason = np.full(self.num_envs, None, dtype=object)
            reason[n_torque > 0] = "torque"
            reason[n_joint > 0] = "joint"  # checked first, as EnvCore.limit_reason
            values["limit_violation"] = reason
            values["n_torque_violations"] = n_torque
            values["n_joint_violations"] = n_joint
            values["n_torque_violations_total"] = self._n_torque_total.copy()
            values["n_joint_violations_total"] = self._n_joint_total.copy()
            values["u_peak"] = st[:, 4].copy()
        if core.x0_noisy:
            values["x0"] = self.run.x0.copy()
        if core.load_noisy:
            values["load_torque"] = self.run.ext[:, 6:8].copy()
        return values

    def _robot_values(self) -> dict[str, np.ndarray]:
        """``robot`` (object (N,): each sub-env's :class:`~ilc_gym.physics.family.RobotDraw`) and,
        held-out, ``heldout_index`` (N,), as ``SyncVectorEnv`` stacks the single env's info."""
        if self.core.robot_family is None:
            return {}
        robots = np.empty(self.num_envs, dtype=object)
        for i, r in enumerate(self._robots):
            robots[i] = None if r is None else r.draw
        values = {"robot": robots}
        if self.core.heldout_index is not None:
            values["heldout_index"] = np.full(self.num_envs, self.core.heldout_index, np.int64)
        return values

    def _infos(
        self, values: dict[str, np.ndarray], done: np.ndarray, final: bool = True
    ) -> dict[str, Any]:
        """Infos of a step in which the sub-envs ``done`` were reset, with ``_key`` masks,
        laid out as ``SyncVectorEnv`` lays them: live sub-envs' step infos, the reset
        sub-envs' reset infos, and (same-step, ``final``) their step infos in
        ``final_info``."""
        live = ~done
        info: dict[str, Any] = {}
        if live.any():
            for key, v in values.items():
                v = v.copy()
                v[done] = _fill(v)
                info[key] = v
                info[f"_{key}"] = live.copy()
        for key, v in self._reset_info(done).items():
            if key.startswith("_"):
                continue
            if key in info:
                info[key][done] = v[done]
                info[f"_{key}"] = live | done
            else:
                info[key] = v
                info[f"_{key}"] = done.copy()
        if not final:
            return info
        final_info: dict[str, Any] = {}
        for key, v in values.items():
            v[live] = _fill(v)
            final_info[key] = v
            final_info[f"_{key}"] = done.copy()
        info["final_info"] = final_info
        info["_final_info"] = done.copy()
        return info

    # -- rendering and closing ---------------------------------------------------------
    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            return None
        return tuple(
            render_frame(
                self.core,
                self._e_hist[i],
                self.run.q[i] if self._has_q[i] else None,
                None if self._robots[i] is None else self._robots[i].sim,
            )
            for i in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        self._needs_reset[:] = True
