"""The registered env ids: importing this module (``import ilc_gym`` does) registers them.

Entry points are strings, so registering imports no env class: ``gym.make`` imports
the class when it first makes the env.
"""

from __future__ import annotations

import gymnasium as _gym

from ilc_gym.envs.core import DEFAULT_BUDGET
from ilc_gym.envs.digital_env import DIGITAL_ENV_DEFAULTS

__all__ = ["DIGITAL_ENV_ID", "ENV_ID", "ENV_IDS", "VERTICAL_ENV_ID", "ilc_env_ids"]

ENV_ID = "TT3000ILC-v0"
#: The vertical 2-link arm with gravity (textbook parameters, see ilc_gym.physics.params),
#: through the same env class: only the plant and model kwargs differ.
VERTICAL_ENV_ID = "Vertical2LinkILC-v0"
#: The sampled-data task (ilc_gym.sim.digital): the benchmark whose best gains are interior.
DIGITAL_ENV_ID = "TT3000DigitalILC-v0"
ENV_IDS = (ENV_ID, DIGITAL_ENV_ID, VERTICAL_ENV_ID)
_ENV_KWARGS = {
    ENV_ID: {"action_mode": "absolute", "budget": DEFAULT_BUDGET},
    DIGITAL_ENV_ID: {"action_mode": "absolute", "budget": DEFAULT_BUDGET, **DIGITAL_ENV_DEFAULTS},
    VERTICAL_ENV_ID: {
        "action_mode": "absolute",
        "budget": DEFAULT_BUDGET,
        "plant": "vertical2link_standard",
        "model": "vertical2link_estimated",
    },
}
for _id, _kwargs in _ENV_KWARGS.items():
    if _id not in _gym.registry:
        _gym.register(
            id=_id,
            entry_point=(
                "ilc_gym.envs.digital_env:TT3000DigitalILCEnv"
                if _id == DIGITAL_ENV_ID
                else "ilc_gym.envs.ilc_env:TT3000ILCEnv"
            ),
            vector_entry_point="ilc_gym.envs.vector_env:TT3000ILCVectorEnv",
            # no TimeLimit: the env truncates at its own ``budget`` kwarg, so that
            # gym.make(id, budget=80) runs 80 trials and a diverged last trial is
            # terminated=True, truncated=False, as in make_vec (see env "Episode End")
            max_episode_steps=None,
            kwargs=_kwargs,
        )


def ilc_env_ids() -> list[str]:
    """Every registered env id whose entry point is an ilc_gym env (these and any
    variant registered on their classes), sorted."""
    return sorted(k for k, s in _gym.registry.items() if str(s.entry_point).startswith("ilc_gym"))
