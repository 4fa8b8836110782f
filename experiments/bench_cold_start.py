"""Cold and warm start of ilc-gym: what a user waits for on the first call.

Each case runs in a fresh Python subprocess. *Cold*: ``NUMBA_CACHE_DIR`` points at a
new empty folder, the state of every fresh install and of CI, so every kernel the
case touches is compiled. *Warm*: the same case again on the cache the cold run left.

Cases (each is a user's first call):

- ``import``: ``import ilc_gym`` (no kernel may compile here);
- ``run_ilc``: ``run_ilc(PAPER_GAINS, 2)``, the paper's task through the simulator;
- ``TT3000ILC-v0 step``: ``gym.make``, ``reset``, one ``step``;
- ``TT3000DigitalILC-v0 step``: the same on the benchmark;
- ``... vector step``: ``gym.make_vec(id, 4)``, ``reset``, one batched ``step``;
- ``TT3000DigitalILC-v0 simd step`` and ``... simd vector step (16 envs)``: the same
  with the opt-in SIMD kernel (``kernel="simd"``; 16 sub-envs: its parallel blocks
  compile too); the default cases never compile it;
- ``all``: every call above in one process (every kernel the package has).

For each case: the wall time of the subprocess, its CPU time (user + system: what the
compile costs, whatever else the machine runs), the time from before ``import ilc_gym``
to the end of the first call (``import + first``), and the peak resident memory of the
subprocess (``ru_maxrss``), which includes the interpreter, numpy and gymnasium.

    python experiments/bench_cold_start.py --json experiments/results/bench_cold_start.json

Repeats (``--repeats``) rerun every case on a new empty cache and report medians.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import numpy as np
import ilc_gym
t_import = time.perf_counter() - t0
import gymnasium as gym
case = sys.argv[1]
def run_ilc():
    ilc_gym.run_ilc(ilc_gym.PAPER_GAINS, 2)
def step(env_id, **kw):
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
def vstep(env_id, n=4, **kw):
    env = gym.make_vec(env_id, num_envs=n, **kw)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
CASES = {
    "import": lambda: None,
    "run_ilc": run_ilc,
    "TT3000ILC-v0 step": lambda: step("TT3000ILC-v0"),
    "TT3000DigitalILC-v0 step": lambda: step("TT3000DigitalILC-v0"),
    "TT3000ILC-v0 vector step": lambda: vstep("TT3000ILC-v0"),
    "TT3000DigitalILC-v0 vector step": lambda: vstep("TT3000DigitalILC-v0"),
    "TT3000DigitalILC-v0 simd step": lambda: step("TT3000DigitalILC-v0", kernel="simd"),
    "TT3000DigitalILC-v0 simd vector step (16 envs)":
        lambda: vstep("TT3000DigitalILC-v0", 16, kernel="simd"),
}
if case == "all":
    for f in CASES.values():
        f()
else:
    CASES[case]()
t_first = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"import_s": t_import, "import_first_s": t_first,
                  "cpu_s": ru.ru_utime + ru.ru_stime, "peak_rss_mb": ru.ru_maxrss / 1024.0}))
"""

CASES = (
    "import",
    "run_ilc",
    "TT3000ILC-v0 step",
    "TT3000DigitalILC-v0 step",
    "TT3000ILC-v0 vector step",
    "TT3000DigitalILC-v0 vector step",
    "TT3000DigitalILC-v0 simd step",
    "TT3000DigitalILC-v0 simd vector step (16 envs)",
    "all",
)

#: targets of a first use: (cold wall [s], warm import + first [s], cold peak RSS [MB])
TARGETS = {"cold_s": 20.0, "cold_all_s": 60.0, "warm_s": 2.0, "rss_mb": 1024.0}


def _run(case: str, cache: str, timeout: float) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, case],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"case {case!r} failed:\n{out.stderr}")
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    rec["wall_s"] = wall
    rec["stderr"] = out.stderr.strip()
    return rec


def measure(cases: tuple[str, ...], repeats: int, timeout: float) -> dict[str, dict]:
    """Cold then warm, per case, ``repeats`` times on new empty caches; medians."""
    rows: dict[str, dict] = {}
    for case in cases:
        cold, warm = [], []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
                cold.append(_run(case, cache, timeout))
                warm.append(_run(case, cache, timeout))
        rows[case] = {
            "cold_wall_s": statistics.median(r["wall_s"] for r in cold),
            "cold_import_first_s": statistics.median(r["import_first_s"] for r in cold),
            "cold_cpu_s": statistics.median(r["cpu_s"] for r in cold),
            "cold_peak_rss_mb": statistics.median(r["peak_rss_mb"] for r in cold),
            "warm_wall_s": statistics.median(r["wall_s"] for r in warm),
            "warm_import_first_s": statistics.median(r["import_first_s"] for r in warm),
            "import_s": statistics.median(r["import_s"] for r in warm),
            "cold_stderr": cold[0]["stderr"],
            "warm_stderr": warm[0]["stderr"],
        }
        r = rows[case]
        print(
            f"{case:<34} cold {r['cold_wall_s']:7.1f} s (cpu {r['cold_cpu_s']:6.1f} s)"
            f"  peak {r['cold_peak_rss_mb']:6.0f} MB"
            f"   warm {r['warm_import_first_s']:5.2f} s",
            file=sys.stderr,
            flush=True,
        )
    return rows


def table(rows: dict[str, dict]) -> str:
    """The cold-start table in Markdown, with each target met or not."""
    lines = [
        "| first use | cold: wall [s] | cold: CPU [s] | cold: peak memory [MB] "
        "| warm: import + first [s] |",
        "|---|---:|---:|---:|---:|",
    ]
    for case, r in rows.items():
        lines.append(
            f"| {case} | {r['cold_wall_s']:.1f} | {r['cold_cpu_s']:.1f} "
            f"| {r['cold_peak_rss_mb']:.0f} | {r['warm_import_first_s']:.2f} |"
        )
    return "\n".join(lines)


def _md(doc: dict) -> str:
    """The table with the command and machine that made it."""
    m = doc["machine"]
    return (
        f"{table(doc['rows'])}\n\n"
        f"Made by `{doc['command']}` ({doc['repeats']} run(s) per case, medians; "
        f"{m['cpus']} CPUs, Python {m['python']}, numba {m['numba']}).\n"
    )


def main(argv: list[str] | None = None) -> int:
    """Command line of the cold-start measurement."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES, metavar="CASE")
    p.add_argument("--repeats", type=int, default=1, help="runs per case (medians)")
    p.add_argument("--timeout", type=float, default=1800.0, help="per subprocess [s]")
    p.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats: must be >= 1")
    t0 = time.time()
    rows = measure(tuple(args.cases), args.repeats, args.timeout)
    print(table(rows))
    if args.json is not None:
        import numba

        doc = {
            "command": " ".join(["python experiments/bench_cold_start.py", *sys.argv[1:]]),
            "targets": TARGETS,
            "repeats": args.repeats,
            "machine": {
                "cpus": os.cpu_count(),
                "python": platform.python_version(),
                "numba": numba.__version__,
            },
            "wall_time_s": time.time() - t0,
            "rows": rows,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        md = args.json.with_suffix(".md")  # the table, for the docs' performance page
        for path, text in ((args.json, json.dumps(doc, indent=2) + "\n"), (md, _md(doc))):
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(text)
            tmp.replace(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
