"""Mismatch randomization draws (ilc_gym.physics.mismatch)."""

import numpy as np
import pytest

from ilc_gym import TT3000_ESTIMATED
from ilc_gym.physics.mismatch import draw_model, heldout_models


def test_draws_stay_within_the_spread_and_are_seeded():
    a = [draw_model(TT3000_ESTIMATED, 0.2, np.random.default_rng(1)) for _ in range(2)]
    assert a[0] == a[1]  # same seed, same draw
    base = TT3000_ESTIMATED.as_array()
    for p in heldout_models(TT3000_ESTIMATED, 0.2, 50):
        ratio = p.as_array()[base != 0] / base[base != 0]
        assert np.all(np.abs(ratio - 1.0) <= 0.2 + 1e-12)
    assert draw_model(TT3000_ESTIMATED, 0.0, np.random.default_rng(0)) is TT3000_ESTIMATED


def test_heldout_set_is_fixed_and_distinct():
    one = heldout_models(TT3000_ESTIMATED, 0.1, 5)
    two = heldout_models(TT3000_ESTIMATED, 0.1, 5)
    assert one == two
    assert len({p.alpha for p in one}) == 5


@pytest.mark.parametrize("spread", [-0.1, 1.0, float("nan")])
def test_bad_spread_raises(spread):
    with pytest.raises(ValueError, match="mismatch_spread"):
        draw_model(TT3000_ESTIMATED, spread, np.random.default_rng(0))
