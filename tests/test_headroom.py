"""``ilc-gym headroom`` (agents.study.headroom): tiny-size end to end, resume, and the
done-when test of issue 12 point 4: the held-out draws are fixed and never seen in
training."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents.study import headroom, scores
from agents.study.headroom import HeadroomConfig, main
from agents.study.headroom_report import score_task, share_ci
from ilc_gym.envs.robot_family import RobotFamily
from ilc_gym.physics import family

TINY = ["--n-heldout", "2", "--n-train", "1", "--n-rule-pool", "2", "--eval-seeds", "1",
        "--popsize", "2", "--robust-generations", "0", "--oracle-generations", "1",
        "--tuner-budget", "40", "--tuners", "grid", "--ppo-timesteps", "0"]  # fmt: skip
COMMITTED = Path(__file__).resolve().parents[1] / "experiments" / "results" / "headroom_digital"


#: cmaes divides by zero in its weights with a population of 2 (mu = 1); harmless here
pytestmark = pytest.mark.filterwarnings("ignore:divide by zero:RuntimeWarning")


def test_tiny_study_writes_every_output_and_resumes(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(headroom, "SOFT_FACTORS", ((0.25, 0.25, 0.25, 0.25),))
    out = tmp_path / "hr"
    assert main([*TINY, "--out", str(out)]) == 0
    for name in ("headroom.md", "headroom.json", "oracle_gains.json", "headroom.png",
                 "command.txt"):  # fmt: skip
        assert (out / name).is_file(), name
    assert (out / "command.txt").read_text().startswith("ilc-gym headroom --n-heldout 2")
    res = json.loads((out / "headroom.json").read_text())
    methods = res["summary"]["methods"]
    assert {"robust", "oracle", "nominal-best", "grid", "saturation-rule",
            "saturation-rule-fit"} <= set(methods)  # fmt: skip
    rule = res["rule"]
    assert rule["fitted"]["pool_mean"] >= rule["robust_pool_mean"]  # never worse on its pool
    oracles = json.loads((out / "oracle_gains.json").read_text())
    assert [o["heldout_index"] for o in oracles] == [0, 1]
    for o in oracles:  # the oracle is the best candidate of its own search
        job = json.loads((out / "jobs" / f"oracle__d{o['heldout_index']}.json").read_text())
        job = job["data"]  # a checked job file: its result under "data"
        assert o["search_score"] == max(h["score"] for h in job["history"])
        # robust, nominal and the rules' distinct soft gains, then 1 generation of 2
        assert 2 + 2 <= job["n_candidates"] == len(job["history"]) <= 4 + 2
    for d in res["summary"]["per_draw"]:
        assert d["headroom"] == pytest.approx(d["oracle"] - d["robust"])
    md = (out / "headroom.md").read_text()
    assert "Headroom = oracle - robust" in md and "| grid |" in md
    # 2 draws x 1 seed: not scored as the family's references are, so no score
    assert "score (mean)" not in md and "Score (mean)" not in md
    assert "score_mean" not in res["summary"]
    capsys.readouterr()
    assert main([*TINY, "--out", str(out)]) == 0  # resume: every piece done before
    err = capsys.readouterr().err
    assert err.count("done before, skipped") == 2 + 2 * 3
    assert json.loads((out / "headroom.json").read_text())["summary"] == res["summary"]


def test_the_heldout_draws_are_fixed_and_never_seen_in_training(monkeypatch, tmp_path):
    # every robot built while the study trains (robust gains, the rule's soft gains and
    # the meta-trained PPO) is recorded: none is a held-out draw
    held = {d.values() for d in family.heldout_draws()}
    seen: list[family.RobotDraw] = []
    original = RobotFamily.task

    def spy(self, draw):
        seen.append(draw)
        return original(self, draw)

    monkeypatch.setattr(RobotFamily, "task", spy)
    monkeypatch.setattr(headroom, "SOFT_FACTORS", ((0.5, 0.5, 0.5, 0.5),))
    cfg = HeadroomConfig(n_train=2, n_rule_pool=3, popsize=2, robust_generations=1,
                         ppo_timesteps=64)  # fmt: skip
    robust = np.array(headroom.robust_piece(cfg)["gains"])
    headroom.rule_piece(cfg, robust)
    headroom.ppo_piece(cfg, tmp_path)
    assert len(seen) > 16
    assert not any(d.heldout or d.values() in held for d in seen)
    # and the held-out draws the study evaluates on are the fixed set, every time
    for i in (0, 7):
        env = gym.make("TT3000DigitalILC-v0", robot_family="heldout", heldout_index=i)
        assert env.reset(seed=i)[1]["robot"] == family.heldout_draws()[i]


def test_share_is_mean_gain_over_mean_headroom():
    head = np.array([1.0, 2.0, 3.0, 10.0])
    point, lo, hi = share_ci(0.5 * head, head)
    assert point == pytest.approx(0.5) and lo == pytest.approx(0.5) and hi == pytest.approx(0.5)
    point, lo, hi = share_ci(np.array([0.0, 0.0, 0.0, 10.0]), head)
    assert point == pytest.approx(10 / 16) and lo < point < hi


def test_bad_sizes_are_refused(tmp_path):
    from ilc_gym.common.errors import UsageError  # exit 2 in one line under ilc-gym

    with pytest.raises(UsageError, match="--n-heldout"):
        main(["--n-heldout", "0", "--out", str(tmp_path / "x")])
    with pytest.raises(UsageError, match="--eval-seeds"):
        main(["--eval-seeds", "0", "--out", str(tmp_path / "x")])
    assert not (tmp_path / "x").exists()  # refused before the folder is made


def test_meta_methods_can_be_added_on_a_rerun_and_keep_every_earlier_number(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(headroom, "SOFT_FACTORS", ((0.25, 0.25, 0.25, 0.25),))
    out = tmp_path / "hr"
    base = [*TINY[:-1], "48"]
    assert base[-3:] == ["grid", "--ppo-timesteps", "48"]
    assert main([*base, "--out", str(out)]) == 0
    first = json.loads((out / "headroom.json").read_text())["summary"]
    assert first["methods"][-1] == "ppo-meta"
    capsys.readouterr()
    assert main([*base, "--meta-methods", "ppo", "td3-tuned", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "[" in err and "meta__td3-tuned (" in err and "meta_eval__td3-tuned__d1 (" in err
    assert err.count("done before, skipped") == 2 + 1 + 2 * 3  # robust, rule, ppo, per draw
    second = json.loads((out / "headroom.json").read_text())["summary"]
    assert second["methods"] == [*first["methods"], "td3-tuned-meta"]
    for m in first["methods"]:  # earlier rows unchanged, bit for bit
        assert second["table"][m] == first["table"][m], m
    job = json.loads((out / "jobs" / "meta__td3-tuned.json").read_text())["data"]
    assert job["model_path"] == "meta/td3-tuned/model.zip" and job["train_steps"] <= 48
    assert (out / job["model_path"]).is_file()
    assert "meta-trained RL (ppo, td3-tuned)" in (out / "headroom.md").read_text()


def test_the_score_applies_to_the_family_as_its_references_are_scored():
    assert score_task(HeadroomConfig()) == scores.FAMILY
    assert scores.references()[scores.FAMILY]["scored_as"].startswith(
        "mean over held-out draws 0-15 and eval seeds 9000-9002")  # fmt: skip
    assert score_task(HeadroomConfig(n_heldout=8)) is None
    assert score_task(HeadroomConfig(eval_seeds=4)) is None
    assert score_task(HeadroomConfig(env_id="TT3000ILC-v0")) is None


def _methods_table(md: str) -> list[list[str]]:
    part = md.split("## Methods on the held-out draws")[1].split("\n## ")[0]
    rows = [line.strip("|").split(" | ") for line in part.splitlines() if line.startswith("|")]
    return [[c.strip() for c in row] for row in rows]


def test_the_committed_table_scores_each_methods_mean_return():
    res = json.loads((COMMITTED / "headroom.json").read_text())
    s = res["summary"]
    assert score_task(HeadroomConfig(**{k: v for k, v in res["config"].items()
                                        if k != "horizon"})) == scores.FAMILY  # fmt: skip
    md = (COMMITTED / "headroom.md").read_text()
    header, _, *rows = _methods_table(md)
    col = header.index("score (mean)")
    assert header[col - 1] == "return mean"
    assert [r[0] for r in rows] == s["methods"]
    for row in rows:
        m = row[0]
        mean_return = s["table"][m]["return_mean"][0]  # the mean over every draw and seed
        want = scores.normalized_score(scores.FAMILY, mean_return)
        assert float(row[col]) == pytest.approx(want, abs=5e-4), m
        assert s["score_mean"][m] == pytest.approx(want, rel=1e-12), m
    assert s["score_task"] == scores.FAMILY and s["scores_version"] == scores.SCORES_VERSION
    assert float(rows[s["methods"].index("oracle")][col]) == 1.0  # the reference's best
    note = (f"Score (mean): the normalized score of the return mean (version "
            f"{scores.SCORES_VERSION}, agents/study/scores.json): 0 = the centre")  # fmt: skip
    assert note in md
