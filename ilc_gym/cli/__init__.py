"""The ``ilc-gym`` console script: one subcommand per job, each with ``--help``.

Subcommands are dispatched lazily so that ``ilc-gym run`` works without the RL
extras; each target module exposes ``main(argv: list[str] | None) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ilc_gym.common.cli import Parser, guarded

#: subcommand -> (module with main(argv), one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("ilc_gym.cli.run", "one learning run at given gains; prints the e_l^max table"),
    "bench": ("ilc_gym.bench.cli", "measure kernel / reference / env throughput"),
    "reproduce": ("ilc_gym.reproduce.paper", "regenerate the paper's figures and comparison table"),
    "tune": ("agents.study.tune", "run one tuning policy on a task (default: the benchmark)"),
    "compare": ("agents.study.compare", "compare every tuning policy on equal trial budgets"),
    "sensitivity": ("agents.study.sensitivity", "return around given gains: each gain x 1/4 .. 4"),
    "ladder": (
        "agents.study.ladder",
        "every tuner at several budgets; trials-to-target (resumable)",
    ),
    "leaderboard": (
        "agents.study.leaderboard",
        "your ladder runs against the committed baselines: normalized score, ECDF",
    ),
    "archive": (
        "agents.study.archive_cli",
        "the archive of baseline runs as one file: build it from result folders, show it",
    ),
    "headroom": (
        "agents.study.headroom",
        "robot family: per-draw oracles vs robust gains vs tuners",
    ),
    "sequential": (
        "agents.study.sequential",
        "gain schedules and switch rules against the best constants, held out",
    ),
    "rl-search": (
        "agents.study.rl_search",
        "Optuna search of PPO/SAC/TD3 hyperparameters (rl-zoo3 way)",
    ),
    "rl-study": (
        "agents.study.rl_study",
        "PPO/SAC/TD3 set up by field practice, against the best constants and the switch rule",
    ),
    "study": (
        "agents.study.parts",
        "the tuner study in named resumable parts, and its results page",
    ),
}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = Parser(
        prog="ilc-gym",
        description="Benchmark for tuning PD-P nonlinear iterative learning control (TT3000). "
        "The commands that run a task (run, tune, compare, sensitivity, ladder, headroom, "
        "rl-search) take --env ID: the default is the benchmark, TT3000DigitalILC-v0 (the "
        "sampled-data task); TT3000ILC-v0 is the idealized continuous-time one.",
    )
    parser.add_argument("command", choices=sorted(COMMANDS), help="subcommand")
    parser.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the subcommand")
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        print("\nsubcommands:")
        for name, (_, text) in COMMANDS.items():
            print(f"  {name:<12} {text}")
        return 0
    if argv[0] not in COMMANDS:
        known = ", ".join(sorted(COMMANDS))
        print(f"ilc-gym: error: unknown subcommand {argv[0]!r}; choose one of {known}",
              file=sys.stderr)  # fmt: skip
        return 2
    module_name, _ = COMMANDS[argv[0]]

    def body(args: list[str]) -> int:
        module = importlib.import_module(module_name)
        return int(module.main(args) or 0)

    # one error path (ilc_gym.common.cli): a user error is one line and exit 2;
    # --debug anywhere shows the traceback
    return guarded(f"ilc-gym {argv[0]}", body, argv[1:])
