"""Tolerance curricula of Sect. 3.5: shrink by 10 % at most every 20,000 steps when > 90 % succeed."""

from __future__ import annotations

from collections import deque

from pydantic import BaseModel, ConfigDict, Field


class CurriculumConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    initial_m: float = Field(gt=0)
    floor_m: float = Field(ge=0, description="smallest tolerance (stage 1: the key radius)")
    snap_to_zero_below_m: float = Field(0.0, ge=0, description=(
        "stage 2: once the tolerance would fall below this (the smallest key-centre distance, where a "
        "tolerance is already equivalent to 0), set it to 0"))
    factor: float = Field(0.9, gt=0, lt=1)
    interval_steps: int = Field(20_000, gt=0)
    success_threshold: float = Field(0.9, gt=0, le=1)
    window: int = Field(200, gt=0, description="recent episodes the success rate is computed over")
    min_episodes: int = Field(50, gt=0)


class Curriculum:
    """Holds the current tolerance; `record` episode outcomes, `update(step)` after env steps."""

    def __init__(self, config: CurriculumConfig, tolerance: float | None = None, last_change: int = 0):
        self.config = config
        self.tolerance = config.initial_m if tolerance is None else tolerance
        self.last_change = last_change
        self.outcomes: deque[bool] = deque(maxlen=config.window)

    @property
    def success_rate(self) -> float:
        return sum(self.outcomes) / len(self.outcomes) if self.outcomes else 0.0

    @property
    def at_floor(self) -> bool:
        return self.tolerance <= self.config.floor_m

    def record(self, success: bool) -> None:
        self.outcomes.append(bool(success))

    def update(self, step: int) -> bool:
        """Shrink if allowed at `step`; returns whether it shrank."""
        c = self.config
        if self.at_floor or step - self.last_change < c.interval_steps:
            return False
        if len(self.outcomes) < c.min_episodes or self.success_rate <= c.success_threshold:
            return False
        new = max(self.tolerance * c.factor, c.floor_m)
        if new < c.snap_to_zero_below_m:
            new = max(0.0, c.floor_m)
        self.tolerance = new
        self.last_change = step
        self.outcomes.clear()  # judge the new tolerance on its own episodes
        return True

    def state_dict(self) -> dict:
        return {"tolerance": self.tolerance, "last_change": self.last_change, "outcomes": list(self.outcomes)}

    def load_state_dict(self, state: dict) -> None:
        self.tolerance = float(state["tolerance"])
        self.last_change = int(state["last_change"])
        self.outcomes.clear()
        self.outcomes.extend(bool(x) for x in state.get("outcomes", []))


def stage1_curriculum(key_radius_m: float) -> CurriculumConfig:
    return CurriculumConfig(initial_m=0.300, floor_m=key_radius_m)


def stage2_curriculum(min_center_distance_m: float) -> CurriculumConfig:
    return CurriculumConfig(initial_m=0.100, floor_m=0.0, snap_to_zero_below_m=min_center_distance_m)
