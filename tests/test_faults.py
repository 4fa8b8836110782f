"""Long runs survive faults: resumable comparisons, safe --out folders, Optuna storage.

Comparisons run as subprocesses killed with SIGINT and SIGKILL, then resumed; the
resumed tables must be byte-identical to an uninterrupted run and the jobs that had
finished must not run again.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("optuna")

from agents.study.compare import main as compare_main
from agents.study.jobstore import read_job_file
from agents.tuners.optuna_tuner import OptunaTuner, StudyBusy

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")

ENV = {"n_samples": 201, "budget": 10}
#: 4 quick jobs (heuristic, grid) then 2 Optuna jobs of ~20 trials each
ARGS = ["--methods", "heuristic", "grid", "optuna-tpe", "--seeds", "0", "1", "--budget", "200",
        *V0, "--env-kwargs", json.dumps(ENV)]  # fmt: skip
DETERMINISTIC = ("results.json", "summary.csv")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "ilc_gym.cli", *args]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "cmp"
    assert compare_main([*ARGS, "--out", str(out)]) == 0
    return out


def _interrupt(out: Path, sig: int, n_done: int = 4) -> subprocess.CompletedProcess:
    proc = subprocess.Popen(_cli("compare", *ARGS, "--out", str(out)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    jobs = out / "jobs"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if jobs.is_dir() and len(list(jobs.glob("*.json"))) >= n_done:
            break
        time.sleep(0.05)
    time.sleep(0.5)  # into the next (Optuna) job
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_an_interrupted_comparison_resumes_to_identical_tables(sig, tmp_path, reference):
    out = tmp_path / "cmp"
    proc = _interrupt(out, sig)
    finished = {
        p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in (out / "jobs").glob("*.json")
    }
    assert 4 <= len(finished) < 6, proc.stderr
    if sig == signal.SIGINT:
        assert proc.returncode == 130
        last = proc.stderr.strip().splitlines()[-1]
        assert f"kept {len(finished)} of 6 jobs" in last and "resume with: ilc-gym compare" in last
        assert "Traceback" not in proc.stderr
    else:
        assert proc.returncode == -signal.SIGKILL
    assert not (out / "results.json").exists()
    resumed = subprocess.run(_cli("compare", *ARGS, "--out", str(out)), capture_output=True,
                             text=True, timeout=300, check=False)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(finished)} of 6 jobs done" in resumed.stderr
    for name, (data, mtime) in finished.items():  # finished jobs were not run again
        p = out / "jobs" / name
        assert p.read_bytes() == data and p.stat().st_mtime_ns == mtime, name
    for name in DETERMINISTIC:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    assert not list(out.rglob("*.tmp"))


def test_an_out_of_another_command_is_refused_and_overwrite_clears_it(tmp_path, capsys):
    out = tmp_path / "cmp"
    small = ["--methods", "heuristic", "--seeds", "0", "--budget", "10",
             *V0, "--env-kwargs", json.dumps(ENV), "--out", str(out)]  # fmt: skip
    assert compare_main(small) == 0
    (out / "stale.txt").write_text("old")
    other = [a if a != "heuristic" else "grid" for a in small]
    capsys.readouterr()
    assert compare_main(other) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--out" in err and "--overwrite" in err
    assert (out / "jobs" / "heuristic__seed0.json").exists()  # nothing was touched
    assert compare_main([*other, "--overwrite"]) == 0
    assert not (out / "stale.txt").exists()
    assert not (out / "jobs" / "heuristic__seed0.json").exists()
    assert "| grid |" in (out / "table.md").read_text()


def test_an_out_with_unknown_files_is_refused(tmp_path, capsys):
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    argv = ["--methods", "heuristic", "--seeds", "0", "--budget", "10", *V0, "--env-kwargs",
            json.dumps(ENV), "--out", str(out)]  # fmt: skip
    assert compare_main(argv) == 2
    assert "unknown origin" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"


def _executor_matches_local(executor: str, tmp_path: Path) -> None:
    argv = ["--methods", "heuristic", "optuna-cmaes", "--seeds", "0", "1", "--budget", "20",
            *V0, "--env-kwargs", json.dumps(ENV)]  # fmt: skip
    local, other = tmp_path / "local", tmp_path / executor
    assert compare_main([*argv, "--out", str(local)]) == 0
    extra = ["--executor", executor, "--workers", "2"]
    assert compare_main([*argv, "--out", str(other), *extra]) == 0
    for name in DETERMINISTIC:
        assert (local / name).read_bytes() == (other / name).read_bytes(), name
    # resuming works across executors: the config, not the executor, defines the folder
    (local / "jobs" / "optuna-cmaes__seed1.json").unlink()
    assert compare_main([*argv, "--out", str(local), *extra]) == 0
    assert (local / "results.json").read_bytes() == (other / "results.json").read_bytes()


def test_the_process_executor_gives_the_local_results_bit_for_bit(tmp_path):
    _executor_matches_local("process", tmp_path)


@pytest.mark.slow  # a local Ray instance takes ~15 s to start on the 2-core machine
def test_the_ray_executor_gives_the_local_results_bit_for_bit(tmp_path):
    pytest.importorskip("ray")
    _executor_matches_local("ray", tmp_path)


# -- Optuna storage -----------------------------------------------------------------------
def _trials(db: Path) -> dict[str, int]:
    with sqlite3.connect(db) as con:
        rows = con.execute(
            "SELECT t.state, COUNT(*) FROM trials t JOIN studies s USING (study_id) "
            "WHERE s.study_name NOT LIKE '%:lock' GROUP BY t.state"
        ).fetchall()
    return dict(rows)


def test_a_rerun_study_resumes_without_simulating_again(tmp_path):
    a = OptunaTuner("tpe", out_dir=tmp_path).tune(100, 3, ENV)
    b = OptunaTuner("tpe", out_dir=tmp_path).tune(100, 3, ENV)
    assert a.to_dict(include_wall_time=False) == b.to_dict(include_wall_time=False)
    assert _trials(tmp_path / "optuna.db") == {"COMPLETE": 10}
    assert b.trials_spent == 100
    # another budget or env config is another study, never a resume of this one
    c = OptunaTuner("tpe", out_dir=tmp_path).tune(50, 3, ENV)
    assert c.trials_spent == 50 and c.extra["study_name"] != a.extra["study_name"]


def test_a_killed_tune_reruns_its_search_and_the_budget_holds(tmp_path):
    out = tmp_path / "tune"
    argv = _cli("tune", "--method", "optuna-tpe", "--budget", "300", "--seed", "0",
                *V0, "--env-kwargs", json.dumps(ENV), "--out", str(out))  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    db = out / "optuna.db"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists():
            try:
                if _trials(db).get("COMPLETE", 0) >= 5:
                    break
            except sqlite3.OperationalError:
                pass
        time.sleep(0.05)
    proc.kill()
    proc.communicate()
    before = _trials(db)
    assert 5 <= before.get("COMPLETE", 0) < 30
    resumed = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=False)
    assert resumed.returncode == 0, resumed.stderr
    # the unfinished search ran again from its start (its sampler state is not in the
    # study, so continuing it would be another search than an uninterrupted run)
    assert _trials(db) == {"COMPLETE": 30}  # budget 300 / horizon 10
    res = read_job_file(out / "optuna-tpe__seed0.json")[0]
    assert res["trials_spent"] == 300 and len(res["log"]) == 30


def test_two_concurrent_tunes_on_one_sqlite_storage_never_lose_trials(tmp_path):
    storage = f"sqlite:///{tmp_path / 'shared.db'}"
    procs = [
        subprocess.Popen(
            _cli(
                "tune",
                "--method",
                "optuna-tpe",
                "--budget",
                "200",
                "--seed",
                "0",
                *V0,
                "--env-kwargs",
                json.dumps(ENV),
                "--storage",
                storage,
                "--out",
                str(tmp_path / f"out{i}"),
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    results = [p.communicate(timeout=300) for p in procs]
    codes = [p.returncode for p in procs]
    for (_, err), code in zip(results, codes, strict=True):
        assert "Traceback" not in err
        assert code == 0 or (code == 2 and "being run by pid" in err.strip()), err
    assert 0 in codes
    assert _trials(tmp_path / "shared.db") == {"COMPLETE": 20}
    for i, code in enumerate(codes):
        if code == 0:
            res = read_job_file(tmp_path / f"out{i}" / "optuna-tpe__seed0.json")[0]
            assert res["trials_spent"] == 200 and len(res["log"]) == 20


def test_a_live_lock_makes_the_second_tuner_refuse(tmp_path):
    import optuna

    from agents.tuners.protocol import EnvConfig

    tuner = OptunaTuner("tpe", out_dir=tmp_path)
    name = tuner.default_study_name(0, 100, EnvConfig.from_env_kwargs(ENV))
    url = f"sqlite:///{tmp_path / 'optuna.db'}"
    lock = optuna.create_study(study_name=f"{name}:lock", storage=url)
    lock.set_user_attr("owner", {"host": os.uname().nodename, "pid": os.getppid()})
    lock.set_user_attr("heartbeat", time.time())
    with pytest.raises(StudyBusy, match="being run by pid"):
        tuner.tune(100, 0, ENV)
    # a lock whose process is dead is taken over
    optuna.delete_study(study_name=f"{name}:lock", storage=url)
    lock = optuna.create_study(study_name=f"{name}:lock", storage=url)
    lock.set_user_attr("owner", {"host": os.uname().nodename, "pid": 2**22 + 12345})
    assert tuner.tune(100, 0, ENV).trials_spent == 100


def test_an_interrupted_tune_stops_in_one_line_and_resumes_within_its_budget(tmp_path):
    out = tmp_path / "tune"
    argv = _cli("tune", "--method", "optuna-tpe", "--budget", "300", "--seed", "1",
                *V0, "--env-kwargs", json.dumps(ENV), "--out", str(out))  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    db = out / "optuna.db"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if db.exists() and _trials(db).get("COMPLETE", 0) >= 3:
                break
        except sqlite3.OperationalError:
            pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().count("\n") == 0 and "resume with: ilc-gym tune" in err
    resumed = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=False)
    assert resumed.returncode == 0, resumed.stderr
    after = _trials(db)
    assert after.get("COMPLETE", 0) + after.get("FAIL", 0) == 30
    assert read_job_file(out / "optuna-tpe__seed1.json")[0]["trials_spent"] == 300


def test_ctrl_c_inside_optuna_finishes_the_trial_then_stops_and_a_second_one_aborts(
    tmp_path, monkeypatch
):
    """The first SIGINT is deferred to the end of the trial under way (so it never lands
    inside Optuna's storage calls); the lock is released; a second SIGINT raises at once."""
    from agents.tuners.budget import BudgetedEnv
    from agents.tuners.optuna_tuner import _deferred_sigint

    real = BudgetedEnv.evaluate
    calls = []

    def evaluate(self, gains):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C during trial 2's simulation
        return real(self, gains)

    monkeypatch.setattr(BudgetedEnv, "evaluate", evaluate)
    with pytest.raises(KeyboardInterrupt):
        OptunaTuner("tpe", out_dir=tmp_path).tune(100, 0, ENV)
    assert len(calls) == 3  # the trial under way ran to its end; no trial after it
    assert _trials(tmp_path / "optuna.db") == {"COMPLETE": 3}
    with sqlite3.connect(tmp_path / "optuna.db") as con:  # lock released
        assert not con.execute("SELECT * FROM studies WHERE study_name LIKE '%:lock'").fetchall()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    monkeypatch.setattr(BudgetedEnv, "evaluate", real)
    assert OptunaTuner("tpe", out_dir=tmp_path).tune(100, 0, ENV).trials_spent == 100

    with pytest.raises(KeyboardInterrupt), _deferred_sigint() as pending:
        os.kill(os.getpid(), signal.SIGINT)
        assert pending.is_set()
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)  # not reached: the second one raises
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ctrl_c_while_the_study_opens_runs_no_trial_and_releases_the_lock(tmp_path, monkeypatch):
    real = OptunaTuner._replay

    def replay(study, benv):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C between storage calls, before optimize
        return real(study, benv)

    monkeypatch.setattr(OptunaTuner, "_replay", staticmethod(replay))
    with pytest.raises(KeyboardInterrupt):
        OptunaTuner("tpe", out_dir=tmp_path).tune(100, 0, ENV)
    assert _trials(tmp_path / "optuna.db") == {}
    with sqlite3.connect(tmp_path / "optuna.db") as con:
        assert not con.execute("SELECT * FROM studies WHERE study_name LIKE '%:lock'").fetchall()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
