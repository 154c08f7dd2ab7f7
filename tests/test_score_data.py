"""Small datasets for the `vkbd score` tests, in both user-data forms, and a synthetic model trace.

The helpers write CSVs into tmp_path; the tests at the bottom check that the helpers themselves
produce what the schema (docs/traces.md) says, so a broken helper cannot make other tests pass.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from vkbd.layout import default_layout

TOUCH_COLUMNS = ["dataset", "participant", "condition", "phrase_id", "repeat", "stimulus", "touch_index", "t_ms",
                 "x_m", "y_m", "key", "intended", "hand"]
STIMULI = ["the quick fox", "hello world", "a cat sat here", "we type fast", "my dog is big"]


def synth_touches(participants: dict[str, float], condition: str = "mid-air", dataset: str = "vkbd-sim",
                  stimuli=STIMULI, sigma_m: float = 0.004, seed: int = 0, error_rate: float = 0.0,
                  interval_jitter_ms: float = 30.0) -> pd.DataFrame:
    """Per-touch rows: touches around the key centres of the default layout, ~interval ms apart.

    `participants` maps a participant id to its mean interval (ms). With error_rate > 0 some touches
    hit a neighbouring key (the nearest other key) so that CER is non-zero.
    """
    lay = default_layout()
    centres = {k.label: np.array([k.x, k.y]) for k in lay.keys}
    labels = list(centres)
    rng = np.random.default_rng(seed)
    rows = []
    for pid, interval in participants.items():
        for phrase_id, stim in enumerate(stimuli):
            t = 0.0
            for i, ch in enumerate(stim):
                label = "space" if ch == " " else ch
                hit = label
                if error_rate and rng.random() < error_rate:
                    d = {o: np.linalg.norm(centres[o] - centres[label]) for o in labels if o != label}
                    hit = min(d, key=d.get)
                xy = centres[hit] + rng.normal(0.0, sigma_m, 2)
                if i:
                    t += max(50.0, interval + rng.normal(0.0, interval_jitter_ms))
                rows.append(dict(dataset=dataset, participant=pid, condition=condition, phrase_id=phrase_id,
                                 repeat=0, stimulus=stim, touch_index=i, t_ms=round(t, 3), x_m=xy[0], y_m=xy[1],
                                 key=hit, intended=label, hand="left" if centres[label][0] < 0 else "right"))
    return pd.DataFrame(rows, columns=TOUCH_COLUMNS)


def write_csv(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False)
    return path


# A hand-computable per-phrase dataset: three participants, durations chosen so WPM is round.
# WPM = (|T| - 1) / S * 12. "abcdefghijk" has 11 characters -> 10 / S * 12.
HAND_PHRASES = pd.DataFrame([
    # participant, stimulus, transcribed, duration_ms, iki_ms
    ("p1", "abcdefghijk", "abcdefghijk", 4000.0, 400.0),   # WPM 30, CER 0
    ("p1", "abcdefghijk", "abcdefghijx", 2000.0, 200.0),   # WPM 60, CER 1/11  -> p1: WPM 45, IKI 300
    ("p2", "abcdefghijk", "abcdefghijk", 2400.0, 240.0),   # WPM 50, CER 0     -> p2: WPM 50, IKI 240
    ("p3", "abcdefghijk", "abcdefghijk", 1500.0, 150.0),   # WPM 80, CER 0
    ("p3", "abcdefghijk", "abxdefghijx", 1500.0, 150.0),   # WPM 80, CER 2/11  -> p3: WPM 80, IKI 150
], columns=["participant", "stimulus", "transcribed", "duration_ms", "iki_ms"])


def test_synth_touches_follow_the_schema():
    df = synth_touches({"a": 300.0, "b": 250.0}, seed=1)
    assert list(df.columns) == TOUCH_COLUMNS
    assert set(df["participant"]) == {"a", "b"}
    assert len(df) == 2 * sum(len(s) for s in STIMULI)
    assert (df["key"] == df["intended"]).all()  # no errors by default
    g = df[(df["participant"] == "a") & (df["phrase_id"] == 0)]
    assert g["t_ms"].iloc[0] == 0.0 and (np.diff(g["t_ms"]) > 0).all()
    assert 200 < np.diff(g["t_ms"]).mean() < 400


def test_synth_touches_with_errors_hit_other_keys():
    df = synth_touches({"a": 300.0}, error_rate=0.5, seed=2)
    assert (df["key"] != df["intended"]).mean() > 0.3
