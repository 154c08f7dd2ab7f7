"""Errors by a hand's keystroke number within a phrase: are a phrase's first keystrokes worse?

    python benchmarks/first_keystrokes.py TRACES.csv [TRACES.csv ...] [--upto 8]

Reads `vkbd simulate` traces; for each file prints, per hand's n-th touch of a phrase (0 = its first),
the share of touches on another key than intended and the count, then the last line
`first=… second=… later=…` (error rates of each hand's first, second and later touches).
A person's first keystroke is slower (the metrics do not time it) but not less accurate; an arm that
starts a phrase in another posture than it types in misses its first keystrokes
(`benchmarks/start_state.py`).
"""

from __future__ import annotations

import argparse

import pandas as pd


def by_keystroke(path: str, upto: int) -> tuple[pd.DataFrame, dict[str, float]]:
    d = pd.read_csv(path, dtype=str, keep_default_na=False)
    d = d[d.touch_index != ""].copy()
    d["touch"] = d.touch_index.astype(int)
    d = d.sort_values(["phrase_id", "repeat", "touch"])
    d["nth"] = d.groupby(["phrase_id", "repeat", "hand"]).cumcount()
    d["error"] = d.key != d.intended
    table = d.groupby(d.nth.clip(upper=upto)).error.agg(["mean", "count"])
    table.index = [str(i) if i < upto else f"{upto}+" for i in table.index]
    rates = {"first": d.error[d.nth == 0].mean(), "second": d.error[d.nth == 1].mean(),
             "later": d.error[d.nth >= 2].mean()}
    return table, rates


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("traces", nargs="+")
    ap.add_argument("--upto", type=int, default=8, help="pool a hand's touches from this number on")
    args = ap.parse_args(argv)
    for path in args.traces:
        table, rates = by_keystroke(path, args.upto)
        print(path)
        print("  touch of the hand: " + " ".join(f"{i:>6}" for i in table.index))
        print("  errors:            " + " ".join(f"{100 * m:5.1f}%" for m in table["mean"]))
        print("  touches:           " + " ".join(f"{int(n):>6}" for n in table["count"]))
        print(" ".join(f"{k}={100 * v:.1f}%" for k, v in rates.items()))


if __name__ == "__main__":
    main()
