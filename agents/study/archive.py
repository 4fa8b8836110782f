"""The committed baseline runs as a data set: the schema of one run and its loader.

Every ``ilc-gym ladder`` folder holds one JSON file per run, ``jobs/<key>.json``, and
``command.json`` (the task: env kwargs and RL overrides). A run is a flat record whose
fields and types are :data:`RUN_FIELDS` (and, where present, :data:`OPTIONAL_FIELDS`;
an absent ``stopped`` or ``unrefereed_trials`` reads as :data:`OPTIONAL_DEFAULTS`; a
``test`` verdict is checked to be whole and consistent),
version :data:`RUN_SCHEMA_VERSION`; ``docs/archive.md`` says what each field means. A
job file holds the record inside a checked ``ilc-gym-job/1`` file
(:func:`agents.study.jobstore.read_job_file`); a file of the older layout without a
checksum is refused, naming it. Every number of a run must be finite (a NaN or an
infinity is refused: :class:`NonFinite`) and every count in range (a budget >= 1, a
seed, trials spent and unrefereed trials >= 0).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

from agents.study.jobstore import read_job_file
from ilc_gym.common.folder import check_no_links, read_text_nofollow

__all__ = [
    "COMPARES",
    "LADDERS",
    "OPTIONAL_DEFAULTS",
    "OPTIONAL_FIELDS",
    "RESULTS",
    "RUN_FIELDS",
    "RUN_SCHEMA_VERSION",
    "NonFinite",
    "check_run",
    "load_runs",
]

#: the version of the run record :data:`RUN_FIELDS` describes
RUN_SCHEMA_VERSION = 3
#: the committed results (in a source checkout; absent from an installed wheel)
RESULTS = Path(__file__).resolve().parents[2] / "experiments" / "results"
#: the ladder folders of the archive, under :data:`RESULTS`
LADDERS = ("ladder_digital", "ladder_v0", "rl_tuned_digital", "rl_tuned_family")
#: the compare folders (another record: a TuningResult and its evaluation per job)
COMPARES = ("compare_digital", "compare_digital_quick")
#: field -> JSON type of every run record
RUN_FIELDS: dict[str, str] = {
    "method": "str",
    "budget": "int",
    "seed": "int",
    "trials_spent": "int",
    "budget_of_result": "int",
    "episode_return": "float",
    "final_e_max": "float",
    "peak_e_max": "float",
    "monotone_tol": "bool",
    "gains": "list[float] (4)",
    "curve": "list[[int, float]]",
}
#: field -> JSON type of the fields some records have
OPTIONAL_FIELDS: dict[str, str] = {
    "wall_time": "float", "hyperparams_sha256": "str", "policy": "dict", "stopped": "bool",
    "unrefereed_trials": "int", "test": "dict",
}  # fmt: skip
#: the value an optional field has when a record leaves it out (records of version 1 have
#: neither): a run not stopped by the referee, with no trial simulated outside its budget
OPTIONAL_DEFAULTS: dict[str, Any] = {"stopped": False, "unrefereed_trials": 0}


def _is(value: Any, kind: str) -> bool:
    if kind == "str":
        return isinstance(value, str)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "float":
        return isinstance(value, float)
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "dict":
        return isinstance(value, dict)
    if kind == "list[float] (4)":
        return isinstance(value, list) and len(value) == 4 and all(_is(v, "float") for v in value)
    if kind == "list[[int, float]]":
        return isinstance(value, list) and all(
            isinstance(p, list) and len(p) == 2 and _is(p[0], "int") and _is(p[1], "float")
            for p in value
        )
    raise ValueError(f"unknown type {kind!r}")


class NonFinite(ValueError):
    """A run holds a NaN or an infinity where a number is due (:func:`check_run`)."""


#: field -> the smallest value it may have
_AT_LEAST = {"budget": 1, "seed": 0, "trials_spent": 0, "budget_of_result": 1,
             "unrefereed_trials": 0}  # fmt: skip


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise NonFinite(f"run field {name!r} is not finite: {value!r}")


def check_run(record: Any) -> dict[str, Any]:
    """``record`` if it is a run of schema :data:`RUN_SCHEMA_VERSION`, else ValueError
    naming the first field that is missing, unknown or of another type; also refused:
    a count out of range (a ``budget`` below 1, a negative ``seed``, ...), a best-so-far
    ``curve`` whose trials decrease, whose score does not rise at every point, or that
    goes past ``trials_spent``, and (:class:`NonFinite`, a ValueError) a NaN or an
    infinity in any number of the run or its test verdict."""
    if not isinstance(record, dict):
        raise ValueError(f"a run is a JSON object, got {type(record).__name__}")
    for name, kind in {**RUN_FIELDS, **OPTIONAL_FIELDS}.items():
        if name not in record:
            if name in RUN_FIELDS:
                raise ValueError(f"run has no field {name!r}")
        elif not _is(record[name], kind):
            raise ValueError(f"run field {name!r} is not {kind}: {record[name]!r}")
    unknown = set(record) - set(RUN_FIELDS) - set(OPTIONAL_FIELDS)
    if unknown:
        raise ValueError(f"run has fields outside schema {RUN_SCHEMA_VERSION}: {sorted(unknown)}")
    for name, low in _AT_LEAST.items():
        if name in record and record[name] < low:
            raise ValueError(f"run field {name!r} must be >= {low}, got {record[name]}")
    if not record["method"].strip():
        raise ValueError("run field 'method' is empty")
    for name in ("episode_return", "final_e_max", "peak_e_max"):
        _finite(name, record[name])
    if not all(math.isfinite(p[1]) for p in record["curve"]):
        raise NonFinite(f"run field 'curve' holds a score that is not finite: {record['curve']}")
    curve = record["curve"]
    for (t0, s0), (t1, s1) in itertools.pairwise(curve):
        if t1 < t0 or not s1 > s0:
            raise ValueError(f"curve is not a best-so-far curve at trials {t1}: {curve}")
    if curve and curve[-1][0] > record["trials_spent"]:
        raise ValueError(f"curve goes past trials_spent {record['trials_spent']}: {curve}")
    if not all(math.isfinite(g) for g in record["gains"]):
        raise NonFinite(f"gains are not finite: {record['gains']}")
    if "test" in record:
        _check_verdict(record["test"])
    return record


def _check_verdict(v: dict[str, Any]) -> None:
    """A run's ``test`` field: the referee's verdict on the test set
    (:func:`agents.tuners.evaluate.verdict`), or one that says why there is none."""
    if v.get("split") != "test":
        raise ValueError(f"run field 'test' is not a test-set verdict: {v!r}")
    if "unavailable" in v:
        if not isinstance(v["unavailable"], str) or set(v) != {"split", "unavailable"}:
            raise ValueError(f"run field 'test' is not a test-set verdict: {v!r}")
        return
    keys = {"split", "n", "mean", "se", "iqm", "diverged", "returns"}
    if set(v) != keys:
        raise ValueError(f"run field 'test' has the fields {sorted(v)}, not {sorted(keys)}")
    r = v["returns"]
    if not (isinstance(r, list) and r and all(_is(x, "float") for x in r)):
        raise ValueError("run field 'test' holds returns that are not numbers")
    if not all(math.isfinite(x) for x in r):
        raise NonFinite("run field 'test' holds returns that are not finite")
    for name in ("mean", "se", "iqm"):
        if not _is(v[name], "float"):
            raise ValueError(f"run field 'test' has a {name} that is not a float: {v[name]!r}")
        if not math.isfinite(v[name]):
            raise NonFinite(f"run field 'test' has a {name} that is not finite: {v[name]!r}")
    if not (_is(v["n"], "int") and _is(v["diverged"], "int") and 0 <= v["diverged"] <= v["n"]):
        raise ValueError(f"run field 'test' has counts out of range: n {v['n']!r}, "
                         f"diverged {v['diverged']!r}")  # fmt: skip
    if v["n"] != len(r) or not math.isclose(v["mean"], math.fsum(r) / len(r), rel_tol=1e-9,
                                            abs_tol=1e-12):  # fmt: skip
        raise ValueError(f"run field 'test' is inconsistent: n {v['n']}, mean {v['mean']}, "
                         f"{len(r)} returns")  # fmt: skip


def load_runs(folder: str | Path) -> list[dict[str, Any]]:
    """Every run of the ladder folder ``folder`` (``jobs/*.json``, in file-name order),
    each checked against the run schema (:func:`agents.study.archive.check_run`).

    ValueError, naming the file, for a folder that is not a ladder's or holds a symbolic
    link (:class:`ilc_gym.common.folder.LinkedFolder`), a damaged job file,
    one of the older layout without a checksum, or a run off the schema (a NaN or an
    infinity included: :class:`NonFinite`). The runs' task is ``folder/command.json``'s
    ``env_kwargs``. The checksums show damage, not forgery (they have no key):
    ``ilc-gym leaderboard`` re-referees the answers it ranks.
    """
    folder = Path(folder)
    check_no_links(folder, "folder")  # a link would read someone else's file as a run
    cmd = folder / "command.json"
    try:
        config = json.loads(read_text_nofollow(cmd)) if cmd.is_file() else None
    except (OSError, ValueError):
        config = None
    if not isinstance(config, dict) or config.get("command") != "ladder":
        raise ValueError(f"{folder} is not an ilc-gym ladder folder (see its command.json)")
    runs = []
    for path in sorted((folder / "jobs").glob("*.json")):
        record, _ = read_job_file(path)
        try:
            runs.append(check_run(record))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
    return runs
