"""Key presses as the keyboard detects them: the keyboard owns its press state, the tasks only read hits.

The keyboard's `PressRule` (layout JSON) says which bodies press, where a press lands and which key it
belongs to. A fingertip press is read from the fingertip alone, as a VR keyboard reads a tracked finger:

- armed: a new press can register only after the fingertip centre has risen `LIFT_OFF_M` above the point
  where the fingertip sphere touches the key plane (a resting fingertip would chatter otherwise);
- crossing: the press lands where the fingertip sphere first reaches the plane; lowest: at the lowest
  point of the tap, registered when the fingertip stops going down;
- the key: the nearest key's outline (`zone` key), or its cell, the outline grown by half the gap to the
  neighbours (`zone` cell); a press outside every zone is a miss (key -1): it types nothing but still
  needs a lift-off.

The paper's rule (`bodies` arm) registers the deepest contact of any arm body with a drawn key; the arm
must touch nothing and the fingertip be clear of the keys before the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from vkbd.layout.schema import Layout
from vkbd.model import constants as C
from vkbd.model.compile import SceneIndex

LIFT_OFF_M = 0.005
HEIGHT_SLACK_M = 1e-9


@dataclass
class Press:
    key: int  # index into layout.keys; -1: it landed outside every key's zone (a miss)
    point: np.ndarray  # where it landed, keyboard frame (m)


@dataclass
class PressState:
    """One slot's press state: may a press register, and the lowest point of a tap in progress."""

    armed: bool = True
    low_height: float = np.inf
    low_point: np.ndarray | None = None

    def disarm(self) -> None:
        self.armed, self.low_height, self.low_point = False, np.inf, None


class Keypad:
    """Press detection on one keyboard geometry (its model and scene index)."""

    def __init__(self, layout: Layout, index: SceneIndex):
        self.layout, self.index, self.rule = layout, index, layout.press
        self.R = layout.rotation()
        self.origin = np.asarray(layout.pose.position_m, dtype=float)
        self.normal = self.R[:, 2].copy()
        plane = float(self.origin @ self.normal)
        self.touch_at = plane + C.FINGERTIP_RADIUS_M  # fingertip-centre height where the sphere meets the plane
        self.armed_above = self.touch_at + LIFT_OFF_M
        self.margin = layout.cell_margin() if self.rule.zone == "cell" else 0.0
        self.fingertip = self.rule.bodies == "fingertip"
        # the fast path's idle bands (heights above the plane): disarmed, and armed with no tap in progress
        self._disarmed_band = (-np.inf, C.FINGERTIP_RADIUS_M + LIFT_OFF_M - HEIGHT_SLACK_M)
        self._armed_band = (C.FINGERTIP_RADIUS_M + HEIGHT_SLACK_M, np.inf)

    def to_keyboard_xy(self, p: np.ndarray) -> np.ndarray:
        return ((p - self.origin) @ self.R)[:2]

    def fingertip_clear(self, d: mujoco.MjData) -> bool:
        """Is the fingertip at least LIFT_OFF_M above the keys, on the user's side?"""
        return float(d.site_xpos[self.index.fingertip_site] @ self.normal) > self.armed_above

    def _arm_keyboard_pairs(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(the geom pairs of d's contacts, which of them join an arm geom to a keyboard geom)."""
        geom = d.contact.geom[:d.ncon]
        arm, kbg = self.index.geom_is_arm[geom], self.index.geom_is_keyboard[geom]
        return geom, (arm[:, 0] & kbg[:, 1]) | (arm[:, 1] & kbg[:, 0])

    def touching(self, d: mujoco.MjData) -> bool:
        """Does any arm geom touch the keyboard (keys or surface)?"""
        return d.ncon > 0 and bool(self._arm_keyboard_pairs(d)[1].any())

    def ready(self, d: mujoco.MjData) -> bool:
        """Armed at a reset: clear of the keys, and touching nothing (a start in contact would swallow
        the phrase's first presses)."""
        return self.fingertip_clear(d) and not self.touching(d)

    def idle_band(self, s: PressState) -> tuple[float, float]:
        """Fingertip presses: the fingertip-centre heights above the key plane (lo, hi] at which nothing can
        change in a physics step, for press state `s` (the batch's fast path, read from the fingertip's
        keyboard-frame sensor; `step` gives the same answer, slower). Narrowed by `HEIGHT_SLACK_M` so that
        the sensor's and `step`'s roundings (1e-16 m apart) never disagree about a step."""
        if not s.armed:
            return self._disarmed_band
        if s.low_point is None:
            return self._armed_band
        return np.inf, -np.inf  # a lowest-point tap in progress: every step counts

    def step(self, s: PressState, d: mujoco.MjData) -> Press | None:
        """After one physics step: the press that registered, if any (updates `s`)."""
        if self.fingertip:
            return self._fingertip_step(s, d)
        return self._arm_step(s, d)

    # -- fingertip presses
    def _fingertip_step(self, s: PressState, d: mujoco.MjData) -> Press | None:
        tip = d.site_xpos[self.index.fingertip_site]
        h = float(tip @ self.normal)
        if not s.armed:
            if h > self.armed_above:
                s.armed = True
            return None
        if self.rule.point == "crossing":
            if h > self.touch_at:
                return None
            s.disarm()
            return self._land(tip)
        if h < s.low_height and h <= self.touch_at:  # still going down
            s.low_height, s.low_point = h, tip.copy()
            return None
        if s.low_point is None:
            return None
        point = s.low_point
        s.disarm()
        return self._land(point)

    def _land(self, p: np.ndarray) -> Press | None:
        xy = self.to_keyboard_xy(p)
        key, dist = self.layout.nearest_key(xy)
        return Press(int(key) if float(dist) <= self.margin + 1e-12 else -1, xy)

    # -- the paper's rule: any arm body on a drawn key
    def _arm_step(self, s: PressState, d: mujoco.MjData) -> Press | None:
        if not s.armed:
            if d.ncon == 0:
                s.armed = self.fingertip_clear(d)
            return None
        if d.ncon == 0:
            return None
        key, point = self._deepest_key_contact(d)
        if key < 0:
            return None  # touching only the surface slab
        s.disarm()
        return Press(key, self.to_keyboard_xy(point))

    def _deepest_key_contact(self, d: mujoco.MjData) -> tuple[int, np.ndarray | None]:
        geom, pair = self._arm_keyboard_pairs(d)
        keys = np.maximum(self.index.geom_key[geom[:, 0]], self.index.geom_key[geom[:, 1]])
        on_key = pair & (keys >= 0)
        if not on_key.any():
            return -1, None
        j = int(np.argmin(np.where(on_key, d.contact.dist[:d.ncon], np.inf)))
        return int(keys[j]), d.contact.pos[j].copy()
