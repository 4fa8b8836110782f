"""Sensitivity of the episode return to each gain, around given gains, on the env itself.

``ilc-gym sensitivity --gains Kp Kv Lp Lv`` scores constant-gain episodes on the
batched vector env (every seed is one episode, ``reset(seed=s)``: on the digital task
each seed draws its own encoder offset) at:

- the given gains (e.g. the best found by the comparison);
- each gain alone multiplied by 1/4, 1/2, 2 and 4 (clipped to the action box);
- the corner of the action box (every gain at ``g_max``), its centre (action 0, the
  mean action of an untrained Gaussian policy) and the paper's gains.

It writes ``sensitivity.json`` and ``sensitivity.md`` (mean return, its standard error
over seeds, and the change from the given gains in units of that standard error).
``--env ID`` picks the env (default ``TT3000DigitalILC-v0``, the benchmark),
``--preset`` and ``--env-kwargs`` a variant of it (e.g. ``'{"velocity": "ideal"}'``, the
digital task with a tachometer); the files record both.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from agents.study.jobstore import atomic_write_text, check_out_dir
from agents.study.options import (
    add_env_arguments,
    check_gains_option,
    check_int_option,
    env_kwargs_from_args,
)
from agents.tuners.budget import make_vec, replay
from agents.tuners.protocol import ENV_ID, EnvConfig, task_constants
from ilc_gym.common.cli import Parser
from ilc_gym.common.folder import claim_folder, command_locks
from ilc_gym.common.gains import GAIN_NAMES, PAPER_GAINS

__all__ = ["FACTORS", "constant_gain_returns", "main", "sensitivity_table"]

FACTORS = (0.25, 0.5, 2.0, 4.0)


def constant_gain_returns(
    env_id: str, gains: np.ndarray, seeds: list[int], env_kwargs: dict[str, Any] | None = None
) -> np.ndarray:
    """Episode returns (G, S) of constant ``gains`` (G, 4), one episode per seed.

    Runs on the tuners' and the referee's path (:func:`agents.tuners.budget.replay` on
    ``gym.make_vec(env_id, num_envs=S)``): sub-env i resets with ``seeds[i]`` and every
    gain vector's episode uses the same seeds, so rows compare on equal draws.
    """
    cfg = EnvConfig.from_env_kwargs({**(env_kwargs or {}), "env_id": env_id})
    space, _, bound = task_constants(cfg)
    g = np.minimum(np.asarray(gains, dtype=np.float64), space.g_max)
    venv = make_vec(cfg, len(seeds))
    try:
        return np.stack(
            [
                replay(venv, space, np.repeat(row[None], len(seeds), 0), list(seeds),
                       cfg.horizon, bound).returns
                for row in g
            ]
        )  # fmt: skip
    finally:
        venv.close()


def _in_sem(delta: float, sem: float) -> float | None:
    """``delta`` in standard errors; None where the spread is zero (a deterministic env)."""
    return float(delta / sem) if sem > 0 else None


def sensitivity_table(
    env_id: str, best: tuple[float, ...], seeds: list[int], env_kwargs: dict | None = None
) -> list[dict[str, Any]]:
    """Rows (label, gains, mean, sem, delta_in_sem) for the settings in the module doc."""
    cfg = EnvConfig.from_env_kwargs({**(env_kwargs or {}), "env_id": env_id})
    space = task_constants(cfg)[0]
    g_max = space.g_max
    labels, rows = ["best"], [np.asarray(best, dtype=np.float64)]
    for j, name in enumerate(GAIN_NAMES):
        for f in FACTORS:
            g = rows[0].copy()
            g[j] = min(g[j] * f, g_max)
            labels.append(f"{name} x {f:g}")
            rows.append(g)
    labels += ["corner (all g_max)", "centre (action 0)", "paper (1, 8, 2, 8)"]
    centre = space.to_gains(np.zeros(4))  # what an untrained Gaussian policy plays
    rows += [np.full(4, g_max), centre, np.asarray(PAPER_GAINS, dtype=np.float64)]
    r = constant_gain_returns(env_id, np.stack(rows), seeds, env_kwargs)
    mean = r.mean(axis=1)
    sem = r.std(axis=1, ddof=1) / math.sqrt(r.shape[1])
    # every row ran on the same seeds (common random numbers: the same encoder offsets and
    # draws), so the standard error of a change from "best" is that of the per-seed
    # differences (paired); the rows' own spreads are mostly the seeds' shared part
    diff = r - r[0]
    sem_d = diff.std(axis=1, ddof=1) / math.sqrt(r.shape[1])
    out = []
    for i, (lab, g, m, s, p) in enumerate(zip(labels, rows, mean, sem, sem_d, strict=True)):
        out.append({
            "setting": lab, "gains": g.tolist(), "mean": float(m), "sem": float(s),
            "delta": float(m - mean[0]), "sem_delta": float(p),
            "delta_in_sem": _in_sem(m - mean[0], p) if i else 0.0,
        })  # fmt: skip
    return out


def _markdown(
    rows: list[dict[str, Any]], env_id: str, n_seeds: int, env_kwargs: dict[str, Any]
) -> str:
    variant = f" with env kwargs `{json.dumps(env_kwargs)}`" if env_kwargs else ""
    lines = [
        f"Return of constant gains on `{env_id}`{variant}, {n_seeds} seeds (one episode "
        "each; mean ± standard error; Δ is the change from the best gains ± its paired "
        "standard error, the rows sharing their seeds, and Δ/σ that change in those "
        "standard errors).",
        "",
        "| setting | Kp, Kv, Lp, Lv | return | Δ | Δ/σ |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        g = ", ".join(f"{x:.4g}" for x in r["gains"])
        lines.append(
            f"| {r['setting']} | {g} | {r['mean']:.2f} ± {r['sem']:.2f} | "
            f"{r['delta']:+.2f} ± {r['sem_delta']:.2f} | "
            + ("n/a" if r["delta_in_sem"] is None else f"{r['delta_in_sem']:+.1f}")
            + " |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym sensitivity``; the output-folder locks it takes end with it."""
    with command_locks():
        return _main(argv)


def _main(argv: list[str] | None = None) -> int:
    p = Parser(
        prog="ilc-gym sensitivity",
        description="Return at given gains, each gain scaled by 1/4 .. 4, the corner and the "
        "paper's gains, on the env (one episode per seed).",
    )
    p.add_argument("--gains", type=float, nargs=4, required=True, metavar=("KP", "KV", "LP", "LV"))
    p.add_argument("--seeds", type=int, default=16, help="episodes (seeds 0 .. N-1)")
    add_env_arguments(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an --out that holds another command's results")  # fmt: skip
    a = p.parse_args(argv)
    check_int_option(a.seeds, "--seeds", 2, 100_000,
                     why="a standard error needs two episodes")  # fmt: skip
    env_kwargs = env_kwargs_from_args(p, a)
    env_id = env_kwargs.pop("env_id", ENV_ID)  # the files record the env and its kwargs apart
    cfg = EnvConfig.from_env_kwargs({**env_kwargs, "env_id": env_id})
    g_max = task_constants(cfg)[0].g_max
    check_gains_option(a.gains, "--gains", g_max)
    check_out_dir(a.out)  # before the computation, not after it
    claim_folder(a.out, "--out", "sensitivity", overwrite=a.overwrite)
    rows = sensitivity_table(env_id, tuple(a.gains), list(range(a.seeds)), env_kwargs)
    a.out.mkdir(parents=True, exist_ok=True)
    payload = {"env_id": env_id, "env_kwargs": env_kwargs, "seeds": a.seeds, "rows": rows}
    md = _markdown(rows, env_id, a.seeds, env_kwargs)
    # each file appears whole or not at all (temp file + rename)
    atomic_write_text(a.out / "sensitivity.json", json.dumps(payload, indent=1) + "\n")
    atomic_write_text(a.out / "sensitivity.md", md)
    sys.stdout.write(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
