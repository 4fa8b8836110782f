"""An SB3 ``VecEnv`` over the batched ``TT3000ILC-v0``, so SB3 agents train on one kernel call.

stable-baselines3 does not accept a Gymnasium ``VectorEnv``; this adapter speaks SB3's
``VecEnv`` API (``reset() -> obs``, ``step -> (obs, rewards, dones, infos list)``,
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` at an
episode end, automatic reset) on top of :class:`ilc_gym.envs.vector_env.TT3000ILCVectorEnv`.
SB3 resets in the step that ends an episode, which is Gymnasium's same-step autoreset:
:func:`make_sb3_vec_env` asks the vector env for ``AutoresetMode.SAME_STEP``. Given a
vector env in another mode (Gymnasium's default is next-step), the adapter resets the
sub-envs that ended itself, in the same step (``reset(options={"reset_mask": ...})``),
which gives the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

from ilc_gym.envs.ilc_env import DEFAULT_BUDGET
from ilc_gym.envs.vector_env import TT3000ILCVectorEnv

__all__ = ["ChargedVecEnv", "SB3BatchedVecEnv", "make_sb3_vec_env"]


def _row(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Sub-env ``i``'s entries of a Gymnasium vector info dict, as one plain dict.

    Every key the vector env reports for sub-env ``i`` (its ``_key`` mask set) is
    kept, so options that add info keys (limits, mismatch, noise) reach SB3 too.
    """
    out: dict[str, Any] = {}
    for key in info:
        if key.startswith("_") or key in ("final_info", "final_obs"):
            continue
        if info[f"_{key}"][i]:
            v = info[key][i]
            if isinstance(v, np.ndarray):
                out[key] = v.copy()
            else:  # numpy scalars become Python scalars; objects (e.g. None, str) stay
                out[key] = v.item() if isinstance(v, np.generic) else v
    return out


class SB3BatchedVecEnv(VecEnv):
    """SB3 view of a :class:`TT3000ILCVectorEnv` (which it owns and closes)."""

    def __init__(self, venv: TT3000ILCVectorEnv) -> None:
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.render_mode = venv.render_mode
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        # SB3 keeps one seed per env (set by .seed(s) as s + i); the vector env takes the list.
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = None
        if any(self._options):  # set_options(): per-env {"gains": ...} for the increment mode
            if not all("gains" in o for o in self._options):
                raise ValueError('options must give "gains" for every env (the only reset option)')
            options = {"gains": np.stack([np.asarray(o["gains"]) for o in self._options])}
        obs, _ = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        same_step = self.venv.autoreset_mode is AutoresetMode.SAME_STEP
        if same_step:
            final, final_obs = info.get("final_info", {}), info.get("final_obs")
        elif dones.any():  # next-step or disabled: reset the ended sub-envs now, SB3's way
            final, final_obs = info, obs.copy()
            reset_obs, _ = self.venv.reset(options={"reset_mask": dones.copy()})
            obs[dones] = reset_obs[dones]
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            if dones[i]:
                d = _row(final, i)
                d["terminal_observation"] = final_obs[i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            else:
                d = _row(info, i)
                d["TimeLimit.truncated"] = False
            infos.append(d)
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)

    # -- attribute plumbing: every sub-env shares the vector env's configuration ---------
    def _n(self, indices: VecEnvIndices) -> int:
        return len(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * self._n(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if self._n(indices) != self.num_envs:
            raise ValueError("set_attr on a subset of a batched env is not supported")
        setattr(self.venv, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        raise NotImplementedError(
            "env_method is not available on the batched env; use the vector env (.venv) directly"
        )

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False] * self._n(indices)


def make_sb3_vec_env(
    num_envs: int, seed: int | None = None, env_id: str | None = None, **env_kwargs: Any
) -> SB3BatchedVecEnv:
    """``num_envs`` batched runs of ``env_id`` (default ``TT3000ILC-v0``) as an SB3 ``VecEnv``.

    ``env_kwargs`` are those of the env (:class:`ilc_gym.envs.ilc_env.TT3000ILCEnv`); ``seed``
    seeds sub-env i with ``seed + i`` at the first reset; every random draw of a
    sub-env (random initial gains, mismatch models, noise and disturbances) comes from
    that generator. Episodes last ``budget`` trials (default 40). Without ``env_id``
    the batched env is built directly; with it through ``gym.make_vec`` (its
    registered batched env and defaults).
    """
    env_kwargs.setdefault("budget", DEFAULT_BUDGET)
    if env_id is None:
        venv = TT3000ILCVectorEnv(
            num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs
        )
    else:
        env_kwargs.setdefault("max_episode_steps", env_kwargs["budget"])
        venv = gym.make_vec(
            env_id, num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs
        )
    vec = SB3BatchedVecEnv(venv)
    if seed is not None:
        vec.seed(seed)
    return vec


class ChargedVecEnv(VecEnvWrapper):
    """A ``VecEnv`` whose every step is charged before it runs: ``charge(num_envs)``
    (one ILC trial per sub-env) may refuse it by raising, and every finished episode is
    reported to ``on_episode({"score", "final", "gains"})`` (its return, last e_l^max
    and last applied gains). The referee hands these out
    (:meth:`agents.tuners.plugins.Task.vector_env`), so an RL agent trains on the task's
    budget like any other tuner."""

    def __init__(
        self,
        venv: VecEnv,
        charge: Callable[[int], None],
        on_episode: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        super().__init__(venv)
        self._charge = charge
        self._on_episode = on_episode
        self._returns = np.zeros(venv.num_envs)

    def reset(self) -> VecEnvObs:
        self._returns[:] = 0.0
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._charge(self.num_envs)  # refuses a step that does not fit, before it runs
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        self._returns += np.asarray(rewards, dtype=np.float64)
        for i in np.flatnonzero(dones):
            if self._on_episode is not None:
                info = infos[i]
                self._on_episode({
                    "score": float(self._returns[i]),
                    "final": float(info.get("e_max", np.nan)),
                    "gains": np.asarray(info.get("gains", np.full(4, np.nan))).tolist(),
                })  # fmt: skip
            self._returns[i] = 0.0
        return obs, rewards, dones, infos
