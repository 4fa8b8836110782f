"""Test-session set-up: compile the numba kernels once, side by side, before the workers.

With ``pytest -n N`` every xdist worker would otherwise compile each kernel path it
meets (a fresh checkout has an empty numba cache), the same work N times over. The
controller instead runs ``python -m ilc_gym.sim.warmup PART`` for the four
independent parts at once, and the workers load the result from the cache. A plain
``pytest`` (no workers) compiles on demand as a user would.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time


def pytest_configure(config) -> None:
    if hasattr(config, "workerinput") or config.option.collectonly:
        return  # an xdist worker (the controller warmed the cache), or nothing runs
    if not getattr(config.option, "numprocesses", None):
        return
    from ilc_gym.sim.warmup import PARTS

    t0 = time.perf_counter()
    env = dict(os.environ, ILC_GYM_QUIET_COMPILE="1")
    procs = [
        subprocess.Popen([sys.executable, "-m", "ilc_gym.sim.warmup", part], env=env)
        for part in PARTS
    ]
    failed = [part for part, p in zip(PARTS, procs, strict=True) if p.wait() != 0]
    if failed:  # the tests that need them will compile (and fail) on their own
        print(f"kernel warm-up failed for {failed}", file=sys.stderr)
    config._ilc_warmup_s = time.perf_counter() - t0


def pytest_report_header(config) -> str | None:
    t = getattr(config, "_ilc_warmup_s", None)
    return None if t is None else f"numba kernels compiled or loaded in {t:.1f} s"
