"""Sweep outputs: per-phrase table, tidy summary (point x metric, mean and 95 % CI), plots, recommendation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from vkbd.intervals import MIN_RELIABLE, mean_interval, paired_difference
from vkbd.files import atomic_path, atomic_write

# metric -> (per-phrase column, factor, axis label)
METRICS: dict[str, tuple[str, float, str]] = {
    "wpm": ("wpm", 1.0, "WPM"),
    "cer_pct": ("cer", 100.0, "CER [%]"),
    "iki_ms": ("iki_ms", 1.0, "IKI [ms]"),
    "cer_corr_pct": ("cer_corr", 100.0, "CER_corr [%] (after decoding)"),
}
TOLERANCE_PP = 1.0  # "within 1 point of the best"


@dataclass
class Report:
    phrases: pd.DataFrame  # one row per grid point, phrase and repeat
    summary: pd.DataFrame  # one row per grid point and metric
    recommendation: str
    files: list[Path]


def point_status(plan, records: dict[str, dict]) -> dict[int, tuple[str, str]]:
    """Per grid point: (ok | partial | failed | unreachable | missing, note)."""
    by_point: dict[int, list] = {}
    for t in plan.tasks:
        by_point.setdefault(t.point, []).append(records.get(t.task_id))
    out = {}
    for v in plan.variants:
        i = v.point.index
        if not v.reachable:
            out[i] = ("unreachable", "; ".join(v.problems[:3]) + (f"; … ({len(v.problems)} problems)"
                                                                   if len(v.problems) > 3 else ""))
            continue
        recs = by_point.get(i, [])
        ok = [r for r in recs if r is not None and r["status"] == "ok"]
        failed = [r for r in recs if r is not None and r["status"] == "failed"]
        missing = sum(r is None for r in recs)
        errors = "; ".join(sorted({f"{r['task']}: {r['error']}" for r in failed}))
        if len(ok) == len(recs):
            out[i] = ("ok", "")
        elif not ok:
            out[i] = ("failed" if failed else "missing", errors or f"{missing} task(s) did not run")
        else:
            note = f"{len(ok)} of {len(recs)} shards"
            out[i] = ("partial", note + (f"; {errors}" if errors else ""))
    return out


def build_tables(plan, records: dict[str, dict]) -> tuple[pd.DataFrame, pd.DataFrame]:
    names = plan.param_names
    metrics = [m for m in METRICS if m != "cer_corr_pct" or plan.decoder_params is not None]
    rows = []
    for rec in records.values():
        if rec.get("status") != "ok":
            continue
        values = plan.points[rec["point"]].as_dict
        for r in rec["rows"]:
            rows.append(dict(point=rec["point"], **values, **r))
    cols = ["point", *names, "phrase_id", "repeat", "stimulus", "typed", "n_touches", "wpm", "cer", "iki_ms"]
    if plan.decoder_params is not None:
        cols += ["decoded", "cer_corr"]
    phrases = pd.DataFrame(rows, columns=cols)
    for c in ("wpm", "cer", "iki_ms") + (("cer_corr",) if plan.decoder_params is not None else ()):
        phrases[c] = pd.to_numeric(phrases[c], errors="coerce")
    phrases = phrases.sort_values(["point", "repeat", "phrase_id"], kind="stable").reset_index(drop=True)
    status = point_status(plan, records)
    srows = []
    groups = dict(iter(phrases.groupby("point"))) if len(phrases) else {}
    for p in plan.points:
        st, note = status[p.index]
        g = groups.get(p.index)
        for m in metrics:
            col, factor, _ = METRICS[m]
            if g is not None and st in ("ok", "partial"):
                iv = mean_interval(g[col].to_numpy(dtype=float) * factor)
                mean, lo, hi, n = iv.mean, iv.low, iv.high, iv.n
            else:
                mean = lo = hi = math.nan
                n = 0
            srows.append(dict(point=p.index, **p.as_dict, status=st, metric=m, mean=mean, ci95_low=lo,
                              ci95_high=hi, n=n, note=note))
    summary = pd.DataFrame(srows, columns=["point", *names, "status", "metric", "mean", "ci95_low", "ci95_high",
                                           "n", "note"])
    return phrases, summary


def paired_cer_differences(plan, phrases: pd.DataFrame, points: list[int], best: int, col: str) -> dict:
    """Per point: the interval of its CER minus the best point's, over the phrases (and repeats) both
    have. Every grid point types a phrase with the same random numbers (the seed depends on the shard
    only), so the difference is what the design changed, not the noise."""
    wide = phrases.pivot_table(index=["phrase_id", "repeat"], columns="point", values=col, aggfunc="first")
    return {p: paired_difference(100.0 * wide[best].to_numpy(dtype=float), 100.0 * wide[p].to_numpy(dtype=float))
            for p in points if p != best and p in wide.columns}


def recommend(plan, phrases: pd.DataFrame, summary: pd.DataFrame) -> str:
    """Advice only where the paired intervals support it.

    The best point has the lowest mean CER (CER_corr with a decoder). A point is *as good* when its paired
    difference to the best lies below TOLERANCE_PP with 95 % confidence (the interval's upper end), and
    *indistinguishable* when that interval reaches 0 without being as good. Key-size sweeps recommend the
    smallest as-good key (the best itself only when nothing is indistinguishable from it); other sweeps
    the fastest as-good point, unless some point cannot be told from the best. Under MIN_RELIABLE phrases
    per point nothing is recommended.
    """
    target = "cer_corr_pct" if plan.decoder_params is not None else "cer_pct"
    label = "CER_corr" if target == "cer_corr_pct" else "CER"
    col = METRICS[target][0]
    s = summary[(summary.metric == target) & summary.status.isin(["ok", "partial"]) & np.isfinite(summary["mean"])]
    unreachable = int((summary[summary.metric == target].status == "unreachable").sum())
    tail = f" ({unreachable} grid point(s) out of reach)" if unreachable else ""
    if s.empty:
        return f"no recommendation: no grid point has a {label}{tail}"
    points = {p.index: p for p in plan.points}
    best = s.loc[s["mean"].idxmin()]
    best_text = f"lowest mean {label} {best['mean']:.1f} % at {points[int(best.point)].label}"
    n = int(s["n"].min())
    if n < MIN_RELIABLE:
        return (f"no recommendation: {n} phrase(s) per grid point are too few for reliable intervals (at least "
                f"{MIN_RELIABLE}; add phrases or --repeats); {best_text}{tail}")
    if len(s) == 1:
        return f"no recommendation: one grid point with results ({best_text}){tail}"
    diffs = paired_cer_differences(plan, phrases, [int(p) for p in s.point], int(best.point), col)
    as_good = [int(best.point)] + [p for p, d in diffs.items() if d.high < TOLERANCE_PP]
    unclear = [p for p, d in diffs.items() if d.low <= 0.0 and p not in as_good]
    wpm = summary[summary.metric == "wpm"].set_index("point")["mean"]

    def speed(p: int) -> float:
        v = float(wpm.get(p, np.nan))
        return v if np.isfinite(v) else -np.inf

    if "key_scale" in plan.param_names:
        pick = min(as_good, key=lambda p: (points[p].as_dict["key_scale"], -speed(p)))
        why = (f"the smallest key size whose {label} is within {TOLERANCE_PP:g} point of the best's "
               f"(95 % interval of the paired difference)")
    else:
        pick = max(as_good, key=speed)
        why = f"the fastest variant whose {label} is within {TOLERANCE_PP:g} point of the best's (95 % paired interval)"
    if unclear and (pick == int(best.point) or "key_scale" not in plan.param_names):
        names = ", ".join(points[p].label for p in [int(best.point)] + unclear)
        return (f"no significant difference in {label} between {names} (95 % intervals of the paired differences "
                f"include 0 over {n} phrases): no recommendation; {best_text}{tail}")
    if as_good == [int(best.point)]:
        why = f"the lowest {label}, lower than every other grid point's (95 % paired intervals exclude 0)"
    d = diffs.get(pick)
    diff = f"; {d.mean:+.1f} points [{d.low:+.1f}, {d.high:+.1f}] against the best" if d is not None else ""
    row = s.set_index("point").loc[pick]
    fast = f", {speed(pick):.1f} WPM" if np.isfinite(speed(pick)) else ""
    return (f"recommendation: {points[pick].label}: {why} ({label} {row['mean']:.1f} %{fast}{diff}; "
            f"{best_text}; {n} phrases per point){tail}")


def _plots(plan, phrases: pd.DataFrame, summary: pd.DataFrame, out: Path) -> list[Path]:
    """Each metric against each swept parameter (mean and 95 % CI band, pooled over the other parameters),
    and a heat map per metric for each pair of parameters; out-of-reach values are marked, not hidden."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = plan.param_names
    metrics = list(dict.fromkeys(summary.metric))
    status = summary.drop_duplicates("point").set_index("point").status
    files = []
    for m in metrics:
        col, factor, axis = METRICS[m]
        for name in names:
            values = sorted({p.as_dict[name] for p in plan.points})
            stats = []
            for v in values:
                g = phrases[np.isclose(phrases[name], v)] if len(phrases) else phrases
                iv = mean_interval(g[col].to_numpy(dtype=float) * factor)
                stats.append((iv.mean, iv.low, iv.high))
            mean, lo, hi = (np.array(x, dtype=float) for x in zip(*stats))
            fig, ax = plt.subplots(figsize=(5, 3.4), dpi=120)
            ax.fill_between(values, lo, hi, alpha=0.25, label="95 % CI")
            ax.plot(values, mean, "o-", label="mean")
            bad = [v for v in values if all(status[p.index] == "unreachable"
                                            for p in plan.points if np.isclose(p.as_dict[name], v))]
            if bad:
                ax.plot(bad, [0.0] * len(bad), "x", color="red", transform=ax.get_xaxis_transform(),
                        clip_on=False, label="out of reach")
            ax.set_xlabel(name)
            ax.set_ylabel(axis)
            others = [n for n in names if n != name]
            ax.set_title(f"{plan.base_name}: {m} vs {name}" + (" (pooled over " + ", ".join(others) + ")"
                                                              if others else ""), fontsize=8)
            ax.legend(fontsize=7)
            fig.tight_layout()
            files.append(_save(fig, out / f"{m}_vs_{name}.png"))
            plt.close(fig)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                xs = sorted({p.as_dict[a] for p in plan.points})
                ys = sorted({p.as_dict[b] for p in plan.points})
                grid = np.full((len(ys), len(xs)), np.nan)
                out_of_reach = np.zeros_like(grid, dtype=bool)
                for yi, yv in enumerate(ys):
                    for xi, xv in enumerate(xs):
                        cell = [p for p in plan.points if np.isclose(p.as_dict[a], xv) and np.isclose(p.as_dict[b], yv)]
                        out_of_reach[yi, xi] = all(status[p.index] == "unreachable" for p in cell)
                        g = phrases[np.isclose(phrases[a], xv) & np.isclose(phrases[b], yv)] if len(phrases) else phrases
                        if len(g):
                            grid[yi, xi] = mean_interval(g[col].to_numpy(dtype=float) * factor).mean
                fig, ax = plt.subplots(figsize=(5.5, 4), dpi=120)
                im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
                fig.colorbar(im, ax=ax, label=axis)
                for yi in range(len(ys)):
                    for xi in range(len(xs)):
                        txt = "out of\nreach" if out_of_reach[yi, xi] else (f"{grid[yi, xi]:.3g}" if np.isfinite(grid[yi, xi]) else "–")
                        ax.text(xi, yi, txt, ha="center", va="center", fontsize=6,
                                color="red" if out_of_reach[yi, xi] else "white")
                ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], fontsize=7)
                ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys], fontsize=7)
                ax.set_xlabel(a)
                ax.set_ylabel(b)
                ax.set_title(f"{plan.base_name}: mean {m}", fontsize=8)
                fig.tight_layout()
                files.append(_save(fig, out / f"{m}_{a}_x_{b}.png"))
                plt.close(fig)
    return files


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    return path


def write_report(plan, records: dict[str, dict]) -> Report:
    out = plan.cfg.out_dir
    phrases, summary = build_tables(plan, records)
    files = []
    for df, name in ((phrases, "phrases.csv"), (summary, "summary.csv")):
        with atomic_path(out / name) as tmp:
            df.to_csv(tmp, index=False)
        files.append(out / name)
    rec = recommend(plan, phrases, summary)
    with atomic_write(out / "recommendation.txt") as fh:
        fh.write(rec + "\n")
    files.append(out / "recommendation.txt")
    files += _plots(plan, phrases, summary, out / "plots")
    return Report(phrases, summary, rec, files)
