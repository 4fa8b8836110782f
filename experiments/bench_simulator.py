"""Kernel vs scipy reference throughput (and the env layer): ``ilc-gym bench`` as a script.

python experiments/bench_simulator.py --help
"""

from ilc_gym.bench.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
