"""From the simulated phrases to paired differences: per-phrase table, per-metric and per-key
differences from the first keyboard with paired 95 % intervals, and one verdict line per keyboard."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from vkbd.compare.bootstrap import bootstrap_difference
from vkbd.compare.plan import Plan


@dataclass(frozen=True)
class Metric:
    column: str  # in the per-phrase table
    scale: float  # to display units
    label: str
    unit: str
    higher_is_better: bool
    digits: int
    diff_column: str = ""  # B − A per phrase in the per-phrase table (table units)


METRICS: dict[str, Metric] = {
    "wpm": Metric("wpm", 1.0, "WPM", "", True, 1, "d_wpm"),
    "cer_pt": Metric("cer", 100.0, "CER", " pt", False, 1, "d_cer"),
    "iki_ms": Metric("iki_ms", 1.0, "IKI", " ms", False, 0, "d_iki_ms"),
    "stalled_pt": Metric("stalled", 100.0, "stalls", " pt", False, 1, "d_stalled"),
}
KEY_METRIC = Metric("error_rate", 100.0, "error rate", " pt", False, 1)
PHRASE_COLUMNS = ["condition", "keyboard", "phrase_id", "repeat", "stimulus", "typed", "n_touches", "duration_ms",
                  "wpm", "cer", "iki_ms", "timeouts", "stalled"]
DIFF_COLUMNS = {"d_wpm": "wpm", "d_cer": "cer", "d_iki_ms": "iki_ms", "d_timeouts": "timeouts", "d_stalled": "stalled"}
KEYS_SHOWN = 3  # in a verdict line, the keys whose error rate differs most


@dataclass
class Comparison:
    plan: Plan
    phrases: pd.DataFrame  # one row per condition, keyboard, phrase and repeat (with the paired differences)
    touches: pd.DataFrame  # condition, keyboard, and the trace columns the worker returns
    summary: pd.DataFrame  # one row per condition, keyboard after the first, metric
    keys: pd.DataFrame  # one row per condition, keyboard after the first, shared key
    key_rates: pd.DataFrame  # condition, keyboard, key, touches, errors, error_rate (every keyboard)
    verdicts: list[str]
    excluded: list[dict]  # phrases not compared: condition ('all' or one), phrase_id, line, phrase, reason
    failures: list[dict]


def signed(v: float, digits: int) -> str:
    """+3.1 / −1.4 (a real minus sign); 'n/a' when undefined."""
    if v is None or not math.isfinite(v):
        return "n/a"
    text = f"{v:+.{digits}f}"
    return "±0" if float(text) == 0 and digits == 0 else text.replace("-", "−")


def finding(diff: float, lo: float, hi: float, higher_is_better: bool) -> str:
    """better | worse | no difference (the interval contains 0) | n/a."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "n/a"
    if lo <= 0.0 <= hi:
        return "no difference"
    return "better" if (lo > 0) == higher_is_better else "worse"


def phrase_table(plan: Plan, results: list[dict], failures: list[dict]) -> tuple[pd.DataFrame, pd.DataFrame, list[dict]]:
    """Per-phrase and per-touch tables of the phrases every keyboard typed in a condition; the phrases
    a failed task took out of a condition join the excluded ones."""
    labels = [kb.label for kb in plan.keyboards]
    rows, touch_rows = [], []
    for res in results:
        extra = dict(condition=res["condition"], keyboard=labels[res["keyboard"]])
        rows += [dict(extra, **r) for r in res["phrases"]]
        touch_rows += [dict(extra, **t) for t in res["touches"]]
    phrases = pd.DataFrame(rows, columns=[c for c in PHRASE_COLUMNS if c not in ("timeouts", "stalled")])
    touches = pd.DataFrame(touch_rows, columns=["condition", "keyboard", "phrase_id", "repeat", "touch_index", "t_ms",
                                                "x_m", "y_m", "key", "intended", "hand"])
    excluded = [dict(condition="all", **e) for e in plan.excluded]
    for f in failures:
        for pid in f["phrase_ids"]:
            excluded.append(dict(condition=f["condition"], phrase_id=pid, line=plan.lines[pid], phrase=plan.phrases[pid],
                                 reason=f"simulation failed on {labels[f['keyboard']]}: {f['error']}"))
        drop = (phrases.condition == f["condition"]) & phrases.phrase_id.isin(f["phrase_ids"])
        phrases = phrases[~drop]
        touches = touches[~((touches.condition == f["condition"]) & touches.phrase_id.isin(f["phrase_ids"]))]
    phrases = phrases.copy()
    phrases["timeouts"] = (phrases["stimulus"].str.len() - phrases["n_touches"]).clip(lower=0).astype(int)
    phrases["stalled"] = phrases["timeouts"] > 0
    order = {lab: i for i, lab in enumerate(labels)}
    phrases = phrases.sort_values(["condition", "keyboard", "repeat", "phrase_id"], key=lambda s: s.map(order)
                                  if s.name == "keyboard" else s, kind="stable").reset_index(drop=True)
    baseline = phrases[phrases.keyboard == labels[0]].set_index(["condition", "phrase_id", "repeat"])
    idx = pd.MultiIndex.from_frame(phrases[["condition", "phrase_id", "repeat"]])
    for d, col in DIFF_COLUMNS.items():
        base = baseline[col].astype(float).reindex(idx).to_numpy()
        phrases[d] = np.where(phrases.keyboard == labels[0], np.nan, phrases[col].astype(float).to_numpy() - base)
    return phrases, touches.reset_index(drop=True), excluded


def _paired_sums(a: pd.DataFrame, b: pd.DataFrame, column: str, scale: float):
    """Per phrase: Σ over repeats of A's and B's value where both are defined, and how many repeats."""
    m = a[["phrase_id", "repeat", column]].merge(b[["phrase_id", "repeat", column]], on=["phrase_id", "repeat"],
                                                 suffixes=("_a", "_b"))
    va, vb = m[f"{column}_a"].astype(float) * scale, m[f"{column}_b"].astype(float) * scale
    m = m.assign(a=va, b=vb)[np.isfinite(va) & np.isfinite(vb)]
    g = m.groupby("phrase_id")
    return g["a"].sum().to_numpy(), g["b"].sum().to_numpy(), g.size().to_numpy(dtype=float)


def summarise(plan: Plan, phrases: pd.DataFrame) -> pd.DataFrame:
    labels = [kb.label for kb in plan.keyboards]
    rows = []
    for condition in plan.conditions:
        here = phrases[phrases.condition == condition]
        a = here[here.keyboard == labels[0]]
        for label in labels[1:]:
            b = here[here.keyboard == label]
            for key, m in METRICS.items():
                sa, sb, n = _paired_sums(a, b, m.column, m.scale)
                args = dict(n_resamples=plan.cfg.bootstrap, seed=plan.cfg.seed)
                diff, lo, hi = bootstrap_difference(sa, sb, n, n, paired=True, **args)
                _, ulo, uhi = bootstrap_difference(sa, sb, n, n, paired=False, **args)
                total = n.sum()
                rows.append(dict(condition=condition, keyboard=label, baseline=labels[0], metric=key, label=m.label,
                                 unit=m.unit.strip(), baseline_mean=sa.sum() / total if total else math.nan,
                                 mean=sb.sum() / total if total else math.nan, difference=diff, ci_low=lo,
                                 ci_high=hi, unpaired_ci_low=ulo, unpaired_ci_high=uhi, n_phrases=len(n),
                                 n_pairs=int(total), finding=finding(diff, lo, hi, m.higher_is_better)))
    return pd.DataFrame(rows)


def key_rates(touches: pd.DataFrame) -> pd.DataFrame:
    """Per condition, keyboard and intended key: touches aimed at it and the share that landed elsewhere."""
    t = touches.assign(error=touches["key"] != touches["intended"])
    g = t.groupby(["condition", "keyboard", "intended"], sort=False)
    out = g.agg(touches=("error", "size"), errors=("error", "sum")).reset_index().rename(columns={"intended": "key"})
    out["error_rate"] = out["errors"] / out["touches"]
    return out


def compare_keys(plan: Plan, touches: pd.DataFrame, phrases: pd.DataFrame) -> pd.DataFrame:
    """Per shared key that the phrases use: error rate of each later keyboard minus the first's, paired
    over phrases."""
    labels = [kb.label for kb in plan.keyboards]
    shared = [k for k in plan.keyboards[0].layout.labels if all(k in kb.layout.labels for kb in plan.keyboards)]
    t = touches.assign(error=(touches["key"] != touches["intended"]).astype(float))
    rows = []
    for condition in plan.conditions:
        ids = np.sort(phrases.loc[phrases.condition == condition, "phrase_id"].unique())
        counts = {}
        for label in labels:
            here = t[(t.condition == condition) & (t.keyboard == label)]
            g = here.groupby(["intended", "phrase_id"])["error"].agg(["size", "sum"])
            counts[label] = g
        for label in labels[1:]:
            for key in shared:
                arrays = []
                for lab in (labels[0], label):
                    g = counts[lab].loc[key] if key in counts[lab].index.get_level_values(0) else None
                    tt = (g["size"] if g is not None else pd.Series(dtype=float)).reindex(ids, fill_value=0)
                    ee = (g["sum"] if g is not None else pd.Series(dtype=float)).reindex(ids, fill_value=0)
                    arrays.append((ee.to_numpy(float), tt.to_numpy(float)))
                (ea, ta), (eb, tb) = arrays
                if ta.sum() == 0 and tb.sum() == 0:
                    continue  # a key neither keyboard was asked to type
                if ta.sum() == 0 or tb.sum() == 0:
                    diff = lo = hi = math.nan
                else:
                    diff, lo, hi = (100.0 * v for v in bootstrap_difference(ea, eb, ta, tb, n_resamples=plan.cfg.bootstrap,
                                                                            seed=plan.cfg.seed))
                rows.append(dict(condition=condition, keyboard=label, baseline=labels[0], key=key,
                                 baseline_touches=int(ta.sum()), baseline_errors=int(ea.sum()),
                                 baseline_error_rate=ea.sum() / ta.sum() if ta.sum() else math.nan,
                                 touches=int(tb.sum()), errors=int(eb.sum()),
                                 error_rate=eb.sum() / tb.sum() if tb.sum() else math.nan,
                                 difference_pt=diff, ci_low=lo, ci_high=hi,
                                 finding=finding(diff, lo, hi, KEY_METRIC.higher_is_better)))
    return pd.DataFrame(rows)


def verdict_lines(plan: Plan, summary: pd.DataFrame, keys: pd.DataFrame) -> list[str]:
    """One line per later keyboard and condition, e.g. 'B vs A, mid-air: WPM +3.1 [+2.2, +4.0];
    CER −1.4 pt [−2.3, −0.6]; no difference in IKI; … — B is better (100 phrases)'."""
    out = []
    for (condition, label), g in summary.groupby(["condition", "keyboard"], sort=False):
        parts, findings = [], []
        for r in g.itertuples():
            m = METRICS[r.metric]
            findings.append(r.finding)
            if r.finding in ("no difference", "n/a"):
                parts.append(f"{r.finding} in {m.label}" if r.finding == "no difference" else f"{m.label} n/a")
            else:
                parts.append(f"{m.label} {signed(r.difference, m.digits)}{m.unit} "
                             f"[{signed(r.ci_low, m.digits)}, {signed(r.ci_high, m.digits)}]")
        k = keys[(keys.condition == condition) & (keys.keyboard == label) & keys.finding.isin(["better", "worse"])]
        if len(k):
            k = k.reindex(k.difference_pt.abs().sort_values(ascending=False).index)
            shown = ", ".join(f"{r.key!r} {signed(r.difference_pt, 1)} pt"
                              for r in k.head(KEYS_SHOWN).itertuples())
            more = f" (+{len(k) - KEYS_SHOWN} more)" if len(k) > KEYS_SHOWN else ""
            parts.append(f"key error rates differ on {len(k)} key(s): {shown}{more}")
        elif len(keys):
            parts.append("no key's error rate differs")
        if "better" in findings and "worse" not in findings:
            overall = f"{label} is better"
        elif "worse" in findings and "better" not in findings:
            overall = f"{label} is worse"
        elif "worse" in findings:
            overall = "mixed"
        else:
            overall = "no difference found"
        n = int(g.n_phrases.max()) if len(g) else 0
        out.append(f"{label} vs {g.baseline.iloc[0]}, {condition}: {'; '.join(parts)} — {overall} ({n} phrases)")
    return out


def analyse(plan: Plan, results: list[dict], failures: list[dict]) -> Comparison:
    phrases, touches, excluded = phrase_table(plan, results, failures)
    summary = summarise(plan, phrases)
    keys = compare_keys(plan, touches, phrases)
    return Comparison(plan, phrases, touches, summary, keys, key_rates(touches), verdict_lines(plan, summary, keys),
                      excluded, failures)
