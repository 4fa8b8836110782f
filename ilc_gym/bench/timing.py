"""Timing helpers of the benchmarks: medians over repeats, interleaved or in rotated rounds.

These machines are noisy: the fast candidates are timed one call of each per repeat
(:func:`interleaved_medians`), so that drift of the machine hits all of them alike, and
the long series run their cases once per round in an order rotated every round
(:func:`rotating_rounds`).
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable

__all__ = [
    "interleaved_medians",
    "interleaved_times",
    "median_ratio",
    "median_time",
    "rotating_rounds",
]


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def interleaved_times(fns: dict[str, Callable[[], object]], repeats: int) -> list[dict[str, float]]:
    """Seconds per call of each candidate, one call of each per repeat: one dict a repeat
    (so that ratios can be taken repeat by repeat, :func:`median_ratio`)."""
    rounds = []
    for _ in range(repeats):
        row = {}
        for key, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            row[key] = time.perf_counter() - t0
        rounds.append(row)
    return rounds


def interleaved_medians(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median seconds per call of each candidate, one call of each per repeat."""
    rounds = interleaved_times(fns, repeats)
    return {k: statistics.median(r[k] for r in rounds) for k in fns}


def rotating_rounds(
    cases: dict[str, Callable[[], float]], n_rounds: int, unit: str = "trials"
) -> tuple[list[dict[str, float]], dict[str, float]]:
    """Rates of every case once per round, the order rotated by one each round.

    Each case returns a rate (``unit``/s). Each round also records the load average
    before it (``load_before``) and prints one line. Returns the rounds and the median
    rate of each case over them.
    """
    names = list(cases)
    rounds: list[dict[str, float]] = []
    for i in range(n_rounds):
        k = i % len(names)
        load0 = os.getloadavg()[0]
        r = {name: cases[name]() for name in names[k:] + names[:k]}
        r["load_before"] = load0
        rounds.append(r)
        rates = ", ".join(f"{name} {r[name]:.0f}" for name in names)
        print(f"round {i + 1}/{n_rounds} (load {load0:.2f}): {rates} {unit}/s", flush=True)
    return rounds, {name: statistics.median(r[name] for r in rounds) for name in names}


def median_ratio(rounds: list[dict[str, float]], num: str, den: str) -> float:
    """The median over the rounds of each round's ``num / den``."""
    return statistics.median(r[num] / r[den] for r in rounds)
