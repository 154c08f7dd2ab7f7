"""The one 95 % interval every command prints for a per-phrase quantity (WPM, CER, IKI) and for the
difference of two keyboards on the same phrases: a percentile bootstrap over phrases.

Why this method (docs/decisions.md, "Intervals"): a percentile interval of resampled means lies
between the smallest and the largest phrase value, so it never leaves the quantity's range (no negative
WPM or IKI, no CER beyond what any phrase had), and it needs no normality that 2 to 50 skewed phrase
values do not have. Values are sorted before resampling, so the same phrases give the same interval
whatever order a command holds them in (`vkbd simulate` and `vkbd score` agree on the same traces).
With fewer than `MIN_RELIABLE` phrases no interval method is trustworthy; `unreliable_note` says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_RELIABLE = 10  # phrases below which a bootstrap interval is too narrow to trust
RESAMPLES = 2000
LEVEL = 0.95
SEED = 0
_CELLS = 2_000_000  # resampled values held in memory at once


@dataclass(frozen=True)
class Interval:
    """A mean over n phrases and its 95 % interval (all NaN with no finite value)."""

    mean: float
    low: float
    high: float
    n: int

    @property
    def reliable(self) -> bool:
        return self.n >= MIN_RELIABLE

    def text(self, digits: int) -> str:
        """'mean [low, high]' with `digits` decimals, or 'n/a'."""
        if not math.isfinite(self.mean):
            return "n/a"
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def _finite(values) -> np.ndarray:
    v = np.asarray(values, dtype=float).ravel()
    return v[np.isfinite(v)]


def _resampled_means(v: np.ndarray, n_resamples: int, seed: int) -> np.ndarray:
    """Means of `n_resamples` resamples (with replacement, same size) of v."""
    rng = np.random.default_rng(seed)
    means = np.empty(n_resamples)
    chunk = max(1, min(n_resamples, _CELLS // v.size))
    for start in range(0, n_resamples, chunk):
        stop = min(n_resamples, start + chunk)
        means[start:stop] = v[rng.integers(0, v.size, size=(stop - start, v.size))].mean(axis=1)
    return means


def _percentile_interval(v: np.ndarray, n_resamples: int, seed: int, level: float) -> Interval:
    if v.size == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    v = np.sort(v)  # order-free: the same phrases give the same draws
    mean = float(v.mean())
    if v.size == 1 or v[0] == v[-1]:
        return Interval(mean, mean, mean, int(v.size))
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(_resampled_means(v, n_resamples, seed), [tail, 1.0 - tail])
    # a mean of values in [min, max] is in [min, max]; clip the last float rounding too
    lo, hi = float(np.clip(lo, v[0], v[-1])), float(np.clip(hi, v[0], v[-1]))
    return Interval(mean, min(lo, mean), max(hi, mean), int(v.size))


def mean_interval(values, n_resamples: int = RESAMPLES, seed: int = SEED, level: float = LEVEL) -> Interval:
    """Mean of the finite per-phrase values and its percentile-bootstrap interval (phrases resampled)."""
    return _percentile_interval(_finite(values), n_resamples, seed, level)


def paired_difference(a, b, n_resamples: int = RESAMPLES, seed: int = SEED, level: float = LEVEL) -> Interval:
    """Mean of b − a over the phrases both have a finite value for (row i of a and b: the same phrase,
    typed with the same random numbers), and its interval: what a phrase does to both cancels."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError("paired_difference: a and b must hold the same phrases")
    both = np.isfinite(a) & np.isfinite(b)
    return _percentile_interval(b[both] - a[both], n_resamples, seed, level)


def unreliable_note(n: int) -> str | None:
    """The caveat printed beside intervals over fewer than MIN_RELIABLE phrases, or None."""
    if n >= MIN_RELIABLE:
        return None
    return (f"intervals over {n} phrase{'s' if n != 1 else ''} are unreliable (fewer than {MIN_RELIABLE}): "
            f"treat them as rough, and simulate more phrases for numbers to quote")
