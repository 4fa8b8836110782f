"""Compare every tuning policy on a task (thin wrapper of ``ilc-gym compare``; its --env).

python experiments/compare_tuners.py --quick --out runs/compare_quick
"""

from __future__ import annotations

import sys

from agents.study.compare import main

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
