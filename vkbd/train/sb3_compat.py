"""The one place that touches a stable-baselines3 internal (tests/test_train.py checks each use).

SB3 keeps a model's gradient-update count only in the private `_n_updates`; an exact resume must carry
it over, or the logged `train/n_updates` and every schedule read from it would restart at zero.
"""

from __future__ import annotations

from stable_baselines3 import SAC


def update_count(model: SAC) -> int:
    """Gradient updates the model has taken (what SB3 logs as `train/n_updates`)."""
    return int(model._n_updates)


def set_update_count(model: SAC, n: int) -> None:
    model._n_updates = int(n)
