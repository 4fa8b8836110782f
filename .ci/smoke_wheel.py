"""Smoke test of an installed ilc-gym wheel, run by .ci/run from a temp dir outside the checkout.

Fails (non-zero exit) unless ``ilc_gym`` and ``agents`` are imported from the installed
wheel, not from ``$ILC_GYM_CHECKOUT``; every registered ``ilc_gym`` env id makes, resets
and steps (single and batched); the package data the code reads is in the wheel; and
an outside tuner package (examples/ilc_gym_random_tuner), installed beside it and run at
the shipped archive's budgets and seeds, is ranked by ``ilc-gym leaderboard`` among the
baselines, sequential ones included, naming the archive's version (about 20 s).
"""

import json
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

# the archive ships: an outside tuner package, installed, run at the archive's budgets and
# seeds (--like-archive, its smallest budget on the fast continuous task), is ranked by
# `ilc-gym leaderboard` among the baselines, sequential ones included, with the version
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402

from agents.study.archive import read_archive  # noqa: E402

assert resources.files("agents").joinpath("study", "data", "archive.json.gz").is_file()
shipped = read_archive()  # checked: format, sha256, every run
bin_dir = Path(sys.executable).parent
subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                str(checkout / "examples" / "ilc_gym_random_tuner")], check=True)  # fmt: skip
with tempfile.TemporaryDirectory() as tmp:
    mine, lb = Path(tmp) / "mine", Path(tmp) / "lb"
    subprocess.run([bin_dir / "ilc-gym", "ladder", "--like-archive", "--budgets", "200",
                    "--env", "TT3000ILC-v0", "--methods", "random-search", "--out", mine],
                   check=True, cwd=tmp, stdout=subprocess.DEVNULL)  # fmt: skip
    text = subprocess.run([bin_dir / "ilc-gym", "leaderboard", mine, "--out", lb], check=True,
                          cwd=tmp, capture_output=True, text=True).stdout  # fmt: skip
    table = text.split("## TT3000ILC-v0", 1)[1]
    assert f"archive version {shipped['version']}" in text, text[:2000]
    for row in ("| random-search | ", "| heuristic | ", "| cmaes-switch | "):
        assert row in table, (row, table[:3000])
    doc = json.loads((lb / "leaderboard.json").read_text())
    assert doc["archive"]["version"] == shipped["version"] and doc["archive"]["file"]
    assert doc["table"]["TT3000ILC-v0"]["random-search"]["200"]["n"] == 10
    check = subprocess.run([bin_dir / "ilc-gym", "leaderboard", "--check", mine], cwd=tmp,
                           capture_output=True, text=True)  # fmt: skip
    assert check.returncode == 0, check.stderr
print(
    f"wheel smoke: an outside tuner ranked against the shipped archive version "
    f"{shipped['version']} ({shipped['n_runs']} runs), sequential baselines included"
)
