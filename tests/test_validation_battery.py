"""The worst cases of the hostile-input battery (issue 27, part C), as tests.

Each hostile CLI call exits 2 with one line on stderr naming the option, before any
work: its ``--out`` is left unclaimed (no ``command.json``, lock or ``jobs/``), so the
corrected command then runs there. Each hostile API call raises a ``ValueError`` or
``TypeError`` whose message names the argument. ``experiments/validation_battery.py``
counts the same cases (and more) against an older commit.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym  # noqa: F401 - registers the envs
from agents.study.jobstore import prepare_out
from agents.tuners import policies as P
from ilc_gym.cli import main
from ilc_gym.cli.run import env_simulator
from ilc_gym.common.folder import LOCK_NAME, is_locked_by_other, owner_of
from ilc_gym.common.validate import (
    BUDGET_MAX,
    EPISODES_MAX,
    GENERATIONS_MAX,
    POPSIZE_MAX,
    RUN_TRIALS_MAX,
    STUDY_TRIALS_MAX,
    TARGETS_MAX,
)

pytest.importorskip("optuna")

BIG, G9, SEED_OVER = str(10**18), str(10**9), str(2**32)
#: a tiny idealized task: a tune or compare on it takes about a second
V0 = ["--env", "TT3000ILC-v0", "--env-kwargs", '{"n_samples": 101, "budget": 10}']
SEQ = ["sequential", "--tasks", "v0", "--generations", "1", "--popsize", "4"]
CMP = ["compare", "--methods", "heuristic", "--seeds", "0", "--budget", "20", *V0]

#: (argv with {out}/{src}, the option the one line must name)
HOSTILE_CLI: list[tuple[list[str], str]] = [
    # no upper bound before: each started work, or ran out of memory
    (["run", "--trials", G9], "--trials"),
    (["run", "--gains", "1e300", "8", "2", "8"], "--gains"),
    (["tune", "--method", "heuristic", "--budget", BIG, "--out", "{out}"], "--budget"),
    (["ladder", "--methods", "heuristic", "--budgets", BIG, "--out", "{out}"], "--budgets"),
    (["compare", "--methods", "heuristic", "--budget", BIG, "--out", "{out}"], "--budget"),
    (["sequential", "--generations", G9, "--out", "{out}"], "--generations"),
    (["sequential", "--popsize", G9, "--out", "{out}"], "--popsize"),
    (["sequential", "--n-train-digital", G9, "--out", "{out}"], "--n-train-digital"),
    (["sequential", "--generations", str(GENERATIONS_MAX), "--out", "{out}"], "--generations"),
    (["sequential", "--rl", "ppo", "--rl-timesteps", BIG, "--out", "{out}"], "--rl-timesteps"),
    (["headroom", "--popsize", G9, "--out", "{out}"], "--popsize"),
    (["headroom", "--tuner-budget", BIG, "--out", "{out}"], "--tuner-budget"),
    (["headroom", "--n-train", G9, "--out", "{out}"], "--n-train"),
    (["leaderboard", "--targets", G9, "--out", "{out}"], "--targets"),
    (["rl-search", "--algo", "ppo", "--n-timesteps", BIG, "--out", "{out}"], "--n-timesteps"),
    (["rl-search", "--algo", "ppo", "--n-trials", G9, "--out", "{out}"], "--n-trials"),
    # refused late before (after claiming --out), or crashed
    ([*SEQ, "--seed", SEED_OVER, "--out", "{out}"], "--seed"),
    (["headroom", "--tuner-seed", SEED_OVER, "--out", "{out}"], "--tuner-seed"),
    (["headroom", "--oracle-generations", "0", "--out", "{out}"], "--oracle-generations"),
    # options that would do nothing in the combination
    ([*CMP, "--spreads", "0.1", "--out", "{out}"], "--spreads"),
    ([*CMP, "--n-draws", "3", "--out", "{out}"], "--n-draws"),
    ([*CMP, "--rl-net-arch", "8", "--out", "{out}"], "--rl-net-arch"),
    (["compare", "--generalize-from", "{src}", "--budget", "100", "--out", "{out}"], "--budget"),
    (["compare", "--generalize-from", "{src}", "--seeds", "1", "--out", "{out}"], "--seeds"),
    (
        ["compare", "--quick", "--budget", "20", "--seeds", "0", *V0[:2], "--out", "{out}"],
        "--quick",
    ),
    ([*SEQ, "--rl-timesteps", "5000", "--out", "{out}"], "--rl-timesteps"),
    ([*SEQ, "--rl-seeds", "3", "--out", "{out}"], "--rl-seeds"),
    ([*SEQ, "--residual-decades", "2", "--out", "{out}"], "--residual-decades"),
    ([*SEQ, "--rl-tasks", "v0", "--out", "{out}"], "--rl-tasks"),
    ([*SEQ, "--rl", "ppo", "--rl-tasks", "digital", "--out", "{out}"], "--rl-tasks"),
    ([*SEQ, "--n-train-family", "3", "--out", "{out}"], "--n-train-family"),
    (["headroom", "--tuners", "--tuner-budget", "100", "--out", "{out}"], "--tuner-budget"),
    (["headroom", "--meta-methods", "--ppo-timesteps", "100", "--out", "{out}"], "--ppo-timesteps"),
    (
        ["headroom", "--meta-methods", "ppo", "--ppo-timesteps", "0", "--out", "{out}"],
        "--meta-methods",
    ),
    (
        [
            "tune",
            "--method",
            "heuristic",
            "--budget",
            "100",
            "--action-mode",
            "increment",
            "--out",
            "{out}",
        ],
        "--action-mode",
    ),
    # a plug-in that raises or exits while it is imported
    (["tune", "--method", "{plug_raise}:T", "--budget", "100", "--out", "{out}"], "--method"),
    (["tune", "--method", "{plug_exit}:T", "--budget", "100", "--out", "{out}"], "--method"),
    (["ladder", "--methods", "{plug_raise}:T", "--budgets", "100", "--out", "{out}"], "--methods"),
    ([*CMP[:2], "{plug_exit}:T", *CMP[3:], "--out", "{out}"], "--methods"),
    (["headroom", "--tuners", "{plug_raise}:T", "--out", "{out}"], "--tuners"),
]


def _claimed(out: Path) -> list[str]:
    """What in ``out`` would block or confuse the corrected command."""
    if not out.exists():
        return []
    names = [p.name for p in out.iterdir()]
    return [n for n in names if n in ("command.json", "command.txt", "jobs", LOCK_NAME)
            or n.startswith(".ilc-gym")]  # fmt: skip


def _fill(argv: list[str], tmp_path: Path, name: str, monkeypatch: pytest.MonkeyPatch):
    """``argv`` with its placeholders: the --out folder, a source folder with a
    results.json, and plug-in modules (unique per test) that raise or exit on import."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "results.json").write_text("[]")
    key = "".join(c if c.isalnum() else "_" for c in name)[-40:]
    plugs = {"plug_raise": f"plug_raise_{key}", "plug_exit": f"plug_exit_{key}"}
    (tmp_path / f"{plugs['plug_raise']}.py").write_text("raise RuntimeError('boom')\n")
    (tmp_path / f"{plugs['plug_exit']}.py").write_text("import sys\nsys.exit(0)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out"
    subs = {"{out}": str(out), "{src}": str(src)} | {f"{{{k}}}": v for k, v in plugs.items()}
    filled = []
    for a in argv:
        for k, v in subs.items():
            a = a.replace(k, v)
        filled.append(a)
    return filled, out


def _call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


@pytest.mark.parametrize(("argv", "option"), HOSTILE_CLI,
                         ids=[" ".join(a) for a, _ in HOSTILE_CLI])  # fmt: skip
def test_hostile_call_exits_2_in_one_line_before_any_work(
    argv, option, tmp_path, capsys, monkeypatch, request
):
    argv, out = _fill(argv, tmp_path, request.node.name, monkeypatch)
    code, err = _call(argv, capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert option in lines[0], lines[0]
    assert "Traceback" not in err and "internal error" not in err
    assert _claimed(out) == [], f"{out} was claimed: {_claimed(out)}"
    assert owner_of(out) is None and not is_locked_by_other(out)


def test_a_refused_seed_leaves_the_folder_to_the_corrected_command(tmp_path, capsys):
    """The issue's example, on a cheap command: the corrected command runs in the same
    folder (before, a late refusal left a manifest that refused it)."""
    out = str(tmp_path / "out")
    base = ["tune", "--method", "heuristic", "--budget", "10", *V0, "--out", out]
    code, err = _call([*base, "--seed", SEED_OVER], capsys)
    assert code == 2 and "--seed" in err
    code, err = _call([*base, "--seed", "0"], capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "out" / "command.json").read_text())["seed"] == 0


def test_a_refused_sequential_study_leaves_its_folder_unclaimed(tmp_path, capsys):
    out = tmp_path / "seq"
    code, err = _call([*SEQ, "--seed", SEED_OVER, "--out", str(out)], capsys)
    assert code == 2 and "--seed" in err, err
    assert _claimed(out) == []
    # the corrected study can claim it (cheap stand-in for running it)
    assert prepare_out(out, {"command": "sequential", "seed": 0}, overwrite=False) is False


def test_the_bounds_have_room_for_the_committed_studies():
    """The bounds refuse absurd values, not the studies the project runs."""
    assert 20_000 * 5 * 11 < STUDY_TRIALS_MAX  # compare: budget x seeds x methods
    assert (40 * 10 + 1) * 16 * 40 * 3 * 3 < STUDY_TRIALS_MAX  # the sequential study
    assert BUDGET_MAX >= 20_000 * 100 and RUN_TRIALS_MAX >= 40
    assert POPSIZE_MAX >= 100 and EPISODES_MAX >= 128 and TARGETS_MAX >= 101


# -- the API ------------------------------------------------------------------------------
def _make(**kw):
    env = gym.make("TT3000ILC-v0", disable_env_checker=True, n_samples=101, **kw)
    env.reset(seed=0)
    return env


def _sim():
    return env_simulator("TT3000ILC-v0", n_samples=101)


RESIDUAL = {"action_mode": "residual"}
PHASES = [[1, 8, 2, 8], [1, 8, 2, 8]]
#: (id, the argument the message must name, the call)
HOSTILE_API = [
    ("base_gains bools", "base_gains", lambda: _make(**RESIDUAL, base_gains=[True] * 4)),
    (
        "base_gains numpy bools",
        "base_gains",
        lambda: _make(**RESIDUAL, base_gains=np.ones(4, dtype=bool)),
    ),
    ("base_gains complex", "base_gains", lambda: _make(**RESIDUAL, base_gains=[1j, 1, 1, 1])),
    ("base_gains string", "base_gains", lambda: _make(**RESIDUAL, base_gains="1234")),
    ("base_gains strings", "base_gains", lambda: _make(**RESIDUAL, base_gains=list("1234"))),
    ("initial_gains bools", "initial_gains", lambda: _make(initial_gains=[True, False] * 2)),
    ("initial_gains complex", "initial_gains", lambda: _make(initial_gains=[1j, 1, 1, 1])),
    ("budget fractional", "budget", lambda: _make(budget=2.5)),
    ("budget too large", "budget", lambda: _make(budget=10**12)),
    (
        "heldout_index fractional",
        "heldout_index",
        lambda: gym.make("TT3000DigitalILC-v0", robot_family="heldout", heldout_index=1.5),
    ),
    ("sim.run gains bools", "gains", lambda: _sim().run([True] * 4, 2)),
    ("sim.run gains strings", "gains", lambda: _sim().run(list("1828"), 2)),
    ("sim.run n_trials fractional", "n_trials", lambda: _sim().run([1, 8, 2, 8], 2.5)),
    ("ConstantGains bools", "gains", lambda: P.ConstantGains([True] * 4)),
    ("ConstantGains complex", "gains", lambda: P.ConstantGains([1j, 1, 1, 1])),
    ("ConstantGains string", "gains", lambda: P.ConstantGains("1234")),
    ("switch_at fractional", "switch_at", lambda: P.PhaseSchedule(PHASES, [2.5])),
    ("switch_at bool", "switch_at", lambda: P.PhaseSchedule(PHASES, [True])),
    ("switch_at string", "switch_at", lambda: P.PhaseSchedule(PHASES, ["3"])),
    ("switch_at not a list", "switch_at", lambda: P.PhaseSchedule(PHASES, 3)),
    (
        "policy dict switch_at fractional",
        "switch_at",
        lambda: P.policy_from_dict(
            {"kind": "phase_schedule", "phases": PHASES, "switch_at": [2.5]}
        ),
    ),
    (
        "SwitchRule high bools",
        "high",
        lambda: P.SwitchRule(high=[True] * 4, low=[1, 8, 2, 8], threshold=1e-3),
    ),
    (
        "SwitchRule threshold string",
        "threshold",
        lambda: P.SwitchRule(high=[1, 8, 2, 8], low=[1, 8, 2, 8], threshold="0.001"),
    ),
    ("step action bools", "action", lambda: _make().step(np.ones(4, dtype=bool))),
    ("step action complex", "action", lambda: _make().step(np.ones(4) * 1j)),
    ("step action string", "action", lambda: _make().step("abcd")),
]


@pytest.mark.parametrize(("name", "call"), [(n, c) for _, n, c in HOSTILE_API],
                         ids=[i for i, _, _ in HOSTILE_API])  # fmt: skip
def test_hostile_api_call_raises_an_error_naming_the_argument(name, call):
    with pytest.raises((ValueError, TypeError)) as info:
        call()
    assert name in str(info.value), str(info.value)


def test_integer_switch_trials_still_work():
    """Numpy integers (from a search) and plain ints are switch trials."""
    assert P.PhaseSchedule(PHASES, [np.int64(3)]).switch_at == [3]
    d = P.PhaseSchedule(PHASES, (2,)).to_dict()
    assert P.policy_from_dict(d).switch_at == [2]
