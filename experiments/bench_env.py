"""Benchmark the env layer of TT3000ILC-v0 against the raw kernel (one run, medians).

Usage: ``python experiments/bench_env.py [--n-samples N] [--repeats R] [--num-envs 2 8 32]
[--json FILE]``. The measuring function is :func:`ilc_gym.bench.env.bench_env`, which
``ilc-gym bench`` also calls. Target: env-layer overhead <= 15 % over the kernel.
"""

from __future__ import annotations

import argparse
import json
import os
import platform

from ilc_gym.bench.env import bench_env
from ilc_gym.sim.simulator import DEFAULT_N_SAMPLES


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print one line per number."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-samples", type=int, default=DEFAULT_N_SAMPLES, help="grid points")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats (median reported)")
    parser.add_argument("--budget", type=int, default=40, help="trials per timed episode")
    parser.add_argument(
        "--num-envs", type=int, nargs="+", default=[2, 8, 32], help="vector env sizes"
    )
    parser.add_argument("--json", default=None, help="also write the numbers to this file")
    ns = parser.parse_args(argv)
    res = bench_env(
        n_samples=ns.n_samples, repeats=ns.repeats, budget=ns.budget, num_envs=ns.num_envs
    )
    print(f"machine: {os.cpu_count()} cpus, python {platform.python_version()}")
    for key, val in res.items():
        print(f"  {key:<32} {val:12.4g}")
    if ns.json:
        with open(ns.json, "w") as fh:
            json.dump({"env": res, "cpus": os.cpu_count()}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
