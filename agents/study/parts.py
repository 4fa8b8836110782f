"""``ilc-gym study``: the tuner study in named resumable parts, and its index.

The study is a handful of long commands. Each *part* below is one or more ``ilc-gym``
commands with fixed arguments, writing into its own folder under ``--root`` (default
``experiments/results``, where the committed study lives). Every command it runs is
itself resumable (finished jobs are files, written atomically, and a rerun skips them),
so a part stopped at any point (Ctrl-C, a killed process) resumes where it was when it
is run again; ``ilc-gym study run all`` runs the parts that are not finished yet.

- ``ilc-gym study``: the parts, their commands, and whether each is finished (or
  *outdated*: made by other commands than the part's current ones, e.g. before a budget
  was added; ``run`` resumes it, computing only what is missing);
- ``ilc-gym study run PART [PART ...]`` (or ``all``): run them; the wall time of each
  sitting is added to ``<part folder>/wall_time.json``;
- ``ilc-gym study index``: write the study's results page, ``<root>/STUDY.md``: the
  headline tables and plots of every finished part, each with the command that made it.

Sizes (budgets, seeds, draws) are chosen so that each part fits in one sitting on the
project's 2-core machine; the index states the measured wall time of each part.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from agents.study import ladder, scores
from agents.study.jobstore import atomic_write_text
from ilc_gym.common.cli import Parser
from ilc_gym.common.folder import command_locks, lock_folder
from ilc_gym.envs.registration import DIGITAL_ENV_ID, ENV_ID

__all__ = ["PARTS", "Part", "index", "main", "mark_finished", "run_part", "state"]


@dataclass(frozen=True)
class Part:
    """One resumable part of the study."""

    folder: str
    """output folder under the root"""
    commands: tuple[tuple[str, ...], ...]
    """``ilc-gym`` argv lists; ``{out}`` is replaced by the part's folder"""
    done_file: str
    """file (relative to the folder) whose presence means the part is finished"""
    what: str
    """one line for the listing"""
    page: str | None = None
    """markdown file (relative to the folder) the index shows; default: the done file's
    ``.md`` twin, or the ladder tables for a ladder"""


def _rl_search_commands(env_kwargs: str | None = None) -> tuple[tuple[str, ...], ...]:
    """``rl-search`` of PPO (16 Optuna trials), SAC and TD3 (8 each), 2,000-trial runs."""
    extra = () if env_kwargs is None else ("--env-kwargs", env_kwargs)
    return tuple(
        (
            "rl-search",
            "--algo",
            algo,
            "--n-trials",
            n,
            "--n-timesteps",
            "2000",
            "--train-seeds",
            "1000",
            "1001",
            "--eval-seeds",
            "2000",
            "2001",
            "--env",
            DIGITAL_ENV_ID,
            *extra,
            "--out",
            "{out}/" + algo,
        )
        for algo, n in (("ppo", "16"), ("sac", "8"), ("td3", "8"))
    )


def _rl_tuned_command(env_kwargs: str | None = None) -> tuple[str, ...]:
    """The ladder of default against tuned PPO/SAC/TD3 at 1,000 and 5,000 trials, 5 seeds."""
    extra = () if env_kwargs is None else ("--env-kwargs", env_kwargs)
    return ("ladder", "--env", DIGITAL_ENV_ID, *extra, "--methods", "ppo", "ppo-tuned", "sac",
            "sac-tuned", "td3", "td3-tuned", "--budgets", "1000", "5000", "--seeds", "5",
            "--seeds-large", "5", "--out", "{out}")  # fmt: skip


_LADDER_NOTE = "every method at 200/1,000/5,000/20,000 trials, 10 seeds up to 1,000, 5 above"

PARTS: dict[str, Part] = {
    "ladder-digital": Part(
        "ladder_digital",
        (
            (
                "ladder",
                "--env",
                DIGITAL_ENV_ID,
                "--executor",
                "process",
                "--workers",
                "2",
                "--out",
                "{out}",
            ),
        ),
        "ladder.json",
        f"budget ladder on TT3000DigitalILC-v0: {_LADDER_NOTE}",
    ),
    "ladder-v0": Part(
        "ladder_v0",
        (("ladder", "--env", ENV_ID, "--executor", "process", "--workers", "2", "--out", "{out}"),),
        "ladder.json",
        f"budget ladder on TT3000ILC-v0: {_LADDER_NOTE}",
    ),
    "rl-search": Part(
        "rl_search_digital",
        _rl_search_commands(),
        "td3/search.json",
        "Optuna search of PPO/SAC/TD3 hyperparameters on TT3000DigitalILC-v0, nominal robot "
        "(rl-zoo3's spaces; training seeds 1000-1001, evaluation seeds 2000-2001)",
        page="README.md",
    ),
    "rl-search-family": Part(
        "rl_search_family",
        _rl_search_commands('{"robot_family": "train"}'),
        "td3/search.json",
        "the same search on the robot family's training robots (a training robot per "
        "episode; held-out draws never used): its YAMLs are agents/hyperparams/tuned/",
        page="README.md",
    ),
    "rl-tuned": Part(
        "rl_tuned_digital",
        (_rl_tuned_command(),),
        "ladder.json",
        "default against tuned RL hyperparameters, 1,000 and 5,000 trials, seeds 0-4 "
        "(disjoint from the search's), nominal robot",
    ),
    "rl-tuned-family": Part(
        "rl_tuned_family",
        (_rl_tuned_command('{"robot_family": "train"}'),),
        "ladder.json",
        "the same on the robot family's training robots (a robot per episode, seeds 0-4: "
        "not the search's seeds)",
    ),
    "headroom": Part(
        "headroom_digital",
        (
            (
                "headroom",
                "--env",
                DIGITAL_ENV_ID,
                "--meta-methods",
                "ppo",
                "ppo-tuned",
                "sac",
                "sac-tuned",
                "td3",
                "td3-tuned",
                "--out",
                "{out}",
            ),
        ),
        "headroom.json",
        "robot family on TT3000DigitalILC-v0: 16 held-out draws, per-draw oracles vs robust "
        "gains, saturation rules, tuners from scratch, meta-trained RL (default and tuned)",
    ),
    "sequential": Part(
        "sequential",
        (
            (
                "sequential",
                "--tasks",
                "digital",
                "v0",
                "family",
                "--rl",
                "ppo",
                "sac",
                "td3",
                "--out",
                "{out}",
            ),
        ),
        "sequential.json",
        "two-phase schedules, switch rules and residual RL against the best constants, "
        "held out, on the digital task, TT3000ILC-v0 and the robot family",
    ),
}


def _argv(part: Part, root: Path) -> list[list[str]]:
    out = str(root / part.folder)
    return [[a.replace("{out}", out) for a in cmd] for cmd in part.commands]


#: written into a part's folder when its commands finish: which commands made it
MARKER = "study_part.json"


def state(name: str, root: Path) -> str:
    """``"finished"``, ``"outdated"`` (its done file was made by other commands than the
    part's current ones, e.g. before a budget was added: ``run`` resumes it) or
    ``"not finished"``."""
    part = PARTS[name]
    folder = root / part.folder
    if not (folder / part.done_file).is_file():
        return "not finished"
    marker = folder / MARKER
    if marker.is_file():
        made_by = json.loads(marker.read_text()).get("commands")
        if made_by == [list(c) for c in part.commands]:
            return "finished"
    return "outdated"


def mark_finished(name: str, root: Path) -> None:
    """Record that part ``name``'s current commands made its folder (``run`` does this)."""
    part = PARTS[name]
    text = json.dumps({"part": name, "commands": [list(c) for c in part.commands]}, indent=1)
    atomic_write_text(root / part.folder / MARKER, text + "\n")


def _wall(folder: Path) -> float | None:
    f = folder / "wall_time.json"
    if not f.is_file():
        return None
    return float(sum(s["seconds"] for s in json.loads(f.read_text())["sittings"]))


def run_part(name: str, root: Path) -> int:
    """Run (or resume) part ``name``; returns the first non-zero exit status, else 0."""
    from ilc_gym.cli import main as cli

    part = PARTS[name]
    folder = root / part.folder
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    status = 0
    for argv in _argv(part, root):
        print(f"ilc-gym study: [{name}] ilc-gym {shlex.join(argv)}", file=sys.stderr)
        status = cli(argv)
        if status:
            break
    f = folder / "wall_time.json"
    log = json.loads(f.read_text()) if f.is_file() else {"sittings": []}
    log["sittings"].append({"seconds": round(time.perf_counter() - t0, 1), "status": status,
                            "started": started})  # fmt: skip
    atomic_write_text(f, json.dumps(log, indent=1) + "\n")
    if status == 0:
        mark_finished(name, root)
    return status


# -- the index page -------------------------------------------------------------------
def _ci(t: list[float]) -> str:
    return f"{t[0]:.1f} [{t[1]:.1f}, {t[2]:.1f}]"


def _ladder_task(folder: Path, summary: dict) -> str | None:
    """The task whose normalized-score references hold for the ladder in ``folder``, or
    None: its summary's ``score_task``, else that of its recorded env kwargs."""
    if "score_task" in summary:
        return summary["score_task"]
    cmd = folder / "command.json"
    if not cmd.is_file():
        return None
    return scores.task_key(json.loads(cmd.read_text()).get("env_kwargs"))


def _ladder_section(name: str, folder: Path) -> list[str]:
    d = json.loads((folder / "ladder.json").read_text())
    s = d["summary"]
    budgets = [str(b) for b in s["budgets"]]
    task = _ladder_task(folder, s)
    if s["best_known"] is None or not any(s["per_budget"].values()):
        return ["No run could be judged on the test set: the trained policies are not "
                "kept.", "", f"![{name}]({folder.name}/ladder.png)", ""]  # fmt: skip
    lines = [
        f"Best known test-set mean return {s['best_known']:.2f} ({s['best_known_source']}); "
        f"target {s['target']:.2f} (best known - {s['margin']}). Each run's final answer "
        "judged on the task's test set; IQM over seeds of those means with its 95 % "
        "stratified bootstrap interval; seeds per cell in `ladder.md`.",
        "",
        # the score column of ladder.md, next to each budget's IQM
        ladder.score_note(task) if task is not None
        else "No score column: the normalized score's references (agents/study/scores.json) "
        "do not hold for this ladder's task (its env kwargs change the nominal one).",
        "",
        "| method | " + " | ".join(f"{b} trials" + (" | score" if task else "") for b in budgets)
        + " | budget to target (median) | budget-aware |",
        "|---|" + "---|" * (len(budgets) * (2 if task else 1) + 2),
    ]  # fmt: skip
    for m, per in s["per_budget"].items():
        cells = []
        for b in budgets:
            cells.append(_ci(per[b]["IQM"]) if b in per else "-")
            if task is not None:
                cells.append(ladder.score_cell(ladder.score_of_iqm(task, per[b]["IQM"]))
                             if b in per else "-")  # fmt: skip
        t = s["trials_to_target"][m]
        if not per:  # no run of the method could be judged
            continue
        top = t["largest_budget"]
        med = (f"{t['median_budget']:.0f} ({t['reached']}/{t['n_seeds']} seeds)"
               if t["median_budget"] is not None
               else f"> {top} ({t['reached']}/{t['n_seeds']})")  # fmt: skip
        aware = t["budget_aware"] if t["budget_aware"] is not None else f"> {top}"
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {med} | {aware} |")
    if s.get("unjudged"):
        lines += ["", "Not judged on the test set (the trained policy is not kept, so the "
                  "referee cannot play it): " + ", ".join(s["unjudged"]) + "."]  # fmt: skip
    lines += ["", f"![{name}]({folder.name}/ladder.png)", ""]
    return lines


def index(root: Path) -> str:
    """The study's results page (markdown) from the finished parts under ``root``."""
    lines = [
        "# The tuner study",
        "",
        "Generated by `ilc-gym study index` from the committed outputs; each part was made "
        "by the commands shown (`ilc-gym study run PART` reruns or resumes it). Wall times "
        "are those measured on the project's shared 2-core machine, informative only.",
        "",
        "| part | what | commands | wall time | state |",
        "|---|---|---|---|---|",
    ]
    for name, part in PARTS.items():
        folder = root / part.folder
        cmds = "<br>".join(f"`ilc-gym {shlex.join(a)}`" for a in _argv(part, root))
        wall = _wall(folder)
        w = f"{wall / 60:.0f} min" if wall is not None else "-"
        lines.append(f"| `{name}` | {part.what} | {cmds} | {w} | {state(name, root)} |")
    lines.append("")
    for name, part in PARTS.items():
        folder = root / part.folder
        if not (folder / part.done_file).is_file():
            continue
        lines += [f"## `{name}`: {part.what}", ""]
        if part.page is None and part.done_file == "ladder.json":
            lines += _ladder_section(name, folder)
        else:
            md = folder / (part.page or part.done_file.replace(".json", ".md"))
            if md.is_file():
                lines += [md.read_text().rstrip(), ""]
            lines += [f"![{name}]({folder.name}/{p.name})" for p in sorted(folder.glob("*.png"))]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym study``; the output-folder locks it takes end with it."""
    with command_locks():
        return _main(argv)


def _main(argv: list[str] | None = None) -> int:
    """The body of :func:`main`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    p = Parser(prog="ilc-gym study", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("action", nargs="?", default="list", choices=("list", "run", "index"))
    p.add_argument("parts", nargs="*", metavar="PART",
                   help=f"with run: parts to run ({', '.join(PARTS)}) or 'all'")  # fmt: skip
    p.add_argument(
        "--root",
        type=Path,
        default=Path("experiments/results"),
        help="folder that holds the parts' folders (default experiments/results)",
    )
    args = p.parse_args(argv)
    if args.action != "list":  # run and index write under --root: one study at a time
        lock_folder(args.root, "--root", command="study")
    if args.action == "list":
        for name, part in PARTS.items():
            print(f"{name:<16} {state(name, args.root):<13} {part.what}")
            for a in _argv(part, args.root):
                print(f"{'':<16} ilc-gym {shlex.join(a)}")
        return 0
    if args.action == "index":
        text = index(args.root)
        atomic_write_text(args.root / "STUDY.md", text)
        print(f"wrote {args.root / 'STUDY.md'}")
        return 0
    names = list(PARTS) if args.parts == ["all"] else args.parts
    unknown = [n for n in names if n not in PARTS]
    if not names or unknown:
        p.error(f"run takes parts among {', '.join(PARTS)} or 'all', got {args.parts or 'none'}")
    for name in names:
        part = PARTS[name]
        if args.parts == ["all"] and state(name, args.root) == "finished":
            print(f"ilc-gym study: [{name}] finished, skipped", file=sys.stderr)
            continue
        status = run_part(name, args.root)
        if status:
            return status
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
