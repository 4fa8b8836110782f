"""RL tuners set torch's thread count only while they tune, and restore it."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

import torch

from agents.tuners.rl import DEFAULT_TORCH_THREADS, RLTuner, torch_threads


def test_torch_threads_is_scoped_and_none_leaves_torch_alone():
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before


def test_every_agent_trains_on_one_thread_whatever_the_machine():
    # PPO's bits change with the thread count, SAC's and TD3's do not (see agents/tuners/rl.py)
    assert DEFAULT_TORCH_THREADS == {"ppo": 1, "sac": 1, "td3": 1}
    assert RLTuner("sac").torch_threads == 1 and RLTuner("ppo").torch_threads == 1
    assert RLTuner("ppo", torch_threads=None).torch_threads is None
    with pytest.raises(ValueError, match="torch_threads"):
        RLTuner("td3", torch_threads=0)
