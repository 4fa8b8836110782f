"""Re-render the tables of the committed ladder, compare and headroom folders from their
finished jobs.

For each folder of ``experiments/results`` whose ``command.txt`` is an ``ilc-gym ladder``,
``ilc-gym compare`` or ``ilc-gym headroom`` command, the recorded command is run again on
a scratch copy of the folder (its ``--out`` pointed at the copy), as a resume in which no
job may run: a command that would start one is stopped before it does, and the folder is
left alone. A render is not a sitting: headroom's "this last sitting" wall time stays the
committed ``headroom.json``'s. Then the copy is compared with the committed folder, and
only if

- every file of ``jobs/`` is byte-identical,
- every other file the command writes is unchanged, except the rendered tables
  (``ladder.md``, ``table.md``, ``headroom.md``) and the plots,
- and the new ``ladder.json`` (``headroom.json``) agrees with the committed one: the same
  records (evaluations), and every committed summary value still there and equal (it may
  gain keys, such as the normalized score's; ``total_wall_time`` is left out, today's
  ladder writes it to ``timing.json``),

are the changed tables copied back, with a new ``ladder.json`` or ``headroom.json`` that
only gained keys: the committed text is the new one with those keys left out, byte for
byte (``ladder.json`` never is: today's ladder moved ``total_wall_time``). Nothing else is
copied: not the plots (one that differs is reported), ``results.json``, ``summary.csv``,
``oracle_gains.json`` or the timing files. Rerun this after a new version of
``agents/study/scores.json`` (the tables' normalized-score column)::

    python experiments/render_tables.py            # every ladder, compare and headroom folder
    python experiments/render_tables.py ladder_v0  # some of them
    python experiments/render_tables.py --check    # compare only, copy nothing back

Exit status 0 if every folder passed (and, with ``--check``, nothing would change), 1
otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import filecmp
import importlib
import json
import shlex
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
#: the subcommands whose folders hold re-renderable tables
COMMANDS = ("ladder", "compare", "headroom")
#: the files that may change (and are copied back)
RENDERED = ("ladder.md", "table.md", "headroom.md")
#: JSON files that may gain keys (copied back only if that is all: :func:`only_added`)
GROWING = ("ladder.json", "headroom.json")
#: keys a GROWING file may lose (today's command writes them elsewhere)
MOVED = ("total_wall_time",)
#: files a command writes that are not compared (wall times, a scratch path)
IGNORED = ("command.txt", "timing.json")


class WouldRun(BaseException):
    """Raised where the command would start a job (not an Exception: no handler eats it)."""


def folders(names: list[str]) -> list[Path]:
    """The folders to render: those named, else every ladder/compare/headroom folder."""
    if names:
        return [RESULTS / n for n in names]
    return sorted(p.parent for p in RESULTS.glob("*/command.txt")
                  if shlex.split(p.read_text())[1] in COMMANDS)  # fmt: skip


def recorded_argv(folder: Path, out: Path) -> tuple[str, list[str]]:
    """(subcommand, argv) of the folder's ``command.txt``, with ``--out`` set to ``out``."""
    words = shlex.split((folder / "command.txt").read_text())
    if words[0] != "ilc-gym" or words[1] not in COMMANDS:
        raise SystemExit(f"{folder}: command.txt is not an ilc-gym {'/'.join(COMMANDS)} "
                         "command")  # fmt: skip
    argv = words[2:]
    argv[argv.index("--out") + 1] = str(out)
    return words[1], argv


@contextlib.contextmanager
def _patched(owner: Any, name: str, value: Any) -> Any:
    """``owner.name = value`` for the duration of the block."""
    real = getattr(owner, name)
    setattr(owner, name, value)
    try:
        yield real
    finally:
        setattr(owner, name, real)


def run_without_jobs(sub: str, argv: list[str], committed: Path) -> int:
    """Run ``ilc-gym sub argv`` in this process; raise :class:`WouldRun` if a job would run.

    ``committed``: the committed folder (headroom's last sitting's wall time is read there).
    """
    from ilc_gym.cli import COMMANDS as CLI

    module = importlib.import_module(CLI[sub][0])
    with contextlib.ExitStack() as stack:
        if sub == "headroom":  # its pieces run through JobStore.run, one at a time
            from agents.study import headroom_report

            class NoJobs(module.JobStore):  # asking for a piece that is not finished (to
                # run it, or to read a model only an unfinished evaluation needs) is a job
                def done(self, key: str) -> bool:
                    if not super().done(key):
                        raise WouldRun(f"job {key} is not finished")
                    return True

            stack.enter_context(_patched(module, "JobStore", NoJobs))
            wall = json.loads((committed / "headroom.json").read_text())["wall_time_this_run"]
            write = headroom_report.write_outputs
            stack.enter_context(_patched(headroom_report, "write_outputs",
                                         lambda evals, cfg, out, _wall: write(evals, cfg, out,
                                                                              wall)))  # fmt: skip
        else:
            real = module.run_jobs

            def no_jobs(todo: list[dict[str, Any]], *args: Any, **kw: Any) -> Any:
                if todo:
                    raise WouldRun(f"{len(todo)} jobs are not finished, "
                                   f"e.g. {todo[0].get('method')}")  # fmt: skip
                return real(todo, *args, **kw)

            stack.enter_context(_patched(module, "run_jobs", no_jobs))
        return module.main(argv)


def _agrees(old: Any, new: Any) -> bool:
    """True if ``new`` holds every key and value of ``old`` (dicts may have gained keys,
    and lost those of :data:`MOVED`)."""
    if isinstance(old, dict):
        return isinstance(new, dict) and all((k in MOVED and k not in new)
                                             or (k in new and _agrees(v, new[k]))
                                             for k, v in old.items())  # fmt: skip
    if isinstance(old, list):
        return (isinstance(new, list) and len(old) == len(new)
                and all(_agrees(a, b) for a, b in zip(old, new, strict=True)))  # fmt: skip
    return old == new


def _pruned(old: Any, new: Any) -> Any:
    """``new`` without the dict keys that ``old`` lacks."""
    if isinstance(old, dict) and isinstance(new, dict):
        return {k: _pruned(old[k], v) for k, v in new.items() if k in old}
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [_pruned(a, b) for a, b in zip(old, new, strict=True)]
    return new


def only_added(committed: Path, fresh: Path) -> bool:
    """True if the JSON file ``fresh`` is ``committed`` with keys added and nothing else:
    without them it is written (``json.dumps(..., indent=1)``) byte for byte as committed."""
    text = committed.read_text()
    pruned = _pruned(json.loads(text), json.loads(fresh.read_text()))
    return json.dumps(pruned, indent=1) == text


def compare_folders(committed: Path, fresh: Path) -> tuple[list[str], list[str], list[str]]:
    """(files to copy back: tables that changed and JSON files that only gained keys,
    files that changed and may not, plots that changed)."""
    tables, bad, plots = [], [], []
    names = {p.relative_to(fresh) for p in fresh.rglob("*") if p.is_file()}
    names |= {p.relative_to(committed) for p in committed.rglob("*") if p.is_file()}
    for rel in sorted(names):
        a, b = committed / rel, fresh / rel
        if rel.name.startswith(".ilc-gym") or rel.parts[0] in ("optuna", "runs"):
            continue  # locks, and the scratch folders of jobs (none ran)
        if rel.parts[0] == "jobs":
            if not (a.is_file() and b.is_file() and filecmp.cmp(a, b, shallow=False)):
                bad.append(str(rel))
            continue
        if not b.is_file():
            continue  # not written by today's command (e.g. wall_time.json): kept as is
        if not a.is_file():
            if str(rel) not in IGNORED:
                bad.append(f"{rel} (new)")
            continue
        if str(rel) in IGNORED or filecmp.cmp(a, b, shallow=False):
            continue
        if rel.suffix == ".png":
            plots.append(str(rel))
        elif str(rel) in GROWING:
            if not _agrees(json.loads(a.read_text()), json.loads(b.read_text())):
                bad.append(f"{rel} (a committed value changed)")
            elif only_added(a, b):
                tables.append(str(rel))
        elif str(rel) in RENDERED:
            tables.append(str(rel))
        else:
            bad.append(str(rel))
    return tables, bad, plots


def render(folder: Path, *, check: bool) -> bool:
    """Re-render ``folder``'s tables; True if it passed."""
    with tempfile.TemporaryDirectory(prefix="render_tables_") as tmp:
        fresh = Path(tmp) / folder.name
        shutil.copytree(folder, fresh)
        sub, argv = recorded_argv(folder, fresh)
        print(f"{folder.name}: ilc-gym {sub} {shlex.join(argv)}", file=sys.stderr)
        try:
            with contextlib.redirect_stdout(sys.stderr):  # its tables: not this script's report
                status = run_without_jobs(sub, argv, folder)
        except WouldRun as exc:
            print(f"{folder.name}: refused, the command would run jobs ({exc})")
            return False
        if status != 0:
            print(f"{folder.name}: the command failed (exit status {status})")
            return False
        tables, bad, plots = compare_folders(folder, fresh)
        if bad:
            print(f"{folder.name}: refused, these would change: {', '.join(bad)}")
            return False
        if plots:
            print(f"{folder.name}: plots differ (not copied): {', '.join(plots)}")
        if not tables:
            print(f"{folder.name}: up to date")
            return True
        if check:
            print(f"{folder.name}: would re-render {', '.join(tables)}")
            return False
        for rel in tables:
            shutil.copyfile(fresh / rel, folder / rel)
        print(f"{folder.name}: re-rendered {', '.join(tables)}")
        return True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("folders", nargs="*", metavar="FOLDER",
                   help="folder names under experiments/results (default: all)")  # fmt: skip
    p.add_argument("--check", action="store_true", help="copy nothing back")
    args = p.parse_args(argv)
    ok = [render(f, check=args.check) for f in folders(args.folders)]
    return 0 if all(ok) else 1


if __name__ == "__main__":
    raise SystemExit(main())
