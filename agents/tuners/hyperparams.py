"""Which hyperparameters a ``-tuned`` RL method ran with: the method's algorithm and the
SHA-256 of ``agents/hyperparams/tuned/<algo>.yml`` (what ``ilc-gym rl-search`` wrote).

Kept apart from :mod:`agents.tuners.rl` so that the job store and the studies can check
a stored result without importing stable-baselines3 and torch.
"""

from __future__ import annotations

import hashlib
from importlib import resources

__all__ = ["tuned_algo", "tuned_hyperparams_sha256"]


def tuned_hyperparams_sha256(algo: str) -> str:
    """SHA-256 of ``agents/hyperparams/tuned/<algo>.yml``: what a ``<algo>-tuned`` run used."""
    data = resources.files("agents").joinpath("hyperparams", "tuned", f"{algo}.yml").read_bytes()
    return hashlib.sha256(data).hexdigest()


def tuned_algo(method: str) -> str | None:
    """The algorithm of a ``<algo>-tuned[-inc]`` method id, else None."""
    base = method.removesuffix("-inc")
    return base.removesuffix("-tuned") if base.endswith("-tuned") else None
