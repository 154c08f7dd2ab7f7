"""Text-entry metrics as the paper defines them (Sect. 4.1). Pure functions, no I/O."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def levenshtein(a: str, b: str) -> int:
    """Edit distance (insertions, deletions, substitutions all cost 1)."""
    if len(a) < len(b):
        a, b = b, a
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def cer(stimulus: str, typed: str) -> float:
    """Character error rate: Levenshtein(stimulus, typed) / |stimulus| (spaces included), a fraction.

    Case-insensitive: the keyboards have no shift key, so case is nothing a typist (or the model) could
    get right or wrong. Undefined for an empty stimulus (ValueError); readers report such a phrase as NaN.
    """
    if not stimulus:
        raise ValueError("CER of an empty stimulus is undefined")
    return levenshtein(stimulus.lower(), typed.lower()) / len(stimulus)


def wpm(typed: str, duration_s: float) -> float:
    """Words per minute: (|T| - 1) / S * 60 / 5, S the seconds from first to last touch."""
    if len(typed) < 2 or duration_s <= 0:
        return math.nan
    return (len(typed) - 1) / duration_s * 60.0 / 5.0


def mean_iki_ms(times_ms: Sequence[float]) -> float:
    """Mean interval between successive touches (ms); NaN with fewer than two touches."""
    t = np.asarray(times_ms, dtype=float)
    if t.size < 2:
        return math.nan
    return float(np.mean(np.diff(t)))

