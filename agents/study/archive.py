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

import gzip
import hashlib
import itertools
import json
import math
from importlib import resources
from pathlib import Path
from typing import Any

from agents.study.jobstore import read_job_file
from ilc_gym.common.folder import check_no_links, read_text_nofollow

__all__ = [
    "ARCHIVE_FORMAT",
    "ARCHIVE_OPTIONAL_FIELDS",
    "ARCHIVE_RUN_FIELDS",
    "ARCHIVE_RUN_SCHEMA",
    "ARCHIVE_SOURCES",
    "COMPARES",
    "LADDERS",
    "OPTIONAL_DEFAULTS",
    "OPTIONAL_FIELDS",
    "RESULTS",
    "RUN_FIELDS",
    "RUN_SCHEMA_VERSION",
    "NonFinite",
    "build_archive",
    "check_archive_run",
    "check_run",
    "comparison_points",
    "describe_archive",
    "load_runs",
    "read_archive",
    "shipped_archive",
    "write_archive",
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
    link (:class:`ilc_gym.common.folder.LinkedFolder`), a damaged job file, one of the
    older layout without a checksum, or a run off the schema (a NaN or an infinity
    included: ``agents.study.archive.NonFinite``). The runs' task is
    ``folder/command.json``'s ``env_kwargs``. The checksums show damage, not forgery
    (they have no key): ``ilc-gym leaderboard`` re-referees the answers it ranks.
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


# -- the shipped archive: one compact, checksummed file of the baseline runs -------------

#: the layout of an archive file (:func:`read_archive`)
ARCHIVE_FORMAT = "ilc-gym-archive/1"
#: the version of the archive's run record (:data:`ARCHIVE_RUN_FIELDS`)
ARCHIVE_RUN_SCHEMA = 1
#: the folders under :data:`RESULTS` the shipped archive is built from
ARCHIVE_SOURCES = ("ladder_digital", "ladder_v0", "sequential", "rl_study")
#: where the shipped archive is, in the package ``agents`` (package data: any install)
SHIPPED = ("study", "data", "archive.json.gz")
#: field -> JSON type of an archive run; ``answer`` is ``{"gains": [4 floats]}``,
#: ``{"policy": {...}}`` or null, and a null answer has ``no_answer`` saying why
ARCHIVE_RUN_FIELDS: dict[str, str] = {
    "method": "str", "budget": "int", "seed": "int", "trials_spent": "int", "test": "dict",
    "answer": "dict|null",
}  # fmt: skip
#: field -> JSON type of the fields some archive runs have
ARCHIVE_OPTIONAL_FIELDS: dict[str, str] = {
    "no_answer": "str", "curve": "list[[int, float]]", "stopped": "bool",
    "unrefereed_trials": "int",
}  # fmt: skip


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def check_archive_run(run: Any) -> dict[str, Any]:
    """``run`` if it is an archive run (:data:`ARCHIVE_RUN_FIELDS`), else ValueError
    naming the field: its verdict is checked as a ladder run's, its answer is gains (4
    finite floats) or a policy dict, and a run without an answer says why."""
    if not isinstance(run, dict):
        raise ValueError(f"an archive run is a JSON object, got {type(run).__name__}")
    for name, kind in {**ARCHIVE_RUN_FIELDS, **ARCHIVE_OPTIONAL_FIELDS}.items():
        if name not in run:
            if name in ARCHIVE_RUN_FIELDS:
                raise ValueError(f"archive run has no field {name!r}")
        elif kind == "dict|null":
            if run[name] is not None and not isinstance(run[name], dict):
                raise ValueError(f"archive run field {name!r} is not an object or null")
        elif not _is(run[name], kind):
            raise ValueError(f"archive run field {name!r} is not {kind}: {run[name]!r}")
    unknown = set(run) - set(ARCHIVE_RUN_FIELDS) - set(ARCHIVE_OPTIONAL_FIELDS)
    if unknown:
        raise ValueError(f"archive run has fields outside schema {ARCHIVE_RUN_SCHEMA}: "
                         f"{sorted(unknown)}")  # fmt: skip
    for name, low in _AT_LEAST.items():
        if name in run and run[name] < low:
            raise ValueError(f"archive run field {name!r} must be >= {low}, got {run[name]}")
    answer = run["answer"]
    if answer is None:
        if not run.get("no_answer"):
            raise ValueError("archive run has no answer and no 'no_answer' saying why")
    elif set(answer) == {"gains"}:
        g = answer["gains"]
        if not (_is(g, "list[float] (4)") and all(math.isfinite(x) for x in g)):
            raise ValueError(f"archive run's answer gains are not 4 finite floats: {g!r}")
    elif set(answer) != {"policy"} or not isinstance(answer["policy"], dict):
        raise ValueError(f"archive run's answer is not {{'gains'}} or {{'policy'}}: {answer!r}")
    _check_verdict(run["test"])
    return run


def _ladder_source(folder: Path, config: dict[str, Any]) -> list[dict[str, Any]]:
    from agents.tuners.methods import RL_METHODS

    doc = folder / "ladder.json"
    if doc.is_file():
        records = [check_run(r) for r in json.loads(read_text_nofollow(doc))["records"]]
    else:
        records = load_runs(folder)
    runs = []
    for r in records:
        run: dict[str, Any] = {k: r[k] for k in ("method", "budget", "seed", "trials_spent")}
        run["test"] = r.get("test", {"split": "test", "unavailable": "not judged"})
        if r["method"].removesuffix("-inc") in RL_METHODS:
            run["answer"] = None
            run["no_answer"] = ("an RL policy plays a schedule of gains; its trained policy is "
                                "not kept, so its verdict cannot be judged again")  # fmt: skip
        elif "policy" in r:
            run["answer"] = {"policy": r["policy"]}
        else:
            run["answer"] = {"gains": r["gains"]}
        if r["curve"]:
            run["curve"] = r["curve"]
        for k in ("stopped", "unrefereed_trials"):
            if r.get(k):
                run[k] = r[k]
        runs.append(check_archive_run(run))
    return [{"name": folder.name, "kind": "ladder", "env_kwargs": config["env_kwargs"],
             "command": _command_text(folder), "runs": runs}]  # fmt: skip


#: the sequential study's task names -> env kwargs (the robot family is judged on held-out
#: draws by ``ilc-gym headroom``'s referee, not by the test set: its runs are not ranked)
SEQUENTIAL_TASKS = {
    "digital": {"env_id": "TT3000DigitalILC-v0"},
    "v0": {},
    "family": {"env_id": "TT3000DigitalILC-v0", "robot_family": "train"},
}


def _task_source(folder: Path, kind: str, task: str, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One archive source of a study folder's ``task`` (a name of :data:`SEQUENTIAL_TASKS`),
    its runs checked."""
    for r in runs:
        check_archive_run(r)
    src = {"name": folder.name, "kind": kind, "task_name": task,
           "env_kwargs": SEQUENTIAL_TASKS[task], "command": _command_text(folder),
           "runs": runs}  # fmt: skip
    if task == "family":  # trained on the family's training robots, judged on held-out
        src["judged_on"] = "held-out draws 0-15 x seeds 9000-9002 (ilc-gym headroom)"
    return src


def _sequential_source(folder: Path, config: dict[str, Any]) -> list[dict[str, Any]]:
    from agents.tuners.evaluate import verdict

    jobs = {p.stem: read_job_file(p)[0] for p in sorted((folder / "jobs").glob("*.json"))}
    seed = int(config.get("seed", 0))
    out = []
    for task in config["tasks"]:
        runs = []
        for key, fit in jobs.items():
            if not key.startswith(f"fit__{task}__"):
                continue
            ev = jobs[f"eval__{task}__{fit['method']}"]
            test = verdict(ev["returns"], "test")
            test["diverged"] = int(ev["diverged"])
            pol = fit["policy"]
            answer = {"gains": pol["gains"]} if pol.get("kind") == "constant" else {"policy": pol}
            runs.append({"method": fit["method"], "budget": int(fit["budget"]), "seed": seed,
                         "trials_spent": int(fit["trials_spent"]), "test": test,
                         "answer": answer})  # fmt: skip
        for key, rl in jobs.items():
            if not key.startswith(f"rl__{task}__"):
                continue
            _, _, method, s = key.split("__")
            test = verdict(rl["returns"], "test")
            test["diverged"] = int(rl["diverged"])
            runs.append({"method": method, "budget": int(rl["trials_spent"]),
                         "seed": int(s.removeprefix("s")), "trials_spent": int(rl["trials_spent"]),
                         "test": test, "answer": None,
                         "no_answer": "a residual RL policy (its model file is not in the "
                         "archive), so its verdict cannot be judged again"})  # fmt: skip
        out.append(_task_source(folder, "sequential", task, runs))
    return out


def _rl_study_source(folder: Path, config: dict[str, Any]) -> list[dict[str, Any]]:
    """The RL agents set up by field practice (``ilc-gym rl-study``): one run per (task,
    algorithm, seed) of its main rows, judged on the sequential study's test episodes; its
    ablation rows (one change at a time, at a tenth of the steps) are a diagnostic and are
    left out."""
    from agents.tuners.evaluate import verdict

    jobs = {p.stem: read_job_file(p)[0] for p in sorted((folder / "jobs").glob("*.json"))}
    out = []
    for task in config["tasks"]:
        runs = []
        for key, rl in jobs.items():
            parts = key.split("__")
            if len(parts) != 3 or parts[0] != task:
                continue
            test = verdict(rl["returns"], "test")
            test["diverged"] = int(rl["diverged"])
            suffix = {"residual": "-res", "increment": "-inc"}.get(rl["mode"], "")
            runs.append({"method": f"{parts[1]}{suffix}", "budget": int(rl["trials_spent"]),
                         "seed": int(rl["seed"]), "trials_spent": int(rl["trials_spent"]),
                         "test": test, "answer": None,
                         "no_answer": "an RL policy played closed loop (its model file is not "
                         "in the archive), so its verdict cannot be judged again"})  # fmt: skip
        out.append(_task_source(folder, "rl-study", task, runs))
    return out


def _command_text(folder: Path) -> str:
    p = folder / "command.txt"
    return read_text_nofollow(p).strip() if p.is_file() else ""


def build_archive(folders: list[str | Path], version: int) -> dict[str, Any]:
    """The archive of the runs in ``folders`` (``ilc-gym ladder``, ``ilc-gym
    sequential`` and ``ilc-gym rl-study`` result folders), data version ``version``: one
    source per folder and task, each with its env kwargs, the command that made it and
    its runs (method, budget, seed, trials spent, the referee's test-set verdict and the
    final answer). A run whose (task, method, budget, seed) an earlier folder holds is
    left out."""
    import ilc_gym
    from agents.study import scores

    sources, seen = [], set()
    for folder in map(Path, folders):
        cmd = folder / "command.json"
        if not cmd.is_file():
            raise ValueError(f"{folder} is not an ilc-gym result folder (no command.json)")
        config = json.loads(read_text_nofollow(cmd))
        kind = config.get("command") if isinstance(config, dict) else None
        if kind == "ladder":
            got = _ladder_source(folder, config)
        elif kind == "sequential":
            got = _sequential_source(folder, config)
        elif kind == "rl-study":
            got = _rl_study_source(folder, config)
        else:
            raise ValueError(f"{folder} holds an ilc-gym {kind} run, not a ladder, sequential "
                             "or rl-study one")  # fmt: skip
        for src in got:
            task = scores.task_key(src["env_kwargs"])
            if src.get("task_name") == "family":
                task = scores.FAMILY  # its references are the headroom study's
            src["task"] = task
            keep = []
            for r in src["runs"]:
                key = (task, json.dumps(src["env_kwargs"], sort_keys=True), r["method"],
                       r["budget"], r["seed"])  # fmt: skip
                if key not in seen:
                    seen.add(key)
                    keep.append(r)
            src["runs"] = keep
            sources.append(src)
    body = {"sources": sources}
    return {"format": ARCHIVE_FORMAT, "version": int(version),
            "run_schema": ARCHIVE_RUN_SCHEMA, "scores_version": scores.SCORES_VERSION,
            "made_with": f"ilc-gym {ilc_gym.__version__}",
            "n_runs": sum(len(s["runs"]) for s in sources),
            "sha256": hashlib.sha256(_canonical(body)).hexdigest(), **body}  # fmt: skip


def write_archive(doc: dict[str, Any], path: str | Path) -> Path:
    """Write ``doc`` (:func:`build_archive`) to ``path``: gzip-compressed compact JSON,
    the same bytes for the same runs (no time stamp in the gzip header)."""
    from ilc_gym.common.folder import atomic_write_bytes

    blob = gzip.compress(_canonical(doc), compresslevel=9, mtime=0)
    return atomic_write_bytes(path, blob, "--out")


def shipped_archive() -> Any:
    """The archive that ships with the package (``agents/study/data/archive.json.gz``, a
    :mod:`importlib.resources` traversable: found in any install)."""
    return resources.files("agents").joinpath(*SHIPPED)


def read_archive(path: str | Path | None = None) -> dict[str, Any]:
    """The archive at ``path`` (default: :func:`shipped_archive`), checked: its format,
    its checksum over the sources and every run (:func:`check_archive_run`); ValueError
    naming the file for one that fails."""
    where = path if path is not None else shipped_archive()
    try:
        raw = where.read_bytes() if path is None else Path(path).read_bytes()
        doc = json.loads(gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw)
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{where}: not an ilc-gym archive file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != ARCHIVE_FORMAT:
        raise ValueError(f"{where}: not an {ARCHIVE_FORMAT} file")
    if doc.get("run_schema") != ARCHIVE_RUN_SCHEMA or not isinstance(doc.get("sources"), list):
        raise ValueError(f"{where}: archive run schema {doc.get('run_schema')!r}, this ilc-gym "
                         f"reads {ARCHIVE_RUN_SCHEMA}")  # fmt: skip
    if hashlib.sha256(_canonical({"sources": doc["sources"]})).hexdigest() != doc.get("sha256"):
        raise ValueError(f"{where}: its runs do not match its sha256 (damaged or edited)")
    for src in doc["sources"]:
        for i, r in enumerate(src.get("runs", [])):
            try:
                check_archive_run(r)
            except ValueError as exc:
                raise ValueError(f"{where}: source {src.get('name')!r} run {i}: {exc}") from None
    return doc


def describe_archive(doc: dict[str, Any]) -> str:
    """One line naming an archive: version, runs and checksum."""
    return (f"archive version {doc['version']} ({doc['format']}, {doc['n_runs']} runs, "
            f"sha256 {doc['sha256'][:12]}, {doc['made_with']})")  # fmt: skip


def comparison_points(doc: dict[str, Any], task: str) -> dict[int, list[int]]:
    """Budget -> seeds of the archive's ladder runs on ``task``: the comparison points a
    run is comparable at (``ilc-gym ladder --like-archive`` runs exactly these)."""
    points: dict[int, set[int]] = {}
    for src in doc["sources"]:
        if src.get("kind") == "ladder" and src.get("task") == task:
            for r in src["runs"]:
                points.setdefault(r["budget"], set()).add(r["seed"])
    return {b: sorted(points[b]) for b in sorted(points)}
