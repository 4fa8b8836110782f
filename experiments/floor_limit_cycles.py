"""How often good gains of ``TT3000DigitalILC-v0`` lock into a limit cycle at the sensor floor.

Runs each of a few good constant gains over reset seeds 0 .. N-1 (default 256; one
40-trial episode each, default env kwargs, the referee's batched path
``agents.tuners.budget.replay``) and flags each episode by the rule of
:mod:`agents.study.floor_cycles`: over the last 16 trials e_l^max repeats with a
period of 2 to 8 trials within half an encoder count and swings by at least one
count. Per gains it reports the rate with its 95 % Wilson interval, the periods
seen, the mean return of all seeds, of the clean ones and of the cycling ones, the
IQM, and the share of the sum of squared deviations from the mean (so of the
variance of the mean) the cycling seeds carry. Episodes that swing by a count or more
without repeating are counted apart.

Gains: the best return of the committed digital ladder (optuna-tpe) and CMA-ES's
best there, the study's best known gains (3700, 107, 4000, 43; the sensitivity
table's), the centre of the gain box and the paper's gains (1, 8, 2, 8).

Run: ``python experiments/floor_limit_cycles.py`` (writes
``experiments/results/floor_limit_cycles.json`` and ``.md``; about 2 minutes on 2
cores). Deterministic: the same bytes on every run.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np

from agents.study import stats
from agents.study.floor_cycles import (
    MIN_AMPLITUDE,
    PERIODS,
    TOL,
    WINDOW,
    cycle_period,
    wilson_interval,
)
from agents.tuners.budget import make_vec, replay
from agents.tuners.protocol import EnvConfig, task_constants

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
LADDER = RESULTS / "ladder_digital"
ENV_ID = "TT3000DigitalILC-v0"


def ladder_job(method: str | None) -> tuple[list[float], str]:
    """Gains of the ladder's best job overall (None) or of ``method``'s best job."""
    if method is None:
        src = json.loads((LADDER / "ladder.json").read_text())["summary"]["best_known_source"]
        m, _, b, _, s = src.split()  # "optuna-tpe budget 20000 seed 4"
        f = LADDER / "jobs" / f"{m}__b{b}__s{s}.json"
    else:
        jobs = sorted((LADDER / "jobs").glob(f"{method}__*.json"))
        f = max(jobs, key=lambda p: json.loads(p.read_text())["episode_return"])
    return json.loads(f.read_text())["gains"], f"ladder_digital/jobs/{f.name}"


def gain_sets(space: object) -> dict[str, tuple[list[float], str]]:
    return {
        "ladder best (optuna-tpe)": ladder_job(None),
        "CMA-ES best": ladder_job("optuna-cmaes"),
        "best known (sensitivity)": ([3700.0, 107.0, 4000.0, 43.0], "docs/physics.md"),
        "centre of the box": ([float(g) for g in space.to_gains(np.zeros(4))], "action 0"),
        "paper (1, 8, 2, 8)": ([1.0, 8.0, 2.0, 8.0], "the paper's gains"),
    }


def characterize(returns: np.ndarray, e_max: np.ndarray, e_floor: float) -> dict:
    n = len(returns)
    period = [cycle_period(e, e_floor) for e in e_max]
    cyc = np.array([p is not None for p in period])
    amp = (e_max[:, -WINDOW:].max(1) - e_max[:, -WINDOW:].min(1)) / e_floor
    aperiodic = ~cyc & (amp >= MIN_AMPLITUDE)
    k = int(cyc.sum())
    lo, hi = wilson_interval(k, n)
    dev2 = (returns - returns.mean()) ** 2
    clean = returns[~cyc]

    def mean(x: np.ndarray) -> float | None:
        return float(x.mean()) if len(x) else None

    return {
        "n_seeds": n,
        "n_cycling": k,
        "rate": k / n,
        "rate_wilson95": [lo, hi],
        "periods": {str(p): c for p, c in sorted(Counter(p for p in period if p).items())},
        "mean_all": float(returns.mean()),
        "sem_all": float(returns.std(ddof=1) / np.sqrt(n)),
        "mean_clean": mean(clean),
        "sem_clean": float(clean.std(ddof=1) / np.sqrt(len(clean))) if len(clean) > 1 else None,
        "mean_cycling": mean(returns[cyc]),
        "iqm_all": float(stats.iqm(returns)),
        "settled_counts": float(np.median(np.median(e_max[:, -WINDOW:], axis=1)) / e_floor),
        "median_all": float(np.median(returns)),
        "variance_share_cycling": float(dev2[cyc].sum() / dev2.sum()),
        "n_aperiodic_swing": int(aperiodic.sum()),
        "mean_aperiodic_swing": mean(returns[aperiodic]),
        "variance_share_aperiodic_swing": float(dev2[aperiodic].sum() / dev2.sum()),
        "p_any_cycling_in_64_seeds": 1.0 - (1.0 - k / n) ** 64,
        # what one cycling seed does to a 64-seed mean of otherwise clean seeds
        "shift_of_a_64_seed_mean_per_cycling_seed": (
            (float(returns[cyc].mean()) - float(clean.mean())) / 64 if k and len(clean) else None
        ),
        "cycling_seeds": {str(i): period[i] for i in np.flatnonzero(cyc)},
        "aperiodic_swing_seeds": [int(i) for i in np.flatnonzero(aperiodic)],
        "returns": [round(float(r), 6) for r in returns],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=256, help="reset seeds 0 .. N-1 (default 256)")
    p.add_argument("--out", type=Path, default=RESULTS, help="output folder")
    args = p.parse_args()
    t0 = time.perf_counter()
    cfg = EnvConfig.from_env_kwargs({"env_id": ENV_ID, "action_mode": "absolute"})
    space, _, bound = task_constants(cfg)
    env = cfg.make()
    e_floor = float(env.unwrapped.core.reward_cfg.e_floor)
    env.close()
    seeds = list(range(args.seeds))
    venv = make_vec(cfg, len(seeds))
    rows = {}
    for name, (gains, source) in gain_sets(space).items():
        g = np.tile(np.asarray(gains, dtype=np.float64), (len(seeds), 1))
        ep = replay(venv, space, g, seeds, cfg.horizon, bound)
        rows[name] = {"gains": gains, "source": source,
                      **characterize(ep.returns, ep.e_max, e_floor)}  # fmt: skip
        print(f"{name}: {rows[name]['n_cycling']}/{len(seeds)} cycling "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
    venv.close()
    overlap: dict[str, list[str]] = {}
    for name, r in rows.items():
        for seed in r["cycling_seeds"]:
            overlap.setdefault(seed, []).append(name)
    out = {
        "env_id": ENV_ID,
        "env_kwargs": "default",
        "seeds": f"reset seeds 0 .. {len(seeds) - 1}, one {cfg.horizon}-trial episode each",
        "e_floor": e_floor,
        "rule": {
            "window": WINDOW,
            "periods": list(PERIODS),
            "tol_counts": TOL,
            "min_amplitude_counts": MIN_AMPLITUDE,
            "text": (
                f"over the last {WINDOW} trials, |e_l - e_(l-p)| <= {TOL} e_floor for every "
                f"pair in the window, for some p in {PERIODS[0]}..{PERIODS[-1]} (the smallest "
                f"is the period), and max - min over the window >= {MIN_AMPLITUDE} e_floor"
            ),
        },
        "variance_share": "sum over the seeds of (r - mean)^2, its share from those seeds",
        "gains": rows,
        "cycling_seed_overlap": {k: overlap[k] for k in sorted(overlap, key=int)},
        "command": "python experiments/floor_limit_cycles.py"
        + ("" if args.seeds == 256 else f" --seeds {args.seeds}"),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "floor_limit_cycles.json").write_text(json.dumps(out, indent=1) + "\n")
    (args.out / "floor_limit_cycles.md").write_text(markdown(out))
    print(f"wrote {args.out / 'floor_limit_cycles.json'} and .md in "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x, fmt)


def markdown(out: dict) -> str:
    lines = [
        "# Floor limit cycles on TT3000DigitalILC-v0",
        "",
        f"Made by `{out['command']}`: {out['seeds']}, default env kwargs. An episode "
        f"cycles if {out['rule']['text']} (e_floor = one encoder count, "
        f"{out['e_floor']:.4g} rad).",
        "",
        "| gains (Kp, Kv, Lp, Lv) | cycling | rate [95 % Wilson] | periods | mean, all seeds "
        "| mean, clean seeds | mean, cycling seeds | IQM, all | cycling seeds' share of "
        "the variance | swing ≥ 1 count, not periodic | settled e_l^max, counts |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in out["gains"].items():
        g = ", ".join(f"{v:.4g}" for v in r["gains"])
        lo, hi = r["rate_wilson95"]
        per = ", ".join(f"{p}: {c}" for p, c in r["periods"].items()) or "-"
        lines.append(
            f"| {name}: {g} | {r['n_cycling']}/{r['n_seeds']} | {100 * r['rate']:.1f} % "
            f"[{100 * lo:.1f}, {100 * hi:.1f}] | {per} | {r['mean_all']:.2f} ± "
            f"{r['sem_all']:.2f} | {_f(r['mean_clean'])} ± {_f(r['sem_clean'])} "
            f"| {_f(r['mean_cycling'])} | {r['iqm_all']:.2f} "
            f"| {100 * r['variance_share_cycling']:.0f} % | {r['n_aperiodic_swing']} "
            f"(mean {_f(r['mean_aperiodic_swing'])}) | {r['settled_counts']:.2f} |"
        )
    lines += [
        "",
        "Means are ± their standard error. The share of the variance is the cycling "
        "seeds' part of the sum of squared deviations from the all-seed mean. Settled "
        f"e_l^max: the median over seeds of each episode's median over the last {WINDOW} "
        "trials; where it is well above one count the episodes never reach the floor, "
        "and the rule does not single out a tail.",
        "",
        "Seeds that cycle, and under which gains:",
        "",
    ]
    for seed, names in out["cycling_seed_overlap"].items():
        lines.append(f"- seed {seed}: {'; '.join(names)}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
