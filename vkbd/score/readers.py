"""Read model traces and user datasets (per touch or per phrase) into one per-phrase table.

Every problem is a `VkbdError` naming the file, the column and the CSV line, so that a user can fix
the file (or pass `--map`) without reading our code. Reading never runs code: CSV via pandas, or
Parquet via pyarrow; every cell is read as text first and converted explicitly.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path

import numpy as np
import pandas as pd

from vkbd import provenance, tables
from vkbd.errors import VkbdError
from vkbd.metrics import cer, mean_iki_ms, wpm
from vkbd.files import sha256_of
from vkbd.score.dataset import Dataset
from vkbd.score.validate import describe_rows, describe_times, validate

TOUCH_REQUIRED = ["participant", "phrase_id", "stimulus", "touch_index", "t_ms", "key"]
TOUCH_OPTIONAL = ["dataset", "condition", "repeat", "x_m", "y_m", "intended", "hand"]
PHRASE_REQUIRED = ["participant", "stimulus"]  # + text column + (duration_ms | wpm)
PHRASE_TEXT = ("transcribed", "typed")  # users write `transcribed`; `vkbd simulate` writes `typed`
PHRASE_OPTIONAL = ["dataset", "condition", "phrase_id", "repeat", "iki_ms", "n_touches"]
SPACE = "space"

# Columns of the per-phrase table every later stage works on.
PHRASE_COLUMNS = ["dataset", "participant", "condition", "phrase_id", "repeat", "stimulus", "typed",
                  "duration_ms", "wpm", "cer", "iki_ms", "usable"]


def parse_map(items: list[str] | None) -> dict[str, str]:
    """`--map new=old` options -> {old: new}; `new` must be a column name of our forms."""
    from vkbd.score.keystrokes import OPTIONAL as KS_OPTIONAL, REQUIRED as KS_REQUIRED

    known = set(TOUCH_REQUIRED + TOUCH_OPTIONAL + PHRASE_REQUIRED + list(PHRASE_TEXT) + PHRASE_OPTIONAL
                + ["duration_ms", "wpm"] + KS_REQUIRED + KS_OPTIONAL)
    out: dict[str, str] = {}
    targets: set[str] = set()
    for item in items or []:
        if item.count("=") != 1 or not all(p.strip() for p in item.split("=")):
            raise VkbdError(f"--map {item!r}: expected NEW=OLD, e.g. --map participant=PARTICIPANT_ID")
        new, old = (p.strip() for p in item.split("="))
        if new not in known:
            hint = difflib.get_close_matches(new, sorted(known), n=1)
            raise VkbdError(f"--map {item!r}: {new!r} is not a column of either user-data form"
                            + (f" (did you mean {hint[0]!r}?)" if hint else "")
                            + f"; known columns: {', '.join(sorted(known))}")
        if new in targets:
            raise VkbdError(f"--map {item!r}: column {new!r} is mapped twice")
        if old in out:
            raise VkbdError(f"--map {item!r}: column {old!r} is mapped twice")
        out[old] = new
        targets.add(new)
    return out


def _read_raw(path: Path, what: str) -> pd.DataFrame:
    return tables.read_table(path, what)


def _line(path: Path, i: int) -> str:
    return tables.row_label(path, i)


def _numeric(df: pd.DataFrame, col: str, path: Path, required: bool, where_col: str) -> np.ndarray:
    return tables.to_float(df, col, path, required, where_col)


def _missing_message(path: Path, what: str, cols: list[str], mapped: dict[str, str]) -> str:
    found = [c for c in cols]
    lines = [f"{path}: {what} match neither form of docs/traces.md (per touch, per phrase)"]
    touch_missing = [c for c in TOUCH_REQUIRED if c not in cols]
    lines.append(f"{path}: per-touch form needs {', '.join(TOUCH_REQUIRED)}; missing: {', '.join(touch_missing)}")
    phrase_missing = [c for c in PHRASE_REQUIRED if c not in cols]
    if not any(t in cols for t in PHRASE_TEXT):
        phrase_missing.append("transcribed")
    if "duration_ms" not in cols and "wpm" not in cols:
        phrase_missing.append("duration_ms or wpm")
    lines.append(f"{path}: per-phrase form needs participant, stimulus, transcribed and duration_ms or wpm; "
                 f"missing: {', '.join(phrase_missing)}")
    renamed_back = {new: old for old, new in mapped.items()}
    shown = [f"{c} (from {renamed_back[c]})" if c in renamed_back else c for c in found]
    lines.append(f"{path}: found columns: {', '.join(shown) if shown else '(none)'}")
    wanted = set(touch_missing + [c for c in phrase_missing if " " not in c])
    hints = []
    for c in cols:
        if c in renamed_back:
            continue
        m = difflib.get_close_matches(c.lower(), sorted(wanted), n=1, cutoff=0.6)
        if m and m[0] != c:
            hints.append(f"--map {m[0]}={c}")
    if hints:
        lines.append(f"{path}: perhaps: {' '.join(hints)}")
    return "\n".join(lines)


def detect_form(cols: list[str]) -> str | None:
    if all(c in cols for c in TOUCH_REQUIRED):
        return "per-touch"
    if (all(c in cols for c in PHRASE_REQUIRED) and any(t in cols for t in PHRASE_TEXT)
            and ("duration_ms" in cols or "wpm" in cols)):
        return "per-phrase"
    return None


def read_dataset(path: str | Path, role: str, mapping: dict[str, str] | None = None, form: str = "auto",
                 condition: str | None = None, layout=None) -> Dataset:
    """Read one file (either form, or a keystroke log with `form="keystrokes"`), validate it, and compute
    per-phrase metrics as docs/traces.md says. `condition` labels rows of a file without a condition column;
    with `layout`, stimuli it cannot type are one of the rules (vkbd.score.validate)."""
    path = Path(path)
    what = "model traces" if role == "model" else "user data"
    mapping = dict(mapping or {})
    if form == "keystrokes":
        from vkbd.score.keystrokes import read_keystrokes

        ds = read_keystrokes(path, mapping, condition)
        ds.sha256 = sha256_of(path)
        ds.mapped = {new: old for old, new in mapping.items()}
        validate(ds, layout, {"time": _mapped("press_ms", mapping)})
        _check_plausible(ds)
        _drop_unusable(ds)
        return ds
    _refuse_keystroke_log(path, role)
    df = _read_raw(path, what)
    cols = [str(c) for c in df.columns]
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise VkbdError(f"{path}: duplicate column{'s' if len(dup) > 1 else ''} {', '.join(dup)}")
    for old in mapping:
        if old not in cols:
            hint = difflib.get_close_matches(old, cols, n=1)
            raise VkbdError(f"--map ...={old}: {path} has no column {old!r}"
                            + (f" (did you mean {hint[0]!r}?)" if hint else "")
                            + f"; found columns: {', '.join(cols)}")
    clash = [new for old, new in mapping.items() if new in cols and new not in mapping]
    if clash:
        raise VkbdError(f"--map: {path} already has a column {clash[0]!r}; map it away first or drop that --map")
    df = df.rename(columns=mapping)
    cols = list(df.columns)
    if len(cols) == 1 and ";" in cols[0]:
        raise VkbdError(f"{path}: one column {cols[0][:60]!r}: the file seems separated by semicolons in a way "
                        f"that could not be read; save it with ',' or ';' between columns")
    form = detect_form(cols)
    if form is None:
        raise VkbdError(_missing_message(path, what, cols, mapping))
    if df.empty:
        raise VkbdError(f"{path}: {what} file has a header but no rows")
    where = {new: f"{new} (mapped from {old})" for old, new in mapping.items()}
    if form == "per-touch":
        ds = _from_touches(df, path, role, where)
    else:
        ds = _from_phrases(df, path, role, where)
    ds.n_rows = len(df)
    ds.sha256 = sha256_of(path)
    ds.mapped = {new: old for old, new in mapping.items()}
    ds.provenance = provenance.from_table(df, path)
    if not ds.has_condition and condition:
        ds.phrases["condition"] = condition
        for extra in (ds.touches, ds.intervals):
            if extra is not None:
                extra["condition"] = condition
        ds.has_condition = True
    validate(ds, layout, {"time": _mapped("t_ms", mapping), "duration": _mapped("duration_ms", mapping)})
    _check_plausible(ds)
    _drop_unusable(ds)
    return ds


def _mapped(col: str, mapping: dict[str, str]) -> str:
    """A column in the user's words: `col (mapped from OLD)` when --map renamed it."""
    old = {new: o for o, new in mapping.items()}.get(col)
    return f"{col} (mapped from {old})" if old else col


# Values no person produces: almost always a unit error (seconds for ms) or a broken log.
PLAUSIBLE = [("wpm", ">", 250.0, "WPM above 250"), ("duration_ms", "<", 50.0, "a phrase shorter than 50 ms"),
             ("iki_ms", "<", 20.0, "a mean key interval below 20 ms")]


def _check_plausible(ds: Dataset) -> None:
    p = ds.phrases
    for col, op, limit, what in PLAUSIBLE:
        if col not in p.columns:
            continue
        v = p[col].to_numpy(dtype=float)
        bad = np.isfinite(v) & ((v > limit) if op == ">" else ((v > 0) & (v < limit)))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            ds.warnings.append(f"{ds.path}: {int(bad.sum())} of {len(p)} phrases have implausible values: {what} "
                               f"(first: participant {p['participant'].iloc[i]}, phrase {p['phrase_id'].iloc[i]}: "
                               f"{col} = {v[i]:.4g}); check the units (durations and times are in ms)")


def _refuse_keystroke_log(path: Path, role: str) -> None:
    """A keystroke log read as a table of touches or phrases fails in confusing ways: name the option."""
    if role != "users" or path.suffix == ".parquet" or not path.is_file():
        return
    with open(path, "rb") as fh:
        header = fh.readline(65536).decode("utf-8-sig", errors="replace")
    names = {c.strip() for c in header.replace(";", "\t").replace(",", "\t").split("\t")}
    if names & {"PRESS_TIME", "press_ms"}:
        raise VkbdError(f"{path}: looks like a keystroke log (column {sorted(names & {'PRESS_TIME', 'press_ms'})[0]}); "
                        f"pass --users-format keystrokes")


def _text(df: pd.DataFrame, col: str, default: str = "") -> pd.Series:
    if col not in df.columns:
        return pd.Series([default] * len(df), index=df.index, dtype=object)
    return df[col].astype(str)


def _ids(df: pd.DataFrame, path: Path, where: dict[str, str]) -> tuple[pd.Series, pd.Series, pd.Series]:
    """participant (prefixed by dataset when a file mixes datasets), condition, and the nonempty check."""
    tables.require_filled(df, path, ["participant"], where)
    participant = _text(df, "participant").str.strip()
    dataset = _text(df, "dataset").str.strip()
    if dataset.nunique() > 1:
        participant = dataset + "/" + participant
    condition = _text(df, "condition").str.strip()
    return dataset, participant, condition


def _int_col(df: pd.DataFrame, col: str, path: Path, where: dict[str, str], default: int = 0) -> np.ndarray:
    if col not in df.columns:
        return np.full(len(df), default, dtype=int)
    vals = _numeric(df, col, path, required=False, where_col=where.get(col, col))
    vals = np.where(np.isnan(vals), default, vals)
    frac = vals != np.round(vals)
    if frac.any():
        i = int(np.flatnonzero(frac)[0])
        raise VkbdError(f"{path}: {_line(path, i)}: column {where.get(col, col)} must be an integer "
                        f"(got {df[col].iloc[i]!r})")
    return vals.astype(int)


def _from_touches(df: pd.DataFrame, path: Path, role: str, where: dict[str, str]) -> Dataset:
    dataset, participant, condition = _ids(df, path, where)
    # as `vkbd decode` reads traces: a row that lost its tail (a truncated copy) is an error
    tables.require_filled(df, path, ["intended", "hand", *provenance.COLUMNS[:-1]], where)
    t = pd.DataFrame({
        "dataset": dataset, "participant": participant, "condition": condition,
        "phrase_id": _int_col(df, "phrase_id", path, where, default=-1),
        "repeat": _int_col(df, "repeat", path, where),
        "stimulus": _text(df, "stimulus"),
        "touch_index": _numeric(df, "touch_index", path, True, where.get("touch_index", "touch_index")),
        "t_ms": _numeric(df, "t_ms", path, True, where.get("t_ms", "t_ms")),
        "key": _text(df, "key"),
        "row": np.arange(len(df)),
    })
    tables.require_filled(df, path, ["phrase_id"], where)
    tables.require_filled(df, path, ["key"], where, hint=" (use 'space' for the space bar)")
    bad_key = (t["key"].str.len() != 1) & (t["key"] != SPACE)
    if bad_key.any():
        i = int(np.flatnonzero(bad_key.to_numpy())[0])
        raise VkbdError(f"{path}: {_line(path, i)}: column {where.get('key', 'key')}: {t['key'].iloc[i]!r} "
                        f"is not a key label (one character, or 'space')")
    has_xy = "x_m" in df.columns and "y_m" in df.columns
    if has_xy:
        t["x_m"] = _numeric(df, "x_m", path, False, where.get("x_m", "x_m"))
        t["y_m"] = _numeric(df, "y_m", path, False, where.get("y_m", "y_m"))
        t["target"] = _text(df, "intended") if "intended" in df.columns else t["key"]
    t["char"] = t["key"].where(t["key"] != SPACE, " ")
    group = ["dataset", "participant", "condition", "phrase_id", "repeat"]
    t = t.sort_values(group + ["touch_index"], kind="stable")
    rows = []
    for key, g in t.groupby(group, sort=True):
        stims = g["stimulus"].unique()
        if len(stims) != 1:
            i = int(g["row"].iloc[int(np.flatnonzero(g["stimulus"].to_numpy() != stims[0])[0])])
            raise VkbdError(f"{path}: {_line(path, i)}: phrase {key[3]} of participant {key[1]} "
                            f"(repeat {key[4]}) has more than one stimulus ({stims[0]!r}, {stims[1]!r})")
        ti = g["touch_index"].to_numpy()
        if len(np.unique(ti)) != len(ti):
            dup = g[g["touch_index"].duplicated()]
            i = int(dup["row"].iloc[0])
            raise VkbdError(f"{path}: {_line(path, i)}: touch_index {int(dup['touch_index'].iloc[0])} appears "
                            f"twice in phrase {key[3]} of participant {key[1]} (repeat {key[4]})")
        times = g["t_ms"].to_numpy(dtype=float)  # in touch_index order: the order they must rise in
        typed = "".join(g["char"])
        stimulus = str(stims[0])
        duration = float(times[-1] - times[0])
        rows.append(dict(dataset=key[0], participant=key[1], condition=key[2], phrase_id=key[3], repeat=key[4],
                         stimulus=stimulus, typed=typed, duration_ms=duration,
                         wpm=wpm(typed, duration / 1000.0),
                         cer=cer(stimulus, typed) if stimulus else math.nan,
                         iki_ms=mean_iki_ms(times), n_touches=len(g),
                         # the simulator's characters without a touch (time limit); people's are errors
                         timeouts=max(0, len(stimulus) - len(g)) if role == "model" else 0,
                         **describe_times(times, g["row"].to_numpy())))
    phrases = pd.DataFrame(rows)
    diffs = t.groupby(group, sort=False)["t_ms"].diff()
    intervals = pd.DataFrame({"participant": t["participant"], "condition": t["condition"],
                              "phrase_id": t["phrase_id"], "repeat": t["repeat"], "iki_ms": diffs})
    intervals = intervals[np.isfinite(intervals["iki_ms"].to_numpy(dtype=float))].reset_index(drop=True)
    touches = None
    if has_xy:
        ok = np.isfinite(t["x_m"].to_numpy()) & np.isfinite(t["y_m"].to_numpy())
        touches = t.loc[ok, ["participant", "condition", "phrase_id", "repeat", "x_m", "y_m", "target", "key",
                             "t_ms"]].reset_index(drop=True)
    return Dataset(path=path, role=role, form="per-touch", n_rows=0, sha256="", phrases=phrases,
                   touches=touches, intervals=intervals, has_condition="condition" in df.columns)


def _from_phrases(df: pd.DataFrame, path: Path, role: str, where: dict[str, str]) -> Dataset:
    dataset, participant, condition = _ids(df, path, where)
    text_col = "transcribed" if "transcribed" in df.columns else "typed"
    stimulus = _text(df, "stimulus")
    typed = _text(df, text_col)
    n = len(df)
    duration = (_numeric(df, "duration_ms", path, False, where.get("duration_ms", "duration_ms"))
                if "duration_ms" in df.columns else np.full(n, np.nan))
    given_wpm = (_numeric(df, "wpm", path, False, where.get("wpm", "wpm"))
                 if "wpm" in df.columns else np.full(n, np.nan))
    iki = (_numeric(df, "iki_ms", path, False, where.get("iki_ms", "iki_ms"))
           if "iki_ms" in df.columns else np.full(n, np.nan))
    n_touches = (_numeric(df, "n_touches", path, False, where.get("n_touches", "n_touches"))
                 if "n_touches" in df.columns else np.full(n, np.nan))
    wpms = np.empty(n)
    cers = np.empty(n)
    for i in range(n):
        # WPM from the duration with the model's formula where we have it, so both sides agree.
        if np.isfinite(duration[i]):
            wpms[i] = wpm(typed.iloc[i], duration[i] / 1000.0)
        else:
            wpms[i] = given_wpm[i]
        cers[i] = cer(stimulus.iloc[i], typed.iloc[i]) if stimulus.iloc[i] else math.nan
        if not np.isfinite(iki[i]) and np.isfinite(duration[i]) and np.isfinite(n_touches[i]) and n_touches[i] >= 2:
            iki[i] = duration[i] / (n_touches[i] - 1)  # mean of successive intervals = span / (n - 1)
    phrases = pd.DataFrame(dict(
        dataset=dataset, participant=participant, condition=condition,
        phrase_id=_int_col(df, "phrase_id", path, where, default=-1) if "phrase_id" in df.columns else np.arange(n),
        repeat=_int_col(df, "repeat", path, where), stimulus=stimulus, typed=typed, duration_ms=duration,
        wpm=wpms, cer=cers, iki_ms=iki, n_touches=n_touches, **describe_rows(n)))
    if "timeouts" in df.columns and role == "model":
        phrases["timeouts"] = np.nan_to_num(_numeric(df, "timeouts", path, False, "timeouts")).astype(int)
    return Dataset(path=path, role=role, form="per-phrase", n_rows=0, sha256="", phrases=phrases,
                   has_condition="condition" in df.columns)


def _drop_unusable(ds: Dataset) -> None:
    """A phrase is usable when WPM and CER are defined; participants left with none are skipped (warned)."""
    p = ds.phrases
    usable = np.isfinite(p["wpm"].to_numpy(dtype=float)) & np.isfinite(p["cer"].to_numpy(dtype=float))
    p["usable"] = usable
    ds.n_unusable_phrases = int((~usable).sum())
    if ds.n_unusable_phrases:
        ds.warnings.append(f"{ds.path}: {ds.n_unusable_phrases} of {len(p)} phrases are unusable "
                           f"(empty stimulus, fewer than two characters typed, or no positive duration/WPM) "
                           f"and are left out")
    per_participant = p.groupby("participant", sort=True)["usable"].any()
    # participants whose every phrase broke a rule of vkbd.score.validate count as skipped too
    per_participant = per_participant.reindex(sorted(set(per_participant.index) | set(ds.participants_read)),
                                              fill_value=False)
    skipped = per_participant[~per_participant].index.tolist()
    ds.skipped_participants = [str(s) for s in skipped]
    if skipped:
        names = ", ".join(ds.skipped_participants[:10]) + (" …" if len(skipped) > 10 else "")
        ds.warnings.append(f"{ds.path}: skipped {len(skipped)} participant{'s' if len(skipped) > 1 else ''} "
                           f"with no usable phrases: {names}")
    ds.phrases = p[p["usable"]].reset_index(drop=True)
    if ds.phrases.empty:
        raise VkbdError(f"{ds.path}: no usable phrases at all ({len(p)} phrases, "
                        f"{p['participant'].nunique()} participants)")
    keep = set(ds.phrases["participant"])
    if ds.touches is not None:
        ds.touches = ds.touches[ds.touches["participant"].isin(keep)].reset_index(drop=True)
    if ds.intervals is not None:
        ds.intervals = ds.intervals[ds.intervals["participant"].isin(keep)].reset_index(drop=True)
