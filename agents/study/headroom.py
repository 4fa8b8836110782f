"""``ilc-gym headroom``: where can learning to tune pay on a family of robots?

On the robot family of :mod:`ilc_gym.physics.family` (env option ``robot_family``, digital task
by default) the study measures, on the fixed held-out draws 0 .. ``n_heldout - 1``:

1. **robust** constant gains: CMA-ES (the ``cmaes`` package, Optuna's CMA-ES backend,
   run ask/tell so a generation is one batched env call) on the mean return over a
   fixed set of ``n_train`` *training* robots (``robot_family="train"`` reset with
   seeds ``TRAIN_SEED + j``), warm-started at the nominal task's best gains
   :data:`NOMINAL_BEST` (the ridge Kp ~ Lp, README sensitivity table);
2. **oracle** gains per held-out draw: CMA-ES on that draw alone
   (``robot_family="heldout", heldout_index=i``), warm-started at the robust gains,
   with the robust and nominal gains among its candidates, on ``oracle_seeds`` search
   episodes per candidate (seeds ``ORACLE_SEED + j``);
3. the **saturation rules**: play the robust gains; if their trial 0 saturates
   (``info["n_torque_violations"] > 0``: "saturation-rule", the one-line rule;
   or at more than a share theta of its samples: "saturation-rule-fit"), switch to
   softer gains from trial 1 on. Soft gains (one of :data:`SOFT_FACTORS` x robust) and
   theta are fitted on ``n_rule_pool`` training robots (seeds ``RULE_SEED + j``) only;
4. **tuners from scratch** on each held-out draw with ``tuner_budget`` trials
   (:func:`agents.tuners.methods.run_tuner`, env kwargs selecting the draw), and **meta-trained
   RL** (``meta_methods``, default PPO): each agent trained on ``robot_family="train"``
   for ``ppo_timesteps`` steps (:func:`agents.tuners.methods.make_tuner`, so ``ppo-tuned`` etc. use
   the hyperparameters that ``ilc-gym rl-search`` found on training robots), then
   deployed on every held-out draw with no further tuning (its deterministic policy
   chooses each trial's gains from the observations). Row ``<method>-meta``.

Every method is then scored on the same ``eval_seeds`` episodes per draw (seeds
``EVAL_SEED + j``: common encoder offsets and noise, disjoint from every search seed),
so the oracle's search luck does not count. Headroom = oracle - robust per draw; a
method's gain = method - robust; its share = mean gain / mean headroom. Everything
reaches the task through the env (:func:`agents.tuners.budget.replay` / ``play``).

Outputs in ``--out``: ``headroom.md`` (tables), ``headroom.json`` (every number),
``oracle_gains.json`` (the per-draw oracles), ``headroom.png`` (headroom per draw
against the draw's peak torque ratio, and the performance profile), ``command.txt``;
finished pieces under ``jobs/`` (atomic JSON, :class:`agents.study.jobstore.JobStore`), so
rerunning the same command resumes it.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.study.jobstore import JobStore, check_out_dir, prepare_out
from agents.study.options import (
    check_extras,
    check_int_option,
    check_seed_option,
    check_total,
    method_option,
    refuse_unless,
)
from agents.tuners.budget import make_vec, play, replay
from agents.tuners.methods import RL_METHODS, file_key, make_tuner, run_tuner
from agents.tuners.policies import TRUST_CODE_HELP
from agents.tuners.protocol import EnvConfig, task_constants
from ilc_gym.cli.options import add_env_option
from ilc_gym.common.cli import Parser, UsageError
from ilc_gym.common.folder import atomic_write_text, command_locks
from ilc_gym.common.validate import (
    BUDGET_MAX,
    EPISODES_MAX,
    GENERATIONS_MAX,
    POPSIZE_MAX,
    STUDY_TRIALS_MAX,
)
from ilc_gym.envs.splits import FAMILY_TEST_DRAWS, FAMILY_TEST_SEEDS

__all__ = [
    "DIGITAL_ID",
    "NOMINAL_BEST",
    "SOFT_FACTORS",
    "HeadroomConfig",
    "main",
    "run_study",
]

DIGITAL_ID = "TT3000DigitalILC-v0"
#: [Kp 1/s^2, Kv 1/s, Lp 1/s^2, Lv 1/s] the nominal digital task's best constant gains
NOMINAL_BEST = (3700.0, 107.0, 4000.0, 43.0)
#: softer candidates of the saturation rule: factors on (Kp, Kv, Lp, Lv) of the robust gains
SOFT_FACTORS = (
    (0.5, 0.5, 0.5, 0.5), (0.25, 0.25, 0.25, 0.25), (0.125, 0.125, 0.125, 0.125),
    (1.0, 1.0, 0.5, 0.5), (1.0, 1.0, 0.25, 0.25), (0.5, 0.5, 1.0, 1.0),
)  # fmt: skip
TRAIN_SEED, RULE_SEED, ORACLE_SEED = 7_000, 8_000, 5_000
EVAL_SEED = FAMILY_TEST_SEEDS[0]  # the family's test seeds (ilc_gym.envs.splits)
TUNERS = ("heuristic", "grid", "optuna-cmaes", "optuna-tpe")


@dataclass
class HeadroomConfig:
    """Sizes of the study (the defaults run in about 15 minutes on a loaded 2-core box)."""

    env_id: str = DIGITAL_ID
    """the task (``robot_family`` is set by the study)"""
    n_heldout: int = FAMILY_TEST_DRAWS
    """held-out draws 0 .. n_heldout - 1 of the fixed set (ilc_gym.physics.family); the
    default is the family's whole test set (ilc_gym.envs.splits)"""
    n_train: int = 8
    """training robots of the robust gains' objective"""
    n_rule_pool: int = 24
    """training robots probed (trial 0) to choose the saturation rule's soft gains"""
    eval_seeds: int = len(FAMILY_TEST_SEEDS)
    """evaluation episodes per method and draw (common seeds, from the family's first test
    seed on)"""
    popsize: int = 6
    """CMA-ES population (robust and oracle searches)"""
    robust_generations: int = 8
    """CMA-ES generations of the robust search"""
    oracle_generations: int = 6
    """CMA-ES generations of each oracle search"""
    oracle_seeds: int = 1
    """search episodes per oracle candidate"""
    sigma0: float = 0.15
    """CMA-ES initial step in action coordinates (0.15 = 0.45 decade of gain)"""
    tuners: tuple[str, ...] = TUNERS
    """tuners run from scratch on every held-out draw"""
    tuner_budget: int = 600
    """ILC trials per tuner run"""
    tuner_seed: int = 0
    """seed of the tuner runs and of PPO"""
    ppo_timesteps: int = 16_384
    """training steps (ILC trials) of every meta-trained RL agent on training robots (named
    for the first one, PPO); 0: no meta-trained RL"""
    meta_methods: tuple[str, ...] = ("ppo",)
    """RL methods (:data:`agents.tuners.methods.RL_METHODS`) meta-trained on training robots; more
    may be added on a rerun (the pieces already run are kept)"""
    horizon: int = field(default=40, init=False)
    """trials per episode (the env's default budget)"""

    def env_kwargs(self, split: str, index: int | None = None, **extra: Any) -> dict[str, Any]:
        kw: dict[str, Any] = {"env_id": self.env_id, "robot_family": split, **extra}
        if index is not None:
            kw["heldout_index"] = int(index)
        return kw


# -- episodes through the env -------------------------------------------------------------
def _episodes(kw: dict[str, Any], gains: np.ndarray, seeds: list[int]) -> Any:
    """Constant gains (B, 4) or schedules (B, horizon, 4), one episode per seed."""
    cfg = EnvConfig.from_env_kwargs(kw)
    space, _, bound = task_constants(cfg)
    venv = make_vec(cfg, len(seeds))
    try:
        return replay(venv, space, np.asarray(gains, np.float64), seeds, cfg.horizon, bound)
    finally:
        venv.close()


def _mean_return(kw: dict[str, Any], seeds: list[int]) -> Any:
    """``score(gains (B, 4)) -> (B,)``: each gains' mean return over episodes ``seeds``
    (one batched env call; the same seeds for every candidate)."""

    def score(g: np.ndarray) -> np.ndarray:
        ep = _episodes(kw, np.repeat(g, len(seeds), axis=0), seeds * len(g))
        return ep.returns.reshape(len(g), len(seeds)).mean(axis=1)

    return score


def _runs_sims(venv: Any) -> list[Any]:
    """The simulators of a vector env's sub-envs (after reset): batched or sync."""
    envs = getattr(venv, "envs", None)
    if envs is not None:  # Gymnasium's SyncVectorEnv over single envs
        return [e.unwrapped.run.sims[0] if hasattr(e.unwrapped.run, "sims")
                else e.unwrapped.run.sim for e in envs]  # fmt: skip
    run = venv.unwrapped.run
    return run.sims if hasattr(run, "sims") else [run.sim] * run.n_runs


def trial0_saturation(kw: dict[str, Any], gains: np.ndarray, seeds: list[int]) -> np.ndarray:
    """(B,) share of trial 0's samples at which ``gains`` ask for more than U_max
    (eq. 1; ``info["n_torque_violations"]`` / samples), on episode ``seeds``."""
    cfg = EnvConfig.from_env_kwargs({**kw, "budget": 1})
    space = task_constants(cfg)[0]
    venv = make_vec(cfg, len(seeds))
    try:
        venv.reset(seed=list(seeds))
        n = np.array([sim.n_samples for sim in _runs_sims(venv)], dtype=np.float64)
        action = np.tile(space.to_action(np.asarray(gains, np.float64)), (len(seeds), 1))
        info = venv.step(action.astype(np.float32))[4]
        counts = info["final_info"]["n_torque_violations"] if "final_info" in info else None
        if counts is None:
            counts = info["n_torque_violations"]
        return np.asarray(counts, dtype=np.float64) / n
    finally:
        venv.close()


def rule_returns(
    kw: dict[str, Any], robust: np.ndarray, soft: np.ndarray, frac: np.ndarray,
    theta: float, robust_returns: np.ndarray, seeds: list[int], horizon: int,
) -> np.ndarray:  # fmt: skip
    """Returns of the rule "robust gains; if trial 0 saturates at more than ``theta`` of
    its samples, ``soft`` gains from trial 1 on" on episode ``seeds``."""
    switch = frac > theta
    out = np.asarray(robust_returns, np.float64).copy()
    if switch.any() and not np.array_equal(soft, robust):
        sched = np.tile(soft, (horizon, 1))
        sched[0] = robust  # trial 0 is the probe, with the robust gains
        idx = np.flatnonzero(switch)
        ep = _episodes(kw, np.repeat(sched[None], len(idx), axis=0), [seeds[k] for k in idx])
        out[idx] = ep.returns
    return out


def _space(cfg: HeadroomConfig) -> Any:
    """The task's gain space (the nominal env's: no robot is built for it)."""
    return task_constants(EnvConfig.from_env_kwargs({"env_id": cfg.env_id}))[0]


def cma_search(
    score: Any, x0: np.ndarray, cfg: HeadroomConfig, generations: int, seed: int,
    extra: list[np.ndarray],
) -> dict[str, Any]:  # fmt: skip
    """Maximize ``score(gains (B, 4)) -> (B,)`` by CMA-ES in action coordinates.

    ``extra`` gains are scored first (warm starts); returns the best gains, its score
    and the history (gains, score) of every candidate."""
    from cmaes import CMA

    space = _space(cfg)
    hist_g = [np.asarray(g, np.float64) for g in extra]
    hist_s = list(score(np.stack(hist_g))) if hist_g else []
    bounds = np.array([[-1.0, 1.0]] * 4)
    opt = CMA(mean=np.asarray(x0, np.float64), sigma=cfg.sigma0, bounds=bounds, seed=seed,
              population_size=cfg.popsize)  # fmt: skip
    for _ in range(generations):
        xs = [opt.ask() for _ in range(opt.population_size)]
        g = np.stack([space.to_gains(x) for x in xs])
        s = np.asarray(score(g), np.float64)
        opt.tell([(x, -float(v)) for x, v in zip(xs, s, strict=True)])
        hist_g += list(g)
        hist_s += list(s)
    best = int(np.argmax(hist_s))
    history = [{"gains": g.tolist(), "score": float(v)}
               for g, v in zip(hist_g, hist_s, strict=True)]  # fmt: skip
    return {"gains": hist_g[best].tolist(), "search_score": float(hist_s[best]),
            "n_candidates": len(hist_s), "history": history}  # fmt: skip


# -- the pieces ---------------------------------------------------------------------------
def robust_piece(cfg: HeadroomConfig) -> dict[str, Any]:
    """The single robust constant gains: best mean return over the training robots."""
    seeds = [TRAIN_SEED + j for j in range(cfg.n_train)]
    score = _mean_return(cfg.env_kwargs("train"), seeds)

    space = _space(cfg)
    res = cma_search(score, space.to_action(NOMINAL_BEST).astype(np.float64), cfg,
                     cfg.robust_generations, 1, [np.array(NOMINAL_BEST)])  # fmt: skip
    return {**res, "train_seeds": seeds}


def rule_piece(cfg: HeadroomConfig, robust: np.ndarray) -> dict[str, Any]:
    """The saturation rules, fitted on training robots only (``n_rule_pool`` robots).

    Every candidate c of :data:`SOFT_FACTORS` x robust is played as [robust, c, c, ...]
    on every pool robot. ``one_line``: switch whenever trial 0 saturates at all
    (theta = 0), with the c of the best pool mean. ``fitted``: the threshold theta on
    trial 0's saturated share of samples and c of the best pool mean (theta = inf, never
    switch, is among the choices, so on the pool it is never worse than robust).
    """
    seeds = [RULE_SEED + j for j in range(cfg.n_rule_pool)]
    kw = cfg.env_kwargs("train")
    frac = trial0_saturation(kw, robust, seeds)
    cands = [robust, *[robust * np.array(f) for f in SOFT_FACTORS]]
    returns = np.zeros((len(cands), len(seeds)))
    for k, c in enumerate(cands):
        sched = np.tile(c, (cfg.horizon, 1))
        sched[0] = robust
        returns[k] = _episodes(kw, np.repeat(sched[None], len(seeds), axis=0), seeds).returns

    def value(theta: float, k: int) -> float:
        return float(np.where(frac > theta, returns[k], returns[0]).mean())

    k1 = max(range(len(cands)), key=lambda k: value(0.0, k))
    thetas = [0.0, *sorted(set(frac.tolist())), float("inf")]
    theta, k2 = max(((t, k) for t in thetas for k in range(len(cands))),
                    key=lambda tk: value(*tk))  # fmt: skip
    return {
        "one_line": {"theta": 0.0, "soft_gains": cands[k1].tolist(), "pool_mean": value(0.0, k1)},
        "fitted": {"theta": theta if np.isfinite(theta) else None,
                   "soft_gains": cands[k2].tolist(), "pool_mean": value(theta, k2)},
        "robust_pool_mean": float(returns[0].mean()), "pool_seeds": seeds,
        "trial0_saturated_share": frac.tolist(),
        "candidate_factors": [list(f) for f in SOFT_FACTORS],
        "pool_returns_robust_then_candidates": returns.tolist(),
    }  # fmt: skip


def oracle_piece(
    cfg: HeadroomConfig, i: int, robust: np.ndarray, softs: list[np.ndarray]
) -> dict[str, Any]:
    """Held-out draw ``i``'s own best constant gains (its search seeds only): CMA-ES
    from the best of the robust, nominal and the rules' soft gains (candidates too)."""
    seeds = [ORACLE_SEED + j for j in range(cfg.oracle_seeds)]
    score = _mean_return(cfg.env_kwargs("heldout", i), seeds)

    space = _space(cfg)
    starts = [robust, np.array(NOMINAL_BEST)]
    starts += [g for g in softs if not any(np.array_equal(g, h) for h in starts)]
    first = score(np.stack(starts))
    x0 = space.to_action(starts[int(np.argmax(first))]).astype(np.float64)
    res = cma_search(score, x0, cfg, cfg.oracle_generations, 100 + i, [])
    hist = [{"gains": g.tolist(), "score": float(v)} for g, v in zip(starts, first, strict=True)]
    res["history"] = hist + res["history"]
    res["n_candidates"] = len(res["history"])
    if float(first.max()) >= res["search_score"]:  # a start beat every CMA-ES candidate
        k = int(np.argmax(first))
        res["gains"], res["search_score"] = starts[k].tolist(), float(first[k])
    return {**res, "heldout_index": i, "search_seeds": seeds}


def tuner_piece(cfg: HeadroomConfig, method: str, i: int) -> dict[str, Any]:
    """``method`` tuning held-out draw ``i`` from scratch within ``tuner_budget``."""
    res = run_tuner(method, cfg.tuner_budget, cfg.tuner_seed, cfg.env_kwargs("heldout", i))
    g = np.asarray(res.gains)
    return {"gains": (g[-1] if g.ndim == 2 else g).tolist(), "trials_spent": res.trials_spent,
            "wall_time": res.wall_time}  # fmt: skip


def _meta_dir(method: str) -> str:
    """Model folder of a meta-trained method under ``--out`` (PPO's predates the others)."""
    return "ppo" if method == "ppo" else f"meta/{method}"


def _meta_key(method: str) -> str:
    return "ppo" if method == "ppo" else f"meta__{method}"


def meta_piece(cfg: HeadroomConfig, out: Path, method: str = "ppo") -> dict[str, Any]:
    """RL ``method`` meta-trained on training robots (``robot_family="train"``); model saved
    (atomically, :func:`agents.tuners.model_files.save_model`) with its sha256."""
    from agents.tuners.model_files import save_model

    tuner = make_tuner(method, out_dir=out / _meta_dir(method))
    res = tuner.tune(cfg.ppo_timesteps + cfg.horizon, cfg.tuner_seed, cfg.env_kwargs("train"))
    rec = save_model(tuner.model, out, f"{_meta_dir(method)}/model.zip")  # type: ignore[attr-defined]
    return {"model_path": rec["path"], "model_sha256": rec["sha256"],
            "train_steps": res.extra["train_steps"], "wall_time": res.wall_time}  # fmt: skip


def _eval_key(method: str, i: int) -> str:
    """The piece holding meta-trained ``method``'s returns on draw ``i`` (PPO's are in the
    draw's evaluation, it came first)."""
    return f"eval__d{i}" if method == "ppo" else f"meta_eval__{method}__d{i}"


def _model_record(job: dict[str, Any]) -> dict[str, Any]:
    """The model record (:mod:`agents.tuners.model_files`) of a meta piece's job."""
    return {"path": job.get("model_path"), "sha256": job.get("model_sha256")}


def ppo_piece(cfg: HeadroomConfig, out: Path) -> dict[str, Any]:
    """PPO meta-trained on training robots: :func:`meta_piece` of ``"ppo"``."""
    return meta_piece(cfg, out, "ppo")


def _policy_returns(cfg: HeadroomConfig, i: int, policy: Any) -> list[float]:
    """A trained policy's returns on draw ``i``'s evaluation episodes."""
    seeds = [EVAL_SEED + j for j in range(cfg.eval_seeds)]
    cfg_e = EnvConfig.from_env_kwargs(cfg.env_kwargs("heldout", i))
    bound = task_constants(cfg_e)[2]
    venv = make_vec(cfg_e, len(seeds))
    try:
        ep = play(venv, seeds, cfg.horizon,
                  lambda _l, obs: np.asarray(policy.predict(obs, deterministic=True)[0],
                                             np.float32), bound)  # fmt: skip
    finally:
        venv.close()
    return ep.returns.tolist()


def eval_piece(
    cfg: HeadroomConfig, i: int, gains: dict[str, np.ndarray], rules: dict[str, Any],
    policy: Any | None,
) -> dict[str, Any]:  # fmt: skip
    """Every method's returns on draw ``i``'s evaluation episodes (common seeds)."""
    from ilc_gym.physics import family

    seeds = [EVAL_SEED + j for j in range(cfg.eval_seeds)]
    kw = cfg.env_kwargs("heldout", i)
    names = list(gains)
    g = np.stack([gains[m] for m in names])
    ep = _episodes(kw, np.repeat(g, len(seeds), axis=0), seeds * len(names))
    ret = {m: ep.returns[k * len(seeds) : (k + 1) * len(seeds)].tolist()
           for k, m in enumerate(names)}  # fmt: skip
    robust = gains["robust"]
    frac = trial0_saturation(kw, robust, seeds)
    for name, key in (("saturation-rule", "one_line"), ("saturation-rule-fit", "fitted")):
        r = rules[key]
        theta = float("inf") if r["theta"] is None else r["theta"]
        ret[name] = rule_returns(kw, robust, np.array(r["soft_gains"]), frac, theta,
                                 np.array(ret["robust"]), seeds, cfg.horizon).tolist()  # fmt: skip
    if policy is not None:
        ret["ppo-meta"] = _policy_returns(cfg, i, policy)
    d = family.heldout_draw(i)
    u_max = np.asarray(family.DEFAULT_FAMILY.torque_limits)
    return {
        "heldout_index": i, "returns": ret, "eval_seeds": seeds,
        "trial0_saturates": (frac > 0).tolist(), "trial0_saturated_share": frac.tolist(),
        "robust_saturates": bool(ep.saturated[: len(seeds)].any()),
        "peak_torque_ratio": float(np.max(family.peak_torque(d) / u_max)), "draw": d.to_dict(),
    }  # fmt: skip


def run_study(
    cfg: HeadroomConfig, out: Path, *, progress: bool = True, trust_code: bool = False
) -> list[dict[str, Any]]:
    """Run (or resume) every piece under ``out/jobs``; return the per-draw evaluations.

    A meta-trained model is loaded only by its job's path inside ``out`` and only if
    its sha256 is the recorded one (``trust_code``: also one recorded without a sha256,
    by an older version); every record is checked before any evaluation runs. A model
    whose evaluations are all finished is not read at all (models are not committed, so
    a committed report re-renders from its pieces alone).
    """
    from agents.tuners.model_files import check_model_record, load_model_checked

    store = JobStore(out / "jobs")
    t_start = time.perf_counter()
    metas = list(cfg.meta_methods) if cfg.ppo_timesteps > 0 else []
    n_pieces = 2 + cfg.n_heldout * (2 + len(cfg.tuners)) + len(metas)
    n_pieces += cfg.n_heldout * len([m for m in metas if m != "ppo"])
    done = [0]

    def piece(key: str, job: Any) -> Any:
        t0 = time.perf_counter()

        def timed() -> Any:
            return {**job(), "piece_wall_time": time.perf_counter() - t0}

        res, ran = store.run(key, timed)
        done[0] += 1
        if progress:
            state = f"{time.perf_counter() - t0:.1f} s" if ran else "done before, skipped"
            total = time.perf_counter() - t_start
            print(f"[{done[0]}/{n_pieces}] {key} ({state}; total {total:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip
        return res

    robust = np.array(piece("robust", lambda: robust_piece(cfg))["gains"])
    rules = piece("rule", lambda: rule_piece(cfg, robust))
    softs = [np.array(rules[k]["soft_gains"]) for k in ("one_line", "fitted")]
    policies: dict[str, Any] = {}
    trained = {m: piece(_meta_key(m), lambda m=m: meta_piece(cfg, out, m)) for m in metas}
    for m, job in trained.items():  # refused here, before any evaluation, not midway
        # A model is read only if an evaluation still to run needs it: a folder whose
        # evaluations are all done (a committed report, whose models are not committed)
        # re-renders without its models; its records are still checked, reading nothing.
        needed = any(not store.done(_eval_key(m, i)) for i in range(cfg.n_heldout))
        try:
            check_model_record(out, _model_record(job), trust_code=trust_code, file=needed)
        except ValueError as exc:
            raise ValueError(f"jobs/{_meta_key(m)}.json: {exc}") from None

    def policy(m: str = "ppo") -> Any | None:  # loaded only when an evaluation needs it
        if m in trained and m not in policies:
            policies[m] = load_model_checked(out, _model_record(trained[m]),
                                             m.removesuffix("-tuned"),
                                             trust_code=trust_code)  # fmt: skip
        return policies.get(m)

    evals = []
    for i in range(cfg.n_heldout):
        gains = {"robust": robust, "nominal-best": np.array(NOMINAL_BEST)}
        gains["oracle"] = np.array(
            piece(f"oracle__d{i}", lambda i=i: oracle_piece(cfg, i, robust, softs))["gains"]
        )
        for m in cfg.tuners:
            r = piece(f"tune__{file_key(m)}__d{i}", lambda m=m, i=i: tuner_piece(cfg, m, i))
            gains[m] = np.array(r["gains"])
        ev = piece(f"eval__d{i}", lambda i=i, g=gains: eval_piece(cfg, i, g, rules, policy()))
        for m in metas:
            if m != "ppo":  # PPO's returns are in eval__d{i} (it came first)

                def returns(m: str = m, i: int = i) -> dict[str, Any]:
                    return {"returns": _policy_returns(cfg, i, policy(m))}

                r = piece(_eval_key(m, i), returns)
                ev = {**ev, "returns": {**ev["returns"], f"{m}-meta": r["returns"]}}
        evals.append(ev)
    return evals


def _config(args: argparse.Namespace, d: HeadroomConfig) -> HeadroomConfig:
    """The study's sizes from the parsed options, each checked (bounds, the options that
    would do nothing, the whole cost) before anything touches ``--out``."""
    from ilc_gym.physics.family import DEFAULT_FAMILY

    tuners = tuple(args.tuners)
    meta = tuple(dict.fromkeys(d.meta_methods if args.meta_methods is None
                               else args.meta_methods))  # fmt: skip
    refuse_unless(args.tuner_budget is not None, "--tuner-budget", bool(tuners),
                  "with --tuners (none are given)")  # fmt: skip
    refuse_unless(args.ppo_timesteps is not None, "--ppo-timesteps", bool(meta),
                  "with --meta-methods (none are given)")  # fmt: skip
    args.tuner_budget = d.tuner_budget if args.tuner_budget is None else args.tuner_budget
    args.ppo_timesteps = d.ppo_timesteps if args.ppo_timesteps is None else args.ppo_timesteps
    check_int_option(args.n_heldout, "--n-heldout", 1, DEFAULT_FAMILY.n_heldout,
                     why="the family's held-out draws")  # fmt: skip
    for name in ("n_train", "n_rule_pool", "eval_seeds", "oracle_seeds"):
        check_int_option(getattr(args, name), f"--{name.replace('_', '-')}", 1, EPISODES_MAX)
    check_int_option(args.robust_generations, "--robust-generations", 0, GENERATIONS_MAX)
    check_int_option(args.oracle_generations, "--oracle-generations", 1, GENERATIONS_MAX,
                     why="an oracle is the best candidate of its search")  # fmt: skip
    check_int_option(args.popsize, "--popsize", 2, POPSIZE_MAX)
    check_int_option(args.tuner_budget, "--tuner-budget", d.horizon if tuners else 1,
                     BUDGET_MAX, why="trials per tuner run, at least one episode")  # fmt: skip
    check_int_option(args.ppo_timesteps, "--ppo-timesteps", 0, BUDGET_MAX)
    refuse_unless(bool(args.meta_methods) and args.ppo_timesteps == 0, "--meta-methods",
                  False, "with --ppo-timesteps > 0 (0 trains no RL agent)")  # fmt: skip
    check_seed_option(args.tuner_seed, "--tuner-seed")
    batch = args.popsize * max(args.n_train, args.oracle_seeds)
    why = "times --n-train or --oracle-seeds: one batched call's episodes"
    check_int_option(batch, "--popsize", high=EPISODES_MAX, why=why)
    check_extras([*tuners, *meta], "--tuners/--meta-methods")
    h = d.horizon
    total = ((args.robust_generations * args.popsize + 1) * args.n_train * h
             + args.n_heldout * args.oracle_generations * args.popsize * args.oracle_seeds * h
             + args.n_heldout * len(tuners) * args.tuner_budget
             + (len(meta) * args.ppo_timesteps if args.ppo_timesteps else 0))  # fmt: skip
    check_total(total, "--popsize/--*-generations/--n-train/--oracle-seeds/--tuner-budget",
                "the study's searches and training", STUDY_TRIALS_MAX)  # fmt: skip
    ints = {k: getattr(args, k) for k in ("n_heldout", "n_train", "n_rule_pool", "eval_seeds",
            "popsize", "robust_generations", "oracle_generations", "oracle_seeds",
            "tuner_budget", "tuner_seed", "ppo_timesteps")}  # fmt: skip
    return HeadroomConfig(env_id=args.env, tuners=tuners, meta_methods=meta, **ints)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym headroom``; the output-folder locks it takes end with it."""
    with command_locks():
        return _main(argv)


def _main(argv: list[str] | None = None) -> int:
    """The body of :func:`main`."""
    from agents.study.headroom_report import write_outputs

    argv = sys.argv[1:] if argv is None else list(argv)
    p = Parser(prog="ilc-gym headroom", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    d = HeadroomConfig()
    add_env_option(p, default=d.env_id, what=" (its robot family)")
    for name in ("n_heldout", "n_train", "n_rule_pool", "eval_seeds", "popsize",
                 "robust_generations", "oracle_generations", "oracle_seeds", "tuner_budget",
                 "tuner_seed", "ppo_timesteps"):  # fmt: skip
        # None unless given: --tuner-budget needs tuners, --ppo-timesteps meta methods
        unset = name in ("tuner_budget", "ppo_timesteps")
        p.add_argument(f"--{name.replace('_', '-')}", type=int,
                       default=None if unset else getattr(d, name),
                       help=f"(default {getattr(d, name)})")  # fmt: skip
    p.add_argument(
        "--tuners", nargs="*", default=list(d.tuners), metavar="METHOD",
        type=method_option((*TUNERS, "optuna-gp")),
        help=f"tuners run from scratch on every held-out draw: built-in ({', '.join(TUNERS)}, "
        "optuna-gp), module.path:Name of your own or an installed one's name "
        f"(docs/own_tuner.md); default {' '.join(d.tuners)}",
    )  # fmt: skip
    p.add_argument(
        "--meta-methods", nargs="*", default=None, choices=RL_METHODS,
        help="RL agents meta-trained on training robots for --ppo-timesteps steps and "
        "deployed on the held-out draws (default: ppo); a rerun may add more",
    )  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/headroom"))
    p.add_argument("--overwrite", action="store_true", help="clear --out of another command")
    p.add_argument("--trust-code", action="store_true", help=TRUST_CODE_HELP)
    args = p.parse_args(argv)
    cfg = _config(args, d)
    try:  # the env must carry the robot family (the vertical arm's plant is its own)
        EnvConfig.from_env_kwargs(cfg.env_kwargs("heldout", 0))
    except (ValueError, TypeError) as exc:
        raise UsageError("--env", f"{args.env} has no robot family here ({exc})") from None
    out = check_out_dir(args.out)  # the last check: it makes the folder (empty)
    # meta_methods may grow on a rerun (each one's pieces are its own); the rest defines
    # every number, so another value is another study
    manifest = {k: v for k, v in asdict(cfg).items() if k != "meta_methods"}
    prepare_out(out, {"command": "headroom", **manifest}, overwrite=args.overwrite)
    atomic_write_text(out / "command.txt", "ilc-gym headroom " + shlex.join(argv) + "\n")
    t0 = time.perf_counter()
    evals = run_study(cfg, out, trust_code=args.trust_code)
    wall = time.perf_counter() - t0
    print(write_outputs(evals, cfg, out, wall))
    print(f"wrote {out}/ (headroom.md, headroom.json, oracle_gains.json, headroom.png, jobs/) "
          f"in {wall:.1f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
