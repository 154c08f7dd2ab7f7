"""The rules every reader of traces and user data applies to the phrases it read, in one place.

A phrase breaks a rule when its times go below zero, its times go back (out of order), its duration is
zero or negative, or its stimulus has characters the layout lacks. User data is real-world data: such
phrases are left out with one warning per rule that says how many phrases and file rows it cost and
names the first. Model traces are written by `vkbd simulate`, so a broken one is refused: one line
naming the first bad row, and how many phrases and rows are affected.

Readers describe each phrase with these columns (besides the per-phrase metrics):
`row` (its first file row, 0-based), `n_rows`, `t_min`/`t_min_row` (its earliest time and where),
`back_row`/`back_from`/`back_to` (the first time that goes back: row, previous and own time; -1 / NaN
when none). Files without times (per phrase) have NaN there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd

from vkbd import tables
from vkbd.errors import VkbdError

PHRASE_KEY = ["participant", "condition", "phrase_id", "repeat"]  # touches and intervals carry it too
DESCRIBING = ["row", "n_rows", "t_min", "t_min_row", "back_row", "back_from", "back_to"]


def describe_times(times: np.ndarray, rows: np.ndarray) -> dict:
    """The describing columns of one phrase from its times in the order they must rise (row numbers alike)."""
    back = np.flatnonzero(np.diff(times) < 0)
    lowest = int(np.argmin(times)) if len(times) else 0
    return dict(row=int(rows.min()), n_rows=len(rows), t_min=float(times[lowest]) if len(times) else np.nan,
                t_min_row=int(rows[lowest]) if len(rows) else -1,
                back_row=int(rows[back[0] + 1]) if back.size else -1,
                back_from=float(times[back[0]]) if back.size else np.nan,
                back_to=float(times[back[0] + 1]) if back.size else np.nan)


def describe_rows(n: int) -> dict:
    """The describing columns of a per-phrase file: one row per phrase, no times."""
    return dict(row=np.arange(n), n_rows=np.ones(n, dtype=int), t_min=np.nan, t_min_row=-1, back_row=-1,
                back_from=np.nan, back_to=np.nan)


@dataclass(frozen=True)
class Rule:
    what: str  # "times out of order": what the broken phrases have
    broken: Callable[[pd.DataFrame], np.ndarray]  # phrases -> bool mask
    where: Callable[[pd.Series, dict], tuple[int, str]]  # a broken phrase -> (its row, what is wrong there)


def _negative(p: pd.DataFrame) -> np.ndarray:
    return (p["t_min"].to_numpy(dtype=float) < 0)


def _out_of_order(p: pd.DataFrame) -> np.ndarray:
    return p["back_row"].to_numpy() >= 0


def _no_duration(p: pd.DataFrame) -> np.ndarray:
    d = p["duration_ms"].to_numpy(dtype=float)
    n = pd.to_numeric(p["n_touches"], errors="coerce").to_numpy(dtype=float) if "n_touches" in p else np.full(len(p), np.nan)
    return np.isfinite(d) & (d <= 0) & ~(n < 2)  # one touch has no duration to speak of: unusable, not broken


RULES = [
    Rule("negative times", _negative,
         lambda r, names: (int(r.t_min_row), f"{names['time']} {r.t_min:g} ms is negative")),
    Rule("times out of order", _out_of_order,
         lambda r, names: (int(r.back_row), f"{names['time']} goes back in time ({r.back_from:g} -> {r.back_to:g} ms)")),
    Rule("zero or negative durations", _no_duration,
         lambda r, names: (int(r.row), f"{names['duration']} is {r.duration_ms:g} ms")),
]


def _layout_rule(layout) -> Rule:
    chars = layout.chars

    def lacking(stimulus: str) -> list[str]:
        return sorted({c for c in str(stimulus).lower() if c not in chars})

    return Rule(f"characters the layout '{layout.name}' lacks",
                lambda p: np.array([bool(lacking(s)) for s in p["stimulus"]], dtype=bool),
                lambda r, names: (int(r.row), f"stimulus {str(r.stimulus)[:40]!r} has "
                                              f"{', '.join(map(repr, lacking(r.stimulus)))}"))


def validate(ds, layout=None, names: dict[str, str] | None = None) -> None:
    """Apply every rule (the layout's too, when given) to `ds.phrases`: refuse model traces that break
    one, leave broken user phrases out with a warning each. `names`: the user's words for the columns
    `time` and `duration` (mapped columns keep the file's name)."""
    names = {"time": "t_ms", "duration": "duration_ms", **(names or {})}
    rules = RULES + ([_layout_rule(layout)] if layout is not None else [])
    p = ds.phrases
    if not ds.participants_read:
        ds.participants_read = sorted(map(str, p["participant"].unique()))
    keep = np.ones(len(p), dtype=bool)
    found = []
    for rule in rules:
        bad = rule.broken(p) & keep
        if not bad.any():
            continue
        first = p[bad].iloc[0]
        row, problem = rule.where(first, names)
        phrase = (f"phrase {first['phrase_id']} of participant {first['participant']}"
                  + (f" (repeat {first['repeat']})" if int(first.get("repeat", 0) or 0) else ""))
        count = f"{int(bad.sum())} of {len(p)} phrases ({int(p['n_rows'][bad].sum())} rows) have {rule.what}"
        if ds.role == "model":
            raise VkbdError(f"{ds.path}: {tables.row_label(ds.path, row)}: {problem} in {phrase}; {count}")
        found.append(f"{count}; left out (first: {tables.row_label(ds.path, row)}: {problem} in {phrase})")
        keep &= ~bad
    if keep.all():
        return
    if not keep.any():
        raise VkbdError(f"{ds.path}: no valid phrases: " + "; ".join(found))
    ds.warnings += [f"{ds.path}: {f}" for f in found]
    ds.n_invalid_phrases += int((~keep).sum())
    ds.phrases = p[keep].reset_index(drop=True)
    kept = pd.MultiIndex.from_frame(ds.phrases[PHRASE_KEY])
    for name in ("touches", "intervals"):
        extra = getattr(ds, name)
        if extra is not None:
            setattr(ds, name, extra[pd.MultiIndex.from_frame(extra[PHRASE_KEY]).isin(kept)].reset_index(drop=True))
