"""The paired bootstrap over phrases: the one statistical step of `vkbd compare`."""

from __future__ import annotations

import math

import numpy as np


def bootstrap_difference(num_a, num_b, den_a=None, den_b=None, *, paired: bool = True, n_resamples: int = 2000,
                         seed: int = 0, level: float = 0.95) -> tuple[float, float, float]:
    """B − A of Σnum / Σden over phrases (a mean when `den` is None: Σx / n), with a percentile interval.

    Row i of every array is phrase i (summed over its repeats). Paired: each resample draws one set of
    phrases for both keyboards, so what a phrase does to both cancels; unpaired: A's and B's phrases are
    drawn independently, as two separate runs would be summarised. The ratio form serves per-key error
    rates (errors / touches aimed at the key). Returns (difference, low, high); NaN where undefined.
    """
    arrays = [np.asarray(x, dtype=float) for x in (num_a, num_b)]
    n = len(arrays[0])
    dens = [np.ones(n) if d is None else np.asarray(d, dtype=float) for d in (den_a, den_b)]
    if n == 0 or len(arrays[1]) != n or any(len(d) != n for d in dens):
        return math.nan, math.nan, math.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        point = arrays[1].sum() / dens[1].sum() - arrays[0].sum() / dens[0].sum()
        rng = np.random.default_rng(seed)
        # each resample as a count per phrase: one matrix product sums a resample's phrases
        counts_a = rng.multinomial(n, np.full(n, 1.0 / n), size=n_resamples).astype(float)
        counts_b = counts_a if paired else rng.multinomial(n, np.full(n, 1.0 / n), size=n_resamples).astype(float)
        stats = counts_b @ arrays[1] / (counts_b @ dens[1]) - counts_a @ arrays[0] / (counts_a @ dens[0])
    stats = stats[np.isfinite(stats)]
    if not math.isfinite(point) or stats.size == 0:
        return float(point) if math.isfinite(point) else math.nan, math.nan, math.nan
    tail = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(stats, [tail, 100.0 - tail])
    return float(point), float(lo), float(hi)
