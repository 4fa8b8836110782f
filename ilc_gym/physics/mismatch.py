"""Model-mismatch randomization: controller models drawn around the identified one.

Physics-free of Gymnasium; shared by the environments (draws at reset, from the env's
seeded RNG) and by the comparison harness (a fixed held-out set of draws), so that a
tuner can be tuned on one mismatch and evaluated on others.

Each draw multiplies every non-zero numeric parameter of the base set (alpha, beta,
chi, d1, d2, fc1, fc2, g1, g2) by an independent factor ``1 + spread * U(-1, 1)``,
and redraws until the inertia matrix is positive definite for all q2.
"""

from __future__ import annotations

import math

import numpy as np

from ilc_gym.physics.params import ArmParams

__all__ = ["HELDOUT_SEED", "draw_model", "heldout_models"]

#: Seed of the held-out mismatch set; training draws come from the env's own RNG, so
#: they never coincide with these except by chance of measure zero.
HELDOUT_SEED = 20_260_101


def _check_spread(spread: float) -> float:
    if not (isinstance(spread, (int, float)) and math.isfinite(spread) and 0 <= spread < 1):
        raise ValueError(f"mismatch_spread must be a number in [0, 1), got {spread!r}")
    return float(spread)


def draw_model(base: ArmParams, spread: float, rng: np.random.Generator) -> ArmParams:
    """One controller model: ``base`` with each parameter scaled by 1 + spread U(-1, 1)."""
    spread = _check_spread(spread)
    if spread == 0.0:
        return base
    for _ in range(100):
        factors = 1.0 + spread * rng.uniform(-1.0, 1.0, size=9)
        try:
            return base.scaled(factors, name=f"{base.name}_draw")
        except ValueError:  # A(q) not positive definite for this draw: draw again
            continue
    raise ValueError(f"mismatch_spread={spread} gives no valid model around {base.name}")


def heldout_models(
    base: ArmParams, spread: float, n: int, seed: int = HELDOUT_SEED
) -> list[ArmParams]:
    """A fixed, reproducible set of ``n`` draws for evaluation (never used in training)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    rng = np.random.default_rng(seed)
    return [draw_model(base, spread, rng) for _ in range(n)]
