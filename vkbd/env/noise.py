"""Motor noise of eq. (1): a = clip(mu * a_hat + eps, -1, 1), mu ~ N(1, sd_signal), eps ~ N(0, sd_const)."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class MotorNoise(BaseModel):
    """Defaults: see docs/environment.md (how they were chosen)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    signal_sd: float = Field(0.1, ge=0, description="sd of the multiplicative (signal-dependent) factor mu around 1")
    constant_sd: float = Field(0.02, ge=0, description="sd of the additive (constant) term eps")

    def perturb(self, a_hat: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        mu = 1.0 + self.signal_sd * rng.standard_normal(a_hat.shape)
        eps = self.constant_sd * rng.standard_normal(a_hat.shape)
        return np.clip(mu * a_hat + eps, -1.0, 1.0)
