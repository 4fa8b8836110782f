"""The normalized score: 0 for the centre of the action box, 1 for the best known policy.

``score = (return - centre) / (best - centre)`` per task, with the reference returns
committed in ``agents/study/scores.json`` (its ``version``, and for each number where it
comes from; ``experiments/normalized_score_refs.py`` rewrites it). The centre is action 0
of the env's action box, the gains an untrained Gaussian policy plays on average; the best
is the best test-set mean among the committed answers, so it scores 1 on its own mean.
Both are means over the task's test set (:func:`agents.tuners.evaluate.judge`), each
with its standard error (``centre_se``, ``best_se``). A score above 1 beats the best
known policy; one below 0 does worse than not tuning at all. A return is comparable with
the references only when it is judged the same way (``scored_as``): the test-set mean
(``ladder``, ``compare``, ``sequential``) on the nominal tasks, the mean over the
held-out draws and evaluation seeds of ``headroom`` on the robot family.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

__all__ = ["SCORES_VERSION", "normalized_score", "references", "task_key"]

#: the version of the reference returns this code was written for
SCORES_VERSION = 3
#: the robot family's task key (its references are the headroom study's)
FAMILY = "TT3000DigitalILC-v0/robot_family"


@cache
def _load() -> dict[str, Any]:
    doc = json.loads(resources.files("agents").joinpath("study", "scores.json").read_text())
    if doc["version"] != SCORES_VERSION:
        raise RuntimeError(f"scores.json has version {doc['version']}, not {SCORES_VERSION}")
    return doc


def references() -> dict[str, dict[str, Any]]:
    """Task -> {centre, best, their sources, scored_as}: the committed reference returns."""
    return {k: dict(v) for k, v in _load()["tasks"].items()}


def task_key(env_kwargs: dict[str, Any] | None) -> str | None:
    """The task of ``env_kwargs`` if the normalized score has references for it (a nominal
    task: ``env_id`` alone, ``TT3000ILC-v0`` by default), else None (a preset or other
    kwargs change the task, and the references do not hold for it)."""
    kw = dict(env_kwargs or {})
    env_id = kw.pop("env_id", "TT3000ILC-v0")
    return env_id if not kw and env_id in _load()["tasks"] else None


def normalized_score(task: str, ret: float) -> float:
    """``(ret - centre) / (best - centre)`` of ``task`` (a key of :func:`references`)."""
    tasks = _load()["tasks"]
    if task not in tasks:
        raise ValueError(f"no normalized-score references for task {task!r}; known: "
                         f"{sorted(tasks)}")  # fmt: skip
    ref = tasks[task]
    return (float(ret) - ref["centre"]) / (ref["best"] - ref["centre"])
