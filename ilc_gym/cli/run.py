"""``ilc-gym run``: one PD-P NILC learning run; prints the e_l^max table."""

from __future__ import annotations

import json

from ilc_gym.common.cli import Parser, UsageError, writable_file
from ilc_gym.common.gains import GAIN_NAMES, PAPER_GAINS
from ilc_gym.physics.model import FRICTION_MODELS
from ilc_gym.sim.run import run_ilc
from ilc_gym.sim.simulator import (
    DEFAULT_FRICTION,
    DEFAULT_FRICTION_EPS,
    DEFAULT_N_SAMPLES,
    OPERATOR_POINTS,
)

__all__ = ["main"]

#: run_ilc's parameter names -> the options that set them
_OPTIONS = {"n_trials": "--trials", "n_samples": "--n-samples", "friction_eps": "--friction-eps",
            "gains": "--gains"}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the process exit code."""
    parser = Parser(
        prog="ilc-gym run",
        description="Simulate one learning run of the TT3000 PD-P NILC (paper eq. 10) and "
        "print e_l^max for every trial.",
    )
    parser.add_argument(
        "--gains", type=float, nargs=4, default=list(PAPER_GAINS),
        metavar=GAIN_NAMES, help="Kp Kv Lp Lv (default: the paper's 1 8 2 8)",
    )  # fmt: skip
    parser.add_argument("--trials", type=int, default=40, help="number of trials (default 40)")
    parser.add_argument("--friction", choices=FRICTION_MODELS, default=DEFAULT_FRICTION)
    parser.add_argument("--friction-eps", type=float, default=DEFAULT_FRICTION_EPS)
    parser.add_argument("--n-samples", type=int, default=DEFAULT_N_SAMPLES)
    parser.add_argument("--operator", choices=OPERATOR_POINTS, default="previous")
    parser.add_argument("--json", default=None, help="also write the result to this file")
    ns = parser.parse_args(argv)
    if ns.json is not None:
        writable_file(ns.json, "--json")  # before the computation, so nothing is lost
    try:
        res = run_ilc(
            ns.gains, ns.trials, friction=ns.friction, friction_eps=ns.friction_eps,
            n_samples=ns.n_samples, operator=ns.operator,
        )  # fmt: skip
    except ValueError as exc:
        msg = str(exc)
        name = msg.split(":")[0].split(" ")[0]
        raise UsageError(_OPTIONS.get(name, "--gains"), msg) from None
    gains = ", ".join(f"{n}={g:g}" for n, g in zip(GAIN_NAMES, ns.gains, strict=True))
    print(f"PD-P NILC on TT3000, {gains}, friction={ns.friction}, n_samples={ns.n_samples}")
    print(f"{'l':>4}  {'e_l^max [rad]':>14}  {'joint 1':>11}  {'joint 2':>11}")
    for ell in range(res.n_trials):
        j1, j2 = res.e_max_joint[ell]
        print(f"{ell:>4}  {res.e_max[ell]:>14.6e}  {j1:>11.4e}  {j2:>11.4e}")
    if res.diverged:
        verdict = f"diverged at trial {res.diverged_at}"
    else:
        verdict = "monotone" if res.monotone else "not monotone"
    print(f"peak e^max = {res.peak:.6e} rad; {verdict}")
    if ns.json:
        with open(ns.json, "w") as fh:
            json.dump(
                {"gains": ns.gains, "e_max": res.e_max.tolist(), "diverged": res.diverged}, fh
            )
    return 0
