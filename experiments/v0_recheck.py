"""Re-check the best policies of the deterministic task ``TT3000ILC-v0`` by local search.

Three searches, every candidate one 40-trial episode with reset seed ``2**32`` (the
task's test seed; the task is deterministic, so the seed does not change a return),
played in batches on the batched vector env (``agents.tuners.budget``):

1. **Constant gains**: multi-start CMA-ES (the ``cmaes`` package, ask/tell) over the 4
   gains in the env's action coordinates (``GainSpace``, bounds [-1, 1]), from the
   committed optimum of ``experiments/results/v0_optimum.json``, the corner of the box
   and random points; then the best point is polished (a small-step CMA-ES and a cyclic
   coordinate search in gain units, window 0.25 then 0.01).
2. **Two-phase schedules** (``PhaseSchedule``: ``first`` gains for trials 0 .. k-1,
   ``second`` from trial k on), for every switch trial k = 1 .. 39: CMA-ES over the 8
   gains from the best constants in both phases and from the corner in both phases
   (every k); from the best point of that k and from random points (the best few k);
   from the best schedule found, moved to every k; then the best schedule is polished
   as above (8 gains).
3. **Switch rules** (``SwitchRule``: ``high`` gains until the error the last trial left
   falls below a threshold, then ``low``), threshold log-spaced over 1e-7 .. 1e-1 rad
   (below the smallest error of an episode: never switch; above e_0^max: switch after
   trial 0): multi-start CMA-ES over 9 parameters (from the best constants, from the
   best schedule as a rule, from the corner, from random points), a scan of the
   threshold over its whole range at the best gains, then the gains are polished.

The three best policies are re-played by the referee (``agents.tuners.evaluate.evaluate``)
with reset seeds 0 and ``2**32``: the script asserts that both give the search's return
bit for bit. Deterministic (every RNG seeded): the same bytes on every run; the wall
time is printed (and written with ``--timing FILE``), not stored in the results.

Run: ``NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python experiments/v0_recheck.py`` (writes
``experiments/results/v0_recheck.json``, ``.md`` and ``.png``; about 30,000 episodes,
8 to 10 minutes on one core of the 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.tuners.budget import make_vec, play_policies, replay
from agents.tuners.evaluate import evaluate
from agents.tuners.policies import PhaseSchedule, SwitchRule, policy_from_dict
from agents.tuners.protocol import EnvConfig, task_constants
from ilc_gym import test_seeds

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
ENV = {"env_id": "TT3000ILC-v0"}
TEST_SEED = 2**32  # the task's test seed (the first held-out seed)
NAMES = ("Kp", "Kv", "Lp", "Lv")
G_MAX = 20.0
LOG_T = (-7.0, -1.0)  # a switch rule's threshold: 10**-7 .. 10**-1 rad
U_STEP = 0.25  # CMA-ES step of a switch rule's threshold coordinate (its range is [0, 1])
CHUNK = 512  # at most this many episodes per env call
#: coordinate search: (half window, values per window) in gain units, coarse then fine
REFINE_LEVELS = ((0.25, 26), (0.01, 21))
REFINE_ROUNDS = 6


class Runner:
    """Episodes of the task (reset seed ``TEST_SEED``) in batches on the vector env."""

    def __init__(self) -> None:
        self.cfg = EnvConfig.from_env_kwargs({**ENV, "action_mode": "absolute"})
        self.space, _, self.bound = task_constants(self.cfg)
        self.h = self.cfg.horizon
        self.venvs: dict[int, object] = {}
        self.episodes = 0

    def _venv(self, n: int):
        if n not in self.venvs:
            self.venvs[n] = make_vec(self.cfg, n)
        return self.venvs[n]

    def schedules(self, s: np.ndarray) -> np.ndarray:
        """Returns of gain schedules (B, horizon, 4)."""
        out = []
        for i in range(0, len(s), CHUNK):
            part = s[i : i + CHUNK]
            ep = replay(self._venv(len(part)), self.space, part, [TEST_SEED] * len(part),
                        self.h, self.bound)  # fmt: skip
            out.append(ep.returns)
        self.episodes += len(s)
        return np.concatenate(out)

    def policies(self, pols: list) -> np.ndarray:
        """Returns of gain policies played closed loop."""
        out = []
        for i in range(0, len(pols), CHUNK):
            part = pols[i : i + CHUNK]
            ep = play_policies(self._venv(len(part)), self.space, part,
                               [[TEST_SEED]] * len(part), self.h, self.bound)  # fmt: skip
            out.append(ep.returns)
        self.episodes += len(pols)
        return np.concatenate(out)

    def close(self) -> None:
        for v in self.venvs.values():
            v.close()


# --- candidates: a parameter vector x in action coordinates (and u in [0, 1]) ----------


def gains_of(space, x: np.ndarray) -> np.ndarray:
    return np.minimum(space.to_gains(x), G_MAX)


def threshold_of(u: float) -> float:
    return 10.0 ** (LOG_T[0] + (LOG_T[1] - LOG_T[0]) * float(np.clip(u, 0.0, 1.0)))


def u_of(threshold: float) -> float:
    return (math.log10(threshold) - LOG_T[0]) / (LOG_T[1] - LOG_T[0])


@dataclass
class Kind:
    """What a parameter vector means: ``constant`` (4), ``schedule`` at switch trial
    ``k`` (8) or ``switch`` rule (9)."""

    name: str
    k: int = 0

    @property
    def dim(self) -> int:
        return {"constant": 4, "schedule": 8, "switch": 9}[self.name]

    def params(self, space, x: np.ndarray) -> dict:
        """The gains (and threshold) of ``x``: the candidate as stored."""
        if self.name == "constant":
            return {"gains": gains_of(space, x[:4])}
        p = {"first": gains_of(space, x[:4]), "second": gains_of(space, x[4:8])}
        if self.name == "switch":
            p["threshold"] = threshold_of(x[8])
        return p


def score(run: Runner, items: list[tuple[Kind, dict]]) -> np.ndarray:
    """Returns of candidates (kind, params), schedules and switch rules each in one batch."""
    r = np.empty(len(items))
    sched = [i for i, (kd, _) in enumerate(items) if kd.name != "switch"]
    rules = [i for i, (kd, _) in enumerate(items) if kd.name == "switch"]
    if sched:
        s = np.empty((len(sched), run.h, 4))
        for j, i in enumerate(sched):
            kd, p = items[i]
            if kd.name == "constant":
                s[j] = p["gains"]
            else:
                s[j, : kd.k], s[j, kd.k :] = p["first"], p["second"]
        r[sched] = run.schedules(s)
    if rules:
        pols = [SwitchRule(items[i][1]["first"], items[i][1]["second"], items[i][1]["threshold"])
                for i in rules]  # fmt: skip
        r[rules] = run.policies(pols)
    return r


@dataclass
class Search:
    """One CMA-ES run: ``kind`` from ``x0`` (played first, not told), step ``sigma``."""

    label: str
    kind: Kind
    x0: np.ndarray
    sigma: float
    seed: int
    best_r: float = -math.inf
    best_x: np.ndarray | None = None

    def record(self, x: np.ndarray, r: float) -> None:
        if r > self.best_r:  # ties: the earlier
            self.best_r, self.best_x = float(r), np.array(x, dtype=float)


def run_cma(run: Runner, searches: list[Search], gens: int, pop: int) -> None:
    """All ``searches`` side by side, each generation of all of them in one batch."""
    from cmaes import CMA

    if not searches:
        return
    opts = []
    for s in searches:
        bounds = np.array([[-1.0, 1.0]] * min(s.kind.dim, 8) + [[0.0, 1.0]] * (s.kind.dim == 9))
        x0 = np.clip(s.x0, bounds[:, 0], bounds[:, 1])
        # a switch rule's threshold coordinate gets its own step, U_STEP of its range
        cov = np.diag([1.0] * 8 + [(U_STEP / s.sigma) ** 2]) if s.kind.dim == 9 else None
        opts.append(CMA(mean=x0, sigma=s.sigma, bounds=bounds, seed=s.seed,
                        population_size=pop, cov=cov))  # fmt: skip
    for gen in range(gens):
        xs = [[o.ask() for _ in range(pop)] for o in opts]
        batch = [[s.x0, *x] if gen == 0 else x for s, x in zip(searches, xs, strict=True)]
        items = [(s.kind, s.kind.params(run.space, x)) for s, b in zip(searches, batch, strict=True)
                 for x in b]  # fmt: skip
        r = score(run, items)
        i = 0
        for s, o, b, x in zip(searches, opts, batch, xs, strict=True):
            rs = r[i : i + len(b)]
            i += len(b)
            for xx, rr in zip(b, rs, strict=True):
                s.record(xx, rr)
            told = rs[1:] if gen == 0 else rs
            o.tell([(xx, -float(rr)) for xx, rr in zip(x, told, strict=True)])


def refine(run: Runner, kind: Kind, p: dict, r: float) -> tuple[dict, float, int]:
    """Cyclic coordinate search over the gains of ``p`` (gain units, capped to the box):
    each gain over a window around it, keeping the best; per level until a round
    without improvement. Returns (params, return, episodes)."""
    keys = ["gains"] if kind.name == "constant" else ["first", "second"]
    p = {k: np.array(v, dtype=float) if k != "threshold" else v for k, v in p.items()}
    n0 = run.episodes
    for half, n in REFINE_LEVELS:
        for _ in range(REFINE_ROUNDS):
            improved = False
            for key in keys:
                for i in range(4):
                    c = p[key][i]
                    values = np.linspace(max(0.0, c - half), min(G_MAX, c + half), n)
                    items = []
                    for v in values:
                        q = {**p, key: p[key].copy()}
                        q[key][i] = v
                        items.append((kind, q))
                    rs = score(run, items)
                    j = int(np.argmax(rs))
                    if rs[j] > r:
                        p[key][i], r, improved = float(values[j]), float(rs[j]), True
            if not improved:
                break
    return p, r, run.episodes - n0


def nelder_mead(run: Runner, kind: Kind, p: dict, r: float, maxfev: int) -> tuple[dict, float]:
    """Nelder-Mead (scipy, bounded to the box) over the gains of ``p`` in gain units,
    one episode per evaluation; the best point it played."""
    from scipy.optimize import minimize

    keys = ["gains"] if kind.name == "constant" else ["first", "second"]
    best = [r, p]

    def f(z: np.ndarray) -> float:
        q = {**p, **{key: np.clip(z[4 * i : 4 * i + 4], 0.0, G_MAX) for i, key in enumerate(keys)}}
        v = float(score(run, [(kind, q)])[0])
        if v > best[0]:
            best[:] = [v, q]
        return -v

    z0 = np.concatenate([p[key] for key in keys])
    simplex = np.array([z0] + [z0 - 0.05 * np.eye(len(z0))[i] for i in range(len(z0))])
    minimize(f, z0, method="Nelder-Mead", bounds=[(0.0, G_MAX)] * len(z0),
             options={"maxfev": maxfev, "initial_simplex": simplex, "xatol": 1e-6,
                      "fatol": 1e-9})  # fmt: skip
    return best[1], best[0]


def polish(run: Runner, kind: Kind, x: np.ndarray, r: float, args, seed: int) -> dict:
    """Small-step CMA-ES from ``x``, Nelder-Mead (``args.nm_fev`` episodes; constants
    only), then the coordinate search."""
    s = Search("polish", kind, x, args.polish_sigma, seed)
    n0 = run.episodes
    run_cma(run, [s], args.polish_gens, args.pop)
    assert s.best_r >= r
    q, r1 = kind.params(run.space, s.best_x), s.best_r
    if kind.name == "constant" and args.nm_fev > 0:
        q, r1 = nelder_mead(run, kind, q, r1, args.nm_fev)
    p, r2, n_ref = refine(run, kind, q, r1)
    return {"params": p, "return": r2, "cma_return": s.best_r, "nelder_mead_return": r1,
            "episodes": run.episodes - n0, "refine_episodes": n_ref}  # fmt: skip


def floats(v) -> list[float]:
    return [float(a) for a in np.asarray(v).ravel()]


def jsonable(p: dict) -> dict:
    return {k: (float(v) if k == "threshold" else floats(v)) for k, v in p.items()}


def referee(policy, ret: float) -> dict:
    """The referee's return at reset seeds 0 and TEST_SEED: both equal ``ret`` exactly."""
    a = evaluate(policy, ENV, eval_seed=TEST_SEED)
    b = evaluate(policy, ENV, eval_seed=0)
    assert a["episode_return"] == b["episode_return"], "seed 0 and 2**32 differ"
    assert a["episode_return"] == ret, f"referee {a['episode_return']!r} != search {ret!r}"
    return a


def switch_trial(ev: dict) -> int | None:
    """The trial a rule's applied gains first differ from trial 0's (None: never)."""
    g = np.asarray(ev["gains"])
    moved = np.flatnonzero(np.any(g != g[0], axis=1))
    return int(moved[0]) if len(moved) else None


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=RESULTS, help="output folder")
    p.add_argument("--seed", type=int, default=0, help="seed of every CMA-ES run and random start")
    p.add_argument("--pop", type=int, default=10, help="CMA-ES population size")
    p.add_argument("--const-gens", type=int, default=40, help="generations per constant start")
    p.add_argument("--const-random", type=int, default=2, help="random starts of the constants")
    p.add_argument("--screen-gens", type=int, default=15,
                   help="generations per schedule start at every k")  # fmt: skip
    p.add_argument("--deep-k", type=int, default=3, help="switch trials searched further")
    p.add_argument("--deep-gens", type=int, default=40, help="generations per deep start")
    p.add_argument("--deep-random", type=int, default=2, help="random starts per deep k")
    p.add_argument("--transfer-gens", type=int, default=10,
                   help="generations from the best schedule moved to every k")  # fmt: skip
    p.add_argument("--switch-gens", type=int, default=40, help="generations per switch start")
    p.add_argument("--switch-random", type=int, default=1, help="random starts of the rule")
    p.add_argument("--polish-gens", type=int, default=30, help="small-step CMA-ES generations")
    p.add_argument("--nm-fev", type=int, default=400,
                   help="Nelder-Mead episodes when polishing the constants")  # fmt: skip
    p.add_argument("--polish-sigma", type=float, default=0.002, help="its step (action units)")
    p.add_argument(
        "--sigma",
        type=float,
        default=0.01,
        help="step of a warm start (action units; half of it from a found best)",
    )
    p.add_argument("--corner-sigma", type=float, default=0.02, help="step from the corner")
    p.add_argument("--random-sigma", type=float, default=0.2, help="step of a random start")
    p.add_argument("--timing", type=Path, default=None, help="write the wall times here (json)")
    p.add_argument("--no-plot", action="store_true", help="skip the .png")
    args = p.parse_args()
    t0 = time.perf_counter()
    walls: dict[str, float] = {}
    rng = np.random.default_rng(args.seed)
    seeds = iter(range(args.seed * 100_000, args.seed * 100_000 + 100_000))
    assert test_seeds(ENV) == [TEST_SEED], "the task's test seed is not 2**32"
    committed = json.loads((RESULTS / "v0_optimum.json").read_text())["points"]["refined"]
    c_gains, c_ret = np.asarray(committed["gains"], dtype=float), committed["episode_return"]
    run = Runner()
    space, h = run.space, run.h
    corner = np.ones(4)
    xc = space.to_action(c_gains).astype(float)

    def rand(dim: int) -> np.ndarray:  # the upper half of the action box: gains 0.6 .. 20
        return rng.uniform(0.0, 1.0, dim)

    # 1. constants ------------------------------------------------------------------
    const = Kind("constant")
    r_committed = float(score(run, [(const, {"gains": c_gains})])[0])
    assert r_committed == c_ret, "the committed optimum does not reproduce at seed 2**32"
    starts = [("committed optimum", xc, args.sigma), ("corner", corner, args.corner_sigma)]
    starts += [(f"random {i}", rand(4), args.random_sigma) for i in range(args.const_random)]
    c_searches = [Search(lab, const, x, sg, next(seeds)) for lab, x, sg in starts]
    run_cma(run, c_searches, args.const_gens, args.pop)
    cb = max(c_searches, key=lambda s: s.best_r)
    c_pol = polish(run, const, cb.best_x, cb.best_r, args, next(seeds))
    best_c, r_c = c_pol["params"]["gains"], c_pol["return"]
    walls["constants"] = time.perf_counter() - t0

    # 2. schedules ------------------------------------------------------------------
    ks = list(range(1, h))
    per_k: dict[int, dict] = {k: {"return": -math.inf} for k in ks}
    xbc = space.to_action(best_c).astype(float)

    def note(stage: str, searches: list[Search]) -> None:
        for s in searches:
            d = per_k[s.kind.k]
            if s.best_r > d["return"]:
                d.update({"return": s.best_r, "x": s.best_x, "found_by": f"{stage}: {s.label}"})

    def top_k() -> int:
        return max(ks, key=lambda k: (per_k[k]["return"], -k))

    screen = [Search("best constants", Kind("schedule", k), np.concatenate([xbc, xbc]),
                     args.sigma, next(seeds)) for k in ks]  # fmt: skip
    run_cma(run, screen, args.screen_gens, args.pop)
    note("screen", screen)
    deep_ks = sorted(sorted(ks, key=lambda k: (-per_k[k]["return"], k))[: args.deep_k])
    deep = []
    for k in deep_ks:
        kd = Kind("schedule", k)
        deep += [Search("best of the screen", kd, per_k[k]["x"], args.sigma / 2, next(seeds)),
                 Search("corner", kd, np.ones(8), args.corner_sigma, next(seeds))]  # fmt: skip
        deep += [Search(f"random {i}", kd, rand(8), args.random_sigma, next(seeds))
                 for i in range(args.deep_random)]  # fmt: skip
    run_cma(run, deep, args.deep_gens, args.pop)
    note("deep", deep)
    k_top = top_k()
    transfer = [Search(f"best schedule (k={k_top})", Kind("schedule", k), per_k[k_top]["x"],
                       args.sigma / 2, next(seeds)) for k in ks]  # fmt: skip
    run_cma(run, transfer, args.transfer_gens, args.pop)
    note("transfer", transfer)
    walls["schedules"] = time.perf_counter() - t0 - sum(walls.values())

    # 3. switch rules ---------------------------------------------------------------
    sw = Kind("switch")

    def as_rule(first: np.ndarray, second: np.ndarray, k: int) -> float | None:
        """A threshold at which the rule (first, second) switches at trial k, as the
        schedule does (the geometric mean of the errors around the switch), or None."""
        e = np.asarray(evaluate(PhaseSchedule([first, second], [k]).to_dict(), ENV,
                                eval_seed=TEST_SEED)["e_max"])  # fmt: skip
        upper = 10.0 ** LOG_T[1] if k == 1 else float(e[: k - 1].min())
        lower = max(float(e[k - 1]), 10.0 ** LOG_T[0])
        return math.sqrt(lower * upper) if lower < upper else None

    k_top = top_k()
    ps = Kind("schedule", k_top).params(space, per_k[k_top]["x"])
    t_top = as_rule(ps["first"], ps["second"], k_top)
    sw_starts = [
        ("best constants", np.concatenate([xbc, xbc, [0.5]]), args.sigma),
        ("corner", np.concatenate([corner, corner, [0.5]]), args.corner_sigma),
    ]
    if t_top is not None:
        sw_starts.insert(
            1,
            (
                f"best schedule (k={k_top})",
                np.concatenate([per_k[k_top]["x"], [u_of(t_top)]]),
                args.sigma / 2,
            ),
        )
    sw_starts += [(f"random {i}", rand(9), args.random_sigma) for i in range(args.switch_random)]
    sw_searches = [Search(lab, sw, x, sg, next(seeds)) for lab, x, sg in sw_starts]
    run_cma(run, sw_searches, args.switch_gens, args.pop)
    swb = max(sw_searches, key=lambda s: s.best_r)
    pb = sw.params(space, swb.best_x)
    sw_rule = SwitchRule(pb["first"], pb["second"], pb["threshold"]).to_dict()
    k_sw = switch_trial(evaluate(sw_rule, ENV, eval_seed=TEST_SEED))
    if k_sw is not None:  # the rule is the schedule with its switch trial
        x_sw = np.concatenate([space.to_action(pb["first"]), space.to_action(pb["second"])])
        note("switch-rule search", [Search(swb.label, Kind("schedule", k_sw), x_sw, 0.0, 0,
                                           swb.best_r, x_sw.astype(float))])  # fmt: skip
    walls["switch rules"] = time.perf_counter() - t0 - sum(walls.values())

    # 4. the best schedule (of both searches), polished; the same as a rule ---------
    k_best = top_k()
    s_pol = polish(run, Kind("schedule", k_best), per_k[k_best]["x"], per_k[k_best]["return"],
                   args, next(seeds))  # fmt: skip
    best_s, r_s = s_pol["params"], s_pol["return"]
    per_k[k_best]["return"] = r_s
    per_k[k_best]["found_by"] += " + polish"
    t_best = as_rule(best_s["first"], best_s["second"], k_best)
    if t_best is not None:  # the rule plays the schedule's gains
        rule, r_rule = SwitchRule(best_s["first"], best_s["second"], t_best), r_s
    else:  # no threshold switches at k_best: the rule search's best
        rule, r_rule = policy_from_dict(sw_rule), swb.best_r
    t_grid = 10.0 ** np.linspace(LOG_T[0], LOG_T[1], 61)
    t_scan = score(run, [(sw, {**best_s, "threshold": float(t)}) for t in t_grid])
    walls["polish"] = time.perf_counter() - t0 - sum(walls.values())
    run.close()

    # referee checks: seed 0 and 2**32, bit for bit, equal to the search ------------
    ev_c = referee(best_c, r_c)
    ev_s = referee(PhaseSchedule([best_s["first"], best_s["second"]], [k_best]).to_dict(), r_s)
    ev_w = referee(rule.to_dict(), r_rule)
    k_w = switch_trial(ev_w)
    assert t_best is None or k_w == k_best
    r_w = ev_w["episode_return"]
    walls["total"] = time.perf_counter() - t0

    def diff(r: float) -> dict:
        return {"vs_committed_constants": r - c_ret, "vs_best_constants": r - r_c}

    out = {
        "env_id": ENV["env_id"],
        "reset_seed": TEST_SEED,
        "scored_as": "one episode of the env, reset seed 2**32 (the same at seed 0, checked "
        "bit for bit for the best points); the referee (agents.tuners.evaluate.evaluate) "
        "gives the same returns",
        "command": "python experiments/v0_recheck.py",
        "config": {
            k: (str(v) if isinstance(v, Path) else v)
            for k, v in vars(args).items()
            if k not in ("out", "timing", "no_plot")
        },
        "gain_box": [0.0, G_MAX],
        "threshold_range": [10.0 ** LOG_T[0], 10.0 ** LOG_T[1]],
        "committed_constants": {
            "gains": floats(c_gains),
            "return": c_ret,
            "source": "experiments/results/v0_optimum.json",
        },
        "best_constants": {
            "gains": floats(best_c),
            "return": r_c,
            **diff(r_c),
            "e_max": ev_c["e_max"],
            "starts": {
                s.label: {
                    "start_gains": floats(gains_of(space, s.x0)),
                    "best_return": s.best_r,
                    "best_gains": floats(gains_of(space, s.best_x)),
                }
                for s in c_searches
            },
            "polish": {
                "from": cb.label,
                "cma_return": c_pol["cma_return"],
                "nelder_mead_return": c_pol["nelder_mead_return"],
                "episodes": c_pol["episodes"],
            },
        },
        "best_schedule": {
            "policy": PhaseSchedule([best_s["first"], best_s["second"]], [k_best]).to_dict(),
            "switch_at": k_best,
            "return": r_s,
            **diff(r_s),
            "e_max": ev_s["e_max"],
            "found_by": per_k[k_best]["found_by"],
            "polish": {"cma_return": s_pol["cma_return"], "episodes": s_pol["episodes"]},
        },
        "schedule_per_k": [
            {
                "k": k,
                "return": per_k[k]["return"],
                "found_by": per_k[k]["found_by"],
                **(
                    {"first": floats(best_s["first"]), "second": floats(best_s["second"])}
                    if k == k_best
                    else jsonable(Kind("schedule", k).params(space, per_k[k]["x"]))
                ),
            }
            for k in ks
        ],
        "deep_k": deep_ks,
        "best_switch_rule": {
            "policy": rule.to_dict(),
            "return": r_w,
            **diff(r_w),
            "switches_at_trial": k_w,
            "e_max": ev_w["e_max"],
            "note": "the best schedule as a rule: its threshold lies between the errors "
            "around the switch trial, so the rule plays the schedule's gains"
            if t_best is not None
            else "the best of the rule search",
            "search": {
                "starts": {s.label: s.best_r for s in sw_searches},
                "best": sw_rule,
                "best_return": swb.best_r,
                "best_switches_at_trial": k_sw,
            },
            "threshold_scan": {
                "thresholds": floats(t_grid),
                "returns": floats(t_scan),
                "at_gains_of": "the best schedule",
            },
        },
        "episodes": run.episodes,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "v0_recheck.json").write_text(json.dumps(out, indent=1) + "\n")
    (args.out / "v0_recheck.md").write_text(markdown(out))
    if not args.no_plot:
        plot(out, args.out / "v0_recheck.png")
    if args.timing is not None:
        args.timing.write_text(json.dumps({k: round(v, 1) for k, v in walls.items()}) + "\n")
    print(f"wrote {args.out / 'v0_recheck.json'} and .md ({run.episodes} episodes, "
          f"{walls['total']:.0f} s: " + ", ".join(f"{k} {v:.0f} s" for k, v in walls.items())
          + ")")  # fmt: skip


def fmt_g(g) -> str:
    return "(" + ", ".join(f"{v:.4f}" for v in g) + ")"


def spans(ks: list[int]) -> str:
    """1, 2, 3, 5 -> '1 .. 3, 5'."""
    parts, i = [], 0
    while i < len(ks):
        j = i
        while j + 1 < len(ks) and ks[j + 1] == ks[j] + 1:
            j += 1
        parts.append(f"{ks[i]}" if i == j else f"{ks[i]} .. {ks[j]}")
        i = j + 1
    return ", ".join(parts)


def meaning(policy: dict, k: int) -> str:
    """What the best schedule does, in words: which gains change at the switch."""
    first, second = policy["phases"]
    words = []
    for name, a, b in zip(NAMES, first, second, strict=True):
        if abs(b - a) >= 0.05:
            words.append(f"{name} {'down' if b < a else 'up'} from {a:.2f} to {b:.2f}")
    trials = "the first trial" if k == 1 else f"the first {k} trials"
    return (
        f"the best schedule plays {fmt_g(first)} in {trials}, then changes "
        + (", ".join(words) if words else "nothing")
        + " for the rest of the episode."
    )


def markdown(out: dict) -> str:
    c, s, w = out["best_constants"], out["best_schedule"], out["best_switch_rule"]
    cc = out["committed_constants"]
    sp, wp = s["policy"], w["policy"]
    k = s["switch_at"]
    when = "in trial 0" if k == 1 else f"for trials 0-{k - 1}"
    rows = [
        ("committed constants", fmt_g(cc["gains"]), cc["return"], 0.0, cc["return"] - c["return"]),
        ("best constants", fmt_g(c["gains"]), c["return"], c["vs_committed_constants"], 0.0),
        ("best two-phase schedule",
         f"{fmt_g(sp['phases'][0])} {when}, then {fmt_g(sp['phases'][1])}",
         s["return"], s["vs_committed_constants"], s["vs_best_constants"]),
        ("best switch rule",
         f"{fmt_g(wp['high'])} until e < {wp['threshold']:.3g} rad (trial "
         f"{w['switches_at_trial']}), then {fmt_g(wp['low'])}",
         w["return"], w["vs_committed_constants"], w["vs_best_constants"]),
    ]  # fmt: skip
    per_k = sorted(out["schedule_per_k"], key=lambda d: -d["return"])
    flat = [d["k"] for d in out["schedule_per_k"] if d["return"] <= c["return"] + 1e-6]
    lines = [
        "# The best policies of TT3000ILC-v0, re-checked",
        "",
        f"Made by `{out['command']}`. Every return is one episode of the deterministic "
        f"task (reset seed 2**32; seed 0 gives the same returns bit for bit), gains (Kp, "
        f"Kv, Lp, Lv) in the box [0, 20]; the referee `agents.tuners.evaluate.evaluate` "
        f"replays each policy to the same return. {out['episodes']:,} episodes in all.",
        "",
        "| policy | gains | return | vs committed constants | vs best constants |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {r:.4f} | {d1:+.4f} | {d2:+.4f} |" for a, b, r, d1, d2 in rows]
    lines += [
        "",
        f"- **Constants**: a local search (multi-start CMA-ES, Nelder-Mead, then a "
        f"coordinate search) "
        f"moves the committed optimum {fmt_g(cc['gains'])} ({cc['return']:.4f}) to "
        f"{fmt_g(c['gains'])}, {c['vs_committed_constants']:+.4f}.",
        f"- **Two-phase schedule**: gains that change once during the episode beat every "
        f"constant gains found: switching after trial {k - 1} (k = {k}) gains "
        f"{s['vs_best_constants']:+.4f} over the best constants "
        f"({s['vs_committed_constants']:+.4f} over the committed ones). Best return by "
        f"switch trial k (all of k = 1 .. {len(per_k)} searched, `v0_recheck.png`): "
        + ", ".join(f"k = {d['k']}: {d['return']:.3f}" for d in per_k[:5])
        + f"; worst k = {per_k[-1]['k']}: {per_k[-1]['return']:.3f}."
        + (
            f" At k = {spans(flat)} no start found a schedule above the best constants."
            if flat
            else ""
        ),
        f"- **Switch rule**: on this deterministic task a switch rule is a two-phase "
        f"schedule whose switch trial is set by the threshold (the best rule switches at "
        f"trial {w['switches_at_trial']} and equals that schedule's return); its best, "
        f"over thresholds {out['threshold_range'][0]:g} .. {out['threshold_range'][1]:g} rad, "
        f"is {w['vs_best_constants']:+.4f} against the best constants.",
        "",
        f"So the best constants are not the best policy of TT3000ILC-v0: {meaning(sp, k)} "
        "Search effort and every start are in `v0_recheck.json`.",
    ]
    return "\n".join(lines) + "\n"


def plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = out["schedule_per_k"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot([x["k"] for x in d], [x["return"] for x in d], "o-", ms=3,
            label="best two-phase schedule")  # fmt: skip
    ax.axhline(out["best_constants"]["return"], color="k", ls="--", lw=1, label="best constants")
    ax.axhline(out["committed_constants"]["return"], color="0.5", ls=":", lw=1,
               label="committed constants")  # fmt: skip
    ax.axhline(out["best_switch_rule"]["return"], color="C3", lw=1, label="best switch rule")
    ax.set_xlabel("switch trial k (first gains for trials 0 .. k-1)")
    ax.set_ylabel("return")
    ax.set_title("TT3000ILC-v0: best return by switch trial")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)


if __name__ == "__main__":
    main()
