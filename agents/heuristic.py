"""The paper's manual tuning heuristic (section 4) as a scripted, deterministic procedure.

Stages, each run a learning run of ``horizon`` trials from u_0 = 0:

1. all four gains zero; if e_0^max <= ``e0_accept`` the feedback stages are skipped;
2. step Kp up its ladder with Kv = Lp = Lv = 0, stopping at the first acceptable
   e_0^max; keep the best Kp by ``feedback_select`` (paper: "reduction of e_0^max");
3. if e_0^max is still unacceptable, step Kv up with Kp fixed and L = 0, same rule;
4. if e_l^max is not monotone (tolerant to the floor ``e_floor``) or the transient is
   inadmissible (e^max = max_l e_l^max > (1 + ``transient_tol``) e_0^max, the paper's
   reason to reject Lp = 4, 8 in Fig. 7a), step Lp up with Lv = 0, then Lv with Lp
   fixed. Each learning ladder is tried in full ("fast monotonic convergence"): among
   monotone admissible candidates (else among admissible ones) the lowest final e^max
   wins; if none is admissible the lowest e^max wins.

Kp ladder: the paper tries Kp = 0.3, 0.6, 0.9, 2 (Fig. 6a) and then *fixes Kp = 1*,
a value off its ladder read from the plot as the minimum of e_0^max. We put 1 on the
ladder ``(0.3, 0.6, 0.9, 1, 2)`` so that the paper's value is reachable by the rule
above instead of by eye; the other ladders are the paper's (1, 2, 4, 8).

Every run is charged to the budget; when the next run does not fit, the heuristic
stops and returns its current choice.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from agents.base import (
    BudgetedSimulator,
    BudgetExceeded,
    EnvConfig,
    TuningResult,
    monotone_tolerant,
)

__all__ = ["HeuristicConfig", "HeuristicTuner"]

FEEDBACK_SELECT = ("e0", "peak", "score")


@dataclass(frozen=True)
class HeuristicConfig:
    """Thresholds and ladders of the scripted heuristic."""

    e0_accept: float = 0.1  # [rad] acceptable initial error e_0^max (paper accepts 0.06028)
    transient_tol: float = 0.0  # admissible e^max <= (1 + transient_tol) * e_0^max
    kp_ladder: tuple[float, ...] = (0.3, 0.6, 0.9, 1.0, 2.0)  # paper's + its fixed Kp = 1
    kv_ladder: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    lp_ladder: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    lv_ladder: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    feedback_select: str = "e0"  # how stages 2-3 keep "the best": e0, peak or score

    def __post_init__(self) -> None:
        if not self.e0_accept > 0:
            raise ValueError(f"e0_accept must be > 0, got {self.e0_accept}")
        if not self.transient_tol >= 0:
            raise ValueError(f"transient_tol must be >= 0, got {self.transient_tol}")
        if self.feedback_select not in FEEDBACK_SELECT:
            raise ValueError(f"feedback_select must be one of {FEEDBACK_SELECT}")
        for name in ("kp_ladder", "kv_ladder", "lp_ladder", "lv_ladder"):
            lad = getattr(self, name)
            if len(lad) == 0 or any(not (v > 0) for v in lad):
                raise ValueError(f"{name} must be a non-empty tuple of positive gains")


class HeuristicTuner:
    """The paper's staged tuning procedure; ``seed`` is recorded but unused."""

    name = "heuristic"

    def __init__(self, config: HeuristicConfig | None = None) -> None:
        self.config = config or HeuristicConfig()

    def tune(self, budget: int, seed: int, env_kwargs: dict[str, Any]) -> TuningResult:
        t0 = time.perf_counter()
        cfg = EnvConfig.from_env_kwargs(env_kwargs)
        bsim = BudgetedSimulator(cfg, budget)
        c = self.config
        floor = cfg.floor_tol
        stages: list[dict[str, Any]] = []

        def try_gains(g: tuple[float, ...], stage: str) -> dict[str, Any] | None:
            if not bsim.can_afford():
                return None
            res, entry = bsim.run(np.asarray(g, dtype=np.float64))
            entry["stage"] = stage
            entry["e_max_hist"] = bsim.cfg.outcome(  # as the env reports it (limits)
                res.e_max, res.diverged_at, res.n_torque_violations, res.n_joint_violations
            )[0]
            return entry

        def admissible(e: dict[str, Any]) -> bool:
            return e["diverged_at"] is None and e["peak"] <= (1.0 + c.transient_tol) * e["e0"]

        def good(e: dict[str, Any]) -> bool:
            return admissible(e) and monotone_tolerant(e["e_max_hist"], floor)

        def feedback_key(e: dict[str, Any]) -> float:
            if c.feedback_select == "score":
                return -e["score"]
            return e[c.feedback_select] if e["diverged_at"] is None else np.inf

        def ladder_runs(base: dict[str, Any], idx: int, values: tuple[float, ...], stage: str):
            """Runs of ``base`` with gain ``idx`` set to each value in turn, lazily, while
            the budget lasts (a run that does not fit sets ``out_of_budget``)."""
            nonlocal out_of_budget
            for v in values:
                g = list(base["gains"])
                g[idx] = v
                e = try_gains(tuple(g), stage)
                if e is None:
                    out_of_budget = True
                    return
                yield e

        current = try_gains((0.0, 0.0, 0.0, 0.0), "zeros")  # stage 1
        if current is None:
            raise BudgetExceeded(f"heuristic: budget {budget} < one run of {cfg.horizon} trials")
        stages.append({"stage": "zeros", "chosen": current["gains"]})
        out_of_budget = False

        # stages 2 and 3: feedback gains, stop at the first acceptable e_0^max
        for stage, idx, ladder in (("Kp", 0, c.kp_ladder), ("Kv", 1, c.kv_ladder)):
            if current["e0"] <= c.e0_accept or out_of_budget:
                break
            best = current
            for e in ladder_runs(current, idx, ladder, stage):
                if feedback_key(e) < feedback_key(best):
                    best = e
                if e["e0"] <= c.e0_accept:
                    best = e
                    break
            current = best
            stages.append({"stage": stage, "chosen": current["gains"]})

        # stage 4: learning gains, each ladder tried in full
        for stage, idx, ladder in (("Lp", 2, c.lp_ladder), ("Lv", 3, c.lv_ladder)):
            if good(current) or out_of_budget:
                break
            cands = list(ladder_runs(current, idx, ladder, stage))
            ok = [e for e in cands if good(e)] or [e for e in cands if admissible(e)]
            if ok:
                current = min(ok, key=lambda e: e["final"])  # min keeps the first on ties
            elif cands:
                pool = [*cands, current]
                current = min(pool, key=lambda e: e["peak"] if e["diverged_at"] is None else np.inf)
            stages.append({"stage": stage, "chosen": current["gains"]})

        e_hist = current["e_max_hist"]
        accepted = bool(good(current))
        for e in bsim.log:  # the numpy histories are for decisions only, not for JSON
            e.pop("e_max_hist", None)
        return TuningResult(
            method=self.name,
            seed=int(seed),
            gains=np.asarray(current["gains"], dtype=np.float64),
            e_max=np.asarray(e_hist, dtype=np.float64),
            diverged_at=current["diverged_at"],
            trials_spent=bsim.spent,
            budget=bsim.budget,
            wall_time=time.perf_counter() - t0,
            log=bsim.log,
            extra={
                "config": asdict(self.config),
                "stages": stages,
                "accepted": accepted,
                "out_of_budget": out_of_budget,
            },
        )
