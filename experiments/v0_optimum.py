"""Where the best gains of ``TT3000ILC-v0`` are: the corner of the box against the best known point.

Scores, with the referee (``agents.tuners.evaluate.evaluate``, eval seed 0; the task is
deterministic): the corner (20, 20, 20, 20) of the gain box, the best point any job of
the committed budget ladder found (``experiments/results/ladder_v0/jobs/``), and the
point a cyclic coordinate search reaches from the best 1-D scan point. The 1-D scans
move one gain over [15, 20] in steps of 0.05 with the other three held, around the
corner and around the ladder's best point. For each point the script also splits the
return into its error terms (trials 0-4 and 5-39) and its rise penalty, and gives each
joint's e_1^max (the error after the first learning update, from the simulator
itself, checked against the env's e_l^max).

Run: ``python experiments/v0_optimum.py`` (writes ``experiments/results/v0_optimum.json``
and ``.md``; about 40 s on 2 cores). Deterministic: the same bytes on every run.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from agents.tuners.budget import gain_actions, make_vec, replay
from agents.tuners.evaluate import evaluate
from agents.tuners.protocol import EnvConfig, task_constants
from ilc_gym.common.gains import GainSpace
from ilc_gym.envs.reward import RewardConfig
from ilc_gym.sim.simulator import ILCSimulator

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
LADDER_JOBS = RESULTS / "ladder_v0" / "jobs"
ENV = {"env_id": "TT3000ILC-v0"}
NAMES = ("Kp", "Kv", "Lp", "Lv")
G_MAX = 20.0
SCAN = np.round(np.linspace(15.0, G_MAX, 101), 10)  # step 0.05
REFINE_HALF, REFINE_N, REFINE_ROUNDS = 0.25, 101, 6  # window +-0.25, step 0.005


def ladder_best() -> tuple[np.ndarray, float, str]:
    """The best-returning job of the committed v0 ladder (ties: the first by file name)."""
    best = None
    for f in sorted(LADDER_JOBS.glob("*.json")):
        job = json.loads(f.read_text())
        if best is None or job["episode_return"] > best[1]:
            best = (np.asarray(job["gains"], dtype=float), float(job["episode_return"]), f.name)
    assert best is not None, f"no jobs in {LADDER_JOBS}"
    return best


class Batch:
    """Constant-gain episodes (eval seed 0) on the batched env, the referee's path."""

    def __init__(self, n: int) -> None:
        self.cfg = EnvConfig.from_env_kwargs({**ENV, "action_mode": "absolute"})
        self.space, _, self.bound = task_constants(self.cfg)
        self.venv = make_vec(self.cfg, n)
        self.n = n

    def returns(self, gains: np.ndarray) -> np.ndarray:
        ep = replay(self.venv, self.space, gains, [0] * self.n, self.cfg.horizon, self.bound)
        return ep.returns

    def scan(self, base: np.ndarray, i: int, values: np.ndarray) -> np.ndarray:
        g = np.tile(base, (len(values), 1))
        g[:, i] = values
        return self.returns(g)

    def close(self) -> None:
        self.venv.close()


def refine(batch: Batch, start: np.ndarray, r_start: float) -> tuple[np.ndarray, float, int]:
    """Cyclic coordinate search: each gain over a window +-0.25 (step 0.005, capped at
    the bound), keeping the best; stops after a round without improvement."""
    x, r = start.copy(), r_start
    for rnd in range(REFINE_ROUNDS):
        improved = False
        for i in range(4):
            lo, hi = x[i] - REFINE_HALF, min(G_MAX, x[i] + REFINE_HALF)
            values = np.linspace(lo, hi, REFINE_N)
            rs = batch.scan(x, i, values)
            j = int(np.argmax(rs))
            if rs[j] > r:
                x[i], r, improved = float(values[j]), float(rs[j]), True
        if not improved:
            return x, r, rnd + 1
    return x, r, REFINE_ROUNDS


def describe(gains: np.ndarray, rc: RewardConfig, sim: ILCSimulator, space: GainSpace) -> dict:
    """The referee's verdict on ``gains`` and the parts of its return."""
    ev = evaluate(gains, ENV)
    e = np.asarray(ev["e_max"])
    err = -np.log10(1.0 + e / rc.e_floor)
    rise = np.maximum(0.0, np.diff(e)) / (e[:-1] + rc.e_floor)
    # the gains the env applies: those of the float32 absolute action (within ~1e-6)
    applied = space.to_gains(gain_actions(space, gains[None])[0].astype(np.float64))
    run = sim.run(applied, len(e))
    assert np.array_equal(run.e_max, e), "simulator and env disagree"
    return {
        "gains": [float(g) for g in gains],
        "applied_gains": [float(g) for g in applied],
        "interior": [n for n, g in zip(NAMES, gains, strict=True) if g < G_MAX],
        "episode_return": ev["episode_return"],
        "monotone_tol": ev["monotone_tol"],
        "e0": float(e[0]),
        "e1": float(e[1]),
        "e1_joint": [float(v) for v in run.e_max_joint[1]],
        "final_e_max": float(e[-1]),
        "error_terms_trials_0_4": float(err[:5].sum()),
        "error_terms_trials_5_39": float(err[5:].sum()),
        "rise_penalty": float(-rc.w_mono * np.minimum(rc.rise_cap, rise).sum()),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=RESULTS, help="output folder")
    args = p.parse_args()
    t0 = time.perf_counter()
    rc = RewardConfig()  # the task's reward (e_floor 1e-5 rad)
    sim = ILCSimulator()
    corner = np.full(4, G_MAX)
    lg, lr, lsrc = ladder_best()
    batch = Batch(len(SCAN))
    scans = {}
    for label, base in (("corner", corner), ("ladder_best", lg)):
        scans[label] = {}
        for i, name in enumerate(NAMES):
            rs = batch.scan(base, i, SCAN)
            j = int(np.argmax(rs))
            scans[label][name] = {"argmax": float(SCAN[j]), "max": float(rs[j]),
                                  "returns": [round(float(v), 6) for v in rs]}  # fmt: skip
    batch.close()
    # start the refinement from the best point any scan visited
    cands = [(s["max"], label, name, s["argmax"])
             for label, d in scans.items() for name, s in d.items()]  # fmt: skip
    r0, label0, name0, v0 = max(cands)
    start = (corner if label0 == "corner" else lg).copy()
    start[NAMES.index(name0)] = v0
    rbatch = Batch(REFINE_N)
    x, _, rounds = refine(rbatch, start, r0)
    points = {
        "corner": describe(corner, rc, sim, rbatch.space),
        "ladder_best": {**describe(lg, rc, sim, rbatch.space), "source": f"ladder_v0/jobs/{lsrc}"},
        "refined": {
            **describe(x, rc, sim, rbatch.space),
            "rounds": rounds,
            "start": {"from": label0, "gain": name0, "value": v0},
        },
    }
    rbatch.close()
    assert points["ladder_best"]["episode_return"] == lr, "the ladder's best does not reproduce"
    wall = time.perf_counter() - t0
    out = {
        "env_id": ENV["env_id"],
        "scored_as": "referee episode (agents.tuners.evaluate.evaluate), eval seed 0",
        "scan_values": [float(v) for v in SCAN],
        "points": points,
        "scans": scans,
        "command": "python experiments/v0_optimum.py",
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "v0_optimum.json").write_text(json.dumps(out, indent=1) + "\n")
    (args.out / "v0_optimum.md").write_text(markdown(out))
    print(f"wrote {args.out / 'v0_optimum.json'} and .md in {wall:.1f} s")


def markdown(out: dict) -> str:
    pts = out["points"]
    c = pts["corner"]["episode_return"]
    lines = [
        "# The corner of TT3000ILC-v0's gain box against the edge",
        "",
        "The best constants and the best policy of the task are in `v0_recheck.md` (a "
        "multi-start search: constants (19.45, 20, 20, 19.29) at -12.373, a two-phase "
        "schedule at -11.870).",
        "",
        f"Made by `{out['command']}`; every return is a referee episode (eval seed 0) of "
        "the deterministic task.",
        "",
        "| point | Kp | Kv | Lp | Lv | return | vs corner | e_0^max | e_1^max (joint 1, 2) "
        "| error terms, trials 0-4 | trials 5-39 | rise penalty |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, d in pts.items():
        g = " | ".join(f"{v:.4f}" for v in d["gains"])
        j1, j2 = d["e1_joint"]
        lines.append(
            f"| {label} | {g} | {d['episode_return']:.4f} | {d['episode_return'] - c:+.4f} "
            f"| {d['e0']:.3e} | {j1:.2e}, {j2:.2e} | {d['error_terms_trials_0_4']:.3f} "
            f"| {d['error_terms_trials_5_39']:.3f} | {d['rise_penalty']:.3f} |"
        )
    lines += [
        "",
        f"`ladder_best` is {pts['ladder_best']['source']}; `refined` is a cyclic coordinate "
        f"search (window ±{REFINE_HALF}, step {2 * REFINE_HALF / (REFINE_N - 1):g}) from the "
        "best point of the scans below.",
        "",
        "## 1-D scans (one gain over [15, 20], step 0.05, the other three held)",
        "",
        "| around | gain | best value | its return | return at 20 |",
        "|---|---|---|---|---|",
    ]
    for label, d in out["scans"].items():
        for name, s in d.items():
            lines.append(
                f"| {label} | {name} | {s['argmax']:.2f} | {s['max']:.4f} "
                f"| {s['returns'][-1]:.4f} |"
            )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
