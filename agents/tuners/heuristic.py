"""The paper's manual tuning heuristic (section 4) as a scripted, deterministic procedure.

Every candidate is one constant-gain episode of ``horizon`` trials on the env, from
u_0 = 0, played through the refereed task (:class:`agents.tuners.plugins.Task`, so it
costs ``horizon`` env trials and meets the env's noise and limits). The paper's
procedure is "raise a gain until the stated criterion holds"; here each gain climbs a
ladder and the criterion ends the climb:

1. **zeros**: all four gains zero (the paper's first simulation, Fig. 5).
2. **feedback** (Kp, then Kv; Lp = Lv = 0, Fig. 6): a gain climbs its ladder from its
   current value. The climb stops at the first rung that

   - ends its episode early (``terminated``: diverged, or broke an eq. (1) limit) or
     saturates (``info["limit_violation"]`` in some trial), or
   - does not lower e_0^max below ``feedback_factor`` (0.995) times the best e_0^max
     of the climb at half its gain or below (the climb's start if none): e_0^max
     "stops decreasing" by more than 0.5 % per doubling of the gain. Per doubling,
     so that the paper's close rungs (0.9, 1) are judged like the doublings above;
     0.5 %, because at Kp far below Kv times the trajectory's frequencies (1-2 rad/s)
     a doubling of Kp lowers e_0^max by only about 1 % (measured on the sampled-data
     task at Kv = 64), so a larger step would stop the climb on that plateau, far
     below the Kp of hundreds where the loop's bandwidth starts to pay; and 0.5 % is
     above the seed-to-seed spread of e_0^max from the encoder offsets (~0.2 %).

   The gain is set to the rung with the lowest e_0^max (a rung that ended early or
   saturated never; ties keep the lower gain). With ``e0_accept`` set, the climb
   also stops at the first rung with e_0^max <= e0_accept (the paper's "acceptable
   initial error"; off by default, so the gains rise while they pay). Kp and Kv
   then alternate ("if needed, repeat the simulation") until a round moves
   neither, at most ``max_rounds`` rounds.
3. **learning** (Lp, then Lv, the feedback fixed, Fig. 7): an episode is *bounded* if it
   ran the whole horizon and its e^max = max_l e_l^max stays within (1 +
   ``transient_tol``) e_0^max, and *admissible* if it is bounded and monotone within the
   env's tolerance (its tolerant ``info["monotone"]``: rises up to its ``monotone_tol``,
   default 2 ``e_floor``). A gain climbs while its runs stay bounded: the first rung
   whose e^max exceeds e_0^max, or that ends early, ends the climb (the paper's reason
   to stop at Lp = 2: "the maximal learning errors for Lp = 4, and Lp = 8 exceed the
   initial error", Fig. 7a), and so does the first non-monotone rung after a monotone
   one. Saturation alone does not (the env scores a saturated run like any other, and
   the learned feedforward may saturate briefly). The gain is set to the fastest-
   converging admissible run, else the fastest bounded one, the current gain included:
   the lowest mean over trials of log10 e_l^max (the area under Fig. 7's curves; e_0^max
   is the same for all, the feedback being fixed); ties keep the lower gain. If none is
   bounded, the one with the lowest e^max. Lp and Lv alternate like Kp and Kv.

Ladders: the paper's rungs, then doubling from the last one, the last rung clipped
to the env's ``g_max`` (its gain space; e.g. 20 on ``TT3000ILC-v0``), so the ladder
reaches the top of the action box whatever it is. Kp: (0.3, 0.6, 0.9, 1, 2, 4, ...):
the paper tries 0.3, 0.6, 0.9, 2 (Fig. 6a) and then fixes Kp = 1, a value off its
ladder read from the plot as the minimum of e_0^max, so 1 is on the ladder and the
paper's value is reachable by the rule instead of by eye. Kv, Lp, Lv: (1, 2, 4, 8,
16, ...), the paper's (Fig. 6b, 7a, 7b) continued.

Every run is charged to the budget (a rung a later round revisits with the same
gains is not run again); when the next run does not fit, the heuristic stops and
answers its current choice (``extra["out_of_budget"]``), with the episode that played
it (:class:`agents.tuners.plugins.Answer`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from agents.tuners.plugins import Answer, SearchTuner, Task
from agents.tuners.protocol import BudgetExceeded

__all__ = ["HeuristicConfig", "HeuristicTuner", "ladder"]


@dataclass(frozen=True)
class HeuristicConfig:
    """Thresholds and the paper's rungs of the scripted heuristic."""

    feedback_factor: float = 0.995  # raise Kp/Kv while a doubling lowers e_0^max by > 0.5 %
    e0_accept: float | None = None  # [rad] stop a feedback climb at this e_0^max (None: off)
    transient_tol: float = 0.0  # admissible: e^max <= (1 + transient_tol) * e_0^max
    max_rounds: int = 4  # alternations Kp/Kv and Lp/Lv at most
    kp_rungs: tuple[float, ...] = (0.3, 0.6, 0.9, 1.0, 2.0)  # paper's + its fixed Kp = 1
    kv_rungs: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    lp_rungs: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    lv_rungs: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)

    def __post_init__(self) -> None:
        if not 0 < self.feedback_factor < 1:
            raise ValueError(f"feedback_factor must be in (0, 1), got {self.feedback_factor}")
        if self.e0_accept is not None and not self.e0_accept > 0:
            raise ValueError(f"e0_accept must be > 0 or None, got {self.e0_accept}")
        if not self.transient_tol >= 0:
            raise ValueError(f"transient_tol must be >= 0, got {self.transient_tol}")
        if self.max_rounds < 1:
            raise ValueError(f"max_rounds must be >= 1, got {self.max_rounds}")
        for name in ("kp_rungs", "kv_rungs", "lp_rungs", "lv_rungs"):
            r = getattr(self, name)
            if len(r) == 0 or any(not (v > 0) for v in r) or list(r) != sorted(set(r)):
                raise ValueError(f"{name} must be increasing positive gains")


def ladder(rungs: tuple[float, ...], g_max: float) -> tuple[float, ...]:
    """``rungs`` then doubling from the last one, up to and including ``g_max``."""
    out = [float(v) for v in rungs if v <= g_max]
    v = out[-1] if out else g_max
    while v < g_max:
        v = min(2.0 * v, g_max)
        out.append(v)
    return tuple(out or [g_max])


class _OutOfBudget(Exception):
    pass


def _rate(e: np.ndarray) -> float:
    """Mean log10 e_l^max over the trials: lower = faster convergence."""
    return float(np.mean(np.log10(np.maximum(e, 1e-300))))


class HeuristicTuner(SearchTuner):
    """The paper's staged tuning procedure on the env (see the module docstring)."""

    name = "heuristic"

    def __init__(self, config: HeuristicConfig | None = None) -> None:
        self.config = config or HeuristicConfig()

    def search(self, task: Task) -> Answer:
        """The staged procedure on ``task``; answers its choice and the episode of it."""
        if task.max_episodes < 1:
            raise BudgetExceeded(
                f"heuristic: budget {task.budget} < one run of {task.horizon} trials"
            )
        c = self.config
        g_max = task.gain_space.g_max
        ladders = [ladder(r, g_max) for r in (c.kp_rungs, c.kv_rungs, c.lp_rungs, c.lv_rungs)]
        hist: dict[int, np.ndarray] = {}  # episode -> e_l^max history (decisions only)
        stages: list[dict[str, Any]] = []
        state: dict[str, Any] = {}  # the current choice, kept when the budget runs out

        seen: dict[tuple[float, ...], dict[str, Any]] = {}

        def run(gains: list[float], stage: str) -> dict[str, Any]:
            if tuple(gains) in seen:  # a later round revisits a rung: the same candidate
                return seen[tuple(gains)]
            if task.max_episodes < 1:
                raise _OutOfBudget
            ep, (entry,) = task.run(np.asarray(gains, dtype=np.float64)[None])
            entry["stage"] = stage
            entry["saturated"] = bool(ep.saturated[0])
            task.note(entry["episode"], stage=stage, saturated=entry["saturated"])
            hist[entry["episode"]] = ep.e_max[0]
            seen[tuple(gains)] = entry
            return entry

        def failed(e: dict[str, Any]) -> bool:
            return e["diverged_at"] is not None or e["saturated"]

        def bounded(e: dict[str, Any]) -> bool:  # ran through, e^max within e_0^max
            return e["diverged_at"] is None and e["peak"] <= (1.0 + c.transient_tol) * e["e0"]

        def admissible(e: dict[str, Any]) -> bool:
            return bounded(e) and e["monotone_tol"]

        def climb_feedback(cur: dict[str, Any], idx: int, stage: str) -> dict[str, Any]:
            best = cur
            tried = [(cur["gains"][idx], cur["e0"])]  # (gain, e_0^max) of this climb
            for v in (v for v in ladders[idx] if v > cur["gains"][idx]):
                g = list(cur["gains"])
                g[idx] = v
                e = run(g, stage)
                if failed(e):
                    break
                # per doubling: against the best e_0^max at half this gain or below
                ref = min((e0 for k, e0 in tried if k <= v / 2), default=tried[0][1])
                improved = e["e0"] < c.feedback_factor * ref
                tried.append((v, e["e0"]))
                if e["e0"] < best["e0"] or failed(best):
                    best = state["cur"] = e
                if not improved or (c.e0_accept is not None and e["e0"] <= c.e0_accept):
                    break
            return best

        def climb_learning(cur: dict[str, Any], idx: int, stage: str) -> dict[str, Any]:
            ok = [cur] if admissible(cur) else []  # monotone and bounded
            within = [cur] if bounded(cur) else []  # bounded
            tried = [cur]

            def choice() -> dict[str, Any]:  # fastest converging; the first wins ties
                pool = ok or within
                if pool:
                    return min(pool, key=lambda e: _rate(hist[e["episode"]]))
                ran = (e for e in tried if e["diverged_at"] is None)
                return min(ran, key=lambda e: e["peak"], default=cur)

            for v in (v for v in ladders[idx] if v > cur["gains"][idx]):
                g = list(cur["gains"])
                g[idx] = v
                e = run(g, stage)
                tried.append(e)
                if not bounded(e):  # e^max above e_0^max, or ended early: Fig. 7a's stop
                    break
                within.append(e)
                if admissible(e):
                    ok.append(e)
                elif ok:  # monotone convergence found and lost
                    break
                state["cur"] = choice()
            return choice()

        def alternate(cur: dict[str, Any], pairs, climb) -> dict[str, Any]:
            for _ in range(c.max_rounds):
                before = cur["gains"]
                for idx, stage in pairs:
                    cur = state["cur"] = climb(cur, idx, stage)
                    stages.append({"stage": stage, "chosen": cur["gains"]})
                if cur["gains"] == before:
                    break
            return cur

        current = state["cur"] = run([0.0, 0.0, 0.0, 0.0], "zeros")  # stage 1
        stages.append({"stage": "zeros", "chosen": current["gains"]})
        out_of_budget = False
        try:
            current = alternate(current, ((0, "Kp"), (1, "Kv")), climb_feedback)
            current = alternate(current, ((2, "Lp"), (3, "Lv")), climb_learning)
        except _OutOfBudget:
            out_of_budget = True
            current = state["cur"]
        return Answer(
            np.asarray(current["gains"], dtype=np.float64),
            episode=current["episode"],
            extra={
                "config": asdict(c),
                "ladders": [list(lad) for lad in ladders],
                "stages": stages,
                "accepted": bool(admissible(current)),
                "out_of_budget": out_of_budget,
            },
        )
