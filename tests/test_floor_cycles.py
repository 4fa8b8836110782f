"""The floor limit-cycle rule (agents.study.floor_cycles) on made-up and on real episodes."""

import json
from pathlib import Path

import numpy as np
import pytest

from agents.study.floor_cycles import cycle_period, wilson_interval
from agents.tuners.budget import make_vec, replay
from agents.tuners.protocol import EnvConfig, task_constants

RESULTS = Path(__file__).resolve().parents[1] / "experiments" / "results"
BEST_KNOWN = [3700.0, 107.0, 4000.0, 43.0]  # the sensitivity table's gains
F = 2.4e-5  # [rad] about one encoder count


def test_a_repeating_pattern_of_counts_is_a_cycle_and_noise_or_a_spike_is_not():
    rng = np.random.default_rng(0)
    head = np.geomspace(1e-2, 1e-4, 24)
    period3 = np.tile([5.2, 2.7, 1.1], 6)[:16] + rng.uniform(-0.2, 0.2, 16)  # within 0.5
    assert cycle_period(np.r_[head, period3 * F], F) == 3
    noise = rng.uniform(0.45, 1.2, 16)  # settled at the floor: swings < 1 count
    assert cycle_period(np.r_[head, noise * F], F) is None
    spike = noise.copy()
    spike[8] = 4.0  # one excursion of 3 counts that does not repeat
    assert cycle_period(np.r_[head, spike * F], F) is None
    # the repeat tolerance is half a count: a 0.6-count mismatch breaks the period
    broken = np.tile([5.0, 2.0, 1.0], 6)[:16]
    broken[10] += 0.6
    assert cycle_period(np.r_[head, broken * F], F) is None


def test_wilson_interval_matches_the_textbook_values():
    lo, hi = wilson_interval(6, 256)
    assert lo == pytest.approx(0.010785, abs=1e-6) and hi == pytest.approx(0.050181, abs=1e-6)
    assert wilson_interval(0, 8)[0] == 0.0


def test_on_the_digital_task_seed_11_cycles_and_the_other_first_16_seeds_do_not():
    # TT3000DigitalILC-v0 (default kwargs) at the best known gains, reset seeds 0-15:
    # seed 11 locks into a period-3 cycle of about 1 to 5 counts (half-count tolerance),
    # every other seed settles below the floor (experiments/results/floor_limit_cycles.md)
    cfg = EnvConfig.from_env_kwargs({"env_id": "TT3000DigitalILC-v0", "action_mode": "absolute"})
    space, _, bound = task_constants(cfg)
    env = cfg.make()
    e_floor = env.unwrapped.core.reward_cfg.e_floor
    env.close()
    seeds = list(range(16))
    venv = make_vec(cfg, len(seeds))
    try:
        ep = replay(venv, space, np.tile(BEST_KNOWN, (16, 1)), seeds, cfg.horizon, bound)
    finally:
        venv.close()
    periods = {s: cycle_period(e, e_floor) for s, e in zip(seeds, ep.e_max, strict=True)}
    assert periods[11] == 3
    assert all(p is None for s, p in periods.items() if s != 11), periods
    # the committed result says the same of these seeds
    row = json.loads((RESULTS / "floor_limit_cycles.json").read_text())["gains"]
    cyc = row["best known (sensitivity)"]["cycling_seeds"]
    assert {int(s) for s in cyc if int(s) < 16} == {11}
