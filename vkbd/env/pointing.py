"""The pointing lab: reciprocal tapping between two round targets on the keyboard plane (ISO 9241-9 style).

The same arm, motors, noise and press rule as typing (a press counts on the drawn target only, and a
press outside both is a miss that ends the tap as an error: `TaskConfig.count_misses`), on keyboards of
two targets of width W at distance D in one of four directions, so that a question about the motor model or the press rule is a short
training run (`vkbd train --lab`) and a Fitts' law fit (`benchmarks/fitts.py`), not a typing
retrain. W and D lie inside the typing keyboards' range (keys 15-35 mm; key-to-key distances 25-250 mm).
"""

from __future__ import annotations

import math

import numpy as np

from vkbd.env.core import Job
from vkbd.env.curriculum import Curriculum, CurriculumConfig, stage1_curriculum
from vkbd.layout.schema import Layout

WIDTHS_M = (0.015, 0.025, 0.035)
DISTANCES_M = (0.05, 0.10, 0.15, 0.20)
DIRECTIONS_DEG = (0.0, 45.0, 90.0, 135.0)
REFERENCE = (0.025, 0.10)  # the W and D the curriculum's tolerances are relative to
TAPS = (20, 40)


def two_targets(base: Layout, width_m: float, distance_m: float, direction_deg: float = 0.0) -> Layout:
    """Targets 'a' and 'b' of diameter `width_m`, `distance_m` apart through the keyboard origin, on the
    base layout's plane and with its press rule, a press counting only on a drawn target (zone 'key', as a
    pointing experiment scores it); and a space bar out of the way (every layout has one)."""
    u = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))])
    a, b = -u * distance_m / 2, u * distance_m / 2
    keys = [dict(label="a", x=float(a[0]), y=float(a[1]), shape="circle", size_m=width_m),
            dict(label="b", x=float(b[0]), y=float(b[1]), shape="circle", size_m=width_m),
            dict(label="space", x=0.0, y=-0.16, shape="rectangle", size_m=(0.06, 0.018))]
    return Layout(name=f"fitts-w{width_m * 1000:.0f}-d{distance_m * 1000:.0f}-a{direction_deg:.0f}",
                  pose=base.pose, keys=keys, surface_margin_m=base.surface_margin_m,
                  press=base.press if base.press.bodies == "arm" else base.press.model_copy(update={"zone": "key"}))


def lab_keyboards(base: Layout) -> tuple[Layout, list[tuple[Layout, float, float]]]:
    """(the reference keyboard, every (keyboard, size scale, pitch scale) of the lab)."""
    w0, d0 = REFERENCE
    variants = [(two_targets(base, w, d, angle), w / w0, d / d0)
                for w in WIDTHS_M for d in DISTANCES_M for angle in DIRECTIONS_DEG]
    return two_targets(base, w0, d0), variants


def lab_curriculum(reference: Layout, stage: int) -> Curriculum:
    """Stage 1 as in typing (down to the target's radius); stage 2 from 100 mm to 0, a press within the
    tolerance of the target's centre counting as correct, whether on a target or a miss beside it, so that
    the agent first learns to press at all and then to land on the target."""
    radius = reference.key("a").radius_m
    if stage == 1:
        return Curriculum(stage1_curriculum(radius))
    return Curriculum(CurriculumConfig(initial_m=0.100, floor_m=0.0, snap_to_zero_below_m=radius))


class Alternating:
    """Reciprocal taps a, b, a, ... (or b, a, ...), 20-40 of them per sequence."""

    def __init__(self, length=TAPS):
        self.length = length

    def sample(self, rng: np.random.Generator, slot: int = 0) -> Job:
        n = int(rng.integers(self.length[0], self.length[1] + 1))
        first = int(rng.integers(2))
        return Job((np.arange(n) + first) % 2)
