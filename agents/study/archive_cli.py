"""``ilc-gym archive``: the archive of baseline runs as one file.

``ilc-gym archive build FOLDER... --version N --out FILE`` makes an archive file from
result folders (``ilc-gym ladder``, ``ilc-gym sequential`` and ``ilc-gym rl-study``
ones): one source per folder and task, each run with its method, task, budget, seed,
trials spent, the referee's test-set verdict and its final answer (gains or a gain
policy; a run whose answer cannot be judged again, an RL policy, says why). The file is
compact JSON, gzip-compressed, schema-versioned and checksummed (sha256 over its runs),
and the same runs give the same bytes. ``ilc-gym leaderboard --archive FILE`` compares
against it.

``ilc-gym archive show [FILE]`` checks a file (default: the archive shipped in the
package) and prints its version, its sources and its comparison points (budgets and
seeds per task).

The package's archive is built from a source checkout by::

    ilc-gym archive build experiments/results/ladder_digital \\
        experiments/results/ladder_v0 experiments/results/sequential \\
        experiments/results/rl_study --version 2 --out agents/study/data/archive.json.gz
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.study.archive import (
    build_archive,
    comparison_points,
    describe_archive,
    read_archive,
    shipped_archive,
    write_archive,
)
from ilc_gym.common.cli import Parser, UsageError, guarded

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ilc-gym archive`` (one error path: :mod:`ilc_gym.common.cli`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return guarded("ilc-gym archive", _main, argv)


def _main(argv: list[str]) -> int:
    p = Parser(prog="ilc-gym archive", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    sub = p.add_subparsers(dest="action", required=True, metavar="{build,show}")
    b = sub.add_parser("build", help="make an archive file from result folders")
    b.add_argument("folders", nargs="+", type=Path, metavar="FOLDER",
                   help="ilc-gym ladder, sequential or rl-study result folders")  # fmt: skip
    b.add_argument(
        "--version",
        type=int,
        required=True,
        help="the archive's data version (raise it when its runs change)",
    )
    b.add_argument("--out", type=Path, required=True, help="the archive file to write")
    s = sub.add_parser("show", help="check an archive file and print what it holds")
    s.add_argument("file", nargs="?", type=Path, default=None,
                   help="an archive file (default: the one shipped in the package)")  # fmt: skip
    args = p.parse_args(argv)
    if args.action == "build":
        if args.version < 1:
            raise UsageError("--version", f"must be >= 1, got {args.version}")
        for f in args.folders:
            if not f.is_dir():
                raise UsageError("FOLDER", f"{f} is not a folder")
        try:
            doc = build_archive(args.folders, args.version)
        except (ValueError, KeyError, OSError) as exc:
            raise UsageError("FOLDER", str(exc)) from None
        write_archive(doc, args.out)
        size = args.out.stat().st_size
        print(f"wrote {args.out} ({size / 1e3:.0f} kB): {describe_archive(doc)}")
        return 0
    try:
        doc = read_archive(args.file)
    except ValueError as exc:
        raise UsageError("FILE", str(exc)) from None
    print(f"{args.file or shipped_archive()}: {describe_archive(doc)}")
    for src in doc["sources"]:
        print(f"  {src['name']} ({src.get('kind')}, {src.get('task')}): {len(src['runs'])} runs, "
              f"methods {', '.join(dict.fromkeys(r['method'] for r in src['runs']))}")  # fmt: skip
    for task in dict.fromkeys(src.get("task") for src in doc["sources"]):
        pts = comparison_points(doc, task)
        if pts:
            cells = ", ".join(f"{b} ({len(s)} seeds)" for b, s in pts.items())
            print(f"  comparison points of {task}: {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
