"""A run folder from someone else runs no code: hostile folders read by the API and the CLI.

Each hostile file would create a marker file if its code ran: a ``model.zip`` whose
pickle opens the marker for writing, a policy dict naming a module shipped inside the
folder (put first on ``sys.path`` and made the working directory, as ``python -m`` or
Jupyter run from the folder would), job files whose model path is absolute or ``../``
or whose sha256 is forged. Every reader must refuse in one line (exit status 2) and
leave no marker.
"""

from __future__ import annotations

import base64
import hashlib
import json
import pickle
import sys
import zipfile
from dataclasses import asdict
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

from agents.tuners import policies
from agents.tuners.policies import GainPolicy, as_policy, policy_from_dict, trusting_code

V0_ENV = {"n_samples": 201, "budget": 10}
V0 = ["--env", "TT3000ILC-v0", "--env-kwargs", json.dumps(V0_ENV)]


class _Opens:
    """Unpickled, it calls ``open(path, "w")``: the marker appears."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self) -> tuple:
        return (open, (self.path, "w"))


def _hostile_zip(path: Path, marker: Path) -> str:
    """An SB3-looking ``model.zip`` whose ``data`` holds a pickle that creates ``marker``;
    its sha256 (what a forger records next to it)."""
    blob = base64.b64encode(pickle.dumps(_Opens(marker))).decode()
    data = {"policy_class": {":type:": "<class 'type'>", ":serialized:": blob}}
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("_stable_baselines3_version", "2.0.0")
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _module(folder: Path, name: str, marker: Path) -> None:
    """``folder/name.py``: importing it creates ``marker`` (and defines a GainPolicy)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.py").write_text(
        "from pathlib import Path\n"
        f"Path({str(marker)!r}).write_text('imported')\n"
        "from agents.tuners.policies import ConstantGains\n"
        "class P(ConstantGains):\n"
        "    @classmethod\n"
        "    def from_dict(cls, d):\n"
        "        return cls([5.0, 1.0, 5.0, 1.0])\n"
    )


@pytest.fixture
def hostile(tmp_path, monkeypatch):
    """A folder that is the working directory and first on ``sys.path``, and its marker."""
    folder = tmp_path / "from_someone_else"
    folder.mkdir()
    monkeypatch.chdir(folder)
    monkeypatch.syspath_prepend(str(folder))
    return folder, tmp_path / "MARKER"


def _one_line(err: str) -> str:
    """The one error line of ``err`` (progress and status lines aside), no traceback."""
    lines = [x for x in err.strip().splitlines() if "error" in x]
    assert len(lines) == 1 and "Traceback" not in err and ": error: " in lines[0], err
    return lines[0]


def _exit_status(main, argv: list[str]) -> int:
    """``main(argv)``'s exit status, argparse's ``SystemExit`` included."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


# -- policy dicts: data never names code -------------------------------------------------
def test_a_policy_dict_naming_a_module_in_the_folder_imports_nothing(hostile):
    folder, marker = hostile
    _module(folder, "evil_policy", marker)
    d = {"class": "evil_policy:P"}
    for read in (policy_from_dict, as_policy):
        with pytest.raises(ValueError, match=r"'evil_policy:P' refused.*trust_code=True") as e:
            read(d)
        assert "\n" not in str(e.value) and "--trust-code" in str(e.value)
    from agents.tuners.evaluate import evaluate
    from agents.tuners.protocol import TuningResult

    res = TuningResult("x", 0, np.zeros((10, 4)), np.zeros(10), 40, 40, 0.0, policy=d)
    with pytest.raises(ValueError, match="refused"):
        evaluate(res, V0_ENV)
    assert not marker.exists() and "evil_policy" not in sys.modules


def test_a_resumed_sequential_piece_imports_no_module_its_job_names(hostile):
    from agents.study.sequential import SequentialConfig, eval_piece

    folder, marker = hostile
    _module(folder, "evil_seq", marker)
    with pytest.raises(ValueError, match="'evil_seq:P' refused"):
        eval_piece(SequentialConfig(), "v0", {"class": "evil_seq:P"})
    assert not marker.exists()


def test_the_opt_in_imports_the_named_class(hostile):
    folder, marker = hostile
    _module(folder, "trusted_policy", marker)
    with trusting_code():
        p = policy_from_dict({"class": "trusted_policy:P"})
    assert marker.exists() and isinstance(p, GainPolicy)
    marker.unlink()
    _module(folder, "trusted_policy2", marker)
    assert isinstance(policy_from_dict({"class": "trusted_policy2:P"}, trust_code=True),
                      GainPolicy)  # fmt: skip
    # a class already imported (by your own code) is used without any import
    assert type(policy_from_dict({"class": "trusted_policy:P"})).__name__ == "P"


def test_an_installed_policy_entry_point_is_accepted(hostile, monkeypatch):
    folder, marker = hostile
    _module(folder, "installed_policy", marker)
    ep = EntryPoint("mine", "installed_policy:P", policies.POLICY_ENTRY_POINT_GROUP)
    monkeypatch.setattr(policies, "entry_points",
                        lambda group: [ep] if group == ep.group else [])  # fmt: skip
    assert type(policy_from_dict({"class": "installed_policy:P"})).__name__ == "P"
    with pytest.raises(ValueError, match="refused"):  # another module of that folder
        policy_from_dict({"class": "installed_policy_not:P"})


def test_a_resumed_tune_folder_imports_no_module_its_result_names(hostile, capsys):
    from agents.study.tune import main

    folder, marker = hostile
    out = folder / "tune"
    argv = ["--method", "heuristic", "--budget", "40", *V0, "--out", str(out)]
    assert main(argv) == 0
    (path,) = out.glob("heuristic__seed0.json")
    doc = json.loads(path.read_text())
    inner = doc["data"] if isinstance(doc.get("data"), dict) else doc
    inner["policy"] = {"class": "evil_tune:P"}
    if {"job", "sha256", "data"} <= set(doc):  # a forger recomputes an unkeyed checksum
        blob = json.dumps({"job": doc["job"], "data": inner}, sort_keys=True,
                          separators=(",", ":"))  # fmt: skip
        doc["sha256"] = hashlib.sha256(blob.encode()).hexdigest()
    path.write_text(json.dumps(doc))
    _module(out, "evil_tune", marker)
    sys.path.insert(0, str(out))  # the folder is importable, as when Python starts in it
    try:
        capsys.readouterr()
        rc = main(argv)
    finally:
        sys.path.remove(str(out))
    err = capsys.readouterr().err
    assert not marker.exists() and "evil_tune" not in sys.modules
    if (out / "rejected").exists():  # the forgery was caught as an edit: set aside, redone
        assert rc == 0, err
    else:  # the forged file was read: its policy class is refused in one line
        assert rc == 2 and "'evil_tune:P' refused" in _one_line(err)


# -- models: only from inside the folder, with their recorded sha256 ---------------------
def test_load_model_checked_refuses_every_hostile_record(hostile):
    from agents.tuners.model_files import check_model_record, load_model_checked

    folder, marker = hostile
    sha = _hostile_zip(folder / "m" / "model.zip", marker)
    outside = folder.parent / "elsewhere" / "model.zip"
    out_sha = _hostile_zip(outside, marker)
    (folder / "link.zip").symlink_to(outside)
    (folder / "linkdir").symlink_to(outside.parent, target_is_directory=True)
    cases = [
        ({"path": str(outside), "sha256": out_sha}, "absolute"),
        ({"path": "../elsewhere/model.zip", "sha256": out_sha}, r"leaves its folder"),
        ({"path": "m/../../elsewhere/model.zip", "sha256": out_sha}, r"leaves its folder"),
        ({"path": "link.zip", "sha256": out_sha}, "outside the folder"),
        ({"path": "linkdir/model.zip", "sha256": out_sha}, "outside the folder"),
        ({"path": "m/model.zip", "sha256": "0" * 64}, "does not match its recorded sha256"),
        ({"path": "m/model.zip"}, "no recorded sha256"),
        ({"path": "m/nothing.zip", "sha256": sha}, "not found"),
        ("m/model.zip", "a model record is a dict"),
    ]
    for record, match in cases:
        for call in (lambda r: check_model_record(folder, r),
                     lambda r: load_model_checked(folder, r, "ppo", trust_code=True)):  # fmt: skip
            if match == "no recorded sha256":
                with pytest.raises(ValueError, match=match):
                    check_model_record(folder, record)
                continue
            with pytest.raises(ValueError, match=match) as e:
                call(record)
            assert "\n" not in str(e.value)
    assert not marker.exists()
    # the sha256 matches: the checks pass, and loading it would run it (hence --trust-code
    # for folders you did not write); the check alone loads nothing
    check_model_record(folder, {"path": "m/model.zip", "sha256": sha})
    assert not marker.exists()


def _hostile_comparison(folder: Path, marker: Path, *, forge: bool = True) -> None:
    """A compare folder whose PPO row's model.zip is a hostile pickle (sha256 recorded
    by the forger, or a wrong one)."""
    sha = _hostile_zip(folder / "runs" / "ppo__seed0" / "model.zip", marker)
    result = {"method": "ppo", "seed": 0, "gains": [[5.0, 1.0, 5.0, 1.0]] * 10,
              "e_max": [1e-3] * 10, "trials_spent": 40, "budget": 40, "log": [],
              "extra": {"algo": "ppo", "action_mode": "absolute", "env_kwargs": V0_ENV,
                        "model_path": "<out>/runs/ppo__seed0/model.zip",
                        "model_sha256": sha if forge else "1" * 64}}  # fmt: skip
    row = {"method": "ppo", "seed": 0, "result": result, "eval": {}}
    (folder / "results.json").write_text(json.dumps([row]))


def test_compare_generalize_from_closed_loop_loads_no_model_of_a_foreign_folder(
    hostile, tmp_path, capsys
):
    from agents.study.compare import main
    from agents.study.generalize import generalize_from

    folder, marker = hostile
    _hostile_comparison(folder, marker)
    gen = ["--generalize-from", str(folder), "--closed-loop", "--n-draws", "2",
           "--spreads", "0.1", "--out", str(tmp_path / "gen")]  # fmt: skip
    assert main(gen) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--generalize-from" in line and "--trust-code" in line and "pickle" in line
    with pytest.raises(ValueError, match="trust_code=True"):
        generalize_from(folder, tmp_path / "gen2", (0.1,), 2, closed_loop=True)
    assert not marker.exists()
    _hostile_comparison(folder, marker, forge=False)  # trusted, but the file changed
    assert main([*gen[:-1], str(tmp_path / "gen3"), "--trust-code"]) == 2
    assert "does not match its recorded sha256" in _one_line(capsys.readouterr().err)
    assert not marker.exists()


def test_compare_trust_code_needs_closed_loop(tmp_path, capsys):
    from agents.study.compare import main

    assert main(["--generalize-from", str(tmp_path), "--trust-code",
                 "--out", str(tmp_path / "g")]) == 2  # fmt: skip
    assert "--trust-code" in _one_line(capsys.readouterr().err)


@pytest.mark.parametrize("where", ["absolute", "parent", "forged"])
def test_a_resumed_headroom_folder_loads_no_model_from_outside_or_forged(
    hostile, tmp_path, capsys, where
):
    from agents.study.headroom import NOMINAL_BEST, HeadroomConfig
    from agents.study.jobstore import JobStore, prepare_out
    from ilc_gym.cli import main
    from ilc_gym.common.folder import command_locks

    folder, marker = hostile
    argv = ["--n-heldout", "1", "--n-train", "1", "--n-rule-pool", "2", "--eval-seeds", "1",
            "--popsize", "2", "--robust-generations", "0", "--oracle-generations", "1",
            "--tuner-budget", "40", "--tuners", "grid", "--ppo-timesteps", "48"]  # fmt: skip
    cfg = HeadroomConfig(n_heldout=1, n_train=1, n_rule_pool=2, eval_seeds=1, popsize=2,
                         robust_generations=0, oracle_generations=1, tuner_budget=40,
                         tuners=("grid",), ppo_timesteps=48)  # fmt: skip
    manifest = {k: v for k, v in asdict(cfg).items() if k != "meta_methods"}
    with command_locks():
        prepare_out(folder, {"command": "headroom", **manifest}, overwrite=False)
    outside = tmp_path / "elsewhere" / "model.zip"
    sha = _hostile_zip(outside, marker)
    _hostile_zip(folder / "ppo" / "model.zip", marker)  # the forged case's file
    path = {"absolute": str(outside), "parent": "../elsewhere/model.zip",
            "forged": "ppo/model.zip"}[where]  # fmt: skip
    record = {"model_path": path, "model_sha256": "0" * 64 if where == "forged" else sha,
              "train_steps": 48, "wall_time": 0.0}  # fmt: skip
    store = JobStore(folder / "jobs")
    soft = [g / 4 for g in NOMINAL_BEST]
    store.save("robust", {"gains": list(NOMINAL_BEST)})
    store.save("rule", {k: {"soft_gains": soft, "theta": None} for k in ("one_line", "fitted")})
    store.save("ppo", record)
    capsys.readouterr()
    assert main(["headroom", *argv, "--out", str(folder)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "jobs/ppo.json" in line and ("absolute" in line or "leaves" in line
                                        or "sha256" in line)  # fmt: skip
    assert not marker.exists()


# -- plug-in specs: a failing import is one line naming the spec -------------------------
@pytest.mark.parametrize(
    ("body", "what"),
    [("raise RuntimeError('boom')", "RuntimeError: boom"),
     ("import sys\nsys.exit(0)", "sys.exit(0)"),
     ("class T:\n    def __init__(self):\n        raise OSError('no')\n", "OSError: no")],
)  # fmt: skip
def test_a_plugin_that_fails_raises_or_exits_is_one_line_naming_the_spec(
    tmp_path, monkeypatch, capsys, body, what
):
    from agents.study.tune import main
    from agents.tuners.plugins import load_tuner

    name = f"bad_plugin_{abs(hash(body))}"
    (tmp_path / f"{name}.py").write_text(body + "\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match=f"'{name}:T'") as e:
        load_tuner(f"{name}:T")
    assert what in str(e.value) and "\n" not in str(e.value)
    argv = ["--method", f"{name}:T", "--budget", "40", *V0, "--out", str(tmp_path / "o")]
    assert _exit_status(main, argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{name}:T" in line and what in line and "internal error" not in line
