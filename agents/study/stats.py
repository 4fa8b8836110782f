"""RL-evaluation aggregates with stratified bootstrap intervals, in numpy.

The statistics that rliable (Agarwal et al., "Deep RL at the Edge of the Statistical
Precipice", NeurIPS 2021) made standard, reimplemented in numpy so that the benchmark
does not depend on rliable: ``pip install --dry-run rliable`` (1.2.0) here pulls no
jax/tf, but ten packages (arch, statsmodels, pandas, seaborn, patsy, formulaic, ...)
for what is about 100 lines of numpy. The definitions follow ``rliable.metrics``
and ``rliable.library``:

- scores of one method are an array of shape ``(n_runs, n_tasks)``: one row per run
  (seed, or seed x robot draw), one column per task (env, or held-out draw);
- :func:`iqm`: the interquartile mean, the mean of the middle 50 % of all
  ``n_runs * n_tasks`` scores (``scipy.stats.trim_mean(.., 0.25)``, flattened);
- :func:`mean`, :func:`median`: of the per-task means over runs;
- :func:`optimality_gap`: ``gamma - mean(min(score, gamma))``, how far below a target
  ``gamma`` the scores fall on average;
- :func:`stratified_bootstrap_ci`: resample runs with replacement **within each task**
  (the strata), independently per method, recompute the aggregate, and take the
  percentile interval of the replicates;
- :func:`performance_profile`: the fraction of all scores above each threshold tau,
  with bootstrap bands;
- :func:`probability_of_improvement`: P(X > Y) + P(X = Y) / 2 per task (the
  Mann-Whitney U statistic over ``n_x * n_y``), averaged over tasks.

Every function is deterministic given ``seed``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

__all__ = [
    "AGGREGATES",
    "aggregate_table",
    "iqm",
    "mean",
    "median",
    "optimality_gap",
    "performance_profile",
    "probability_of_improvement",
    "stratified_bootstrap_ci",
]

Aggregate = Callable[[np.ndarray], float]


def _as_scores(scores: object) -> np.ndarray:
    """``(n_runs, n_tasks)`` float array; a 1-D input is one task."""
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"scores must have shape (n_runs, n_tasks), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("scores must be finite")
    return a


def iqm(scores: object) -> float:
    """Interquartile mean over all runs and tasks: the mean of the middle 50 %.

    As ``scipy.stats.trim_mean(scores, 0.25, axis=None)``: with N scores sorted, the
    ``int(0.25 N)`` lowest and highest are cut and the rest averaged.
    """
    a = np.sort(_as_scores(scores), axis=None)
    cut = int(0.25 * a.size)
    return float(a[cut : a.size - cut].mean())


def mean(scores: object) -> float:
    """Mean over tasks of the per-task mean over runs."""
    return float(_as_scores(scores).mean(axis=0).mean())


def median(scores: object) -> float:
    """Median over tasks of the per-task mean over runs (rliable's ``aggregate_median``)."""
    return float(np.median(_as_scores(scores).mean(axis=0)))


def optimality_gap(scores: object, gamma: float) -> float:
    """``gamma - mean(min(score, gamma))``: 0 when every score reaches ``gamma``."""
    return float(gamma - np.minimum(_as_scores(scores), gamma).mean())


#: the aggregates of the study's tables, by name
AGGREGATES: dict[str, Aggregate] = {"IQM": iqm, "mean": mean, "median": median}


def _bootstrap_indices(rng: np.random.Generator, n_runs: int, n_tasks: int, reps: int):
    """Run indices of shape (reps, n_runs, n_tasks): runs resampled within each task."""
    return rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))


def _replicates(a: np.ndarray, func: Aggregate, reps: int, rng: np.random.Generator) -> np.ndarray:
    n_runs, n_tasks = a.shape
    idx = _bootstrap_indices(rng, n_runs, n_tasks, reps)
    cols = np.arange(n_tasks)[None, None, :]
    resampled = a[idx, cols]  # (reps, n_runs, n_tasks)
    return np.array([func(r) for r in resampled])


def stratified_bootstrap_ci(
    scores: object,
    func: Aggregate = iqm,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(point estimate, lower, upper): percentile interval of a stratified bootstrap.

    Runs are resampled with replacement within each task (column), so every replicate
    keeps each task's number of runs; the interval is the ``(1 - confidence) / 2`` and
    ``(1 + confidence) / 2`` quantiles of ``func`` over ``reps`` replicates.
    """
    a = _as_scores(scores)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps!r}")
    rep = _replicates(a, func, reps, np.random.default_rng(seed))
    lo, hi = np.quantile(rep, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(func(a)), float(lo), float(hi)


def aggregate_table(
    score_dict: Mapping[str, object],
    aggregates: Mapping[str, Aggregate] | None = None,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> dict[str, dict[str, tuple[float, float, float]]]:
    """``{method: {aggregate: (point, lo, hi)}}``: each method bootstrapped on its own
    (per-method strata; a different but fixed stream per method and aggregate)."""
    aggregates = dict(aggregates or AGGREGATES)
    out: dict[str, dict[str, tuple[float, float, float]]] = {}
    for i, (method, scores) in enumerate(score_dict.items()):
        out[method] = {
            name: stratified_bootstrap_ci(
                scores, f, reps=reps, confidence=confidence, seed=seed + 1000 * i + j
            )
            for j, (name, f) in enumerate(aggregates.items())
        }
    return out


def performance_profile(
    scores: object,
    taus: object,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(profile, lower, upper), each of shape (len(taus),).

    ``profile[k]`` is the fraction of all runs and tasks with score > ``taus[k]``
    (rliable's score distribution); the band is the percentile interval of a
    stratified bootstrap over runs.
    """
    a = _as_scores(scores)
    t = np.asarray(taus, dtype=np.float64).ravel()

    def profile(x: np.ndarray) -> np.ndarray:
        return (x.reshape(-1)[:, None] > t[None, :]).mean(axis=0)

    rng = np.random.default_rng(seed)
    n_runs, n_tasks = a.shape
    idx = _bootstrap_indices(rng, n_runs, n_tasks, reps)
    resampled = a[idx, np.arange(n_tasks)[None, None, :]]
    rep = np.stack([profile(r) for r in resampled])
    lo, hi = np.quantile(rep, [(1 - confidence) / 2, (1 + confidence) / 2], axis=0)
    return profile(a), lo, hi


def probability_of_improvement(scores_x: object, scores_y: object) -> float:
    """P(X > Y) over tasks: per task the Mann-Whitney U / (n_x n_y), ties counted 1/2,
    then averaged over tasks. Both arrays need the same number of tasks."""
    x, y = _as_scores(scores_x), _as_scores(scores_y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"scores need the same tasks, got {x.shape[1]} and {y.shape[1]}")
    per_task = []
    for j in range(x.shape[1]):
        d = x[:, j][:, None] - y[:, j][None, :]
        per_task.append(float((d > 0).mean() + 0.5 * (d == 0).mean()))
    return float(np.mean(per_task))
