"""Judge every committed final answer on its task's test set, in place.

Each job file of the committed ladders and comparisons holds a tuner's final answer
(its gains, or its gain policy). This script adds to each job's record the referee's
verdict on the task's test set (``"test"``: :func:`agents.tuners.evaluate.judge`, the
returns on every test seed of :mod:`ilc_gym.envs.splits`, with their mean, standard
error and IQM), exactly as a fresh run of the same job records it, and rewrites the job
file through the folder's job store (atomic, checked). Nothing is tuned again. A
record that already has its verdict is left as it is, so the script resumes.

An RL row of a ladder keeps only the last trial's gains of the schedule its policy
played, and the trained policy is not committed: it cannot be judged again, and its
verdict says so (``{"split": "test", "unavailable": ...}``). An RL row of a comparison
keeps the whole schedule, which the referee replays as the answer, as for a fresh run.

Run: ``python experiments/rescore_test_set.py`` (all folders; ``--folders`` picks some).
Each distinct answer costs one batched call (about 5-8 s on the digital task on 2 cores;
answers that recur, such as the heuristic's, are judged once). The tables are then
re-rendered with ``python experiments/render_tables.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from agents.study.jobstore import JobStore, read_job_file
from agents.study.ladder import LADDER_RL_UNAVAILABLE, record_answer
from agents.tuners.evaluate import deterministic, judge, verdict
from agents.tuners.methods import RL_METHODS
from agents.tuners.protocol import EnvConfig, task_constants

RESULTS = Path(__file__).resolve().parent / "results"
LADDERS = ("ladder_digital", "ladder_v0", "rl_tuned_digital", "rl_tuned_family")
COMPARES = ("compare_digital", "compare_digital_quick")


def _base(method: str) -> str:
    return method.removesuffix("-inc")


def _read(path: Path) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """(record, job header) of a job file; a bare record of the older layout (no
    checksum, which the readers of the package refuse) is read as it is, with no header:
    this script migrates such files by judging them and writing them checked."""
    text = path.read_text()
    d = json.loads(text)
    if isinstance(d, dict) and "format" not in d:
        return d, None
    return read_job_file(path)


def rescore_folder(folder: Path, cache: dict[str, Any]) -> tuple[int, int]:
    """Add the test verdict to every job of ``folder``; (jobs judged, jobs already done)."""
    command = json.loads((folder / "command.json").read_text())
    env_kwargs = command["env_kwargs"]
    ladder = command["command"] == "ladder"
    judged = skipped = 0
    det = deterministic(env_kwargs)
    bound = task_constants(EnvConfig.from_env_kwargs(env_kwargs))[2]  # divergence bound
    paths = sorted((folder / "jobs").glob("*.json"))
    for i, path in enumerate(paths):
        rec, job = _read(path)
        redo = det and "unavailable" in rec.get("test", {})
        if "test" in rec and not redo:
            skipped += 1
            continue
        if ladder:
            describe = {"method": rec["method"], "budget": rec["budget"], "seed": rec["seed"],
                        "env_kwargs": env_kwargs,
                        "rl_overrides": command["rl_overrides"]}  # fmt: skip
            answer = None if _base(rec["method"]) in RL_METHODS else record_answer(rec)
        else:
            describe = {"method": rec["method"], "seed": rec["seed"],
                        "budget": command["budget"], "env_kwargs": env_kwargs,
                        "rl_overrides": command["rl_overrides"]}  # fmt: skip
            res = rec["result"]
            answer = res.get("policy") or res["gains"]
        if job is not None:  # a checked file: its own header, as it was written
            if job != describe:
                raise RuntimeError(f"{path}: its job {job} is not {describe}")
            describe = job
        if answer is None and det:
            # one deterministic episode: the referee's episode of the schedule the policy
            # played is its whole test set (any reset seed gives the same bits)
            diverged = rec["final_e_max"] >= bound
            v: dict[str, Any] = verdict([rec["episode_return"]], "test", [diverged])
        elif answer is None:
            v = dict(LADDER_RL_UNAVAILABLE)
        else:
            key = json.dumps([env_kwargs, answer], sort_keys=True)
            if key not in cache:
                cache[key] = judge(answer, env_kwargs)
            v = cache[key]
            if det and v["mean"] != rec.get("episode_return", v["mean"]):
                raise RuntimeError(f"{path}: the deterministic task gave another return")
        rec = {**{k: x for k, x in rec.items() if k != "test"}, "test": v}
        JobStore(path.parent, describe=lambda _k, d=describe: d).save(path.stem, rec)
        judged += 1
        print(f"{folder.name} [{i + 1}/{len(paths)}] {path.stem}: "
              f"{v.get('mean', 'unavailable')}", file=sys.stderr, flush=True)  # fmt: skip
    return judged, skipped


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--folders", nargs="+", default=[*LADDERS, *COMPARES],
                   choices=[*LADDERS, *COMPARES], help="committed folders to re-score")  # fmt: skip
    args = p.parse_args(argv)
    cache: dict[str, Any] = {}
    for name in args.folders:
        t0 = time.perf_counter()
        judged, skipped = rescore_folder(RESULTS / name, cache)
        print(f"{name}: {judged} jobs judged, {skipped} already judged, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
