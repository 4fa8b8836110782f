"""Generalization of tuned gains to held-out model mismatch.

Every method's result, tuned on the nominal controller model (Table 1's estimated
set), is replayed on the env's fixed held-out set of mismatch draws
(``mismatch_split="heldout"``, :func:`ilc_gym.physics.mismatch.heldout_models`: each model
parameter scaled by 1 + spread U(-1, 1), seed :data:`ilc_gym.physics.mismatch.HELDOUT_SEED`),
with the plant unchanged. It runs on the same path as the tuners and the referee
(:func:`agents.tuners.budget.replay` on the batched vector env, every (result, draw) pair
a sub-env, ``reset(seed=eval_seed, options={"mismatch_index": k})``), so the env's
other options (limits, noise, load) apply as they do in tuning and evaluation, and
the spread-0 row equals :func:`agents.tuners.evaluate.evaluate`.

RL results are replayed as their nominal gain schedule, open loop: a closed-loop
policy could react to the mismatch through its observations, which this replay does
not credit. With ``closed_loop=True`` (CLI ``--closed-loop``) each saved RL model
(``model.zip``) is also rolled out, deterministically, on the env with
``mismatch_split="heldout"``, once per draw; those rows are labelled
``"<method> (policy)"``. This is one env episode per draw, so it is much slower than
the batched replay. A saved model is a pickle, which can run code when it is loaded:
it is loaded only by a path inside the results folder and only if its sha256 is the
one recorded with it (:mod:`agents.tuners.model_files`), and from a folder you did
not write (``--generalize-from DIR``) only with ``trust_code=True`` (``--trust-code``).

Per (method, spread), over seeds x draws: final e^max (mean ± std and median), peak
e^max = max_l e_l^max, the fraction monotone (rises up to the floor tolerance
allowed), the fraction diverged (ended early) and the episode return (the env's).
Spread 0 ("nominal", one draw = the tuned-on model) is the reference row.
"""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents.tuners.budget import make_vec, replay, summary
from agents.tuners.protocol import EnvConfig, TuningResult, task_constants
from ilc_gym.common.folder import atomic_write_text, save_figure
from ilc_gym.physics.mismatch import HELDOUT_SEED

__all__ = [
    "DEFAULT_N_DRAWS",
    "DEFAULT_SPREADS",
    "check_closed_loop",
    "generalize",
    "generalize_from",
    "generalize_policies",
    "heldout_env_kwargs",
    "load_results",
    "summarize",
    "write_generalization",
]

DEFAULT_SPREADS = (0.1, 0.2)
DEFAULT_N_DRAWS = 32
#: sub-envs per vector-env batch of the replay (bounds its memory)
MAX_BATCH = 256
_METRICS = ("final_e_max", "peak_e_max", "monotone_tol", "diverged", "episode_return")


def heldout_env_kwargs(env_kwargs: dict[str, Any], spread: float, n: int) -> dict[str, Any]:
    """The env kwargs of the held-out set of ``n`` draws at ``spread`` (0: unchanged)."""
    if spread == 0:
        return dict(env_kwargs)
    return {**env_kwargs, "mismatch_spread": float(spread), "mismatch_split": "heldout",
            "mismatch_heldout_n": int(n)}  # fmt: skip


def _schedule(result: TuningResult, horizon: int) -> np.ndarray:
    g = np.asarray(result.gains, dtype=np.float64)
    if g.ndim == 1:
        return np.repeat(g[None, :], horizon, axis=0)
    if g.shape[0] != horizon:
        raise ValueError(f"{result.method}: schedule of {g.shape[0]} rows, horizon {horizon}")
    return g


def generalize(
    rows: list[dict[str, Any]],
    spreads: tuple[float, ...] = DEFAULT_SPREADS,
    n_draws: int = DEFAULT_N_DRAWS,
    *,
    eval_seed: int = 0,
    nominal: bool = True,
) -> list[dict[str, Any]]:
    """Replay every result on the held-out draws; one dict per (result, spread, draw).

    ``rows`` are ``{"method", "seed", "result"}`` with ``result`` a
    :class:`TuningResult` or its dict; ``result.extra["env_kwargs"]`` (set by
    ``run_tuner``) gives the env, default: the nominal env.
    """
    runs: list[dict[str, Any]] = []
    groups: dict[str, list[tuple[dict, TuningResult]]] = {}
    for r in rows:
        res = r["result"]
        res = res if isinstance(res, TuningResult) else TuningResult.from_dict(res)
        kw = {k: v for k, v in res.extra.get("env_kwargs", {}).items() if k != "action_mode"}
        groups.setdefault(json.dumps(kw, sort_keys=True), []).append((r, res))
    levels = ([0.0] if nominal else []) + [float(s) for s in spreads]
    jobs = [(key, s) for key in groups for s in levels]
    for key, spread in tqdm(jobs, desc="generalize", unit="batch", file=sys.stderr):
        kw = heldout_env_kwargs({**json.loads(key), "action_mode": "absolute"}, spread, n_draws)
        cfg = EnvConfig.from_env_kwargs(kw)
        space, tol, bound = task_constants(cfg)
        members = groups[key]
        nd = 1 if spread == 0 else n_draws
        pairs = [(m, k) for m in range(len(members)) for k in range(nd)]
        venvs: dict[int, Any] = {}
        try:
            for start in range(0, len(pairs), MAX_BATCH):
                chunk = pairs[start : start + MAX_BATCH]
                if len(chunk) not in venvs:
                    venvs[len(chunk)] = make_vec(cfg, len(chunk))
                sched = np.stack([_schedule(members[m][1], cfg.horizon) for m, _ in chunk])
                options = None if spread == 0 else {"mismatch_index": [k for _, k in chunk]}
                ep = replay(venvs[len(chunk)], space, sched, [eval_seed] * len(chunk),
                            cfg.horizon, bound, options)  # fmt: skip
                for b, (m, k) in enumerate(chunk):
                    r = members[m][0]
                    runs.append(_run_row(r["method"], r["seed"], spread, k, ep.e_max[b],
                                         ep.ended_at(b), float(ep.returns[b]),
                                         tol))  # fmt: skip
        finally:
            for v in venvs.values():
                v.close()
    return runs


def _run_row(method: str, seed: int, spread: float, draw: int, e: np.ndarray,
             div: int | None, ret: float, floor_tol: float) -> dict[str, Any]:  # fmt: skip
    h = summary(e, div, floor_tol)
    return {
        "method": method, "seed": int(seed), "spread": spread, "draw": int(draw),
        "final_e_max": h["final"], "peak_e_max": h["peak"], "monotone": h["monotone"],
        "monotone_tol": h["monotone_tol"], "diverged": div is not None, "diverged_at": div,
        "episode_return": ret,
    }  # fmt: skip


def _model_record(res: TuningResult) -> dict[str, Any]:
    """The model record (:mod:`agents.tuners.model_files`) of an RL result: its
    ``extra["model_path"]`` relative to the results folder (``<out>/`` dropped, as
    compare writes it) and ``extra["model_sha256"]`` (None if not recorded)."""
    path = res.extra["model_path"]
    if isinstance(path, str) and path.startswith("<out>/"):
        path = path.removeprefix("<out>/")
    return {"path": path, "sha256": res.extra.get("model_sha256")}


def _saved_models(
    rows: list[dict[str, Any]], results_dir: str | Path, *, trust_code: bool, own: bool
) -> list[tuple[dict[str, Any], TuningResult, dict[str, Any]]]:
    """(row, result, model record) of every row with a saved RL model, every record
    checked (:func:`agents.tuners.model_files.check_model_record`); loads nothing."""
    from agents.tuners.model_files import check_model_record

    todo = []
    for r in rows:
        res = r["result"]
        res = res if isinstance(res, TuningResult) else TuningResult.from_dict(res)
        if "model_path" in res.extra and "algo" in res.extra:
            todo.append((r, res, _model_record(res)))
    if todo and not (own or trust_code):
        raise ValueError(
            f"results_dir: {results_dir} holds {len(todo)} saved RL model(s); a model file "
            "is a pickle, which can run code when loaded, and this folder is not one this "
            "command wrote: roll them out only with trust_code=True (CLI: --trust-code), "
            "and only if you trust who wrote it"
        )
    for r, _res, rec in todo:
        try:
            check_model_record(Path(results_dir), rec, trust_code=trust_code)
        except ValueError as exc:
            raise ValueError(f"results_dir: {r['method']} seed {r['seed']}: {exc}") from None
    return todo


def check_closed_loop(
    results_dir: str | Path, methods: list[str] | None = None, *, trust_code: bool = False,
    own: bool = False,
) -> None:  # fmt: skip
    """Raise the ``ValueError`` that :func:`generalize_policies` would raise on the saved
    models of ``results_dir`` before it loads any (nothing is loaded or run here)."""
    _saved_models(load_results(results_dir, methods), results_dir, trust_code=trust_code,
                  own=own)  # fmt: skip


def generalize_policies(
    rows: list[dict[str, Any]],
    results_dir: str | Path,
    spreads: tuple[float, ...] = DEFAULT_SPREADS,
    n_draws: int = DEFAULT_N_DRAWS,
    *,
    eval_seed: int = 0,
    nominal: bool = True,
    trust_code: bool = False,
    own: bool = False,
) -> list[dict[str, Any]]:
    """Closed-loop rollouts of the saved RL models on the env's held-out draws.

    Rows without a saved model (non-RL methods, or RL run without ``out_dir``) are
    skipped. A saved model is loaded only from inside ``results_dir``, by its recorded
    relative path, and only if its sha256 is the recorded one; and only if ``own`` (the
    folder is one you wrote: compare's ``--generalize`` on its own ``--out``) or
    ``trust_code`` (you trust who wrote it; it also admits models recorded without a
    sha256). Otherwise ``ValueError``, before any model is loaded.
    """
    from agents.tuners.evaluate import rollout_episodes
    from agents.tuners.model_files import load_model_checked

    runs: list[dict[str, Any]] = []
    todo = _saved_models(rows, results_dir, trust_code=trust_code, own=own)
    levels = ([0.0] if nominal else []) + [float(s) for s in spreads]
    bar = tqdm(total=len(todo) * sum(1 if s == 0 else n_draws for s in levels),
               desc="generalize (policies)", unit="episode", file=sys.stderr)  # fmt: skip
    for r, res, rec in todo:
        model = load_model_checked(Path(results_dir), rec, res.extra["algo"],
                                   trust_code=trust_code)  # fmt: skip
        kw = {**res.extra.get("env_kwargs", {}), "action_mode": res.extra["action_mode"]}
        for spread in levels:
            cfg = EnvConfig.from_env_kwargs(heldout_env_kwargs(kw, spread, n_draws))
            tol = task_constants(cfg)[1]
            for k in range(1 if spread == 0 else n_draws):
                opt = None if spread == 0 else {"mismatch_index": k}
                ep = rollout_episodes(model, cfg, eval_seed, opt)
                runs.append(_run_row(f"{r['method']} (policy)", r["seed"], spread, k, ep.e_max[0],
                                     ep.ended_at(0), float(ep.returns[0]), tol))  # fmt: skip
                bar.update()
    bar.close()
    return runs


def _ms(a: np.ndarray) -> tuple[float, float]:
    return float(a.mean()), float(a.std() if np.ptp(a) > 0 else 0.0)


def summarize(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (method, spread): mean, std (and median of final e^max) over seeds x draws."""
    out = []
    methods = list(dict.fromkeys(r["method"] for r in runs))
    spreads = sorted({r["spread"] for r in runs})
    for s in spreads:
        for m in methods:
            rs = [r for r in runs if r["method"] == m and r["spread"] == s]
            if not rs:
                continue
            row: dict[str, Any] = {
                "method": m, "spread": s, "n_runs": len(rs),
                "n_seeds": len({r["seed"] for r in rs}),
            }  # fmt: skip
            for k in _METRICS:
                a = np.array([float(r[k]) for r in rs])
                if k in ("monotone_tol", "diverged"):
                    row[f"frac_{k}"] = float(a.mean())
                else:
                    row[f"{k}_mean"], row[f"{k}_std"] = _ms(a)
            row["final_e_max_median"] = float(np.median([r["final_e_max"] for r in rs]))
            out.append(row)
    return out


def _spread_label(s: float) -> str:
    return "nominal (spread 0)" if s == 0 else f"spread {s:g}"


def write_generalization(
    runs: list[dict[str, Any]], out: Path, meta: dict[str, Any]
) -> tuple[str, list[dict[str, Any]]]:
    """Write ``generalization.{json,csv,md,png}`` under ``out``; return (table, summary)."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(runs)
    # every file through ilc_gym.common.folder: written whole, through no link
    atomic_write_text(
        out / "generalization.json",
        json.dumps({"config": meta, "summary": summary, "runs": runs}, indent=1),
    )
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(summary[0]))
    w.writeheader()
    w.writerows(summary)
    atomic_write_text(out / "generalization.csv", buf.getvalue())
    lines = [
        f"Gains tuned on the nominal model, replayed on {meta['n_draws']} held-out "
        f"mismatch draws per spread (model parameters x (1 + spread U(-1, 1)), seed "
        f"{meta['heldout_seed']}); mean ± std over seeds x draws. RL: nominal schedule "
        f"replayed open loop; '(policy)' rows: the saved model rolled out closed loop on "
        f"the env. 'diverged': the run diverged, or (limits set, terminate_on_limit) broke "
        f"eq. (1) and ended, its e^max then read as the divergence bound. "
        f"Source: {meta['source']}.",
        "",
        "| spread | method | runs | final e^max [rad] | median final e^max [rad] "
        "| peak e^max [rad] | monotone | diverged | episode return |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        lines.append(
            f"| {r['spread']:g} | {r['method']} | {r['n_runs']} "
            f"| {r['final_e_max_mean']:.3g} ± {r['final_e_max_std']:.3g} "
            f"| {r['final_e_max_median']:.3g} "
            f"| {r['peak_e_max_mean']:.3g} ± {r['peak_e_max_std']:.3g} "
            f"| {r['frac_monotone_tol']:.2f} | {r['frac_diverged']:.2f} "
            f"| {r['episode_return_mean']:.4g} ± {r['episode_return_std']:.4g} |"
        )
    table = "\n".join(lines) + "\n"
    atomic_write_text(out / "generalization.md", table)
    _box_plot(runs, out / "generalization.png")
    return table, summary


def _box_plot(runs: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r["method"] for r in runs))
    spreads = sorted({r["spread"] for r in runs if r["spread"] > 0}) or [0.0]
    fig, axes = plt.subplots(1, len(spreads), figsize=(0.9 * len(methods) * len(spreads) + 2, 3.8),
                             squeeze=False, sharey=True)  # fmt: skip
    for ax, s in zip(axes[0], spreads, strict=True):
        data = [[r["final_e_max"] for r in runs if r["method"] == m and r["spread"] == s]
                for m in methods]  # fmt: skip
        ax.boxplot(data, tick_labels=methods, whis=(0, 100))
        nominal = [[r["final_e_max"] for r in runs if r["method"] == m and r["spread"] == 0]
                   for m in methods]  # fmt: skip
        if all(nominal):
            ax.plot(np.arange(1, len(methods) + 1), [np.median(v) for v in nominal], "rx",
                    label="nominal model (median over seeds)")  # fmt: skip
            ax.legend(fontsize=7, loc="upper left")
        ax.set_yscale("log")
        ax.set_title(_spread_label(s), fontsize=9)
        ax.tick_params(axis="x", labelrotation=45, labelsize=7)
        ax.grid(True, which="both", axis="y", alpha=0.3)
    axes[0, 0].set_ylabel("final e^max on held-out models [rad]")
    fig.suptitle("whiskers: min to max over seeds x draws", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def load_results(results_dir: str | Path, methods: list[str] | None = None) -> list[dict]:
    """The rows of a comparison's ``results.json`` (optionally only ``methods``); a folder
    holding a symbolic link is refused (a row or a model is never read from elsewhere)."""
    from ilc_gym.common.folder import check_no_links

    check_no_links(results_dir, "results_dir")
    path = Path(results_dir) / "results.json"
    if not path.exists():
        raise ValueError(f"results_dir: no results.json in {results_dir}")
    try:
        rows = json.loads(path.read_text())
    except (ValueError, RecursionError) as exc:
        raise ValueError(f"{path} is not valid JSON ({exc})") from None
    keys = {"method", "seed", "result", "eval"}
    if (
        not isinstance(rows, list)
        or not rows
        or not all(isinstance(r, dict) and keys <= set(r) for r in rows)
    ):
        raise ValueError(f"{path} holds no comparison results (a non-empty list of rows with "
                         f"{sorted(keys)}, as ilc-gym compare writes)")  # fmt: skip
    if methods is not None:
        unknown = sorted(set(methods) - {r["method"] for r in rows})
        if unknown:
            raise ValueError(f"methods: {unknown} not in {path}")
        rows = [r for r in rows if r["method"] in methods]
    return rows


def generalize_from(
    results_dir: str | Path,
    out: str | Path,
    spreads: tuple[float, ...] = DEFAULT_SPREADS,
    n_draws: int = DEFAULT_N_DRAWS,
    methods: list[str] | None = None,
    *,
    closed_loop: bool = False,
    trust_code: bool = False,
    own: bool = False,
) -> str:
    """Read ``results_dir/results.json``, evaluate on held-out draws, write under ``out``.

    ``closed_loop`` adds the rollouts of the saved RL models (:func:`generalize_policies`:
    they are loaded only with ``own`` or ``trust_code``, checked before anything runs).
    """
    rows = load_results(results_dir, methods)
    if closed_loop:  # refused before the replay, not after it
        _saved_models(rows, results_dir, trust_code=trust_code, own=own)
    runs = generalize(rows, spreads, n_draws)
    if closed_loop:
        runs += generalize_policies(rows, results_dir, spreads, n_draws, trust_code=trust_code,
                                    own=own)  # fmt: skip
    meta = {"source": str(results_dir), "spreads": list(spreads), "n_draws": n_draws,
            "heldout_seed": HELDOUT_SEED, "closed_loop": closed_loop}  # fmt: skip
    table, _ = write_generalization(runs, Path(out), meta)
    return table
