"""``ilc-gym run``: one PD-P NILC learning run on an env's task; prints the e_l^max table."""

from __future__ import annotations

import json

import gymnasium as gym

from ilc_gym.cli.options import add_env_option
from ilc_gym.common.cli import Parser, UsageError, writable_file
from ilc_gym.common.folder import atomic_write_text, check_not_owned
from ilc_gym.common.gains import GAIN_NAMES, PAPER_GAINS
from ilc_gym.common.validate import ENV_RANGES, RUN_TRIALS_MAX
from ilc_gym.physics.model import FRICTION_MODELS
from ilc_gym.sim.simulator import OPERATOR_POINTS, ILCSimulator

__all__ = ["env_simulator", "main"]

#: the env kwargs (and the run's parameters) -> the options that set them
_OPTIONS = {"n_trials": "--trials", "n_samples": "--n-samples", "friction_eps": "--friction-eps",
            "friction": "--friction", "operator": "--operator", "gains": "--gains"}  # fmt: skip


def env_simulator(env_id: str, **env_kwargs: object) -> ILCSimulator:
    """The simulator of ``env_id``'s task (its registered kwargs under ``env_kwargs``),
    built by the env itself, so that it is the task the env runs."""
    env = gym.make(env_id, disable_env_checker=True, **env_kwargs)
    try:
        return env.unwrapped.core.sim
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the process exit code."""
    parser = Parser(
        prog="ilc-gym run",
        description="Simulate one learning run of the PD-P NILC on an env's task (paper eq. "
        "10 on TT3000ILC-v0; the sampled-data controller on TT3000DigitalILC-v0) and print "
        "e_l^max for every trial.",
    )
    add_env_option(parser)
    parser.add_argument(
        "--gains", type=float, nargs=4, default=list(PAPER_GAINS),
        metavar=GAIN_NAMES, help="Kp Kv Lp Lv (default: the paper's 1 8 2 8)",
    )  # fmt: skip
    parser.add_argument("--trials", type=int, default=40, help="number of trials (default 40)")
    for option, kw in (
        ("--friction", {"choices": FRICTION_MODELS, "help": "Coulomb model (default: the env's)"}),
        ("--friction-eps", {"type": float, "help": "[rad/s] width of the tanh model"}),
        ("--n-samples", {"type": int, "help": "grid points (continuous tasks only)"}),
        ("--operator", {"choices": OPERATOR_POINTS, "help": "where L = A_hat(q) is evaluated "
                        "(continuous tasks only)"}),
    ):  # fmt: skip
        parser.add_argument(option, default=None, **kw)  # None: the env's own setting
    parser.add_argument("--json", default=None, help="also write the result to this file")
    parser.add_argument("--overwrite", action="store_true",
                        help="allow --json in another command's results folder")  # fmt: skip
    ns = parser.parse_args(argv)
    # every check before the first file is written
    if not 1 <= ns.trials <= RUN_TRIALS_MAX:
        raise UsageError("--trials", f"must be in [1, {RUN_TRIALS_MAX}] (one learning run: the "
                         f"env's bound on an episode's trials), got {ns.trials}")  # fmt: skip
    g_max = ENV_RANGES["g_max"].high  # the largest gain any env's box holds
    for name, g in zip(GAIN_NAMES, ns.gains, strict=True):  # (NaN, < 0: the simulator's)
        if g > g_max:
            raise UsageError("--gains", f"{name} must be <= {g_max:g} (the largest g_max of an "
                             f"env), got {g:g}")  # fmt: skip
    if ns.json is not None:
        writable_file(ns.json, "--json")
        check_not_owned(ns.json, "--json", "run", overwrite=ns.overwrite, file=True)
    if ns.friction == "sign" and ns.friction_eps is not None:
        raise UsageError("--friction-eps", "only applies with --friction tanh (the sign law "
                         "has no width); drop one")  # fmt: skip
    given = {"friction": ns.friction, "friction_eps": ns.friction_eps,
             "n_samples": ns.n_samples, "operator": ns.operator}  # fmt: skip
    try:
        sim = env_simulator(ns.env, **{k: v for k, v in given.items() if v is not None})
        # from u_0 = 0, no noise; on the digital task the encoders sit at zero offset
        # (an env episode draws one within a count)
        res = sim.run(ns.gains, ns.trials)
    except ValueError as exc:
        msg = str(exc)
        name = msg.split(":")[0].split(" ")[0]
        raise UsageError(_OPTIONS.get(name, "--gains"), msg) from None
    gains = ", ".join(f"{n}={g:g}" for n, g in zip(GAIN_NAMES, ns.gains, strict=True))
    friction = f"friction={sim.plant.friction}"
    print(f"PD-P NILC on {ns.env}, {gains}, {friction}, n_samples={sim.n_samples}")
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
        payload = {"env": ns.env, "gains": ns.gains, "e_max": res.e_max.tolist(),
                   "diverged": res.diverged}  # fmt: skip
        atomic_write_text(ns.json, json.dumps(payload), option="--json")
    return 0
