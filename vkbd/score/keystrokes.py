"""Per-keystroke logs as large typing studies publish them (Dhakal et al., CHI 2018, "136M keystrokes").

Tab-separated, quoting off (typed text holds unbalanced quote characters), one row per key press:
participant, test section (phrase), the stimulus sentence, the final input, press and release times
in ms, the key label (letters, and rows such as BKSP and SHIFT) and the key code. Each test section
becomes one phrase: WPM = (|T| − 1) / S × 60 / 5 with T the final input and S the time from the first
to the last press, uncorrected CER of the final input, mean inter-key interval, share of backspaces.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from vkbd import tables
from vkbd.errors import VkbdError
from vkbd.metrics import cer, mean_iki_ms, wpm
from vkbd.score.dataset import Dataset
from vkbd.score.validate import describe_times

REQUIRED = ["participant", "phrase_id", "stimulus", "transcribed", "press_ms"]
OPTIONAL = ["release_ms", "key_label", "keycode", "condition", "dataset"]
# The published files' own column names, understood without --map.
DHAKAL = {"PARTICIPANT_ID": "participant", "TEST_SECTION_ID": "phrase_id", "SENTENCE": "stimulus",
          "USER_INPUT": "transcribed", "PRESS_TIME": "press_ms", "RELEASE_TIME": "release_ms",
          "LETTER": "key_label", "KEYCODE": "keycode"}
BACKSPACE_LABELS = {"BKSP", "BACKSPACE"}
BACKSPACE_KEYCODE = 8


def read_keystrokes(path: Path, mapping: dict[str, str], users_condition: str | None):
    """One keystroke log -> a per-phrase Dataset."""
    df = tables.read_table(path, "keystroke log", tab=True, quoting=False)
    cols = list(df.columns)
    for old in mapping:
        if old not in cols:
            raise VkbdError(f"--map ...={old}: {path} has no column {old!r}; found columns: {', '.join(cols)}")
    rename = {c: n for c, n in DHAKAL.items() if c in cols and c not in mapping and n not in mapping.values()}
    rename.update(mapping)
    df = df.rename(columns=rename)
    where = {new: f"{new} (column {old})" for old, new in rename.items()}
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise VkbdError(f"{path}: keystroke log needs columns {', '.join(REQUIRED)} (or the published "
                        f"{', '.join(DHAKAL)}); missing: {', '.join(missing)}; found columns: {', '.join(cols)} "
                        f"(rename with --map NEW=OLD)")
    if df.empty:
        raise VkbdError(f"{path}: keystroke log has a header but no rows")
    tables.require_filled(df, path, ["participant", "phrase_id"], where)
    press = tables.to_float(df, "press_ms", path, True, where.get("press_ms"))
    label = df["key_label"].astype(str) if "key_label" in df.columns else pd.Series([""] * len(df), index=df.index)
    code = (tables.to_float(df, "keycode", path, False, where.get("keycode"))
            if "keycode" in df.columns else np.full(len(df), np.nan))
    backspace = label.str.strip().str.upper().isin(BACKSPACE_LABELS).to_numpy() | (code == BACKSPACE_KEYCODE)
    has_condition = "condition" in df.columns
    work = pd.DataFrame({
        "dataset": df["dataset"].str.strip() if "dataset" in df.columns else "",
        "participant": df["participant"].str.strip(), "phrase_id": df["phrase_id"].str.strip(),
        "condition": df["condition"].str.strip() if has_condition else "",
        "stimulus": df["stimulus"], "transcribed": df["transcribed"], "press": press, "backspace": backspace,
        "row": np.arange(len(df))})
    rows = []
    for (dataset, participant, phrase), g in work.groupby(["dataset", "participant", "phrase_id"], sort=True):
        stim, final = g["stimulus"].iloc[0], g["transcribed"].iloc[0]
        for col, value in (("stimulus", stim), ("transcribed", final)):
            other = g[col].to_numpy() != value
            if other.any():
                i = int(g["row"].iloc[int(np.flatnonzero(other)[0])])
                raise VkbdError(f"{path}: {tables.row_label(path, i)}: test section {phrase} of participant "
                                f"{participant} has more than one {where.get(col, col)}")
        in_rows = g["press"].to_numpy(dtype=float)  # presses must rise in the order of the rows
        times = np.sort(in_rows)
        duration = float(times[-1] - times[0]) if len(times) > 1 else math.nan
        rows.append(dict(dataset=dataset, participant=participant, condition=g["condition"].iloc[0],
                         phrase_id=phrase, repeat=0, stimulus=stim, typed=final, duration_ms=duration,
                         wpm=wpm(final, duration / 1000.0) if np.isfinite(duration) else math.nan,
                         cer=cer(stim, final) if stim else math.nan, iki_ms=mean_iki_ms(times),
                         backspace_share=float(g["backspace"].mean()), n_keystrokes=len(g), n_touches=len(g),
                         **describe_times(in_rows, g["row"].to_numpy())))
    phrases = pd.DataFrame(rows)
    ids = pd.factorize(phrases["phrase_id"])[0] if not _all_int(phrases["phrase_id"]) else None
    phrases["phrase_id"] = ids if ids is not None else phrases["phrase_id"].astype(int)
    if phrases["dataset"].nunique() > 1:
        phrases["participant"] = phrases["dataset"] + "/" + phrases["participant"]
    if not has_condition and users_condition:
        phrases["condition"] = users_condition
    return Dataset(path=path, role="users", form="keystrokes", n_rows=len(df), sha256="", phrases=phrases,
                   has_condition=has_condition or bool(users_condition))


def _all_int(s: pd.Series) -> bool:
    return bool(s.astype(str).str.fullmatch(r"-?\d+").all())
