"""Key centres the decoder needs, from a `Layout` or given directly (tests, synthetic keyboards)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkbd.errors import VkbdError

SPACE = "space"
DELIMITER_LABELS = (SPACE, ",", ".", "?", "!")


@dataclass
class KeyMap:
    """Labels and centres (metres). `boxes` holds half-extents of rectangular keys (the space bar).

    Touches are classified by containment in a rectangular key first (a wide space bar's centre is far
    from most of its surface), else by the nearest centre.
    """

    labels: list[str]
    centers_m: np.ndarray  # (K, 2)
    boxes: dict[str, tuple[float, float]] = field(default_factory=dict)
    name: str = "keyboard"

    def __post_init__(self) -> None:
        self.centers_m = np.asarray(self.centers_m, dtype=float).reshape(-1, 2)
        if len(self.labels) != len(self.centers_m):
            raise VkbdError(f"{self.name}: {len(self.labels)} labels but {len(self.centers_m)} key centres")
        self.index = {lab: i for i, lab in enumerate(self.labels)}
        self.letter_labels = [lab for lab in self.labels if lab not in DELIMITER_LABELS]
        if not self.letter_labels:
            raise VkbdError(f"{self.name}: layout has no letter keys")
        self.letter_index = {lab: i for i, lab in enumerate(self.letter_labels)}
        self.letter_centers_mm = np.array([self.centers_m[self.index[lab]] for lab in self.letter_labels]) * 1000.0

    def space_loglik(self, xy_mm: np.ndarray, vx: float, vy: float) -> np.ndarray:
        """ln density of each touch (N, 2 mm) under "meant as a space": uniform over the space bar,
        Gaussian (the letters' variances) in the distance outside it; -inf without a space key."""
        xy_mm = np.asarray(xy_mm, dtype=float).reshape(-1, 2)
        if SPACE not in self.index:
            return np.full(len(xy_mm), -np.inf)
        c = self.centers_m[self.index[SPACE]] * 1000.0
        hw, hh = (np.asarray(self.boxes[SPACE]) * 1000.0) if SPACE in self.boxes else (0.0, 0.0)
        dx = np.maximum(np.abs(xy_mm[:, 0] - c[0]) - hw, 0.0)
        dy = np.maximum(np.abs(xy_mm[:, 1] - c[1]) - hh, 0.0)
        # a box of zero size is a Gaussian key like the letters: its normaliser is theirs
        norm = np.log(max(2 * hw, np.sqrt(2 * np.pi * vx))) + np.log(max(2 * hh, np.sqrt(2 * np.pi * vy)))
        return -0.5 * (dx * dx / vx + dy * dy / vy) - norm

    @property
    def letters(self) -> set[str]:
        return set(self.letter_labels)

    def char_of(self, label: str) -> str:
        return " " if label == SPACE else label

    def classify(self, xy_m: np.ndarray) -> list[str]:
        """Label of the key each touch (N, 2) lands on."""
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        d2 = ((xy[:, None, :] - self.centers_m[None]) ** 2).sum(-1)
        idx = np.argmin(d2, axis=1)
        out = [self.labels[i] for i in idx]
        for lab, (hw, hh) in self.boxes.items():
            c = self.centers_m[self.index[lab]]
            inside = (np.abs(xy[:, 0] - c[0]) <= hw) & (np.abs(xy[:, 1] - c[1]) <= hh)
            for i in np.flatnonzero(inside):
                out[i] = lab
        return out

    @classmethod
    def from_layout(cls, layout) -> "KeyMap":
        labels, centers, boxes = [], [], {}
        for k in layout.keys:
            labels.append(k.label)
            centers.append((k.x, k.y))
            if isinstance(k.size_m, tuple):  # rectangles (the space bar) are [width, height]
                boxes[k.label] = (k.size_m[0] / 2.0, k.size_m[1] / 2.0)
        return cls(labels=labels, centers_m=np.array(centers), boxes=boxes, name=layout.name)


def load_keymap(path: str | Path | None = None) -> KeyMap:
    """Key map of a layout file (default: the shipped default layout)."""
    from vkbd.layout import load_layout
    from vkbd.paths import default_layout_path

    return KeyMap.from_layout(load_layout(Path(path) if path is not None else default_layout_path()))
