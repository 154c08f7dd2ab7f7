"""The rich summary table printed at the end of `vkbd simulate`."""

from __future__ import annotations

import numpy as np
from rich.table import Table

from vkbd.metrics import mean_ci95


def summary_table(table, touches, title: str) -> Table:
    t = Table(title=title)
    for col in ("phrases", "touches", "WPM (95% CI)", "CER % (95% CI)", "IKI ms (95% CI)"):
        t.add_column(col, justify="right")

    def fmt(values, scale=1.0, digits=1):
        m, lo, hi = mean_ci95(np.asarray(values, dtype=float) * scale)
        return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"

    t.add_row(str(len(table)), str(len(touches)), fmt(table["wpm"]), fmt(table["cer"], 100.0, 2), fmt(table["iki_ms"], 1.0, 0))
    return t
