"""`Dataset`: one input file of `vkbd score`, reduced to per-phrase metrics; every reader returns one."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd


@dataclass
class Dataset:
    """One input file, reduced to per-phrase metrics (+ the touches when the file has them)."""

    path: Path
    role: str  # "model" or "users"
    form: str  # "per-touch" or "per-phrase"
    n_rows: int
    sha256: str
    phrases: pd.DataFrame  # PHRASE_COLUMNS; cer a fraction
    touches: pd.DataFrame | None = None  # participant, condition, x_m, y_m, target, t_ms (per-touch only)
    intervals: pd.DataFrame | None = None  # participant, condition, iki_ms: every successive interval
    has_condition: bool = False
    mapped: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    skipped_participants: list[str] = field(default_factory=list)
    n_unusable_phrases: int = 0
    n_invalid_phrases: int = 0  # left out by vkbd.score.validate's rules
    participants_read: list[str] = field(default_factory=list)  # before any phrase was left out
    provenance: dict | None = None  # what a vkbd trace file records (vkbd.provenance); None for user data

    def conditions(self) -> list[str]:
        return sorted(self.phrases["condition"].unique().tolist())
