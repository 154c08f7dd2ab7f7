"""Per-phrase stall counts and the rich summary table printed at the end of `vkbd simulate`."""

from __future__ import annotations

import numpy as np
import pandas as pd
from rich.table import Table

from vkbd.intervals import mean_interval


def add_timeouts(table: pd.DataFrame) -> pd.DataFrame:
    """`timeouts`: characters of the phrase that got no touch within the time limit (each costs the
    whole limit, so a stalled hand shows as one phrase with a huge IKI, not as slow typing)."""
    out = table.copy()
    out["timeouts"] = (out["stimulus"].str.len() - out["n_touches"]).clip(lower=0).astype(int)
    return out


def n_stalled(table: pd.DataFrame) -> int:
    return int((table["timeouts"] > 0).sum()) if "timeouts" in table.columns else 0


def stall_warning(table: pd.DataFrame, where) -> str | None:
    """The warning printed when any phrase stalled, or None."""
    stalled = n_stalled(table)
    if not stalled:
        return None
    return (f"{stalled} of {len(table)} phrases stalled ({int(table['timeouts'].sum())} characters timed out "
            f"without a touch); their IKI is the time limit, not typing: see the timeouts column of {where}")


def summary_table(table, touches, title: str) -> Table:
    """Mean [95 % CI] and median side by side: a few stalled phrases move the mean, not the median.
    The interval is vkbd.intervals' (as `vkbd score` prints it for the same traces)."""
    t = Table(title=title, caption=f"{len(table)} phrases, {len(touches)} touches, {n_stalled(table)} stalled")
    for col in ("metric", "mean [95% CI]", "median"):
        t.add_column(col, justify="right")
    for name, col, scale, digits in (("WPM", "wpm", 1.0, 1), ("CER %", "cer", 100.0, 2), ("IKI ms", "iki_ms", 1.0, 0)):
        v = np.asarray(table[col], dtype=float) * scale
        med = float(np.nanmedian(v)) if np.isfinite(v).any() else float("nan")
        t.add_row(name, mean_interval(v).text(digits), f"{med:.{digits}f}")
    return t
