"""``ilc-gym ladder`` on tiny budgets: budgets kept, results written atomically, resume."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("optuna")

from agents.study import ladder
from agents.study.jobstore import JobStore, write_json_atomic

#: these tests run on the fast continuous task (the CLI default is the digital one)
V0 = ("--env", "TT3000ILC-v0")

#: a coarse grid and 10-trial episodes keep each run well under a second
ENV = {"n_samples": 201, "budget": 10}


def _cfg(methods=("heuristic", "grid", "optuna-tpe"), budgets=(20, 60)) -> ladder.LadderConfig:
    return ladder.LadderConfig(methods=list(methods), budgets=list(budgets), seeds=3,
                               seeds_large=2, small_max=20, env_kwargs=dict(ENV))  # fmt: skip


def test_jobs_give_more_seeds_to_small_budgets():
    jobs = _cfg().jobs()
    assert sum(1 for _, b, _ in jobs if b == 20) == 3 * 3
    assert sum(1 for _, b, _ in jobs if b == 60) == 3 * 2
    assert [b for _, b, _ in jobs] == sorted(b for _, b, _ in jobs)


def test_ladder_spends_exactly_the_budgets_it_states(tmp_path):
    pytest.importorskip("stable_baselines3")
    cfg = _cfg(methods=("heuristic", "grid", "optuna-tpe", "ppo"))
    cfg.rl_overrides = {"policy_kwargs": {"net_arch": [8]}}
    records = ladder.run_ladder(cfg, tmp_path, progress=False)
    assert {(r["method"], r["budget"], r["seed"]) for r in records} == set(cfg.jobs())
    for r in records:
        assert r["budget_of_result"] == r["budget"]
        assert 0 < r["trials_spent"] <= r["budget"]
        if r["method"] == "optuna-tpe":  # budget a multiple of the horizon: all of it spent
            assert r["trials_spent"] == r["budget"]
        if r["method"] == "ppo":  # 16 envs per vector step: the largest multiple that fits
            # (at most the training budget) beside its charged 10-trial evaluation episode
            n_envs = min(16, r["budget"] - 10)
            assert r["trials_spent"] == (r["budget"] - 10) // n_envs * n_envs + 10
    # the table states what was spent, and it is what the records say
    summary = ladder.summarize(records, cfg, reps=50)
    for m in cfg.methods:
        for b in cfg.budgets:
            spent = [r["trials_spent"] for r in records if r["method"] == m and r["budget"] == b]
            assert summary["per_budget"][m][str(b)]["trials_spent"] == spent
    text = ladder.write_outputs(records, summary, cfg, tmp_path)
    assert "| optuna-tpe | 60 | 2 |" in text and "| 60 |" in text
    assert (tmp_path / "ladder.png").exists()
    assert json.loads((tmp_path / "ladder.json").read_text())["summary"]["target"] == (
        summary["best_known"] - cfg.margin
    )


def test_rerun_skips_finished_jobs_and_reruns_only_missing_ones(tmp_path, monkeypatch):
    cfg = _cfg(methods=("grid", "optuna-tpe"))
    first = ladder.run_ladder(cfg, tmp_path, progress=False)
    calls = []
    real = ladder.run_job

    def counting(*args, **kwargs):
        calls.append(args[:3])
        return real(*args, **kwargs)

    monkeypatch.setattr(ladder, "run_job", counting)
    again = ladder.run_ladder(cfg, tmp_path, progress=False)
    assert calls == []
    assert again == first
    (tmp_path / "jobs" / f"{ladder.job_key('optuna-tpe', 60, 1)}.json").unlink()
    third = ladder.run_ladder(cfg, tmp_path, progress=False)
    assert calls == [("optuna-tpe", 60, 1)]
    strip = [{k: v for k, v in r.items() if k != "wall_time"} for r in third]
    assert strip == [{k: v for k, v in r.items() if k != "wall_time"} for r in first]


def test_atomic_write_leaves_no_partial_file(tmp_path):
    class Boom:
        pass

    with pytest.raises(TypeError):
        write_json_atomic(tmp_path / "x.json", {"bad": Boom()})
    assert list(tmp_path.iterdir()) == []
    store = JobStore(tmp_path)
    store.save("a__b1__s0", {"v": 1})
    assert store.run("a__b1__s0", lambda: pytest.fail("must not run")) == ({"v": 1}, False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a__b1__s0.json"]
    with pytest.raises(ValueError, match="job key"):
        store.path("../escape")


def test_best_known_is_the_score_reference_unless_a_run_judged_on_the_test_set_beats_it():
    from agents.study import scores

    ref = scores.references()["TT3000ILC-v0"]["best"]
    best, source = ladder.best_known([], {})
    assert best == ref and "normalized score" in source
    fake = [{"method": "m", "budget": 1, "seed": 0, "episode_return": ref + 50.0,
             "test": {"split": "test", "mean": ref + 5.0}}]  # fmt: skip
    assert ladder.best_known(fake, {}) == (ref + 5.0, "m budget 1 seed 0")
    # a lucky seed-0 episode without a verdict is no evidence: it is not a candidate
    lucky = [{"method": "m", "budget": 1, "seed": 0, "episode_return": ref + 50.0}]
    assert ladder.best_known(lucky, {}) == (ref, source)
    with pytest.raises(ValueError, match="no record has a test-set verdict"):
        ladder.best_known(lucky, dict(ENV))  # a task without references


def test_ladder_cli_help(capsys):
    with pytest.raises(SystemExit) as exc:
        ladder.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "trials-to-target" in text
    assert "Why a subcommand" not in text and "is being given" not in text  # no developer note


def test_shards_split_the_jobs_and_a_full_rerun_skips_them(tmp_path, monkeypatch):
    cfg = _cfg(methods=("grid",))
    a = ladder.run_ladder(cfg, tmp_path, progress=False, shard=(0, 2))
    b = ladder.run_ladder(cfg, tmp_path, progress=False, shard=(1, 2))
    keys = [(r["method"], r["budget"], r["seed"]) for r in a + b]
    assert sorted(keys) == sorted(cfg.jobs()) and len(set(keys)) == len(keys)
    monkeypatch.setattr(ladder, "run_job", lambda *a, **k: pytest.fail("must skip"))
    assert len(ladder.run_ladder(cfg, tmp_path, progress=False)) == len(cfg.jobs())


def test_a_capped_method_skips_the_budgets_above_its_cap(tmp_path):
    cfg = _cfg(methods=("grid", "optuna-tpe"))
    cfg.max_budget = {"optuna-tpe": 20}
    jobs = cfg.jobs()
    assert {b for m, b, _ in jobs if m == "optuna-tpe"} == {20}
    assert {b for m, b, _ in jobs if m == "grid"} == {20, 60}
    records = ladder.run_ladder(cfg, tmp_path, progress=False)
    summary = ladder.summarize(records, cfg, reps=50)
    assert set(summary["per_budget"]["optuna-tpe"]) == {"20"}
    # trials-to-target of a capped method is read in its own largest-budget runs
    assert summary["trials_to_target"]["optuna-tpe"]["largest_budget"] == 20
    assert summary["trials_to_target"]["optuna-tpe"]["n_seeds"] == 3
    text = ladder.write_outputs(records, summary, cfg, tmp_path)
    assert "| optuna-tpe | 20 |" in text and "| optuna-tpe | 60 |" not in text


def test_a_process_pool_gives_the_records_of_a_local_run(tmp_path):
    cfg = _cfg(methods=("grid", "optuna-tpe"), budgets=(20,))
    cfg.seeds = 2
    local = ladder.run_ladder(cfg, tmp_path / "local", progress=False)
    pool = ladder.run_ladder(cfg, tmp_path / "pool", progress=False, executor="process",
                             workers=2)  # fmt: skip

    def strip(records):
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in records]

    assert strip(pool) == strip(local)  # same order (the ladder's), same bits
    assert len(list((tmp_path / "pool" / "jobs").glob("*.json"))) == len(cfg.jobs())


def test_the_cli_refuses_to_mix_another_tasks_results_into_its_out(tmp_path, capsys):
    from ilc_gym.cli import main

    out = str(tmp_path / "l")
    base = ["ladder", "--methods", "grid", "--budgets", "20", "--seeds", "1", "--out", out]
    assert main([*base, *V0, "--env-kwargs", json.dumps(ENV)]) == 0
    first = (tmp_path / "l" / "ladder.json").read_text()
    # more seeds of the same task: a resume that extends it
    assert (
        main([*base[:-4], "--seeds", "2", "--out", out, *V0, "--env-kwargs", json.dumps(ENV)]) == 0
    )
    assert len(list((tmp_path / "l" / "jobs").glob("*.json"))) == 2
    other = dict(ENV, friction="sign")
    capsys.readouterr()
    assert main([*base, *V0, "--env-kwargs", json.dumps(other)]) == 2
    assert "--out" in capsys.readouterr().err
    assert main([*base, *V0, "--env-kwargs", json.dumps(other), "--overwrite"]) == 0
    assert (tmp_path / "l" / "ladder.json").read_text() != first


def test_no_run_writes_partial_tables_that_name_the_missing_runs(tmp_path):
    from ilc_gym.cli import main

    out = tmp_path / "l"
    argv = ["ladder", "--methods", "grid", "--budgets", "20", "--seeds", "2", "--out", str(out),
            *V0, "--env-kwargs", json.dumps(ENV)]  # fmt: skip
    assert main([*argv, "--shard", "0/2"]) == 0  # one of the two runs
    assert main([*argv, "--no-run"]) == 0
    assert len(list((out / "jobs").glob("*.json"))) == 1  # nothing more was run
    text = (out / "ladder.md").read_text()
    assert "**Partial: 1 of 2 runs finished**" in text and "grid__b20__s1" in text
    assert json.loads((out / "ladder.json").read_text())["summary"]["missing_jobs"] == [
        "grid__b20__s1"
    ]


NAN_TUNER = """
import numpy as np


class NanOnOdd:
    name = "nan-on-odd"

    def search(self, task):
        task.evaluate(np.zeros((1, 4)))
        if task.seed % 2:
            return [float("nan")] * 4  # the referee refuses this answer
        return task.gain_space.to_gains(np.zeros(4))
"""


def test_a_failed_job_is_one_failed_row_and_the_ladder_exits_non_zero_listing_it(
    tmp_path, monkeypatch, capsys
):
    from ilc_gym.cli import main

    (tmp_path / "nan_tuner.py").write_text(NAN_TUNER)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "l"
    argv = ["ladder", "--methods", "nan_tuner:NanOnOdd", "grid", "--budgets", "20",
            "--seeds", "2", "--out", str(out), *V0, "--env-kwargs", json.dumps(ENV)]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "1 of 4 jobs failed" in err and "nan_tuner:NanOnOdd at budget 20, seed 1:" in err
    doc = json.loads((out / "ladder.json").read_text())
    (fail,) = doc["failures"]
    assert (fail["method"], fail["budget"], fail["seed"]) == ("nan_tuner:NanOnOdd", 20, 1)
    assert fail["reason"]  # the referee's own words
    # the other three jobs ran and are in the tables
    assert {(r["method"], r["seed"]) for r in doc["records"]} == {
        ("nan_tuner:NanOnOdd", 0), ("grid", 0), ("grid", 1)}  # fmt: skip
    md = (out / "ladder.md").read_text()
    assert "**Failed: 1 jobs**" in md and "seed 1" in md
    # the failed job wrote no job file: a rerun tries it again (and fails again)
    assert len(list((out / "jobs").glob("*.json"))) == 3
    assert main(argv) == 1


def test_run_ladder_without_a_failures_list_raises_after_every_job_ran(tmp_path, monkeypatch):
    (tmp_path / "nan_tuner.py").write_text(NAN_TUNER)
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg = _cfg(methods=("nan_tuner:NanOnOdd", "grid"), budgets=(20,))
    cfg.seeds = 2
    with pytest.raises(ladder.LadderFailed, match="seed 1") as exc:
        ladder.run_ladder(cfg, tmp_path / "out", progress=False)
    assert len(exc.value.failures) == 1
    assert len(list((tmp_path / "out" / "jobs").glob("*.json"))) == 3
