"""Where the model sits in the population of users (paper Sect. 4.1, eq. 7): z-scores, percentiles, bootstrap.

Users are summarised across participants (each participant's mean first), so that a participant who
typed many phrases does not count more than one who typed few. The model is summarised over its
phrases, as the paper reports it (mean over 500 sampled stimuli).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from vkbd.intervals import LEVEL, RESAMPLES, SEED, mean_interval

# metric key -> (column in the per-phrase table, scale to display units, label)
METRICS: dict[str, tuple[str, float, str]] = {
    "iki_ms": ("iki_ms", 1.0, "IKI [ms]"),
    "cer_pct": ("cer", 100.0, "CER [%]"),
    "wpm": ("wpm", 1.0, "WPM"),
}


@dataclass
class BootstrapConfig:
    """How the model mean's 95 % interval is resampled (vkbd.intervals: phrases with replacement)."""

    n_resamples: int = RESAMPLES
    seed: int = SEED
    level: float = LEVEL


@dataclass
class MetricScore:
    """One row of the paper's Table 3/4, plus where the model falls among participants."""

    condition: str
    metric: str
    label: str
    users_source: str  # "users" (per-participant data) or a reference name
    users_mean: float
    users_std: float
    users_std_derived: bool  # True for published references: std derived from the paper's z-scores
    n_participants: int
    model_mean: float
    model_ci_low: float
    model_ci_high: float
    n_model_phrases: int
    z: float
    percentile: float  # % of participants whose mean is below the model's (ties count half)
    percentile_method: str  # "empirical" or "normal approximation (derived)"
    more_typical_than_pct: float  # % of participants further from the users' mean than the model
    note: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def normal_cdf(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def z_score(x: float, mean: float, std: float) -> float:
    """Eq. (7): z = (x − E(x)) / std(x); NaN when the spread is unknown or zero."""
    if not (math.isfinite(x) and math.isfinite(mean) and math.isfinite(std)) or std <= 0:
        return math.nan
    return (x - mean) / std


def participant_means(phrases: pd.DataFrame, column: str, scale: float = 1.0) -> pd.Series:
    """Each participant's mean of one per-phrase metric (participants without a finite value dropped)."""
    v = phrases[["participant", column]].copy()
    v[column] = pd.to_numeric(v[column], errors="coerce") * scale
    v = v[np.isfinite(v[column].to_numpy(dtype=float))]
    return v.groupby("participant", sort=True)[column].mean()


def empirical_percentile(values: np.ndarray, x: float) -> float:
    """Mid-rank percentile of x among `values`: 100 · (#below + ½ #equal) / n (ties within 1e-9 relative)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0 or not math.isfinite(x):
        return math.nan
    equal_mask = np.isclose(values, x, rtol=1e-9, atol=1e-12)  # ties up to floating-point noise
    below = float(np.sum((values < x) & ~equal_mask))
    equal = float(np.sum(equal_mask))
    return 100.0 * (below + 0.5 * equal) / values.size


def more_typical_than(values: np.ndarray, x: float) -> float:
    """% of participants whose mean is further from the users' mean than x is (paper: "more average than")."""
    values = np.asarray(values, dtype=float)
    if values.size == 0 or not math.isfinite(x):
        return math.nan
    mu = float(values.mean())
    return 100.0 * float(np.mean(np.abs(values - mu) > abs(x - mu)))


def model_summary(model_phrases: pd.DataFrame, metric: str, cfg: BootstrapConfig) -> tuple[float, float, float, int]:
    col, scale, _ = METRICS[metric]
    v = pd.to_numeric(model_phrases[col], errors="coerce").to_numpy(dtype=float) * scale
    iv = mean_interval(v, n_resamples=cfg.n_resamples, seed=cfg.seed, level=cfg.level)
    return iv.mean, iv.low, iv.high, iv.n


def score_against_users(condition: str, model_phrases: pd.DataFrame, user_phrases: pd.DataFrame,
                        cfg: BootstrapConfig) -> list[MetricScore]:
    """Table rows for one condition against per-participant user data."""
    rows = []
    for metric, (col, scale, label) in METRICS.items():
        pm = participant_means(user_phrases, col, scale).to_numpy(dtype=float)
        n = int(pm.size)
        mean = float(pm.mean()) if n else math.nan
        std = float(pm.std(ddof=1)) if n >= 2 else math.nan  # sample std across participants
        m, lo, hi, n_model = model_summary(model_phrases, metric, cfg)
        note = []
        if n == 0:
            note.append(f"users have no {label} values")
        elif n < 2:
            note.append("one participant: no standard deviation, no z-score")
        if n_model == 0:
            note.append(f"model has no {label} values")
        rows.append(MetricScore(
            condition=condition, metric=metric, label=label, users_source="users",
            users_mean=mean, users_std=std, users_std_derived=False, n_participants=n,
            model_mean=m, model_ci_low=lo, model_ci_high=hi, n_model_phrases=n_model,
            z=z_score(m, mean, std), percentile=empirical_percentile(pm, m), percentile_method="empirical",
            more_typical_than_pct=more_typical_than(pm, m) if n >= 2 else math.nan, note="; ".join(note)))
    return rows


def score_against_reference(condition: str, model_phrases: pd.DataFrame, reference, cfg: BootstrapConfig
                            ) -> list[MetricScore]:
    """Table rows against a published reference: means as published, stds derived (marked)."""
    rows = []
    for metric, (_, _, label) in METRICS.items():
        ref = reference.metrics[metric]
        m, lo, hi, n_model = model_summary(model_phrases, metric, cfg)
        z = z_score(m, ref.mean, ref.std)
        pct = 100.0 * normal_cdf(z) if math.isfinite(z) else math.nan
        typical = 100.0 * 2.0 * (1.0 - normal_cdf(abs(z))) if math.isfinite(z) else math.nan
        rows.append(MetricScore(
            condition=condition, metric=metric, label=label, users_source=reference.name,
            users_mean=ref.mean, users_std=ref.std, users_std_derived=True,
            n_participants=reference.n_participants, model_mean=m, model_ci_low=lo, model_ci_high=hi,
            n_model_phrases=n_model, z=z, percentile=pct,
            percentile_method="normal approximation (derived)", more_typical_than_pct=typical,
            note=f"std derived: {ref.derivation}"))
    return rows
