"""The tuners' one way to the task: constant-gain episodes on the batched vector env.

Every tuner that proposes gains (the paper's heuristic, grid search, Optuna) and the
referee (:func:`agents.tuners.evaluate.evaluate`) run them through :func:`play`: B episodes
on ``gym.make_vec(env_id, num_envs=B, **env_kwargs)`` (one parallel kernel call per
step; for B = 1 Gymnasium's sync vector env over the single env, the same numbers
without the thread pool), each reset with its own seed and stepped for the
``horizon`` (until every episode has ended). The
env is the only definition of the task: reward, termination on a limit, noise and
every seeded draw are the env's, so a tuner searching a noisy env meets the noise,
and a reported return *is* an env return.

:class:`BudgetedEnv` adds the trial budget: one episode costs ``horizon`` env steps
(ILC trials), a batch of B costs B * horizon, and a batch that does not fit is
refused with :class:`BudgetExceeded` before anything runs.

Episode seeds: episode k (0, 1, ... in the order a tuner asks for them) of a run
with tuner seed s resets with :func:`episode_seed` (s, k) =
``SeedSequence(s, spawn_key=(k,)).generate_state(1)[0]``, a 32-bit seed. So the
same tuner with the same seed meets the same draws, and an episode can be replayed
alone: ``env.reset(seed=episode_seed(s, k))`` followed by ``horizon`` steps of the
same action gives the same return (the log records each episode's seed).

Autoreset: :func:`play` never relies on it. It resets every sub-env explicitly with
a list of seeds, runs at most ``horizon`` steps and ignores a sub-env from the step
after its episode ended (whatever the env does with it then). It reads a terminal
step's info from ``info["final_info"]`` when the env reset that sub-env in the same
step (same-step mode) and from the top-level info otherwise (next-step mode). If
the env accepts an ``autoreset_mode`` kwarg, it is asked for same-step, where a
finished sub-env simply carries on and nothing else changes.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.tuners.protocol import BudgetExceeded, EnvConfig, TuningResult, task_constants
from ilc_gym.common.gains import GainSpace, validate_gains
from ilc_gym.common.monotone import is_monotone

__all__ = [
    "BudgetExceeded", "BudgetedEnv", "Episodes", "count_refereed", "episode_seed",
    "gain_actions", "make_vec", "play", "play_policies", "refereed_trials", "replay", "summary",
    "training_seed",
]  # fmt: skip

#: the episode counter of training seed 0 (:func:`training_seed`): far above the counter
#: of any run's fresh episodes (a million episodes is 40 million trials)
TRAINING_K0 = 1_000_000


#: trials simulated on a budgeted path in this process (:func:`refereed_trials`)
_refereed = 0


def refereed_trials() -> int:
    """Trials this process simulated on a budgeted path: every :class:`BudgetedEnv`'s
    episodes and the RL tuner's own training and evaluation episodes
    (:func:`count_refereed`). :func:`agents.tuners.methods.run_tuner` compares it with
    the simulators' ledger (:func:`ilc_gym.sim.ledger.trials_run`)."""
    return _refereed


def count_refereed(n: int) -> None:
    """Count ``n`` trials a budgeted path simulated (see :func:`refereed_trials`)."""
    global _refereed
    _refereed += int(n)


def episode_seed(seed: int, k: int) -> int:
    """The reset seed of episode ``k`` of a tuner run with seed ``seed`` (both >= 0)."""
    for name, v in (("seed", seed), ("k", k)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(k),))
    return int(ss.generate_state(1, np.uint32)[0])


def training_seed(seed: int, i: int) -> int:
    """Reset seed of training episode ``i`` of a run with seed ``seed``: the seeds a
    sequential tuner fits a policy on, replayed for every candidate (common random
    numbers). They are :func:`episode_seed` ``(seed, TRAINING_K0 + i)``, so they never
    meet the run's fresh episodes nor the referee's evaluation seeds."""
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 0:
        raise ValueError(f"i must be an integer >= 0, got {i!r}")
    return episode_seed(seed, TRAINING_K0 + int(i))


def _accepts_autoreset_mode(env_id: str) -> bool:
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    entry = gym.registry[env_id].vector_entry_point
    if entry is None:
        return False
    creator = entry if callable(entry) else load_env_creator(entry)
    try:
        return "autoreset_mode" in inspect.signature(creator).parameters
    except (TypeError, ValueError):
        return False


def make_vec(cfg: EnvConfig, num_envs: int) -> Any:
    """The batched env of ``cfg`` with ``num_envs`` sub-envs and episodes of the horizon.

    One sub-env runs in Gymnasium's ``SyncVectorEnv`` over the single env (the same
    numbers; the batched kernel's thread pool costs more than it saves for one run).
    """
    import gymnasium as gym

    kw: dict[str, Any] = {**cfg.env_kwargs, "max_episode_steps": cfg.horizon}
    if num_envs == 1:
        kw["vectorization_mode"] = "sync"
    elif _accepts_autoreset_mode(cfg.env_id):
        from gymnasium.vector import AutoresetMode

        kw["autoreset_mode"] = AutoresetMode.SAME_STEP
    try:
        return gym.make_vec(cfg.env_id, num_envs=num_envs, **kw)
    except TypeError as exc:  # an unknown keyword: the env's own message names it
        raise ValueError(f"env_kwargs: {exc}") from None


@dataclass
class Episodes:
    """B finished episodes of ``horizon`` trials, as the env reported them.

    ``returns`` (B,) sum of the env's rewards; ``e_max`` (B, horizon) ``info["e_max"]``
    per trial, from the trial an episode ended early on (``end``) the divergence bound,
    as :class:`~ilc_gym.sim.simulator.ILCResult` pads a diverged run; ``gains`` (B, horizon,
    4) ``info["gains"]`` (the gains the env applied, the last held after an early end);
    ``end`` (B,) the trial an episode terminated on, -1 if it ran the whole horizon;
    ``diverged`` (B,) ``info["diverged"]`` at that trial (False: ended on a limit);
    ``saturated`` (B,) an eq. (1) torque or joint violation in some trial
    (``info["limit_violation"]``, only with limits); ``seeds`` (B,) reset seeds.
    """

    returns: np.ndarray
    e_max: np.ndarray
    gains: np.ndarray
    end: np.ndarray
    diverged: np.ndarray
    saturated: np.ndarray
    seeds: np.ndarray

    @property
    def terminated(self) -> np.ndarray:
        return self.end >= 0

    def ended_at(self, b: int) -> int | None:
        return None if self.end[b] < 0 else int(self.end[b])


def _column(info: dict[str, Any], key: str) -> np.ndarray | None:
    """Every sub-env's value of ``key`` this step: the top-level info, or the final info
    for a sub-env the env reset in the same step (same-step autoreset); None if absent."""
    final = info.get("final_info")
    in_final = final is not None and key in final
    if key not in info and not in_final:
        return None
    v = np.array(info[key] if key in info else final[key])
    if in_final:
        m = np.asarray(info["_final_info"], dtype=bool) & np.asarray(final[f"_{key}"], dtype=bool)
        v[m] = np.asarray(final[key])[m]
    return v


def play(
    venv: Any,
    seeds: list[int],
    horizon: int,
    act: Callable[[int, np.ndarray], np.ndarray],
    divergence_bound: float,
    options: dict[str, Any] | None = None,
) -> Episodes:
    """Run one episode in every sub-env of ``venv``: ``reset(seed=seeds)``, then
    ``horizon`` steps of ``act(step, obs) -> (B, 4)`` actions. Not budgeted."""
    nb = venv.num_envs
    obs, _ = venv.reset(seed=[int(s) for s in seeds], options=options)
    live = np.ones(nb, dtype=bool)
    returns = np.zeros(nb)
    e_max = np.full((nb, horizon), float(divergence_bound))
    gains = np.zeros((nb, horizon, 4))
    end = np.full(nb, -1, dtype=np.int64)
    diverged = np.zeros(nb, dtype=bool)
    saturated = np.zeros(nb, dtype=bool)
    for ell in range(horizon):
        obs, rewards, terminated, truncated, info = venv.step(act(ell, obs))
        terminated = np.asarray(terminated, dtype=bool)
        done = terminated | np.asarray(truncated, dtype=bool)
        returns[live] += np.asarray(rewards, dtype=np.float64)[live]
        e_max[live, ell] = _column(info, "e_max")[live]
        gains[live, ell] = _column(info, "gains")[live]
        reason = _column(info, "limit_violation")  # only with eq. (1) limits
        if reason is not None:
            saturated |= live & np.array([r is not None for r in reason], dtype=bool)
        ended = live & terminated
        if ended.any():
            flag = _column(info, "diverged")
            for i in np.flatnonzero(ended):
                end[i] = ell
                diverged[i] = bool(flag[i])
                e_max[i, ell:] = float(divergence_bound)
                gains[i, ell + 1 :] = gains[i, ell]
        if ell + 1 < horizon and (live & done & ~terminated).any():
            raise RuntimeError(f"the env truncated an episode at trial {ell} < horizon {horizon}")
        live &= ~done
        if not live.any():  # every episode ended early: nothing left to read
            break
    return Episodes(returns, e_max, gains, end, diverged, saturated, np.asarray(seeds, np.int64))


def gain_actions(space: GainSpace, gains: np.ndarray) -> np.ndarray:
    """Absolute-mode actions (float32) of gains (..., 4) in the env's gain space."""
    g = np.asarray(gains, dtype=np.float64)
    flat = [space.to_action(row) for row in g.reshape(-1, 4)]  # validates, raises > g_max
    return np.stack(flat).reshape(g.shape).astype(np.float32)


def replay(
    venv: Any, space: GainSpace, gains: np.ndarray, seeds: list[int], horizon: int,
    divergence_bound: float, options: dict[str, Any] | None = None,
) -> Episodes:  # fmt: skip
    """:func:`play` of constant gains (B, 4) or gain schedules (B, horizon, 4)."""
    a = gain_actions(space, gains)
    if a.ndim == 2:
        return play(venv, seeds, horizon, lambda _l, _o: a, divergence_bound, options)
    if a.shape[1] != horizon:
        raise ValueError(f"a schedule must have {horizon} rows (the horizon), got {a.shape[1]}")
    return play(venv, seeds, horizon, lambda ell, _o: a[:, ell], divergence_bound, options)


def play_policies(
    venv: Any, space: GainSpace, policies: list[Any], seeds: list[list[int]], horizon: int,
    divergence_bound: float,
) -> Episodes:  # fmt: skip
    """:func:`play` of gain policies closed loop (:mod:`agents.tuners.policies`): policy
    i plays one episode per seed of ``seeds[i]``, all in one batch (``venv`` has
    ``sum(len(s) for s in seeds)`` sub-envs), episodes in that order."""
    sizes = [len(s) for s in seeds]
    cuts = np.cumsum([0, *sizes])
    for p, n in zip(policies, sizes, strict=True):
        p.reset(n)

    def act(ell: int, obs: np.ndarray) -> np.ndarray:
        g = np.concatenate([p.gains(ell, obs[cuts[i] : cuts[i + 1]])
                            for i, p in enumerate(policies)])  # fmt: skip
        return gain_actions(space, np.minimum(g, space.g_max))

    flat = [int(x) for s in seeds for x in s]
    return play(venv, flat, horizon, act, divergence_bound)


class BudgetedEnv:
    """Constant-gain episodes of the task ``env_kwargs`` within a budget of env trials.

    Args:
        env_kwargs: env kwargs; the reserved ``env_id`` picks the registered env
            (default ``TT3000ILC-v0``), ``budget`` sets the horizon (trials per episode).
        budget: env trials (steps) this tuner may spend; an episode costs ``horizon``.
        seed: the tuner's seed; episode k resets with :func:`episode_seed` (seed, k).

    :meth:`evaluate` logs every episode as ``{"episode", "episode_seed", "gains",
    "n_trials", "trials_spent", "score", "e0", "final", "peak", "monotone",
    "monotone_tol", "diverged_at"}`` (``score``: the env return; ``trials_spent``:
    cumulative) and keeps the best-scoring one (ties keep the earlier). Vector envs are
    built once per batch size and closed by :meth:`close` (or ``with``).

    ``spent`` is what the run is charged (a stopped run is charged the whole budget);
    :attr:`trials_run` counts the trials its episodes really simulated (an episode that
    ended early simulates fewer than ``horizon``), the number the referee compares with
    the process's trial ledger (:mod:`ilc_gym.sim.ledger`).
    """

    def __init__(self, env_kwargs: dict[str, Any] | None, budget: int, seed: int = 0) -> None:
        if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 0:
            raise ValueError(f"budget must be an integer >= 0, got {budget!r}")
        episode_seed(seed, 0)  # validates the seed
        self.cfg = EnvConfig.from_env_kwargs(env_kwargs, check=False)  # checked next
        self.horizon = self.cfg.horizon
        self.budget = int(budget)
        self.seed = int(seed)
        self.spent = 0
        self._trials_run = 0  # trials really simulated (``spent`` also holds charges)
        self.n_episodes = 0
        self.log: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None
        self.best_e_max: np.ndarray | None = None
        self.best_applied: np.ndarray | None = None  # a policy episode's applied gains
        #: every logged episode's e_l^max history (and a policy episode's applied gains),
        #: by its ``"episode"`` number: the referee's record of an answer's episode
        self.e_max_of: dict[int, np.ndarray] = {}
        self.applied_of: dict[int, np.ndarray] = {}
        self._vecs: dict[int, Any] = {}
        # the env's own gain space (clipping, rounding, g_max) and thresholds
        self.gain_space, self.monotone_tol, self.divergence_bound = task_constants(self.cfg)
        env = self.cfg.make()
        try:
            self.e_floor = float(env.unwrapped.core.reward_cfg.e_floor)  # [rad]
        finally:
            env.close()

    # -- plumbing ------------------------------------------------------------------
    def _vec(self, n: int) -> Any:
        if n not in self._vecs:
            self._vecs[n] = make_vec(self.cfg, n)
        return self._vecs[n]

    def close(self) -> None:
        for v in self._vecs.values():
            v.close()
        self._vecs.clear()

    def __enter__(self) -> BudgetedEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def remaining(self) -> int:
        return self.budget - self.spent

    @property
    def trials_run(self) -> int:
        """Trials this env's episodes simulated (at most ``spent``)."""
        return self._trials_run

    def _ran(self, ep: Episodes) -> None:
        """Count the trials :func:`play` simulated for ``ep``: every sub-env steps until
        the last episode ends (the whole horizon unless all of them ended early)."""
        steps = self.horizon if (ep.end < 0).any() else int(ep.end.max()) + 1
        self._trials_run += len(ep.end) * steps
        count_refereed(len(ep.end) * steps)

    def can_afford(self, n_episodes: int = 1) -> bool:
        return n_episodes * self.horizon <= self.remaining

    @property
    def floor_tol(self) -> float:
        """[rad] rise of e_l^max read as floor wiggle: the env's monotone tolerance."""
        return self.monotone_tol

    # -- the budgeted evaluation -----------------------------------------------------
    def evaluate(self, gains_batch: object) -> tuple[Episodes, list[dict[str, Any]]]:
        """B constant-gain episodes (gains (B, 4), absolute actions); costs B * horizon."""
        g = np.asarray(gains_batch, dtype=np.float64)
        if g.ndim != 2 or g.shape[1] != 4 or g.shape[0] < 1:
            raise ValueError(f"gains must have shape (B, 4), got {g.shape}")
        for b, row in enumerate(g):
            validate_gains(row, parameter=f"gains[{b}]")
        gain_actions(self.gain_space, g)  # raises above g_max, before anything is charged
        cost = g.shape[0] * self.horizon
        if cost > self.remaining:
            raise BudgetExceeded(
                f"{g.shape[0]} episode(s) of {self.horizon} trials exceed the remaining budget "
                f"{self.remaining} (budget {self.budget}, spent {self.spent})"
            )
        ks = range(self.n_episodes, self.n_episodes + g.shape[0])
        seeds = [episode_seed(self.seed, k) for k in ks]
        self.n_episodes += g.shape[0]
        self.spent += cost
        ep = replay(self._vec(g.shape[0]), self.gain_space, g, seeds, self.horizon,
                    self.divergence_bound)  # fmt: skip
        self._ran(ep)
        entries = []
        spent0 = self.spent - cost
        for b, k in enumerate(ks):
            entry = {
                "episode": k,
                "episode_seed": seeds[b],
                "gains": [float(x) for x in g[b]],
                "n_trials": self.horizon,
                "trials_spent": spent0 + (b + 1) * self.horizon,
                "score": float(ep.returns[b]),
                **summary(ep.e_max[b], ep.ended_at(b), self.floor_tol),
            }
            self._keep(entry, ep.e_max[b])
            entries.append(entry)
        return ep, entries

    def _keep(self, entry: dict[str, Any], e_max: object, applied: object = None) -> None:
        """Log an episode and keep it if it scores best so far (ties keep the earlier)."""
        self.log.append(entry)
        self.e_max_of[entry["episode"]] = np.asarray(e_max, dtype=np.float64).copy()
        if applied is not None:
            self.applied_of[entry["episode"]] = np.asarray(applied).copy()
        if self.best is None or entry["score"] > self.best["score"]:
            self.best = entry
            self.best_e_max = np.asarray(e_max, dtype=np.float64).copy()
            if applied is not None:
                self.best_applied = np.asarray(applied).copy()

    def evaluate_policies(
        self, policies: list[Any], seeds: list[list[int]] | None = None
    ) -> tuple[Episodes, list[dict[str, Any]]]:
        """Episodes of gain policies (:mod:`agents.tuners.policies`), closed loop.

        Policy i plays one fresh episode (the run's next episode seed), or with
        ``seeds`` one episode per reset seed of ``seeds[i]`` (e.g. the run's
        :func:`training_seed` s, the same for every candidate). Costs the number of
        episodes times the horizon, refused before anything runs if it does not fit.
        Each episode is logged as in :meth:`evaluate`, with ``"policy"`` (the policy's
        dict) in place of ``"gains"``.
        """
        from agents.tuners.policies import as_policy

        pols = [as_policy(p) for p in policies]
        if not pols:
            raise ValueError("policies must hold at least one policy")
        fresh = seeds is None
        if fresh:
            n_eps = len(pols)
        else:
            if len(seeds) != len(pols) or any(len(s) < 1 for s in seeds):
                raise ValueError("seeds must hold one non-empty list of reset seeds per policy")
            n_eps = sum(len(s) for s in seeds)
        cost = n_eps * self.horizon
        if cost > self.remaining:
            raise BudgetExceeded(
                f"{n_eps} episode(s) of {self.horizon} trials exceed the remaining budget "
                f"{self.remaining} (budget {self.budget}, spent {self.spent})"
            )
        if fresh:
            ks = list(range(self.n_episodes, self.n_episodes + n_eps))
            seeds = [[episode_seed(self.seed, k)] for k in ks]
            self.n_episodes += n_eps
        spent0 = self.spent
        self.spent += cost
        ep = play_policies(self._vec(n_eps), self.gain_space, pols, seeds, self.horizon,
                           self.divergence_bound)  # fmt: skip
        self._ran(ep)
        entries = []
        b = 0
        for p, ss in zip(pols, seeds, strict=True):
            spec = p.to_dict()
            for s in ss:
                entry = {
                    "episode": len(self.log), "episode_seed": int(s), "policy": spec,
                    "n_trials": self.horizon, "trials_spent": spent0 + (b + 1) * self.horizon,
                    "score": float(ep.returns[b]),
                    **summary(ep.e_max[b], ep.ended_at(b), self.floor_tol),
                }  # fmt: skip
                self._keep(entry, ep.e_max[b], ep.gains[b])
                entries.append(entry)
                b += 1
        return ep, entries

    def charge_replayed(self, entry: dict[str, Any], e_max: np.ndarray) -> None:
        """Count and log an episode run earlier (a resumed study), without running it.

        ``entry`` is the log entry :meth:`evaluate` made for it and ``e_max`` its history;
        the episode counter advances, so the episodes after it get the seeds they would
        have had in an uninterrupted run.
        """
        if self.horizon > self.remaining:
            raise BudgetExceeded(f"replayed episode exceeds the remaining budget {self.remaining}")
        self.n_episodes += 1
        self.spent += self.horizon
        self._keep({**entry, "trials_spent": self.spent}, e_max)

    def charge_simulated(self, ran: int, charge: int | None = None) -> None:
        """Charge the trials of a closed-loop predictor's episodes or of an RL agent's
        training env (:meth:`agents.tuners.plugins.Task.vector_env`): ``ran`` trials
        simulated, ``charge`` (default ``ran``) charged, refused before anything is
        charged if they do not fit."""
        ran = int(ran)
        charge = ran if charge is None else int(charge)
        if charge > self.remaining:
            raise BudgetExceeded(f"{charge} trials exceed the remaining budget {self.remaining} "
                                 f"(budget {self.budget}, spent {self.spent})")  # fmt: skip
        self.spent += charge
        self._trials_run += ran
        count_refereed(ran)

    def log_training(self, entry: dict[str, Any]) -> None:
        """Log a finished training episode of an RL agent (``"kind": "training"``; it
        is no answer, so it is not kept as the best)."""
        self.log.append({"kind": "training", **entry, "trials_spent": self.spent})

    def log_closed_loop(self, ep: Episodes, b: int, seed: int) -> dict[str, Any]:
        """Log episode ``b`` of ``ep``, a closed-loop episode of a predictor (an RL
        agent's deterministic policy) reset with ``seed``, as the next episode: its entry
        (``"kind": "closed_loop"``), e_l^max history and applied gains (already charged
        by :meth:`charge_simulated`)."""
        entry = {
            "episode": len(self.log), "kind": "closed_loop", "episode_seed": int(seed),
            "n_trials": self.horizon, "trials_spent": self.spent,
            "score": float(ep.returns[b]), **summary(ep.e_max[b], ep.ended_at(b), self.floor_tol),
        }  # fmt: skip
        self._keep(entry, ep.e_max[b], ep.gains[b])
        return entry

    def charge_lost(self) -> None:
        """Count an episode that was charged but left no result (a killed or failed run)."""
        if self.horizon > self.remaining:
            raise BudgetExceeded(f"lost episode exceeds the remaining budget {self.remaining}")
        self.n_episodes += 1
        self.spent += self.horizon

    def result(self, method: str, wall_time: float, extra: dict | None = None) -> TuningResult:
        """A constant-gain tuner's result: the best-scoring episode it paid for."""
        if self.best is None:
            why = (f"budget {self.budget} is below one episode of {self.horizon} trials"
                   if self.budget < self.horizon else "it played no episode")  # fmt: skip
            raise BudgetExceeded(f"{method}: {why}")
        if "policy" in self.best:  # a policy episode: the policy, and the gains it applied
            return TuningResult(
                method=method, seed=self.seed, gains=np.asarray(self.best_applied),
                e_max=np.asarray(self.best_e_max), diverged_at=self.best["diverged_at"],
                trials_spent=self.spent, budget=self.budget, wall_time=wall_time, log=self.log,
                extra={"episode_seed": self.best["episode_seed"], **dict(extra or {})},
                policy=self.best["policy"],
            )  # fmt: skip
        return TuningResult(
            method=method,
            seed=self.seed,
            gains=np.asarray(self.best["gains"], dtype=np.float64),
            e_max=np.asarray(self.best_e_max),
            diverged_at=self.best["diverged_at"],
            trials_spent=self.spent,
            budget=self.budget,
            wall_time=wall_time,
            log=self.log,
            extra={"episode_seed": self.best["episode_seed"], **dict(extra or {})},
        )

    def answer_result(
        self, answer: object, method: str, wall_time: float, extra: dict | None = None
    ) -> TuningResult:
        """The result of a tuner's own answer (gains (4,), or a gain policy or its dict):
        ``e_max`` and the applied gains of the best-scoring episode that played it, if
        one did (else empty, and the answer's gains as they are)."""
        from agents.tuners.policies import ConstantGains, GainPolicy, as_policy

        if isinstance(answer, (GainPolicy, dict)):
            pol = as_policy(answer)
            spec = pol.to_dict()
            if isinstance(pol, ConstantGains):
                answer, spec = pol.value, None
        else:
            spec = None
        base = {"trials_spent": self.spent, "budget": self.budget, "wall_time": wall_time,
                "log": self.log, "method": method, "seed": self.seed}  # fmt: skip
        if spec is None:
            g = validate_gains(answer, parameter="the tuner's answer")
            gain_actions(self.gain_space, g[None])  # raises above g_max
            played = [e for e in self.log if e.get("gains") == [float(x) for x in g]]
            best = max(played, key=lambda e: e["score"], default=None)
            keep = best is not None and best is self.best
            return TuningResult(
                **base, gains=g, e_max=np.asarray(self.best_e_max) if keep else np.zeros(0),
                diverged_at=None if best is None else best["diverged_at"],
                extra={**({"episode_seed": best["episode_seed"]} if best else {}),
                       **dict(extra or {})},
            )  # fmt: skip
        played = [e for e in self.log if e.get("policy") == spec]
        best = max(played, key=lambda e: e["score"], default=None)
        keep = best is not None and best is self.best
        return TuningResult(
            **base, gains=np.asarray(self.best_applied) if keep else np.zeros((0, 4)),
            e_max=np.asarray(self.best_e_max) if keep else np.zeros(0),
            diverged_at=None if best is None else best["diverged_at"],
            extra={**({"episode_seed": best["episode_seed"]} if best else {}),
                   **dict(extra or {})},
            policy=spec,
        )  # fmt: skip

    def episode_result(
        self, answer: object, episode: int, method: str, wall_time: float,
        extra: dict | None = None,
    ) -> TuningResult:  # fmt: skip
        """The result of a tuner's answer that names the episode which played it
        (``answer`` None: that episode's own gains or policy): its e_l^max history,
        applied gains and early end, as the referee recorded them. ``ValueError`` if no
        logged episode has that number or it played something else."""
        from agents.tuners.policies import ConstantGains, GainPolicy, as_policy

        found = [e for e in self.log if e.get("episode") == episode]
        if isinstance(episode, bool) or not found:
            raise ValueError(f"{method}: the answer names episode {episode!r}, which it did not "
                             f"play (episodes 0..{len(self.log) - 1})")  # fmt: skip
        entry = found[-1]
        k = entry["episode"]
        if entry.get("kind") == "closed_loop":  # a predictor's episode: the schedule it applied
            if answer is not None:
                raise ValueError(f"{method}: episode {episode} was played closed loop by a "
                                 "predictor; its answer is that episode (value None)")  # fmt: skip
            return TuningResult(
                method=method, seed=self.seed, gains=self.applied_of[k], e_max=self.e_max_of[k],
                diverged_at=entry["diverged_at"], trials_spent=self.spent, budget=self.budget,
                wall_time=wall_time, log=self.log,
                extra={"episode_seed": entry["episode_seed"], **dict(extra or {})},
            )  # fmt: skip
        if answer is None:
            answer = entry.get("policy", entry.get("gains"))
        spec = None
        if isinstance(answer, (GainPolicy, dict)):
            pol = as_policy(answer)
            spec = pol.to_dict()
            if isinstance(pol, ConstantGains):
                answer, spec = pol.value, None
        if spec is None:
            g = validate_gains(answer, parameter="the tuner's answer")
            played = entry.get("gains") == [float(x) for x in g]
        else:
            played = entry.get("policy") == spec
        if not played:
            raise ValueError(f"{method}: episode {episode} did not play the answer")
        return TuningResult(
            method=method, seed=self.seed,
            gains=self.applied_of[k] if spec is not None else g,
            e_max=self.e_max_of[k], diverged_at=entry["diverged_at"], trials_spent=self.spent,
            budget=self.budget, wall_time=wall_time, log=self.log,
            extra={"episode_seed": entry["episode_seed"], **dict(extra or {})}, policy=spec,
        )  # fmt: skip


def summary(e_max: np.ndarray, ended_at: int | None, floor_tol: float) -> dict[str, Any]:
    """Short JSON-friendly summary of one e_l^max history (``monotone``: strict)."""
    e = np.asarray(e_max, dtype=np.float64)
    ok = ended_at is None
    return {
        "e0": float(e[0]),
        "final": float(e[-1]),
        "peak": float(e.max()),
        "monotone": ok and is_monotone(e),
        "monotone_tol": bool(ok and is_monotone(e, floor_tol)),
        "diverged_at": ended_at,
    }
