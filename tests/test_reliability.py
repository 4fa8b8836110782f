"""Never lose or mix a result: one lock per output folder, checked job files, resume
equal to an uninterrupted run, folder ownership, and clear file-system messages.

Everything runs on the fast continuous task with 201 samples and 10 trials a run.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.study.compare import _jobs, job_specs
from agents.study.compare import main as compare_main
from agents.study.jobstore import JOB_FORMAT, JobStore
from agents.study.ladder import main as ladder_main
from agents.study.tune import main as tune_main
from ilc_gym.common import folder
from ilc_gym.common.cli import guarded
from ilc_gym.common.folder import LOCK_NAME, OutputError, atomic_write_text, lock_folder

ROOT = Path(__file__).resolve().parents[1]
V0 = ("--env", "TT3000ILC-v0")
ENV = {"n_samples": 201, "budget": 10}
ARGS = ["--methods", "heuristic", "grid", "optuna-tpe", "--seeds", "0", "1", "--budget", "100", *V0,
        "--env-kwargs", json.dumps(ENV)]  # fmt: skip
DETERMINISTIC = ("results.json", "summary.csv")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "ilc_gym.cli", *args]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "cmp"
    assert compare_main([*ARGS, "--out", str(out)]) == 0
    return out


# -- one lock per output folder -----------------------------------------------------------
def test_a_second_command_on_a_busy_folder_refuses_at_once_and_the_first_is_unharmed(
    tmp_path, capsys, reference
):
    out = tmp_path / "cmp"
    first = subprocess.Popen(_cli("compare", *ARGS, "--out", str(out)), env=_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    lock = out / LOCK_NAME
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and first.poll() is None:
        try:
            if json.loads(lock.read_text()).get("pid") == first.pid:
                break
        except (OSError, ValueError):
            pass
        time.sleep(0.02)
    assert first.poll() is None, "the first compare ended before the test could race it"
    capsys.readouterr()
    t0 = time.monotonic()
    assert compare_main([*ARGS, "--out", str(out)]) == 2
    assert time.monotonic() - t0 < 2.0
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert f"pid {first.pid} on {socket.gethostname()}" in err and "--out" in err
    kw = ["--env-kwargs", json.dumps(ENV)]
    for other in (["tune", "--method", "heuristic", "--budget", "10", *V0, *kw],
                  ["ladder", "--methods", "heuristic", "--budgets", "10", *V0, *kw]):  # fmt: skip
        from ilc_gym.cli import main as cli_main

        assert cli_main([*other, "--out", str(out)]) == 2
        assert f"pid {first.pid}" in capsys.readouterr().err
    _, first_err = first.communicate(timeout=240)
    assert first.returncode == 0, first_err.decode()
    for name in DETERMINISTIC:
        assert (out / name).read_bytes() == (reference / name).read_bytes()


def test_the_overwrite_path_takes_the_lock_before_deleting(tmp_path, capsys):
    out = tmp_path / "busy"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from ilc_gym.common.folder import "
         f"lock_folder; lock_folder({str(out)!r}); print('held', flush=True); time.sleep(60)"],
        env=_env(), stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        (out / "precious.txt").write_text("x")
        assert compare_main([*ARGS, "--out", str(out), "--overwrite"]) == 2
        assert "in use by pid" in capsys.readouterr().err
        assert (out / "precious.txt").read_text() == "x"
    finally:
        holder.kill()
        holder.communicate()
    # the holder died (SIGKILL): its lock is gone with it and is taken over
    assert lock_folder(out) == out.resolve()
    folder.release_locks()


def test_a_stale_lock_of_a_dead_process_is_taken_over(tmp_path, capsys):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "stale"
    out.mkdir()
    (out / LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname()}))
    assert compare_main([*ARGS, "--out", str(out)]) == 0
    assert f"taking over the stale lock of pid {dead.pid}" in capsys.readouterr().err
    assert not folder.held_locks()  # released when the command ended


# -- checked job files --------------------------------------------------------------------
def _damage(kind: str, path: Path, other: Path) -> None:
    text = path.read_text()
    if kind == "truncated":
        path.write_text(text[: len(text) // 2])
    elif kind == "garbage":
        path.write_bytes(b"\x00\xff\xfe garbage \x80")
    elif kind == "empty":
        path.write_text("")
    elif kind == "braces":
        path.write_text("{}")
    elif kind == "wrong-method":
        shutil.copy(other, path)
    elif kind == "edited-value":
        d = json.loads(text)
        d["data"]["eval"]["episode_return"] += 1.0
        path.write_text(json.dumps(d, indent=1))
    elif kind == "legacy-wrong-method":
        path.write_text(json.dumps(json.loads(other.read_text())["data"]))
    else:
        raise AssertionError(kind)


KINDS = ["truncated", "garbage", "empty", "braces", "wrong-method", "edited-value",
         "legacy-wrong-method"]  # fmt: skip


@pytest.mark.parametrize("kind", KINDS)
def test_a_damaged_job_file_is_set_aside_and_rerun(kind, tmp_path, capsys, reference):
    out = tmp_path / "cmp"
    shutil.copytree(reference, out)
    victim = out / "jobs" / "heuristic__seed0.json"
    _damage(kind, victim, out / "jobs" / "grid__seed0.json")
    capsys.readouterr()
    assert compare_main([*ARGS, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    warning = [line for line in err.splitlines() if line.startswith("warning: job file")]
    assert len(warning) == 1 and str(victim) in warning[0], err
    assert (out / "jobs" / "rejected" / "heuristic__seed0.json").is_file()
    for name in DETERMINISTIC:
        assert (out / name).read_bytes() == (reference / name).read_bytes()
    assert json.loads(victim.read_text())["format"] == JOB_FORMAT  # rerun, written anew


def test_a_job_file_records_what_it_is_and_an_old_one_without_checksum_is_rescored(
    tmp_path, capsys, reference
):
    d = json.loads((reference / "jobs" / "grid__seed1.json").read_text())
    assert d["job"] == {"method": "grid", "seed": 1, "budget": 100,
                        "env_kwargs": json.loads(reference.joinpath("command.json").read_text())
                        ["env_kwargs"], "rl_overrides": None}  # fmt: skip
    assert len(d["sha256"]) == 64 and d["version"]
    out = tmp_path / "cmp"
    shutil.copytree(reference, out)
    old = sorted((out / "jobs").glob("*.json"))
    for f in old:  # the files as written before the checks: not trusted, so re-scored
        f.write_text(json.dumps(json.loads(f.read_text())["data"], indent=1))
    assert compare_main([*ARGS, "--out", str(out)]) == 0
    warnings = [w for w in capsys.readouterr().err.splitlines() if w.startswith("warning")]
    assert len(warnings) == len(old) and all("older layout" in w for w in warnings)
    assert len(list((out / "jobs" / "rejected").glob("*.json"))) == len(old)
    assert all(json.loads(f.read_text())["format"] == JOB_FORMAT for f in old)  # migrated
    for name in DETERMINISTIC:
        assert (out / name).read_bytes() == (reference / name).read_bytes()


def _committed(command: str) -> list[Path]:
    folders = []
    for m in sorted((ROOT / "experiments" / "results").glob("*/command.json")):
        if json.loads(m.read_text()).get("command") == command and (m.parent / "jobs").is_dir():
            folders.append(m.parent)
    return folders


@pytest.mark.parametrize("command", ["compare", "ladder", "headroom"])
def test_the_committed_results_folders_still_resume(command):
    """Their job files are checked ones, each of its job (a resume redoes none)."""
    folders = _committed(command)
    if not folders:
        pytest.skip(f"no committed {command} folder")
    for out in folders:
        cfg = json.loads((out / "command.json").read_text())
        if command == "compare":
            specs = job_specs(cfg["methods"], cfg["seeds"], cfg["budget"], out,
                              cfg["env_kwargs"], cfg["rl_overrides"])  # fmt: skip
            store = _jobs(out, specs)
        elif command == "ladder":

            def describe(key, cfg=cfg):
                m, b, s = key.split("__")
                return {"method": m, "budget": int(b[1:]), "seed": int(s[1:]),
                        "env_kwargs": cfg["env_kwargs"],
                        "rl_overrides": cfg["rl_overrides"]}  # fmt: skip

            store = JobStore(out / "jobs", describe=describe)
        else:
            store = JobStore(out / "jobs")
        files = sorted((out / "jobs").glob("*.json"))
        assert files
        for f in files:
            _, why = store._check(f.stem, f.read_text())
            assert why is None, f"{f}: {why}"


def test_a_damaged_manifest_is_reported_as_damaged(tmp_path, capsys, reference):
    out = tmp_path / "cmp"
    shutil.copytree(reference, out)
    (out / "command.json").write_text('{"command": "comp')
    assert compare_main([*ARGS, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "damaged command.json" in err and "another command" not in err


# -- resume equals an uninterrupted run ----------------------------------------------------
@pytest.mark.parametrize("method", ["optuna-tpe", "optuna-cmaes", "optuna-gp"])
def test_an_interrupted_tune_resumes_to_the_uninterrupted_files(method, tmp_path, monkeypatch):
    pytest.importorskip("optuna")
    from agents.tuners.budget import BudgetedEnv

    argv = ["--method", method, "--budget", "100", "--seed", "3", *V0,
            "--env-kwargs", json.dumps(ENV)]  # fmt: skip
    alone = tmp_path / "alone"
    assert tune_main([*argv, "--out", str(alone)]) == 0
    real = BudgetedEnv.evaluate
    calls = []

    def evaluate(self, gains):
        calls.append(1)
        if len(calls) == 4:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C during the 4th trial
        return real(self, gains)

    monkeypatch.setattr(BudgetedEnv, "evaluate", evaluate)
    out = tmp_path / "resumed"
    assert tune_main([*argv, "--out", str(out)]) == 130
    monkeypatch.setattr(BudgetedEnv, "evaluate", real)
    assert tune_main([*argv, "--out", str(out)]) == 0
    name = f"{method}__seed3.json"
    assert (out / name).read_bytes() == (alone / name).read_bytes()
    assert '"<out>/optuna.db"' in (out / name).read_text().replace("sqlite:///", "")
    assert "wall_time" not in json.loads((out / name).read_text())
    assert json.loads((out / "timing.json").read_text())["wall_time"] > 0
    with sqlite3.connect(out / "optuna.db") as con:  # the search ran once, from its start
        rows = con.execute("SELECT state, COUNT(*) FROM trials GROUP BY state").fetchall()
    assert rows == [("COMPLETE", 10)]


def test_two_ladders_write_byte_identical_ladder_json(tmp_path):
    argv = ["--methods", "heuristic", "grid", "--budgets", "10", "20", "--seeds", "2",
            "--seeds-large", "1", "--small-max", "10", *V0,
            "--env-kwargs", json.dumps(ENV)]  # fmt: skip
    a, b = tmp_path / "a", tmp_path / "b"
    assert ladder_main([*argv, "--out", str(a)]) == 0
    assert ladder_main([*argv, "--out", str(b)]) == 0
    assert (a / "ladder.json").read_bytes() == (b / "ladder.json").read_bytes()
    assert "wall_time" not in (a / "ladder.json").read_text()
    timing = json.loads((a / "timing.json").read_text())
    assert timing["total_wall_time"] > 0 and len(timing["records"]) == 6


# -- ownership ----------------------------------------------------------------------------
def _one_error_line(capsys, option: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and option in err and "internal error" not in err, err
    return err


@pytest.mark.parametrize(
    "argv",
    [
        ["sensitivity", "--gains", "1", "8", "2", "8", "--seeds", "2", *V0, "--out", "{cmp}"],
        ["reproduce", "--out", "{cmp}", "--no-plots", "--quiet"],
        ["run", "--json", "{cmp}/results.json"],
        ["bench", "--json", "{cmp}/summary.csv", "--no-env"],
    ],
    ids=["sensitivity", "reproduce", "run", "bench"],
)
def test_commands_refuse_a_folder_another_command_owns(argv, tmp_path, capsys, reference):
    from ilc_gym.cli import main as cli_main

    cmp = tmp_path / "cmp"
    shutil.copytree(reference, cmp)
    before = {f: f.read_bytes() for f in cmp.rglob("*") if f.is_file()}
    argv = [a.replace("{cmp}", str(cmp)) for a in argv]
    t0 = time.monotonic()
    assert cli_main(argv) == 2
    assert time.monotonic() - t0 < 5  # refused before any computation
    option = "--json" if "--json" in argv else "--out"
    assert "compare" in _one_error_line(capsys, option)
    assert {f: f.read_bytes() for f in cmp.rglob("*") if f.is_file()} == before


def test_sensitivity_takes_the_lock_and_overwrite_lets_it_in(tmp_path, capsys, reference):
    from ilc_gym.cli import main as cli_main

    cmp = tmp_path / "cmp"
    shutil.copytree(reference, cmp)
    argv = ["sensitivity", "--gains", "1", "8", "2", "8", "--seeds", "2", *V0,
            "--env-kwargs", json.dumps(ENV), "--out", str(cmp)]  # fmt: skip
    assert cli_main([*argv, "--overwrite"]) == 0
    assert (cmp / "sensitivity.json").is_file() and (cmp / LOCK_NAME).is_file()


# -- file-system messages -----------------------------------------------------------------
@pytest.mark.parametrize(
    ("code", "words"),
    [
        (errno.ENOSPC, "no space left on device"),
        (errno.EROFS, "read-only file system"),
        (errno.EACCES, "permission denied"),
    ],
)
def test_a_full_disk_or_a_read_only_folder_names_the_file_and_the_option(
    code, words, tmp_path, monkeypatch, capsys
):
    def replace(src, dst, **_dir_fds):
        raise OSError(code, os.strerror(code), str(dst))

    monkeypatch.setattr(folder.os, "replace", replace)
    target = tmp_path / "x" / "results.json"
    with pytest.raises(OutputError, match=words) as info:
        atomic_write_text(target, "{}")
    assert str(target) in str(info.value) and "--out" in str(info.value)
    assert not list((tmp_path / "x").glob(".results.json.*"))  # no temporary file left
    out = tmp_path / "cmp"
    assert compare_main([*ARGS, "--out", str(out)]) == 2
    err = _one_error_line(capsys, "--out")
    assert words in err and str(out) in err


def test_sqlite_storage_errors_under_a_full_disk_say_so(capsys):
    def body(_argv):
        try:
            raise sqlite3.OperationalError("database or disk is full")
        except sqlite3.OperationalError as exc:
            raise RuntimeError("(sqlite3.OperationalError) database or disk is full") from exc

    assert guarded("ilc-gym tune", body, []) == 2
    err = _one_error_line(capsys, "--out")
    assert "disk is full" in err and "free space and rerun" in err


def test_output_files_get_the_users_umask(tmp_path):
    old = os.umask(0o022)
    folder._UMASK = None
    try:
        p = atomic_write_text(tmp_path / "a.json", "{}")
        assert p.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)
        folder._UMASK = None


# -- the battery of bad calls ---------------------------------------------------------------
KW = ["--env-kwargs", json.dumps(ENV)]
DEEP = "{" + '"a": {' * 5000 + "}" * 5001
#: (argv, the option the one-line error names); {out} is a fresh folder, {empty} one whose
#: results.json is []
BAD_CLI = [
    (["ladder", "--methods", "heuristic", "--budgets", "5", *V0, *KW], "--budgets"),
    (["ladder", "--methods", "heuristic", "--budgets", "10", "--max-budget", "heuristic=5",
      *V0, *KW], "--max-budget"),
    (["ladder", "--methods", "heuristic", "--margin", "nan", *V0, *KW], "--margin"),
    (["ladder", "--methods", "heuristic", "--margin", "inf", *V0, *KW], "--margin"),
    (["ladder", "--methods", "heuristic", "--margin", "-1", *V0, *KW], "--margin"),
    (["ladder", "--methods", "heuristic", "--small-max", "-5", *V0, *KW], "--small-max"),
    (["ladder", "--methods", "heuristic", "--seeds", "0", *V0, *KW], "--seeds"),
    (["ladder", "--methods", "heuristic", "--seeds-large", "0", *V0, *KW], "--seeds-large"),
    (["ladder", "--methods", "heuristic", "--executor", "process", "--workers", "0", *V0],
     "--workers"),
    (["ladder", "--methods", "heuristic", "--workers", "2", *V0], "--workers"),
    (["ladder", "--methods", "heuristic", "--address", "auto", *V0], "--address"),
    (["ladder", "--methods", "ppo", "--rl-net-arch", "0", *V0], "--rl-net-arch"),
    (["ladder", "--methods", "ppo", "--budgets", "10", *V0, *KW], "--budgets"),
    (["rl-search", "--algo", "ppo", "--n-timesteps", "5", *V0, *KW], "--n-timesteps"),
    (["rl-search", "--algo", "ppo", "--eval-seeds", "-1", *V0], "--eval-seeds"),
    (["rl-search", "--algo", "ppo", "--train-seeds", "-1", *V0], "--train-seeds"),
    (["rl-search", "--algo", "ppo", "--sampler-seed", str(2**32), *V0], "--sampler-seed"),
    (["rl-search", "--algo", "ppo", "--n-trials", "0", *V0], "--n-trials"),
    (["sensitivity", "--gains", "inf", "1", "1", "1", "--seeds", "2", *V0], "--gains"),
    (["sensitivity", "--gains", "1e9", "1", "1", "1", "--seeds", "2", *V0], "--gains"),
    (["sensitivity", "--gains", "-1", "1", "1", "1", "--seeds", "2", *V0], "--gains"),
    (["sensitivity", "--gains", "1", "8", "2", "8", "--seeds", "1", *V0], "--seeds"),
    (["tune", "--method", "heuristic", "--budget", "40", "--seed", str(2**32), *V0], "--seed"),
    (["tune", "--method", "heuristic", "--budget", "40", "--seed", "-1", *V0], "--seed"),
    (["tune", "--method", "heuristic", "--budget", "0", *V0], "--budget"),
    (["tune", "--method", "heuristic", "--budget", "40", "--tensorboard", "tb", *V0],
     "--tensorboard"),
    (["tune", "--method", "ppo", "--budget", "10", *V0, *KW], "--budget"),
    (["compare", "--methods", "heuristic", "--seeds", str(2**32), "--budget", "40", *V0],
     "--seeds"),
    (["compare", "--methods", "heuristic", "--budget", "40", "--workers", "4", *V0],
     "--workers"),
    (["compare", "--methods", "heuristic", "--budget", "40", "--closed-loop", *V0],
     "--closed-loop"),
    (["compare", "--methods", "heuristic", "--budget", "40", "--n-draws", "0", *V0],
     "--n-draws"),
    (["compare", "--methods", "heuristic", "--budget", "40", "--spreads", "nan", *V0],
     "--spreads"),
    (["compare", "--methods", "heuristic", "--budget", "40", "--rl-net-arch", "0", *V0],
     "--rl-net-arch"),
    (["compare", "--generalize-from", "{empty}"], "--generalize-from"),
    (["compare", "--methods", "heuristic", "--budget", "40", *V0, "--env-kwargs", DEEP],
     "--env-kwargs"),
    (["compare", "--methods", "heuristic", "--budget", "40", *V0, "--env-kwargs",
      json.dumps({"plant": {"alpha": 1e300, "beta": 1, "chi": 1, "d1": 0, "d2": 0, "fc1": 0,
                            "fc2": 0}})], "--env-kwargs"),
    (["compare", "--methods", "heuristic", "--budget", "40", *V0, "--env-kwargs",
      json.dumps({"plant": {"alpha": True, "beta": 0.1, "chi": 0.5, "d1": 0, "d2": 0, "fc1": 0,
                            "fc2": 0}})], "--env-kwargs"),
    (["run", "--friction", "sign", "--friction-eps", "5", *V0], "--friction-eps"),
    (["run", "--trials", "0", *V0], "--trials"),
    (["run", "--gains", "nan", "1", "1", "1", *V0], "--gains"),
    (["bench", "--batch", "0"], "--batch"),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "option"), BAD_CLI, ids=[f"{a[0]}:{o}:{i}" for i, (a, o)
                                                           in enumerate(BAD_CLI)])  # fmt: skip
def test_a_bad_call_ends_in_one_line_naming_its_option(argv, option, tmp_path, capsys):
    from ilc_gym.cli import main as cli_main

    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "results.json").write_text("[]")
    argv = [a.replace("{empty}", str(empty)) for a in argv]
    if argv[0] != "run" and argv[0] != "bench" and "--generalize-from" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    elif "--generalize-from" in argv:
        argv += ["--out", str(tmp_path / "out")]
    t0 = time.monotonic()
    assert cli_main(argv) == 2
    assert time.monotonic() - t0 < 20  # before any work
    err = _one_error_line(capsys, option)
    assert "Traceback" not in err
    assert not (tmp_path / "out" / "jobs").exists()


def _api_cases():
    import dataclasses

    import gymnasium as gym
    import numpy as np

    from ilc_gym import run_ilc
    from ilc_gym.envs.vector_env import TT3000ILCVectorEnv
    from ilc_gym.physics.params import TT3000_STANDARD
    from ilc_gym.sim.simulator import ILCSimulator

    arm = {k: v for k, v in dataclasses.asdict(TT3000_STANDARD).items() if k != "name"}

    def step(env_id, action):
        kw = {"n_samples": 201} if env_id == "TT3000ILC-v0" else {}
        env = gym.make(env_id, disable_env_checker=True, **kw)
        env.reset(seed=0)
        try:
            return env.step(action)
        finally:
            env.close()

    def vstep(actions):
        venv = TT3000ILCVectorEnv(2, n_samples=201)
        venv.reset(seed=0)
        try:
            return venv.step(actions)
        finally:
            venv.close()

    def plant(**kw):
        env = gym.make("TT3000ILC-v0", disable_env_checker=True, plant={**arm, **kw})
        return env.reset(seed=0)

    def batch(plants):
        return ILCSimulator(n_samples=201).run_batch(np.ones((2, 4)), 2, plants=plants)

    return [
        ("plant bool", lambda: plant(alpha=True), "alpha"),
        ("plant string", lambda: plant(alpha="1.2"), "alpha"),
        ("plant complex", lambda: plant(beta=1j), "beta"),
        ("plant 1e300", lambda: plant(alpha=1e300), "alpha"),
        ("step complex", lambda: step("TT3000ILC-v0", np.array([1j, 0, 0, 0])), "action"),
        ("step strings", lambda: step("TT3000ILC-v0", ["a", "b", "c", "d"]), "action"),
        ("step bools", lambda: step("TT3000ILC-v0", np.array([True, False, True, False])),
         "action"),
        ("step nan", lambda: step("TT3000ILC-v0", [np.nan, 0, 0, 0]), "action"),
        ("step None", lambda: step("TT3000ILC-v0", None), "action"),
        ("digital step complex", lambda: step("TT3000DigitalILC-v0", np.array([0, 1j, 0, 0])),
         "action"),
        ("vector step complex", lambda: vstep(np.full((2, 4), 1j)), "actions"),
        ("run_ilc strings", lambda: run_ilc(("1", "8", "2", "8"), 3, n_samples=201), "gains"),
        ("run_ilc bools", lambda: run_ilc((True, 8, 2, 8), 3, n_samples=201), "gains"),
        ("run_ilc complex", lambda: run_ilc((1j, 8, 2, 8), 3, n_samples=201), "gains"),
        ("run_ilc record yes", lambda: run_ilc((1, 8, 2, 8), 3, n_samples=201, record="yes"),
         "record"),
        ("run_ilc record 1", lambda: run_ilc((1, 8, 2, 8), 3, n_samples=201, record=1),
         "record"),
        ("run_batch zero plants", lambda: batch(np.zeros((2, 12))), "plants"),
        ("run_batch plants rows", lambda: batch(np.zeros((3, 12))), "plants"),
        ("run_batch plants columns", lambda: batch(np.zeros((2, 11))), "plants"),
        ("run_batch plants strings", lambda: batch([["a"] * 12] * 2), "plants"),
    ]  # fmt: skip


API_IDS = [c[0] for c in _api_cases()]


@pytest.mark.parametrize("case", API_IDS)
def test_a_bad_api_call_raises_naming_its_argument(case):
    _, call, name = next(c for c in _api_cases() if c[0] == case)
    with pytest.raises((ValueError, TypeError)) as info:
        call()
    assert type(info.value).__name__ not in ("SystemError",)
    assert name in str(info.value), str(info.value)


# -- a real full disk: a small tmpfs (needs root to mount; skipped otherwise) ----------------
@pytest.fixture
def full_tmpfs(tmp_path):
    mnt = tmp_path / "small"
    mnt.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                             capture_output=True, check=False)  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"no tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        fd = os.open(mnt / "fill", os.O_WRONLY | os.O_CREAT)
        try:  # every block taken
            while True:
                os.write(fd, b"\0" * 4096)
        except OSError:
            pass
        finally:
            os.close(fd)
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_a_full_disk_is_one_line_naming_the_file_and_the_option(full_tmpfs):
    out = full_tmpfs / "out"
    r = subprocess.run(
        [sys.executable, "-m", "ilc_gym.cli", "tune", "--method", "heuristic", "--budget", "40",
         "--seed", "0", *V0, "--env-kwargs", json.dumps(ENV), "--out", str(out)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert "full" in last or "No space" in last, last
    assert str(full_tmpfs) in last and "--out" in last, last
