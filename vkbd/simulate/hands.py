"""Which hand types which character (bimanual composite, Sect. 3.6).

Rule (docs/simulate.md): a key left of the keyboard's centre line (x < -1 mm) is the left hand's, right
of it (x > +1 mm) the right hand's. Keys on the centre line (|x| <= 1 mm) and the space bar go to the
hand that did not type the previous character (the right hand for a phrase's first character), as a
two-finger typist's free hand takes them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vkbd.layout.schema import SPACE, Layout

CENTRE_LINE_M = 0.001
LEFT, RIGHT = "left", "right"


def assign_hands(labels: list[str], layout: Layout, hands: int = 2) -> list[str]:
    if hands == 1:
        return [RIGHT] * len(labels)
    out: list[str] = []
    for label in labels:
        key = layout.key(label)
        if label == SPACE or abs(key.x) <= CENTRE_LINE_M:
            prev = out[-1] if out else LEFT  # first character: the right hand
            out.append(RIGHT if prev == LEFT else LEFT)
        else:
            out.append(LEFT if key.x < 0 else RIGHT)
    return out


@dataclass(frozen=True)
class HandJob:
    """What one hand types of a phrase: the characters' positions in the phrase and their key indices."""

    positions: list[int]
    keys: np.ndarray


@dataclass(frozen=True)
class PhrasePlan:
    labels: list[str]  # the key label of each character
    hands: list[str]  # the hand that types each character
    jobs: dict[str, HandJob]  # per hand that types anything: right first, then left


def plan_jobs(layout: Layout, phrase: str, hands: int = 2) -> PhrasePlan:
    """A phrase as one job per hand (the bimanual composite types each hand's characters in one go)."""
    labels = [layout.label_of(c) for c in phrase]
    hand_of = assign_hands(labels, layout, hands)
    index = {k.label: i for i, k in enumerate(layout.keys)}
    jobs = {}
    for hand in (RIGHT, LEFT):
        positions = [j for j, h in enumerate(hand_of) if h == hand]
        if positions:
            jobs[hand] = HandJob(positions, np.array([index[labels[j]] for j in positions]))
    return PhrasePlan(labels, hand_of, jobs)
