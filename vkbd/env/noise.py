"""Motor noise of eq. (1): a = clip(mu * a_hat + eps, -1, 1), mu ~ N(1, sd_signal), eps ~ N(0, sd_const).

A white-noise sd has no meaning without the interval it is drawn for, so the noise states it: each draw of
(mu, eps) is held for `interval_s` and then redrawn. The shipped policies were trained with a draw every
2 ms physics step (the default). The models the sds come from draw once per control step and hold it
over the step: sim-mpc (Klar et al. 2023: 0.103 / 0.185 on the excitation of the same 30 / 40 ms
second-order activation, its control step 40 ms) and User-in-the-Box (its 50 ms action); with our 20 ms
control step that is `interval_s=0.02`, which the typing curriculum did not yet train through
(docs/decisions.md). The paper's instant motors draw once per control step.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

# What a policy that recorded no interval was trained with: a draw every physics step (second-order
# motors), or once per control period (instant motors).
LEGACY_SECOND_ORDER_INTERVAL_S = 0.002
PHYSICS_STEP_INTERVAL_S = 0.002  # a draw every physics step: what the shipped policies trained with


class MotorNoise(BaseModel):
    """Defaults: the second-order motors' noise (what ships); `for_actuator` gives each motor model's."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    signal_sd: float = Field(0.103, ge=0, description="sd of the multiplicative (signal-dependent) factor mu around 1")
    constant_sd: float = Field(0.185, ge=0, description="sd of the additive (constant) term eps")
    interval_s: float = Field(PHYSICS_STEP_INTERVAL_S, gt=0, description="each draw is held this long, then redrawn")

    def perturb(self, a_hat: np.ndarray, rng: np.random.Generator, shape: tuple[int, ...] | None = None) -> np.ndarray:
        """Perturbed copies of `a_hat`, of `shape` (default its own; a_hat broadcasts to it), one draw each."""
        shape = np.shape(a_hat) if shape is None else shape
        return self.apply(a_hat, rng.standard_normal((2,) + tuple(shape)))

    def apply(self, a_hat: np.ndarray, z: np.ndarray) -> np.ndarray:
        """`a_hat` perturbed by the standard-normal pair z = (z_mu, z_eps) (leading axis 2)."""
        return np.clip((1.0 + self.signal_sd * z[0]) * a_hat + self.constant_sd * z[1], -1.0, 1.0)

    def hold_steps(self, physics_dt_s: float) -> int:
        """The interval in physics steps (at least one)."""
        return max(1, int(round(self.interval_s / physics_dt_s)))

    @classmethod
    def for_actuator(cls, actuator: str, control_dt_s: float = 0.02) -> "MotorNoise":
        """Instant motors: the values the paper-style policies were trained with, once per control step.
        Second-order activation: Fischer et al. (2021) after van Beers et al. (2004), 0.103 signal-dependent
        and 0.185 constant on the normalised excitation, a draw every physics step (docs/arm-model.md)."""
        if actuator == "instant":
            return cls(signal_sd=0.1, constant_sd=0.02, interval_s=control_dt_s)
        return cls()

    @classmethod
    def recorded(cls, fields: dict, actuator: str, control_dt_s: float) -> "MotorNoise":
        """The noise a policy's metadata records; without an interval, the one it was trained with."""
        fields = dict(fields)
        if "interval_s" not in fields:
            fields["interval_s"] = control_dt_s if actuator == "instant" else LEGACY_SECOND_ORDER_INTERVAL_S
        return cls(**fields)


class HeldNoise:
    """Per-slot noise draws held over `hold` physics steps, across control periods.

    `period(i, rng, K)` gives the standard-normal pairs of the K physics steps of slot i's next control
    period, shape (2, K, joints), drawing only what is due; a period cut short (`restart(i)`: a hit ended the
    episode) makes the next movement start with a fresh draw. With hold = 1 it draws (2, K, joints) at
    once, and with hold = K once per period, as the two legacy noise models did.
    """

    def __init__(self, n: int, joints: int, hold: int):
        self.hold = hold
        self.z = np.zeros((n, 2, joints))
        self.left = np.zeros(n, dtype=np.int64)  # physics steps the current draw still holds
        self._plans: dict[tuple[int, int], tuple[np.ndarray, int, int]] = {}

    def restart(self, i: int) -> None:
        """The next physics step draws afresh (a reset, or a hit that cut the control period short)."""
        self.left[i] = 0

    def _plan(self, left0: int, K: int) -> tuple[np.ndarray, int, int]:
        """(which draw each step uses: 0 the held one, j the j-th new one; new draws; steps left after)."""
        key = (left0, K)
        if key not in self._plans:
            k, hold = np.arange(K), self.hold
            which = np.where(k < left0, 0, 1 + (k - left0) // hold)
            n_new = int(which[-1])
            self._plans[key] = (which, n_new, left0 - K if n_new == 0 else hold - ((K - 1 - left0) % hold) - 1)
        return self._plans[key]

    def period(self, i: int, rng: np.random.Generator, K: int) -> np.ndarray:
        out = np.empty((2, K, self.z.shape[2]))
        self.period_into(out, i, rng, K)
        return out

    def period_into(self, out: np.ndarray, i: int, rng: np.random.Generator, K: int) -> None:
        """`period` written into `out` (2, K, joints)."""
        left0 = int(self.left[i])
        if left0 == 0 and K % self.hold == 0:  # whole draws from the period's start: each step's draw is new
            new = rng.standard_normal((2, K // self.hold, self.z.shape[2]))
            out.reshape(2, K // self.hold, self.hold, -1)[:] = new[:, :, None]
            self.z[i] = new[:, -1]
            return
        which, n_new, left = self._plan(left0, K)
        if n_new:
            draws = np.concatenate([self.z[i][:, None], rng.standard_normal((2, n_new, self.z.shape[2]))], axis=1)
        else:
            draws = self.z[i][:, None]
        self.z[i] = draws[:, n_new]
        self.left[i] = left
        out[:] = draws[:, which]
