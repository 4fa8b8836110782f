"""How closely the digital task's SIMD kernel (``kernel="simd"``) agrees with the default one.

    python experiments/simd_agreement.py --json experiments/results/simd_agreement.json

Two measurements, each made with both kernels on the same inputs:

- e_l^max of ``--runs`` learning runs of 40 trials (gains drawn log-uniformly around the
  ridge of best returns, encoder offsets drawn within one count): the relative
  difference per trial (median, 99th percentile, maximum) and the runs whose divergence
  differs;
- the referee's verdict (:func:`agents.tuners.evaluate.judge`, the 128 test seeds of
  :mod:`ilc_gym.envs.splits`) on a few answers: the committed best constants, the
  paper's heuristic (tuned here on the default kernel), the paper's gains, the ridge
  gains and Kp = Lp = 3e4; their mean returns, the largest per-seed difference and
  whether the ranking changes.

The JSON holds every number; a Markdown summary is written next to it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from agents import HeuristicTuner
from agents.tuners.evaluate import judge
from ilc_gym import PAPER_GAINS
from ilc_gym.envs.registration import DIGITAL_ENV_ID
from ilc_gym.sim.digital import DigitalSimulator

RESULTS = Path(__file__).resolve().parent / "results"


def emax_agreement(n_runs: int, n_trials: int, seed: int) -> dict:
    """Relative differences in e_l^max between the kernels over ``n_runs`` learning runs."""
    rng = np.random.default_rng(seed)
    lo, hi = np.log10([300.0, 10.0, 300.0, 5.0]), np.log10([3e4, 300.0, 3e4, 200.0])
    gains = 10.0 ** rng.uniform(lo, hi, (n_runs, 4))
    res = {}
    for kernel in ("default", "simd"):
        sim = DigitalSimulator(kernel=kernel)
        offsets = np.random.default_rng(seed + 1).uniform(0.0, sim.resolution, (n_runs, 2))
        t0 = time.perf_counter()
        res[kernel] = sim.run_batch(gains, n_trials, encoder_offsets=offsets)
        res[f"{kernel}_s"] = time.perf_counter() - t0
    a, b = res["simd"].e_max, res["default"].e_max
    rel = np.abs(a / b - 1.0)
    same_div = res["simd"].diverged_at == res["default"].diverged_at
    live = (res["default"].diverged_at < 0) & same_div
    r = rel[live].ravel()
    return {
        "runs": n_runs,
        "trials": n_trials,
        "diverged_default": int(np.sum(res["default"].diverged_at >= 0)),
        "divergence_mismatches": int(np.sum(~same_div)),
        "rel_diff_median": float(np.median(r)),
        "rel_diff_p99": float(np.quantile(r, 0.99)),
        "rel_diff_max": float(np.max(r)),
        "trials_above_1e-6": int(np.sum(r > 1e-6)),
        "seconds": {k: res[f"{k}_s"] for k in ("default", "simd")},
    }


def referee_agreement() -> dict:
    """The referee's verdict with each kernel on the same answers (128 test seeds)."""
    best = json.loads((RESULTS / "best_constants.json").read_text())["gains"]
    heuristic = HeuristicTuner().tune(budget=1000, seed=0, env_kwargs={"env_id": DIGITAL_ENV_ID})
    answers = {
        "best constants": list(best),
        "heuristic (1000 trials, seed 0)": [float(g) for g in heuristic.gains],
        "paper gains": list(PAPER_GAINS),
        "ridge (3e3, 80, 3e3, 40)": [3000.0, 80.0, 3000.0, 40.0],
        "Kp = Lp = 3e4": [30000.0, 120.0, 30000.0, 40.0],
    }
    verdicts = {}
    for kernel in ("default", "simd"):
        kw = {"env_id": DIGITAL_ENV_ID, "kernel": kernel}
        verdicts[kernel] = {name: judge(g, kw) for name, g in answers.items()}
    rows = []
    for name, g in answers.items():
        d, s = verdicts["default"][name], verdicts["simd"][name]
        diff = np.abs(np.asarray(s["returns"]) - np.asarray(d["returns"]))
        rows.append({"answer": name, "gains": g, "n": d["n"], "mean_default": d["mean"],
                     "mean_simd": s["mean"], "max_seed_abs_diff": float(diff.max()),
                     "diverged": [d["diverged"], s["diverged"]]})  # fmt: skip
    rank = {k: sorted(answers, key=lambda a, k=k: -verdicts[k][a]["mean"]) for k in verdicts}
    return {"rows": rows, "ranking_default": rank["default"], "ranking_simd": rank["simd"],
            "same_ranking": rank["default"] == rank["simd"]}  # fmt: skip


def _md(doc: dict) -> str:
    e, r = doc["e_max"], doc["referee"]
    lines = [
        f"e_l^max of {e['runs']} learning runs x {e['trials']} trials (gains log-uniform "
        f"around the ridge, random encoder offsets), SIMD against default kernel: relative "
        f"difference median {e['rel_diff_median']:.1e}, 99th percentile "
        f"{e['rel_diff_p99']:.1e}, max {e['rel_diff_max']:.1e}; "
        f"{e['trials_above_1e-6']} trial(s) above 1e-6; {e['divergence_mismatches']} run(s) "
        f"whose divergence differs ({e['diverged_default']} diverge with the default kernel).",
        "",
        "| answer (referee, 128 test seeds) | mean return, default | mean return, simd "
        "| largest per-seed difference |",
        "|---|---:|---:|---:|",
    ]
    for row in r["rows"]:
        lines.append(f"| {row['answer']} | {row['mean_default']:.6f} | {row['mean_simd']:.6f} "
                     f"| {row['max_seed_abs_diff']:.1e} |")  # fmt: skip
    lines += [
        "",
        f"Ranking the same with both kernels: {'yes' if r['same_ranking'] else 'NO'} "
        f"({' > '.join(r['ranking_default'])}).",
        "",
        f"Made by `{doc['command']}` ({doc['machine']['cpus']} CPUs, Python "
        f"{doc['machine']['python']}).",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=64, help="learning runs of the e_max comparison")
    p.add_argument("--trials", type=int, default=40, help="trials per run")
    p.add_argument("--seed", type=int, default=0, help="seed of the gains and offsets")
    p.add_argument("--json", type=Path, default=None, help="write the numbers here (+ .md)")
    args = p.parse_args(argv)
    doc = {
        "command": " ".join(["python experiments/simd_agreement.py", *sys.argv[1:]]),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "e_max": emax_agreement(args.runs, args.trials, args.seed),
        "referee": referee_agreement(),
    }
    md = _md(doc)
    print(md)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
        args.json.with_suffix(".md").write_text(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
