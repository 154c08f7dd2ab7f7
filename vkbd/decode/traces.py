"""Reading per-touch traces (docs/traces.md) for decoding, with errors that name file, column and row."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from vkbd.errors import VkbdError

GROUP = ["dataset", "participant", "condition", "phrase_id", "repeat"]
REQUIRED = ["dataset", "participant", "condition", "phrase_id", "stimulus", "touch_index", "x_m", "y_m"]


@dataclass
class PhraseTouches:
    group: tuple
    stimulus: str
    xy_m: np.ndarray  # (N, 2)


def read_table(path: str | Path) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise VkbdError(f"{path}: traces file not found")
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path, dtype={"stimulus": str, "dataset": str, "participant": str, "condition": str},
                           keep_default_na=False, na_values=[""])
    except (ValueError, OSError, pd.errors.ParserError) as exc:
        raise VkbdError(f"{path}: cannot read traces: {str(exc).splitlines()[0]}") from None


def load_phrases(path: str | Path) -> list[PhraseTouches]:
    """Touches grouped by (dataset, participant, condition, phrase_id, repeat), in touch order."""
    path = Path(path)
    df = read_table(path)
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise VkbdError(f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                        f"(see docs/traces.md)")
    if df.empty:
        raise VkbdError(f"{path}: no touches")
    df = df.copy()
    if "repeat" not in df.columns:
        df["repeat"] = 0
    df["repeat"] = df["repeat"].fillna(0)
    row0 = 2 if path.suffix != ".parquet" else 0  # CSV line of the first data row
    for col in ("dataset", "participant", "condition", "phrase_id", "stimulus"):
        bad = df[col].isna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise VkbdError(f"{path}: row {i + row0}: column {col} is empty")
    for col in ("phrase_id", "repeat"):
        try:
            df[col] = pd.to_numeric(df[col]).astype(int)
        except (ValueError, TypeError):
            raise VkbdError(f"{path}: column {col} must hold integers") from None
    no_touch = df["x_m"].isna() & df["y_m"].isna() & df["touch_index"].isna()
    if no_touch.any():
        i = int(np.flatnonzero(no_touch.to_numpy())[0])
        g = df.iloc[i]
        raise VkbdError(f"{path}: row {i + row0}: phrase {g['phrase_id']} (participant {g['participant']}, "
                        f"repeat {g['repeat']}) has no touches")
    for col in ("touch_index", "x_m", "y_m"):
        vals = pd.to_numeric(df[col], errors="coerce")
        bad = ~np.isfinite(vals.to_numpy(dtype=float))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise VkbdError(f"{path}: row {i + row0}: column {col} is not a finite number "
                            f"(got {df[col].iloc[i]!r})")
        df[col] = vals
    out: list[PhraseTouches] = []
    for key, g in df.groupby(GROUP, sort=True):
        stims = g["stimulus"].unique()
        if len(stims) != 1:
            raise VkbdError(f"{path}: phrase {key[3]} (participant {key[1]}, repeat {key[4]}) has "
                            f"{len(stims)} different stimuli")
        if g["touch_index"].duplicated().any():
            raise VkbdError(f"{path}: phrase {key[3]} (participant {key[1]}, repeat {key[4]}): duplicate touch_index")
        g = g.sort_values("touch_index")
        stim = str(stims[0])
        if not stim.strip():
            raise VkbdError(f"{path}: phrase {key[3]} (participant {key[1]}): empty stimulus")
        out.append(PhraseTouches(group=tuple(key), stimulus=stim, xy_m=g[["x_m", "y_m"]].to_numpy(float)))
    return out
