"""Reproduce the paper's Figs. 4-7 and numbers; write experiments/results/paper_reproduction.md.

Same as ``ilc-gym reproduce``; see ``--help``. Run from the repository root:

    python experiments/reproduce_paper.py            # figures, summary.json, report
    python experiments/reproduce_paper.py --check    # recompute and compare
"""

from ilc_gym.reproduce.paper import main

if __name__ == "__main__":
    raise SystemExit(main())
