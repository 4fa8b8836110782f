"""stable-baselines3 PPO, SAC and TD3 as tuners, in three action modes.

Hyperparameters live in ``agents/hyperparams/<algo>.yml``, one entry per env id
(rl-zoo style: ``n_timesteps``, ``policy``, ``n_envs``, ``policy_kwargs``, the
algorithm's own keys, and ``noise_type``/``noise_std`` for TD3). An RL agent is a tuner
like any other: it has ``search(task)`` and is run by the referee
(:func:`agents.tuners.plugins.referee`), which counts its trials. It trains on the
batched vector env the task hands out (:meth:`agents.tuners.plugins.Task.vector_env`,
every step of every sub-env one charged trial), selects a checkpoint on the task's
validation episodes if its loop asks for it (:meth:`~agents.tuners.plugins.Task.validate`,
charged), and answers with the trained policy's deterministic episode of ``horizon``
trials (``reset(seed=eval_seed)``, :meth:`~agents.tuners.plugins.Task.rollout`,
charged ``horizon``): the result's gains are the schedule it applied there. Training
gets what is left: ``total_timesteps`` is capped there and a callback stops collection
before a vector step would overspend it (PPO's ``n_steps`` and the off-policy
``learning_starts`` are shrunk so that small budgets still learn). Scoring the result
afterwards with the referee (:func:`agents.tuners.evaluate.evaluate`) is not charged,
as for every method.

The action mode and the residual mode's base gains and range are the agent's way of
acting, not the task (:data:`agents.tuners.protocol.INTERFACE_KEYS`): given among the
env kwargs of :meth:`RLTuner.tune` (or ``run_tuner``), they go to the agent's envs; the
task is the rest.

Logs: SB3's CSV logger (plus TensorBoard if installed and asked for) under
``out_dir/logs``; the model is saved as ``out_dir/model.zip`` and loads with
:func:`load_model`.
"""

from __future__ import annotations

import contextlib
import copy
import importlib.util
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path
from typing import Any

import numba
import numpy as np
import torch
import yaml
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger, make_output_format
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize
from torch import nn

from agents.tuners.hyperparams import tuned_hyperparams_sha256
from agents.tuners.plugins import Answer, SearchTuner
from agents.tuners.protocol import ENV_ID, INTERFACE_KEYS, BudgetExceeded

__all__ = [
    "ACTION_MODES",
    "ALGOS",
    "DEFAULT_TORCH_THREADS",
    "SETUPS",
    "BudgetCallback",
    "EndIsTerminal",
    "NormalizedPredictor",
    "RLTuner",
    "ValidationCallback",
    "load_hyperparams",
    "load_model",
    "torch_threads",
]

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "td3": TD3}
#: torch intra-op threads while tuning, per algorithm (``torch_threads()``). SAC and
#: TD3 train with 1 thread: 5-10 times faster under load and, checked on the digital
#: task (budget 1,000, seeds 0 and 1, and ``compare --quick --preset digital``), the
#: same results to the last bit as with torch's default. PPO keeps torch's default
#: (None): with 1 thread its results differ in the last bits, and the committed PPO
#: numbers were made with the default. The ``-tuned`` methods use 1 thread throughout,
#: as their search did.
DEFAULT_TORCH_THREADS: dict[str, int | None] = {"ppo": 1, "sac": 1, "td3": 1}
ACTION_MODES = ("absolute", "increment", "residual")
#: hyperparameter sets: ``default`` (``agents/hyperparams/<algo>.yml``), ``tuned`` (what
#: ``ilc-gym rl-search`` wrote, ``tuned/<algo>.yml``) and ``zoo`` (``zoo/<algo>.yml``: set
#: up as rl-zoo3 sets up low-dimensional continuous control; every choice and its
#: reason is in that file and in ``docs/study.md``)
SETUPS = ("default", "tuned", "zoo")
#: keys of a YAML entry that configure the training loop, not the algorithm
_LOOP_KEYS = ("normalize", "end_is_terminal", "warmup", "init_at_base", "validate_every",
              "validation_seeds")  # fmt: skip


def load_hyperparams(
    algo: str,
    env_id: str = ENV_ID,
    path: str | Path | None = None,
    *,
    tuned: bool = False,
    setup: str = "default",
) -> dict:
    """The hyperparameters of ``algo`` for ``env_id`` from its YAML file.

    ``path`` None reads the package's file of ``setup`` (one of ``SETUPS``): the default
    ``agents/hyperparams/<algo>.yml``, ``tuned`` the file that ``ilc-gym rl-search``
    wrote, ``agents/hyperparams/tuned/<algo>.yml`` (only the env ids it was searched
    on), or ``zoo`` the field-practice set ``agents/hyperparams/zoo/<algo>.yml``.
    ``tuned=True`` is ``setup="tuned"``.
    """
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    if setup not in SETUPS:
        raise ValueError(f"setup must be one of {SETUPS}, got {setup!r}")
    if tuned:
        setup = "tuned"
    if path is not None and setup != "default":
        raise ValueError("give either path or a setup (tuned), not both")
    if path is None:
        sub = () if setup == "default" else (setup,)
        parts = ("hyperparams", *sub, f"{algo}.yml")
        text = resources.files("agents").joinpath(*parts).read_text()
    else:
        text = Path(path).read_text()
    table = yaml.safe_load(text)
    if env_id not in table:
        which = "" if setup == "default" else f"{setup} "
        raise ValueError(
            f"env_id {env_id!r} not in the {which}{algo} hyperparameters ({sorted(table)})"
        )
    return dict(table[env_id])


class BudgetCallback(BaseCallback):
    """Stops training before the next vector step would pass ``budget`` env steps, and
    logs every finished training episode (its return and cumulative steps)."""

    def __init__(self, budget: int) -> None:
        super().__init__()
        self.budget = int(budget)
        self.episodes: list[dict[str, Any]] = []
        self._ret: np.ndarray | None = None

    def _on_step(self) -> bool:
        rewards = np.asarray(self.locals["rewards"], dtype=np.float64)
        dones = np.asarray(self.locals["dones"], dtype=bool)
        if self._ret is None:
            self._ret = np.zeros_like(rewards)
        self._ret += rewards
        for i in np.flatnonzero(dones):
            info = self.locals["infos"][i]
            self.episodes.append(
                {
                    "trials_spent": int(self.num_timesteps),
                    "score": float(self._ret[i]),
                    "final": float(info.get("e_max", np.nan)),
                    "gains": np.asarray(info.get("gains", np.full(4, np.nan))).tolist(),
                }
            )
            self._ret[i] = 0.0
        return self.num_timesteps + self.training_env.num_envs <= self.budget


class EndIsTerminal(VecEnvWrapper):
    """The budget's last trial is the episode's true end: reported as terminal, not as
    a time-limit truncation, so the agent does not bootstrap past it.

    Why: a tuner with a 40-trial budget stops at the 40th trial; nothing follows it, and
    the observation carries the trial fraction, so the end is part of the state (the
    time-aware case of Pardo et al., 2018, "Time limits in reinforcement learning").
    SB3 bootstraps where ``info["TimeLimit.truncated"]`` is True; this wrapper clears it.
    """

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self) -> tuple:
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if info.get("TimeLimit.truncated"):
                info["TimeLimit.truncated"] = False
        return obs, rewards, dones, infos


class NormalizedPredictor:
    """A trained policy as a predictor of raw observations: they are normalized with the
    ``VecNormalize`` statistics (mean, var, clip) it was trained with, then passed on.

    The statistics are plain arrays (kept in JSON, never pickled): ``obs_mean``,
    ``obs_var``, ``clip_obs`` and ``epsilon``."""

    def __init__(self, policy: Any, stats: dict[str, Any] | None) -> None:
        self.policy = policy
        self.stats = None if stats is None else {
            "obs_mean": np.asarray(stats["obs_mean"], dtype=np.float64),
            "obs_var": np.asarray(stats["obs_var"], dtype=np.float64),
            "clip_obs": float(stats["clip_obs"]), "epsilon": float(stats["epsilon"]),
        }  # fmt: skip

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.stats is None:
            return obs
        s = self.stats
        z = np.asarray(obs, dtype=np.float64) - s["obs_mean"]
        z /= np.sqrt(s["obs_var"] + s["epsilon"])
        return np.clip(z, -s["clip_obs"], s["clip_obs"]).astype(np.float32)

    def predict(self, observation: np.ndarray, *args: Any, **kwargs: Any) -> tuple:
        return self.policy.predict(self.normalize(observation), *args, **kwargs)


def normalizer_stats(vec: Any) -> dict[str, Any] | None:
    """The observation statistics of the ``VecNormalize`` in ``vec``'s wrapper chain
    (None without one), as JSON-ready lists."""
    while vec is not None and not isinstance(vec, VecNormalize):
        vec = getattr(vec, "venv", None)
    if vec is None or not vec.norm_obs:
        return None
    return {"obs_mean": vec.obs_rms.mean.tolist(), "obs_var": vec.obs_rms.var.tolist(),
            "obs_count": float(vec.obs_rms.count), "clip_obs": float(vec.clip_obs),
            "epsilon": float(vec.epsilon)}  # fmt: skip


class ValidationCallback(BaseCallback):
    """Every ``every`` training steps, the deterministic policy's mean return over the
    validation episodes, ``validate(predictor) -> returns`` (the task's
    :meth:`~agents.tuners.plugins.Task.validate`: held-out seeds that no training episode
    meets, each episode charged); keeps the parameters (and normalizer statistics) of
    the best one, for :meth:`restore_best`. Model selection on validation seeds only:
    the test set is not touched."""

    def __init__(self, every: int, validate: Callable[[Any], np.ndarray]) -> None:
        super().__init__()
        self.every = int(every)
        self.validate = validate
        self.curve: list[dict[str, Any]] = []
        self.best: tuple[float, int, dict, dict | None] | None = None
        self._next = 0

    def _evaluate(self) -> None:
        stats = normalizer_stats(self.training_env)
        pred = NormalizedPredictor(self.model.policy, stats)
        mean = float(np.mean(self.validate(pred)))
        step = int(self.num_timesteps)
        self.curve.append({"train_steps": step, "validation_mean": mean})
        if self.best is None or mean > self.best[0]:
            state = copy.deepcopy(self.model.policy.state_dict())
            self.best = (mean, step, state, stats)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._evaluate()
            self._next = self.num_timesteps + self.every
        return True

    def _on_training_end(self) -> None:
        if not self.curve or self.curve[-1]["train_steps"] != int(self.num_timesteps):
            self._evaluate()

    def restore_best(self) -> tuple[int, float, dict | None]:
        """Load the best parameters into the model; (their training steps, validation
        mean, normalizer statistics)."""
        assert self.best is not None, "no validation ran"
        mean, step, state, stats = self.best
        self.model.policy.load_state_dict(state)
        return step, mean, stats


class _PolicyWarmup:
    """SAC/TD3 whose warm-up (the first ``learning_starts`` steps, before any gradient
    step) acts with the policy's own noisy actions, not SB3's uniform draws over the
    whole action box: around a good base, uniform actions are random gains."""

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1):
        return super()._sample_action(0, action_noise, n_envs)  # type: ignore[misc]


class SACPolicyWarmup(_PolicyWarmup, SAC):
    """SAC with the policy's own actions in its warm-up."""


class TD3PolicyWarmup(_PolicyWarmup, TD3):
    """TD3 with the policy's (plus action noise) actions in its warm-up."""


def _init_at_base(model: BaseAlgorithm, algo: str, log_std_init: float | None) -> None:
    """Start the policy's mean action at 0, the residual mode's base gains: the last
    layer of the actor is scaled by 0.01 and its bias zeroed (PPO's orthogonal init
    already does this, with gain 0.01).

    SAC's log-std is a layer of its own (state-dependent; ``log_std_init`` sets it only
    with gSDE), whose random init gives a std near 1: it is scaled by 0.01 too, with
    its bias at ``log_std_init``, so SAC starts with the std it was given."""
    if algo == "ppo":
        return
    mu = model.actor.mu
    layers = [m for m in mu.modules() if isinstance(m, nn.Linear)]
    last = layers[-1]
    with torch.no_grad():
        last.weight.mul_(0.01)
        last.bias.zero_()
        if algo == "sac" and not model.actor.use_sde and log_std_init is not None:
            model.actor.log_std.weight.mul_(0.01)
            model.actor.log_std.bias.fill_(float(log_std_init))
    if algo == "td3":
        model.actor_target.load_state_dict(model.actor.state_dict())


def _build_kwargs(algo: str, hp: dict, n_timesteps: int, n_envs: int) -> dict:
    """Algorithm kwargs from the YAML entry, shrunk to fit ``n_timesteps``."""
    kw = dict(hp)
    noise_type = kw.pop("noise_type", None)
    noise_std = float(kw.pop("noise_std", 0.1))
    for key in _LOOP_KEYS:  # the training loop's, handled by RLTuner
        kw.pop(key, None)
    if algo == "ppo":
        n_steps = max(2, min(int(kw.get("n_steps", 2048)), n_timesteps // n_envs))
        kw["n_steps"] = n_steps
        rollout = n_steps * n_envs
        batch = max(2, min(int(kw.get("batch_size", 64)), rollout))
        while rollout % batch:  # SB3 wants minibatches that tile the rollout
            batch -= 1
        kw["batch_size"] = batch
    else:
        kw["learning_starts"] = min(int(kw.get("learning_starts", 100)), n_timesteps // 2)
        kw["batch_size"] = min(int(kw.get("batch_size", 256)), max(8, n_timesteps // 2))
    if noise_type == "normal":
        kw["action_noise"] = NormalActionNoise(np.zeros(4), noise_std * np.ones(4))
    elif noise_type is not None:
        raise ValueError(f"noise_type must be 'normal' or absent, got {noise_type!r}")
    return kw


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)`` (None: leave torch's setting),
    then restore the previous count.

    Why SAC and TD3 train with 1 (``DEFAULT_TORCH_THREADS``): the policies are
    small MLPs, where intra-op threads buy little, and torch's OpenMP workers wait for
    each other at every op. On a loaded machine (the numba kernel's threads, other
    jobs) a descheduled worker stalls every gradient step: SAC at a 1,000-trial budget
    on the digital task took 30-113 s with torch's default 2 threads against 4.5-10 s
    with 1, on the same 2 loaded cores, with the same result to the last bit (see
    ``experiments/results/rl_tuned_digital/README.md``).

    Why PPO does too: its results depend on the thread count (PPO at 1,000 trials on the
    digital task, seed 0, returned -13.28 with 1 thread and -14.23 with 2: its larger
    minibatch reductions are split across threads), so with torch's default, the
    machine's core count, the same seed would give other numbers on another machine.
    One thread everywhere makes every RL result a function of its seed alone.
    """
    if n is None:
        yield
        return
    # numba's OpenMP threading layer sets the OpenMP thread count, which torch shares,
    # when it starts its pool at the first parallel kernel call: start it now, so the
    # count set below survives the env's first step
    numba.get_num_threads()
    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def load_model(path: str | Path, algo: str) -> BaseAlgorithm:
    """Load a saved model (``.zip``) of ``algo`` on the CPU."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    return ALGOS[algo].load(str(path), device="cpu")


class RLTuner(SearchTuner):
    """An SB3 agent trained within the trial budget; result = its deterministic schedule.

    Args:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        action_mode: the env's ``"absolute"``, ``"increment"`` or ``"residual"`` mode (the
            residual mode needs ``base_gains`` among the env kwargs).
        hyperparams: overrides of the YAML entry (e.g. ``{"policy_kwargs": {"net_arch": [16]}}``).
        out_dir: where logs (CSV) and ``model.zip`` go (nothing is written without it).
        tensorboard: a folder: log the training curves to TensorBoard event files in
            ``tensorboard/{name}__seed{seed}`` (``tensorboard --logdir tensorboard``);
            True: in ``out_dir/logs``; None/False: no TensorBoard (needs the
            ``tensorboard`` package, in the ``rl`` extra).
        eval_seed: reset seed of the separate evaluation env.
        tuned: read the hyperparameters of ``ilc-gym rl-search``
            (``agents/hyperparams/tuned/<algo>.yml``) instead of the default file; the
            tuner is then named ``<algo>-tuned``.
        setup: the hyperparameter set (one of ``SETUPS``); ``"zoo"`` names the tuner
            ``<algo>-zoo`` and reads ``agents/hyperparams/zoo/<algo>.yml``, whose
            training-loop keys (``normalize``, ``end_is_terminal``, ``warmup``,
            ``init_at_base``, ``validate_every``, ``validation_seeds``) are applied
            here; any set may use them through ``hyperparams``.
        torch_threads: torch's intra-op threads while tuning (``torch_threads()``;
            None: torch's own setting; "default": ``DEFAULT_TORCH_THREADS``).
    """

    def __init__(
        self,
        algo: str = "ppo",
        action_mode: str = "absolute",
        *,
        hyperparams: dict[str, Any] | None = None,
        out_dir: str | Path | None = None,
        tensorboard: bool | str | Path | None = None,
        eval_seed: int = 0,
        verbose: int = 0,
        tuned: bool = False,
        torch_threads: int | str | None = "default",
        setup: str = "default",
    ) -> None:
        if algo not in ALGOS:
            raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
        if tensorboard and importlib.util.find_spec("tensorboard") is None:
            raise ValueError("tensorboard logging needs the tensorboard package (rl extra)")
        if tensorboard is True and out_dir is None:
            raise ValueError("tensorboard=True logs into out_dir/logs: give out_dir or a folder")
        self.algo = algo
        self.action_mode = action_mode
        if setup not in SETUPS:
            raise ValueError(f"setup must be one of {SETUPS}, got {setup!r}")
        if tuned and setup not in ("default", "tuned"):
            raise ValueError(f"give tuned=True or setup={setup!r}, not both")
        self.setup = "tuned" if tuned else setup
        self.tuned = self.setup == "tuned"
        if torch_threads == "default":
            torch_threads = DEFAULT_TORCH_THREADS[algo]
        if torch_threads is not None and (
            isinstance(torch_threads, (str, bool)) or int(torch_threads) < 1
        ):
            raise ValueError(
                f'torch_threads must be >= 1, None or "default", got {torch_threads!r}'
            )
        self.torch_threads = torch_threads
        base = algo if self.setup == "default" else f"{algo}-{self.setup}"
        suffix = {"absolute": "", "increment": "-inc", "residual": "-res"}[action_mode]
        self.name = base + suffix
        self.overrides = dict(hyperparams or {})
        self.out_dir = None if out_dir is None else Path(out_dir)
        #: True: TensorBoard next to the CSV log; a folder: one run folder in it per tune()
        self.tensorboard = tensorboard if tensorboard is True else (
            Path(tensorboard) if tensorboard else None
        )  # fmt: skip
        self.eval_seed = int(eval_seed)
        self.verbose = int(verbose)
        self.model: BaseAlgorithm | None = None
        #: the trained policy as a predictor of raw observations (a
        #: ``NormalizedPredictor``: observations normalized inside), after ``tune``
        self.predictor: Any = None
        #: the residual mode's ``base_gains`` and ``residual_decades`` for the agent's envs
        #: (:meth:`take_interface` takes them from the env kwargs)
        self.interface: dict[str, Any] = {}

    def take_interface(self, env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
        """Split ``env_kwargs`` into the task (returned) and this agent's way of acting
        (``base_gains``, ``residual_decades``: kept for its envs; an ``action_mode``
        other than the agent's is refused)."""
        kw = dict(env_kwargs or {})
        mode = kw.pop("action_mode", self.action_mode)
        if mode != self.action_mode:
            raise ValueError(f"env_kwargs['action_mode'] is {mode!r}, but {self.name} acts in "
                             f"the {self.action_mode!r} mode")  # fmt: skip
        for key in INTERFACE_KEYS:
            if key in kw:
                self.interface[key] = kw.pop(key)
        return kw

    def search(self, task: Any) -> Answer:
        """Train on the task's charged vector env (:meth:`agents.tuners.plugins.Task.vector_env`),
        select a checkpoint on its validation episodes if the loop asks for it, then play
        the trained policy's deterministic episode (reset seed ``eval_seed``): that
        episode is the answer."""
        with torch_threads(self.torch_threads):
            return self._search(task)

    def _search(self, task: Any) -> Answer:
        interface = {**self.interface, "action_mode": self.action_mode}
        budget, seed, horizon = task.budget, task.seed, task.horizon
        # deep copy: SB3 writes into policy_kwargs (e.g. SAC adds use_sde)
        table = load_hyperparams(self.algo, task.env_id, setup=self.setup)
        hp = copy.deepcopy({**table, **self.overrides})
        loop = {k: hp.pop(k) for k in _LOOP_KEYS if k in hp}
        policy = hp.pop("policy", "MlpPolicy")
        validating = bool(loop.get("validate_every"))
        n_timesteps = int(hp.pop("n_timesteps"))
        val_cost = 0
        if validating:  # every validation episode is charged: reserve them
            every = int(loop["validate_every"])
            per = task.validation_size(loop.get("validation_seeds")) * horizon
            val_cost = (-(-min(n_timesteps, int(budget)) // every) + 1) * per
        train_budget = int(budget) - horizon - val_cost  # the evaluation episode too
        n_timesteps = min(n_timesteps, train_budget)
        n_envs = min(int(hp.pop("n_envs", 8)), n_timesteps)
        if n_envs < 1:
            raise BudgetExceeded(
                f"{self.name}: budget {budget} allows no training step besides the "
                f"{horizon}-trial evaluation episode"
            )
        kw = _build_kwargs(self.algo, hp, n_timesteps, n_envs)
        # VecMonitor: episode returns in SB3's logs (rollout/ep_rew_mean); numbers unchanged
        vec = VecMonitor(task.vector_env(n_envs, **interface))
        if loop.get("end_is_terminal"):
            vec = EndIsTerminal(vec)
        norm = loop.get("normalize")
        if norm:
            vec = VecNormalize(vec, norm_obs=bool(norm.get("obs", True)),
                               norm_reward=bool(norm.get("reward", True)),
                               clip_obs=float(norm.get("clip_obs", 10.0)),
                               gamma=float(kw.get("gamma", 0.99)))  # fmt: skip
        cls = ALGOS[self.algo]
        if loop.get("warmup", "uniform") == "policy" and self.algo != "ppo":
            cls = {"sac": SACPolicyWarmup, "td3": TD3PolicyWarmup}[self.algo]
        model = cls(policy, vec, seed=seed, device="cpu", verbose=self.verbose, **kw)
        if loop.get("init_at_base"):
            _init_at_base(model, self.algo, kw.get("policy_kwargs", {}).get("log_std_init"))
        formats = []
        if self.out_dir is not None:
            formats.append(make_output_format("csv", str(self.out_dir / "logs")))
        if self.tensorboard is True:
            formats.append(make_output_format("tensorboard", str(self.out_dir / "logs")))
        elif self.tensorboard is not None:
            run = self.tensorboard / f"{self.name}__seed{int(seed)}"
            formats.append(make_output_format("tensorboard", str(run)))
        if formats:
            model.set_logger(Logger(folder=None, output_formats=formats))
        cb = BudgetCallback(train_budget)
        vcb = None
        if validating:
            n_val = loop.get("validation_seeds")
            vcb = ValidationCallback(
                int(loop["validate_every"]), lambda p: task.validate(p, n_val, **interface)
            )
        spent0 = task.spent
        try:
            model.learn(total_timesteps=n_timesteps, callback=[cb, vcb] if vcb else cb)
        finally:
            vec.close()
            model.logger.close()  # flush and close the CSV (and TensorBoard) files
        stats = normalizer_stats(vec)
        selected: dict[str, Any] = {}
        if vcb is not None:
            step, mean, stats = vcb.restore_best()
            selected = {
                "validation_curve": vcb.curve, "selected_train_steps": step,
                "selected_validation_mean": mean,
                "validation_trials": task.spent - spent0 - int(model.num_timesteps),
            }  # fmt: skip
        self.model = model
        extra: dict[str, Any] = {
            "algo": self.algo,
            "action_mode": self.action_mode,
            "n_envs": n_envs,
            "train_steps": int(model.num_timesteps),
            "eval_trials": horizon,
            "eval_seed": self.eval_seed,
            "hyperparams": {k: v for k, v in kw.items() if k != "action_noise"},
        }
        if loop:  # only then: the default methods' results stay byte for byte
            extra["loop"] = loop
            extra["normalizer"] = stats
            extra.update(selected)
        if self.tuned:  # only then: the default methods' results stay byte for byte
            extra["hyperparams_file"] = f"agents/hyperparams/tuned/{self.algo}.yml"
            extra["hyperparams_sha256"] = tuned_hyperparams_sha256(self.algo)
        if self.out_dir is not None:
            from agents.tuners.model_files import save_model

            rec = save_model(model, self.out_dir, "model.zip")  # atomic, with its sha256
            extra["model_path"] = str(self.out_dir / rec["path"])
            extra["model_sha256"] = rec["sha256"]
        self.predictor = NormalizedPredictor(model, stats)
        episode = task.rollout(self.predictor, self.eval_seed, **interface)
        return Answer(episode=episode, extra=extra)
