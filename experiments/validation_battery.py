"""Hostile-input battery of issue 27, part C: how ``ilc-gym`` and the API refuse bad input.

Runs a list of hostile CLI calls (each in a fresh process and folder, against the code
under ``--root``) and hostile API calls (in one worker process against the same code),
and classifies every outcome:

- ``clean``: the CLI exits 2 with one line on stderr naming the option, before any work
  (``--out`` not claimed: no ``command.json``, lock or ``jobs/``); the API raises a
  ``ValueError``/``TypeError`` whose one-line message names the argument;
- ``imprecise``: refused, but in more than one line, without naming the option, or
  after claiming ``--out`` (the corrected command would then be refused);
- ``internal``: a traceback, an internal error (exit 1) or another exception type;
- ``accepted``: exit 0, or still working after ``--timeout`` seconds (killed), or the
  API call returned.

Usage (the "before" numbers come from a worktree of an older commit)::

    git worktree add /tmp/before HEAD
    python experiments/validation_battery.py --root /tmp/before --label before
    python experiments/validation_battery.py --label after

Writes ``experiments/results/validation_battery.json`` (both labels kept: a run
replaces only its own) and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "validation_battery"
BIG = str(10**18)
G9 = str(10**9)
SEED_OVER = str(2**32)
V0_SMALL = ["--env", "TT3000ILC-v0", "--env-kwargs", '{"n_samples": 101, "budget": 10}']

#: (id, argv with {out}/{tmp} placeholders, the option the error must name)
CLI_CASES: list[tuple[str, list[str], str]] = [
    ("run trials 1e9", ["run", "--trials", G9], "--trials"),
    ("run gains 1e300", ["run", "--gains", "1e300", "8", "2", "8"], "--gains"),
    (
        "tune budget 1e18",
        ["tune", "--method", "heuristic", "--budget", BIG, "--out", "{out}"],
        "--budget",
    ),
    (
        "tune seed 2**32",
        ["tune", "--method", "heuristic", "--budget", "100", "--seed", SEED_OVER, "--out", "{out}"],
        "--seed",
    ),
    (
        "tune env budget 1e12",
        [
            "tune",
            "--method",
            "heuristic",
            "--budget",
            "100",
            "--env-kwargs",
            '{"budget": 1000000000000}',
            "--out",
            "{out}",
        ],
        "--env-kwargs",
    ),
    (
        "tune plugin raises",
        ["tune", "--method", "badplug_raise:T", "--budget", "100", "--out", "{out}"],
        "--method",
    ),
    (
        "tune plugin exits 0",
        ["tune", "--method", "badplug_exit:T", "--budget", "100", "--out", "{out}"],
        "--method",
    ),
    (
        "tune action-mode on heuristic",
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
    (
        "ladder budgets 1e18",
        ["ladder", "--methods", "heuristic", "--budgets", BIG, "--out", "{out}"],
        "--budgets",
    ),
    (
        "ladder seeds 1e9",
        ["ladder", "--methods", "heuristic", "--budgets", "100", "--seeds", G9, "--out", "{out}"],
        "--seeds",
    ),
    (
        "ladder plugin raises",
        ["ladder", "--methods", "badplug_raise:T", "--budgets", "100", "--out", "{out}"],
        "--methods",
    ),
    (
        "ladder workers local",
        [
            "ladder",
            "--methods",
            "heuristic",
            "--budgets",
            "100",
            "--workers",
            "2",
            "--out",
            "{out}",
        ],
        "--workers",
    ),
    (
        "compare budget 1e18",
        ["compare", "--methods", "heuristic", "--seeds", "0", "--budget", BIG, "--out", "{out}"],
        "--budget",
    ),
    (
        "compare spreads w/o generalize",
        [
            "compare",
            "--methods",
            "heuristic",
            "--seeds",
            "0",
            "--budget",
            "20",
            *V0_SMALL,
            "--spreads",
            "0.1",
            "--out",
            "{out}",
        ],
        "--spreads",
    ),
    (
        "compare n-draws w/o generalize",
        [
            "compare",
            "--methods",
            "heuristic",
            "--seeds",
            "0",
            "--budget",
            "20",
            *V0_SMALL,
            "--n-draws",
            "3",
            "--out",
            "{out}",
        ],
        "--n-draws",
    ),
    (
        "compare n-draws 1e9",
        [
            "compare",
            "--methods",
            "heuristic",
            "--seeds",
            "0",
            "--budget",
            "20",
            *V0_SMALL,
            "--generalize",
            "--n-draws",
            G9,
            "--out",
            "{out}",
        ],
        "--n-draws",
    ),
    (
        "compare budget w/ generalize-from",
        ["compare", "--generalize-from", "{tmp}", "--budget", "100", "--out", "{out}"],
        "--budget",
    ),
    (
        "compare plugin exits 0",
        [
            "compare",
            "--methods",
            "badplug_exit:T",
            "--seeds",
            "0",
            "--budget",
            "20",
            *V0_SMALL,
            "--out",
            "{out}",
        ],
        "--methods",
    ),
    (
        "sequential seed 2**32",
        [
            "sequential",
            "--tasks",
            "v0",
            "--generations",
            "1",
            "--popsize",
            "4",
            "--seed",
            SEED_OVER,
            "--out",
            "{out}",
        ],
        "--seed",
    ),
    (
        "sequential generations 1e9",
        ["sequential", "--generations", G9, "--out", "{out}"],
        "--generations",
    ),
    ("sequential popsize 1e9", ["sequential", "--popsize", G9, "--out", "{out}"], "--popsize"),
    (
        "sequential n-train-digital 1e9",
        ["sequential", "--n-train-digital", G9, "--out", "{out}"],
        "--n-train-digital",
    ),
    (
        "sequential rl-timesteps w/o rl",
        [
            "sequential",
            "--tasks",
            "v0",
            "--generations",
            "1",
            "--popsize",
            "4",
            "--rl-timesteps",
            "5000",
            "--out",
            "{out}",
        ],
        "--rl-timesteps",
    ),
    (
        "sequential rl-seeds w/o rl",
        [
            "sequential",
            "--tasks",
            "v0",
            "--generations",
            "1",
            "--popsize",
            "4",
            "--rl-seeds",
            "3",
            "--out",
            "{out}",
        ],
        "--rl-seeds",
    ),
    (
        "sequential rl-tasks outside tasks",
        [
            "sequential",
            "--tasks",
            "v0",
            "--generations",
            "1",
            "--popsize",
            "4",
            "--rl",
            "ppo",
            "--rl-tasks",
            "digital",
            "--out",
            "{out}",
        ],
        "--rl-tasks",
    ),
    (
        "sequential rl-timesteps 1e18",
        ["sequential", "--rl", "ppo", "--rl-timesteps", BIG, "--out", "{out}"],
        "--rl-timesteps",
    ),
    (
        "headroom oracle-generations 0",
        ["headroom", "--oracle-generations", "0", "--out", "{out}"],
        "--oracle-generations",
    ),
    ("headroom popsize 1e9", ["headroom", "--popsize", G9, "--out", "{out}"], "--popsize"),
    (
        "headroom tuner-budget 1e18",
        ["headroom", "--tuner-budget", BIG, "--out", "{out}"],
        "--tuner-budget",
    ),
    ("headroom n-train 1e9", ["headroom", "--n-train", G9, "--out", "{out}"], "--n-train"),
    (
        "headroom tuner-seed 2**32",
        ["headroom", "--tuner-seed", SEED_OVER, "--out", "{out}"],
        "--tuner-seed",
    ),
    (
        "headroom tuner-budget w/o tuners",
        ["headroom", "--tuners", "--tuner-budget", "100", "--out", "{out}"],
        "--tuner-budget",
    ),
    (
        "headroom plugin raises",
        ["headroom", "--tuners", "badplug_raise:T", "--out", "{out}"],
        "--tuners",
    ),
    ("leaderboard targets 1e9", ["leaderboard", "--targets", G9, "--out", "{out}"], "--targets"),
    (
        "rl-search n-timesteps 1e18",
        ["rl-search", "--algo", "ppo", "--n-timesteps", BIG, "--out", "{out}"],
        "--n-timesteps",
    ),
    (
        "rl-search n-trials 1e9",
        ["rl-search", "--algo", "ppo", "--n-trials", G9, "--out", "{out}"],
        "--n-trials",
    ),
    (
        "sensitivity seeds 1e9",
        ["sensitivity", "--gains", "1", "8", "2", "8", "--seeds", G9, "--out", "{out}"],
        "--seeds",
    ),
]

PLUGINS = {
    "badplug_raise.py": "raise RuntimeError('plug-in import fails')\n",
    "badplug_exit.py": "import sys\nsys.exit(0)\n",
}


def _claimed(out: Path) -> bool:
    """True if ``out`` holds a trace that would block or confuse the corrected command."""
    if not out.exists():
        return False
    names = {p.name for p in out.iterdir()}
    return bool(names & {"command.json", "jobs", "command.txt"}) or any(
        n.startswith(".ilc-gym") and n.endswith(".lock") for n in names
    )


def run_cli_case(root: Path, argv: list[str], option: str, timeout: float) -> dict[str, Any]:
    """Run one CLI call in a fresh folder; its outcome, classified."""
    with tempfile.TemporaryDirectory(prefix="battery-") as tmp:
        t = Path(tmp)
        for name, text in PLUGINS.items():
            (t / name).write_text(text)
        src = t / "src"
        src.mkdir()
        (src / "results.json").write_text("[]")
        out = t / "out"
        args = [a.replace("{out}", str(out)).replace("{tmp}", str(src)) for a in argv]
        env = dict(os.environ, PYTHONPATH=f"{root}{os.pathsep}{t}", PYTHONDONTWRITEBYTECODE="1")
        env.pop("ILC_GYM_DEBUG", None)
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "ilc_gym.cli", *args], cwd=t, env=env, text=True,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
        )  # fmt: skip
        try:
            _, err = proc.communicate(timeout=timeout)
            rc: int | None = proc.returncode
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the group of the process started here
            _, err = proc.communicate()
            rc = None
        wall = time.perf_counter() - t0
        claimed = _claimed(out)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    if rc is None:
        verdict, why = "accepted", f"still working after {timeout:g} s (killed)"
    elif "Traceback" in err or rc == 1 or "internal error" in err or rc < 0:
        verdict, why = "internal", (lines[-1] if lines else f"exit {rc}")
    elif rc == 0:
        verdict, why = "accepted", "exit 0"
    elif rc == 2 and len(lines) == 1 and option in lines[0] and not claimed:
        verdict, why = "clean", lines[0]
    else:
        bits = []
        if rc != 2:
            bits.append(f"exit {rc}")
        if len(lines) != 1:
            bits.append(f"{len(lines)} lines on stderr")
        elif option not in lines[0]:
            bits.append(f"does not name {option}")
        if claimed:
            bits.append("--out left claimed")
        verdict, why = "imprecise", "; ".join(bits) + (f": {lines[-1]}" if lines else "")
    return {"verdict": verdict, "why": why[:300], "exit": rc, "wall_s": round(wall, 1)}


#: (id, the argument the error must name, Python code that makes the call)
API_CASES: list[tuple[str, str, str]] = [
    ("base_gains bools", "base_gains", "make(action_mode='residual', base_gains=[True] * 4)"),
    (
        "base_gains numpy bools",
        "base_gains",
        "make(action_mode='residual', base_gains=np.ones(4, dtype=bool))",
    ),
    (
        "base_gains complex",
        "base_gains",
        "make(action_mode='residual', base_gains=[1 + 1j, 1, 1, 1])",
    ),
    ("base_gains string", "base_gains", "make(action_mode='residual', base_gains='1234')"),
    (
        "base_gains strings",
        "base_gains",
        "make(action_mode='residual', base_gains=['1', '2', '3', '4'])",
    ),
    (
        "base_gains nan",
        "base_gains",
        "make(action_mode='residual', base_gains=[float('nan'), 1, 1, 1])",
    ),
    ("base_gains shape", "base_gains", "make(action_mode='residual', base_gains=[1, 1, 1])"),
    ("initial_gains bools", "initial_gains", "make(initial_gains=[True, False, True, True])"),
    ("initial_gains complex", "initial_gains", "make(initial_gains=[1j, 1, 1, 1])"),
    ("budget fractional", "budget", "make(budget=2.5)"),
    ("budget 1e12", "budget", "make(budget=10**12)"),
    (
        "heldout_index fractional",
        "heldout_index",
        "make(robot_family='heldout', heldout_index=1.5)",
    ),
    ("heldout_index bool", "heldout_index", "make(robot_family='heldout', heldout_index=True)"),
    ("load_torque_noise string", "load_torque_noise", "make(load_torque_noise='x')"),
    ("terminate_on_limit int", "terminate_on_limit", "make(terminate_on_limit=1)"),
    (
        "residual_decades complex",
        "residual_decades",
        "make(action_mode='residual', base_gains=[1, 1, 1, 1], residual_decades=1j)",
    ),
    ("sim.run gains bools", "gains", "sim().run([True, True, True, True], 2)"),
    ("sim.run gains complex", "gains", "sim().run([1j, 8, 2, 8], 2)"),
    ("sim.run gains strings", "gains", "sim().run(['1', '8', '2', '8'], 2)"),
    ("sim.run n_trials fractional", "n_trials", "sim().run([1, 8, 2, 8], 2.5)"),
    ("ConstantGains bools", "gains", "P.ConstantGains([True] * 4)"),
    ("ConstantGains complex", "gains", "P.ConstantGains([1j, 1, 1, 1])"),
    ("ConstantGains string", "gains", "P.ConstantGains('1234')"),
    (
        "PhaseSchedule switch_at fractional",
        "switch_at",
        "P.PhaseSchedule([[1, 8, 2, 8], [1, 8, 2, 8]], [2.5])",
    ),
    (
        "PhaseSchedule switch_at bool",
        "switch_at",
        "P.PhaseSchedule([[1, 8, 2, 8], [1, 8, 2, 8]], [True])",
    ),
    (
        "PhaseSchedule switch_at string",
        "switch_at",
        "P.PhaseSchedule([[1, 8, 2, 8], [1, 8, 2, 8]], ['3'])",
    ),
    (
        "policy dict switch_at fractional",
        "switch_at",
        "P.policy_from_dict({'kind': 'phase_schedule', 'phases': [[1, 8, 2, 8], [1, 8, 2, 8]], "
        "'switch_at': [2.5]})",
    ),
    (
        "SwitchRule gains bools",
        "high",
        "P.SwitchRule(high=[True] * 4, low=[1, 8, 2, 8], threshold=1e-3)",
    ),
    ("step action bools", "action", "make().step(np.ones(4, dtype=bool))"),
    ("step action complex", "action", "make().step(np.ones(4) * 1j)"),
    ("step action string", "action", "make().step('abcd')"),
    ("step action nan", "action", "make().step(np.full(4, np.nan))"),
]

_WORKER_PRELUDE = """
import numpy as np, gymnasium as gym
import ilc_gym  # registers the envs
from agents.tuners import policies as P
from ilc_gym.cli.run import env_simulator

def make(env_id='TT3000ILC-v0', **kw):
    kw.setdefault('n_samples', 101) if env_id == 'TT3000ILC-v0' else None
    env = gym.make(env_id, disable_env_checker=True, **kw)
    env.reset(seed=0)
    return env

def sim():
    return env_simulator('TT3000ILC-v0', n_samples=101)
"""


def api_worker() -> None:
    """Evaluate every API case in this process (sys.path holds the code under test)."""
    import warnings

    warnings.simplefilter("ignore")
    scope: dict[str, Any] = {}
    exec(_WORKER_PRELUDE, scope)
    rows = {}
    for case, name, code in API_CASES:
        try:
            eval(code, scope)
        except (ValueError, TypeError) as exc:
            msg = str(exc)
            good = name in msg and "\n" not in msg.strip()
            rows[case] = {"verdict": "clean" if good else "imprecise",
                          "why": f"{type(exc).__name__}: {msg}"[:300]}  # fmt: skip
        except Exception as exc:
            rows[case] = {"verdict": "internal", "why": f"{type(exc).__name__}: {exc}"[:300]}
        else:
            rows[case] = {"verdict": "accepted", "why": "returned"}
    print(json.dumps(rows))


def run_api(root: Path) -> dict[str, Any]:
    """The API cases' outcomes, from one worker process on the code under ``root``."""
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--api-worker"], cwd=root, env=env,
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    if proc.returncode != 0:
        raise SystemExit(f"the API worker failed: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


VERDICTS = ("clean", "imprecise", "internal", "accepted")


def _counts(rows: dict[str, Any]) -> dict[str, int]:
    return {v: sum(r["verdict"] == v for r in rows.values()) for v in VERDICTS}


def render(data: dict[str, Any]) -> str:
    """The Markdown page of every label's counts and outcomes."""
    labels = list(data)
    lines = ["# Validation battery (issue 27, part C)", "",
             "Hostile CLI calls (each in a fresh process and folder) and API calls, "
             "classified: **clean** (exit 2 / ValueError or TypeError, one line naming the "
             "option or argument, `--out` not claimed), **imprecise** (refused, but not in one "
             "line naming it, or after claiming `--out`), **internal** (traceback, internal "
             "error, other exception), **accepted** (ran: exit 0, still working at the "
             "timeout, or the call returned). Made by `experiments/validation_battery.py`.", "",
             "| run | part | " + " | ".join(VERDICTS) + " |", "|---|---|" + "---|" * 4]  # fmt: skip
    for label in labels:
        for part in ("cli", "api"):
            c = _counts(data[label][part])
            lines.append(f"| {label} | {part} | " + " | ".join(str(c[v]) for v in VERDICTS) + " |")
    for part in ("cli", "api"):
        head = "| case | " + " | ".join(labels) + " |"
        lines += ["", f"## {part.upper()} cases", "", head, "|---|" + "---|" * len(labels)]
        for case in data[labels[-1]][part]:
            cells = []
            for label in labels:
                r = data[label][part].get(case)
                why = r["why"].replace("|", "\\|") if r else ""
                cells.append(f"**{r['verdict']}**: {why}" if r else "")
            lines.append(f"| {case} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    """Run the battery on the code under ``--root`` and record it under ``--label``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=HERE.parent, help="checkout to test")
    ap.add_argument("--label", default="after", help="name of this run in the results")
    ap.add_argument("--timeout", type=float, default=30.0, help="[s] per CLI call")
    ap.add_argument("--only", default=None, help="run only the cases whose id holds this")
    ap.add_argument("--api-worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.api_worker:
        api_worker()
        return
    root = a.root.resolve()
    rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                         capture_output=True, text=True, check=False).stdout.strip()  # fmt: skip
    cli = {}
    for case, argv, option in CLI_CASES:
        if a.only and a.only not in case:
            continue
        cli[case] = run_cli_case(root, argv, option, a.timeout)
        print(f"{case:<40} {cli[case]['verdict']:<10} {cli[case]['why'][:110]}", flush=True)
    api = run_api(root)
    for case, r in api.items():
        print(f"{case:<40} {r['verdict']:<10} {r['why'][:110]}", flush=True)
    if a.only:
        return
    path = RESULTS.with_suffix(".json")
    data = json.loads(path.read_text()) if path.is_file() else {}
    data[a.label] = {"commit": rev,
                     "cli": cli, "api": api}  # fmt: skip
    data = {k: data[k] for k in sorted(data, key=lambda k: (k != "before", k))}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1) + "\n")
    RESULTS.with_suffix(".md").write_text(render(data))
    for part in ("cli", "api"):
        print(f"{a.label} {part}: {_counts(data[a.label][part])}")


if __name__ == "__main__":
    main()
