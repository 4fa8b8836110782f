"""Smoke test of an installed ilc-gym wheel, run by .ci/run from a temp dir outside the checkout.

Fails (non-zero exit) unless ``ilc_gym`` and ``agents`` are imported from the installed
wheel, not from ``$ILC_GYM_CHECKOUT``; every registered ``ilc_gym`` env id makes, resets
and steps (single and batched); and the package data the code reads is in the wheel.
"""

import os
from importlib import metadata, resources
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents
import ilc_gym

checkout = Path(os.environ["ILC_GYM_CHECKOUT"]).resolve()
for mod in (ilc_gym, agents):
    where = Path(mod.__file__).resolve()
    assert checkout not in where.parents, f"{mod.__name__} imported from the checkout: {where}"
assert ilc_gym.__version__ == metadata.version("ilc-gym"), (
    ilc_gym.__version__, metadata.version("ilc-gym"),
)  # fmt: skip

# package data: the RL hyperparameters and the reproduction report template
for algo in ("ppo", "sac", "td3"):
    assert resources.files("agents").joinpath("hyperparams", f"{algo}.yml").is_file(), algo
from ilc_gym.reproduce.report import REPORT_TEMPLATE  # noqa: E402  (reads the template)

assert "{{TABLE}}" in REPORT_TEMPLATE

ids = sorted(k for k, s in gym.registry.items() if str(s.entry_point).startswith("ilc_gym"))
assert "TT3000ILC-v0" in ids, ids
for env_id in ids:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(reward), env_id
    assert "e_max" in info and "monotone" in info, env_id
    env.close()
    if gym.spec(env_id).vector_entry_point is not None:
        venv = gym.make_vec(env_id, num_envs=2)
        venv.reset(seed=0)
        obs, *_ = venv.step(venv.action_space.sample())
        assert obs.shape[0] == 2, env_id
        venv.close()
print(f"wheel smoke: ilc-gym {ilc_gym.__version__} from {Path(ilc_gym.__file__).parent}; "
      f"env ids {ids} make, reset and step")  # fmt: skip
