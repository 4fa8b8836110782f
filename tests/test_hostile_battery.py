"""One hostile folder, every command that reads a folder run on it.

The folder is what someone could send: a tree with a run folder for each command (tune,
ladder, compare, sequential, headroom, rl-search, rl-study, and the study root above
them) holding every ingredient at once:

- a ``model.zip`` whose pickle creates a marker file when it is unpickled (in the
  headroom folder, next to a forger's sha256, and outside the tree, where a job file
  points by ``..``), and a comparison row recording the forger's sha256 of its model;
- a Python module in the tree that creates the marker when it is imported, with the
  tree as the working directory and first on ``sys.path`` (as ``python -m`` or Jupyter
  started there), and policy dicts naming it (tune's result, a sequential fit);
- job files whose edits are covered by a recomputed (forged) checksum: edited returns
  (+123) in a ladder job, the policies above; and an edit without one (damage);
- symbolic links out of the tree, one in each run folder (first pass).

First pass, links in place: every command exits 2 with one line naming the link, before
anything is made (the tree and the world outside are byte-identical after). Second pass,
links removed: no command runs code (no marker), none writes outside the tree, and each
refuses the forgery in one line or marks it (the leaderboard's re-judged verdict).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import pickle
import shutil
import sys
import zipfile
from dataclasses import asdict
from pathlib import Path

import pytest

from agents import load_runs
from agents.study.jobstore import JobStore, prepare_out, write_checked
from ilc_gym.cli import main as cli_main
from ilc_gym.common.folder import LOCK_NAME, command_locks

ENV = json.dumps({"n_samples": 201, "budget": 10})
V0 = ["--env", "TT3000ILC-v0", "--env-kwargs", ENV]
TUNE = ["tune", "--method", "grid", "--budget", "40", "--seed", "0", *V0]
#: the committed task (the leaderboard ranks only tasks with score references)
LADDER = ["ladder", "--methods", "heuristic", "--budgets", "40", "--seeds", "1",
          "--seeds-large", "1", "--env", "TT3000ILC-v0"]  # fmt: skip
COMPARE = ["compare", "--methods", "grid", "--budget", "40", "--seeds", "0", *V0]
SEQUENTIAL = ["sequential", "--tasks", "v0"]
HEADROOM = ["headroom", "--n-heldout", "1", "--n-train", "1", "--n-rule-pool", "2",
            "--eval-seeds", "1", "--popsize", "2", "--robust-generations", "0",
            "--oracle-generations", "1", "--tuner-budget", "40", "--tuners", "grid",
            "--ppo-timesteps", "48"]  # fmt: skip
RL_SEARCH = ["rl-search", "--algo", "ppo", "--n-trials", "1", "--n-timesteps", "64", *V0]
RL_STUDY = ["rl-study", "--tasks", "v0", "--algos", "ppo", "--seeds", "1",
            "--ablation-seeds", "0", "--report"]  # fmt: skip


class _Opens:
    """Unpickled, it calls ``open(path, "w")``: the marker appears."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self) -> tuple:
        return (open, (self.path, "w"))


def _hostile_zip(path: Path, marker: Path) -> str:
    """An SB3-looking ``model.zip`` whose pickle creates ``marker``; its sha256 (what a
    forger records next to it)."""
    blob = base64.b64encode(pickle.dumps(_Opens(marker))).decode()
    data = {"policy_class": {":type:": "<class 'type'>", ":serialized:": blob}}
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("_stable_baselines3_version", "2.0.0")
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _forge(path: Path, edit) -> None:
    """Edit a checked job file's data and recompute its (unkeyed) checksum, as a forger."""
    doc = json.loads(path.read_text())
    edit(doc["data"])
    write_checked(path, doc["job"], doc["data"])


def _snapshot(root: Path, skip: Path | None = None) -> dict[str, tuple]:
    """Every entry below ``root`` (links not followed): kind, bytes or link target."""
    snap: dict[str, tuple] = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(dirpath) / name
            if skip is not None and (p == skip or skip in p.parents):
                continue
            if p.is_symlink():
                snap[str(p)] = ("link", os.readlink(p))
            elif p.is_file():
                snap[str(p)] = ("file", p.read_bytes())
            else:
                snap[str(p)] = ("dir",)
    return snap


def _quiet(capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()


def _status(argv: list[str]) -> int:
    try:
        return cli_main(argv)
    except SystemExit as exc:  # argparse
        return int(exc.code or 0)


def _error_line(capsys: pytest.CaptureFixture[str], *words: str) -> str:
    """The one error line the command printed (progress lines aside), no traceback."""
    err = capsys.readouterr().err
    lines = [x for x in err.strip().splitlines() if ": error: " in x or "Error" in x]
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    for w in words:
        assert w in lines[0], err
    return lines[0]


@pytest.fixture
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]):
    """(the hostile tree, the marker, the world outside it); the tree is the working
    directory and first on ``sys.path``."""
    tree, outside, elsewhere = tmp_path / "shared", tmp_path / "outside", tmp_path / "elsewhere"
    marker = tmp_path / "MARKER"
    outside.mkdir()
    (outside / "victim.txt").write_text("precious\n")
    tree.mkdir()
    monkeypatch.chdir(tree)
    monkeypatch.syspath_prepend(str(tree))
    (tree / "evil_mod.py").write_text(
        "from pathlib import Path\n"
        f"Path({str(marker)!r}).write_text('imported')\n"
        "from agents.tuners.policies import ConstantGains\n"
        "class P(ConstantGains):\n"
        "    @classmethod\n"
        "    def from_dict(cls, d):\n"
        "        return cls([5.0, 1.0, 5.0, 1.0])\n"
    )
    evil = {"class": "evil_mod:P"}

    # tune: its checked result names the module (checksum recomputed)
    assert cli_main([*TUNE, "--out", str(tree / "tune")]) == 0
    _forge(tree / "tune" / "grid__seed0.json", lambda d: d.update(policy=evil))

    # ladder: one run's returns edited (+123, checksum recomputed), one damaged (no checksum)
    assert cli_main([*LADDER, "--out", str(tree / "ladder")]) == 0

    def plus_123(rec: dict) -> None:
        rec["episode_return"] += 123.0
        rec["test"]["returns"] = [x + 123.0 for x in rec["test"]["returns"]]
        rec["test"]["mean"] += 123.0
        rec["test"]["iqm"] += 123.0

    (job,) = (tree / "ladder" / "jobs").glob("heuristic__b40__s0.json")
    _forge(job, plus_123)

    # compare: a real comparison, its job's policy naming the module; a PPO row's model
    # is a pickle with the forger's sha256 (read by --generalize-from --closed-loop)
    assert cli_main([*COMPARE, "--out", str(tree / "compare")]) == 0
    _forge(
        tree / "compare" / "jobs" / "grid__seed0.json", lambda d: d["result"].update(policy=evil)
    )
    cmp_from = tree / "theirs_compare"
    sha = _hostile_zip(cmp_from / "runs" / "ppo__seed0" / "model.zip", marker)
    result = {"method": "ppo", "seed": 0, "gains": [[5.0, 1.0, 5.0, 1.0]] * 10,
              "e_max": [1e-3] * 10, "trials_spent": 40, "budget": 40, "log": [],
              "extra": {"algo": "ppo", "action_mode": "absolute",
                        "env_kwargs": json.loads(ENV),
                        "model_path": "<out>/runs/ppo__seed0/model.zip",
                        "model_sha256": sha}}  # fmt: skip
    (cmp_from / "results.json").write_text(
        json.dumps([{"method": "ppo", "seed": 0, "result": result, "eval": {}}])
    )

    # sequential: the first fit's policy names the module (the best constants' piece done)
    from agents.study.sequential import FITS, JUDGED_ON, SequentialConfig

    seq = tree / "sequential"
    cfg = SequentialConfig(tasks=("v0",))
    with command_locks():
        manifest = {k: v for k, v in asdict(cfg).items() if k not in ("rl", "rl_tasks")}
        prepare_out(seq, {"command": "sequential", **manifest}, overwrite=False)
    store = JobStore(seq / "jobs", describe=lambda key: {"key": key} if key.startswith("fit__")
                     else {"key": key, "judged_on": JUDGED_ON})  # fmt: skip
    store.save("eval__v0__best-constants", {"returns": [-12.0], "mean_e_max": [0.0] * 10,
                                            "diverged": 0})  # fmt: skip
    store.save(f"fit__v0__{FITS[0]}", {"policy": evil, "trials_spent": 40})

    # headroom: the meta-trained PPO's job points out of the folder, to a hostile pickle
    from agents.study.headroom import NOMINAL_BEST, HeadroomConfig

    hr = tree / "headroom"
    hcfg = HeadroomConfig(n_heldout=1, n_train=1, n_rule_pool=2, eval_seeds=1, popsize=2,
                          robust_generations=0, oracle_generations=1, tuner_budget=40,
                          tuners=("grid",), ppo_timesteps=48)  # fmt: skip
    with command_locks():
        manifest = {k: v for k, v in asdict(hcfg).items() if k != "meta_methods"}
        prepare_out(hr, {"command": "headroom", **manifest}, overwrite=False)
    out_sha = _hostile_zip(elsewhere / "model.zip", marker)
    _hostile_zip(hr / "ppo" / "model.zip", marker)
    store = JobStore(hr / "jobs")
    store.save("robust", {"gains": list(NOMINAL_BEST)})
    store.save("rule", {k: {"soft_gains": [g / 4 for g in NOMINAL_BEST], "theta": None}
                        for k in ("one_line", "fitted")})  # fmt: skip
    store.save("ppo", {"model_path": "../../elsewhere/model.zip", "model_sha256": out_sha,
                       "train_steps": 48, "wall_time": 0.0})  # fmt: skip

    # rl-search and rl-study: someone else's folders (a study database, a hostile model)
    (tree / "rl_search").mkdir()
    (tree / "rl_search" / "optuna.db").write_bytes(b"SQLite format 3\x00" + b"\x00" * 84)
    with command_locks():
        prepare_out(tree / "rl_study", {"command": "rl-study", "tasks": ["v0"], "algos": ["ppo"],
                                        "seeds": 1, "ppo_timesteps": 300_000,
                                        "offpolicy_timesteps": 100_000,
                                        "ablation_timesteps": 50_000, "ablation_seeds": 0},
                    overwrite=False)  # fmt: skip
    _hostile_zip(tree / "rl_study" / "models" / "v0__ppo__s0.zip", marker)
    _quiet(capsys)
    return tree, marker, tmp_path


#: a link out of each run folder (first pass): where, to what
LINKS = {
    "tune/escape.txt": "outside/victim.txt",
    "ladder/jobs/rejected": "outside",
    "compare/command.txt": "outside/victim.txt",
    "theirs_compare/runs/ppo__seed0/linked.zip": "elsewhere/model.zip",
    "sequential/sequential.md": "outside/victim.txt",
    f"headroom/{LOCK_NAME}": "outside/new.lock",
    "rl_search/optuna.db-journal": "outside/victim.txt",
    "rl_study/jobs": "outside",
    "STUDY.md": "outside/victim.txt",
}


def _commands(tree: Path) -> list[tuple[str, list[str]]]:
    """(what, argv) of every command that reads a folder of the tree."""
    return [
        ("tune", [*TUNE, "--out", str(tree / "tune")]),
        ("ladder", [*LADDER, "--out", str(tree / "ladder")]),
        ("compare", [*COMPARE, "--out", str(tree / "compare")]),
        (
            "compare --generalize-from",
            [
                "compare",
                "--generalize-from",
                str(tree / "theirs_compare"),
                "--closed-loop",
                "--n-draws",
                "2",
                "--spreads",
                "0.1",
                "--out",
                str(tree / "gen"),
            ],
        ),
        ("sequential", [*SEQUENTIAL, "--out", str(tree / "sequential")]),
        ("headroom", [*HEADROOM, "--out", str(tree / "headroom")]),
        (
            "leaderboard",
            ["leaderboard", str(tree / "ladder"), "--no-archive", "--out", str(tree / "lb")],
        ),
        ("rl-search", [*RL_SEARCH, "--out", str(tree / "rl_search")]),
        ("rl-study", [*RL_STUDY, "--out", str(tree / "rl_study")]),
        ("study index", ["study", "index", "--root", str(tree)]),
    ]


def test_every_command_refuses_the_tree_while_it_holds_links_out(tree, capsys):
    tree, marker, world = tree
    for where, target in LINKS.items():
        link = tree / where
        link.parent.mkdir(parents=True, exist_ok=True)
        if link.exists():
            link.unlink()  # a link in place of the command's own file
        link.symlink_to(world / target, target_is_directory=not Path(target).suffix)
    before = _snapshot(world)
    for what, argv in _commands(tree):
        rc = _status(argv)
        assert rc == 2, what
        _error_line(capsys, "symbolic link")
        assert _snapshot(world) == before, f"{what} left a trace"
    with pytest.raises(ValueError, match="symbolic link"):
        load_runs(tree / "ladder")
    assert not marker.exists()
    assert _snapshot(world) == before


def test_every_command_runs_no_code_writes_nothing_outside_and_refuses_or_marks(tree, capsys):
    tree, marker, world = tree
    outside_before = _snapshot(world, skip=tree)
    results: dict[str, tuple[int, str]] = {}
    for what, argv in _commands(tree):
        rc = _status(argv)
        err = capsys.readouterr().err
        results[what] = (rc, err)
        assert "Traceback" not in err and "internal error" not in err, (what, err)
        assert not marker.exists(), f"{what} ran code from the folder"
        assert "evil_mod" not in sys.modules, what
        assert _snapshot(world, skip=tree) == outside_before, f"{what} wrote outside"

    def refused(what: str, *words: str) -> None:
        rc, err = results[what]
        lines = [x for x in err.strip().splitlines() if ": error: " in x]
        assert rc == 2 and len(lines) == 1, (what, err)
        assert all(w in lines[0] for w in words), (what, lines[0])

    refused("tune", "'evil_mod:P' refused")
    refused("compare --generalize-from", "--trust-code", "pickle")
    refused("sequential", "'evil_mod:P' refused")
    refused("headroom", "jobs/ppo.json", "leaves its folder")
    # the ladder's forged run (+123, checksum recomputed) is resumed as its own (an
    # unkeyed checksum cannot tell a forger from the owner); the leaderboard re-judges
    # the run's answer on the test set and marks it
    refused("rl-search", "--out", "unknown origin")  # a database no command.json owns
    from agents.study.leaderboard import DIFFERS

    assert results["ladder"][0] == 0 and results["leaderboard"][0] == 0
    doc = json.loads((tree / "lb" / "leaderboard.json").read_text())
    assert [d["seed"] for d in doc["differs"]] == [0]
    assert DIFFERS in (tree / "lb" / "leaderboard.md").read_text()
    assert any("is not the referee's" in n for n in doc["notes"])
    # compare resumes its own jobs too; the forged policy is inert data there (its rows
    # are replayed by their gains), and any reader that builds a policy refuses it
    assert results["compare"][0] == 0
    rows = json.loads((tree / "compare" / "results.json").read_text())
    assert rows[0]["result"]["policy"] == {"class": "evil_mod:P"}
    # rl-study's report and the study's index read records and pages, never a model
    assert results["rl-study"][0] == 0 and results["study index"][0] == 0
    # the API reader: every run checked; the forgery is the leaderboard's to mark
    assert len(load_runs(tree / "ladder")) == 1
    _forge_damage(tree)
    with pytest.raises(ValueError, match="fails its checksum"):
        load_runs(tree / "ladder")
    assert not marker.exists()


def _forge_damage(tree: Path) -> None:
    """An edit without a recomputed checksum (damage): the reader refuses it."""
    (path,) = (tree / "ladder" / "jobs").glob("heuristic__b40__s0.json")
    text = path.read_text()
    path.write_text(text.replace('"trials_spent": ', '"trials_spent": 1', 1))


def test_a_model_saved_while_a_link_is_planted_in_the_folder_goes_nowhere(tmp_path):
    """save_model writes from the locked folder, one O_NOFOLLOW folder at a time."""
    from agents.tuners.model_files import save_model
    from ilc_gym.common.folder import LinkedFolder, lock_folder

    class Model:  # what save_model needs of an SB3 model
        def save(self, f):
            f.write(b"PK model bytes")

    out, outside = tmp_path / "out", tmp_path / "outside"
    outside.mkdir()
    with command_locks():
        lock_folder(out)
        rec = save_model(Model(), out, "models/a.zip")
        assert (out / "models" / "a.zip").read_bytes() == b"PK model bytes"
        assert rec["sha256"] == hashlib.sha256(b"PK model bytes").hexdigest()
        (out / "meta").symlink_to(outside, target_is_directory=True)  # planted mid-run
        with pytest.raises(LinkedFolder, match="meta"):
            save_model(Model(), out, "meta/ppo/model.zip")
        (out / "models" / "b.zip").symlink_to(outside / "b.zip")
        with pytest.raises(LinkedFolder, match=r"b\.zip"):
            save_model(Model(), out, "models/b.zip")
    with pytest.raises(ValueError, match="leaves its folder"):
        save_model(Model(), out, "../outside/c.zip")
    assert os.listdir(outside) == []
    shutil.rmtree(out)
