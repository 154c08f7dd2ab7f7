"""Figures as in the paper: per-stimulus WPM/CER box plots (Figs. 6, 7), touch ellipses (Fig. 8), IKI histograms.

Each function returns a matplotlib Figure; `render_png` turns it into bytes so that all outputs can be
built in memory first and written only once everything has succeeded.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

MODEL_COLOR = "#d62728"
USERS_COLOR = "#1f77b4"
# 50 % of a 2-D normal lies within the ellipse of Mahalanobis radius sqrt(chi2_2(0.5)) = sqrt(-2 ln 0.5).
CHI2_2_50 = -2.0 * math.log(0.5)


@dataclass
class FigureInput:
    """What one condition contributes to the figures."""

    condition: str
    model_phrases: pd.DataFrame
    users_phrases: pd.DataFrame | None  # None when scoring against a published reference
    users_label: str
    reference_mean: dict[str, float] | None = None  # metric -> mean (published)
    reference_std: dict[str, float] | None = None  # metric -> std (derived)
    model_intervals: pd.DataFrame | None = None
    users_intervals: pd.DataFrame | None = None
    model_touches: pd.DataFrame | None = None
    users_touches: pd.DataFrame | None = None


def render_png(fig, dpi: int = 110) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def _cond_name(c: str) -> str:
    return c if c else "(no condition)"


def box_figure(inputs: list[FigureInput], column: str, scale: float, ylabel: str, metric: str, title: str):
    """Per-stimulus box plots, users beside model for each condition; whiskers 1.5 IQR as in the paper."""
    fig, ax = plt.subplots(figsize=(max(4.5, 2.6 * len(inputs) + 1.5), 4.0))
    ticks, labels = [], []
    for i, fi in enumerate(inputs):
        base = 3 * i
        model_v = pd.to_numeric(fi.model_phrases[column], errors="coerce").to_numpy(dtype=float) * scale
        model_v = model_v[np.isfinite(model_v)]
        if fi.users_phrases is not None:
            user_v = pd.to_numeric(fi.users_phrases[column], errors="coerce").to_numpy(dtype=float) * scale
            user_v = user_v[np.isfinite(user_v)]
            if user_v.size:
                b = ax.boxplot([user_v], positions=[base], widths=0.7, whis=1.5, patch_artist=True)
                for p in b["boxes"]:
                    p.set_facecolor(USERS_COLOR + "55")
        elif fi.reference_mean is not None:
            ax.errorbar([base], [fi.reference_mean[metric]], yerr=[fi.reference_std[metric]], fmt="s",
                        color=USERS_COLOR, capsize=6, label="reference mean ± derived std" if i == 0 else None)
        if model_v.size:
            b = ax.boxplot([model_v], positions=[base + 1], widths=0.7, whis=1.5, patch_artist=True)
            for p in b["boxes"]:
                p.set_facecolor(MODEL_COLOR + "55")
        ticks += [base, base + 1]
        labels += [f"{fi.users_label}\n{_cond_name(fi.condition)}", f"model\n{_cond_name(fi.condition)}"]
    ax.set_xticks(ticks)
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if any(fi.users_phrases is None for fi in inputs):
        ax.legend(fontsize=8, loc="best")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def iki_figure(inputs: list[FigureInput]):
    """IKI distributions (every successive interval where touches are known, else per-phrase means)."""
    fig, axes = plt.subplots(1, len(inputs), figsize=(4.6 * len(inputs), 3.6), squeeze=False)
    for ax, fi in zip(axes[0], inputs):
        series = []
        what = []
        for label, color, intervals, phrases in (
                (fi.users_label, USERS_COLOR, fi.users_intervals, fi.users_phrases),
                ("model", MODEL_COLOR, fi.model_intervals, fi.model_phrases)):
            if intervals is not None and len(intervals):
                v, kind = intervals["iki_ms"].to_numpy(dtype=float), "intervals"
            elif phrases is not None:
                v, kind = pd.to_numeric(phrases["iki_ms"], errors="coerce").to_numpy(dtype=float), "phrase means"
            else:
                continue
            v = v[np.isfinite(v)]
            if v.size:
                series.append((label, color, v, kind))
                what.append(kind)
        if series:
            hi = np.quantile(np.concatenate([s[2] for s in series]), 0.99)
            lo = min(0.0, float(min(s[2].min() for s in series)))
            bins = np.linspace(lo, max(hi, lo + 1.0), 40)
            for label, color, v, kind in series:
                ax.hist(np.clip(v, lo, bins[-1]), bins=bins, density=True, alpha=0.5, color=color,
                        label=f"{label} ({kind}, n={v.size})")
        if fi.reference_mean is not None:
            ax.axvline(fi.reference_mean["iki_ms"], color=USERS_COLOR, ls="--",
                       label="reference mean IKI")
        ax.set_xlabel("IKI [ms]")
        ax.set_ylabel("density")
        ax.set_title(f"IKI — {_cond_name(fi.condition)}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def ellipse_params(points: np.ndarray) -> tuple[np.ndarray, float, float, float] | None:
    """Centre, width, height, angle (deg) of the 50 % covariance ellipse of (N, 2) points (N ≥ 3)."""
    pts = np.asarray(points, dtype=float)
    if pts.shape[0] < 3:
        return None
    cov = np.cov(pts.T)
    vals, vecs = np.linalg.eigh(cov)
    vals = np.clip(vals, 0.0, None)
    order = vals.argsort()[::-1]
    vals, vecs = vals[order], vecs[:, order]
    width, height = 2.0 * np.sqrt(CHI2_2_50 * vals)
    angle = math.degrees(math.atan2(vecs[1, 0], vecs[0, 0]))
    return pts.mean(axis=0), float(width), float(height), angle


def ellipse_figure(fi: FigureInput, layout):
    """Touch-point 50 % ellipses per intended key over the layout (Fig. 8), model and users."""
    from vkbd.layout.draw import draw_layout

    fig, ax = plt.subplots(figsize=(9, 3.8))
    draw_layout(layout, ax, facecolor="#f4f4f4", edgecolor="#888888")
    for label, color, touches in (("model", MODEL_COLOR, fi.model_touches), (fi.users_label, USERS_COLOR, fi.users_touches)):
        if touches is None or not len(touches):
            continue
        first = True
        for _, g in touches.groupby("target", sort=True):
            e = ellipse_params(g[["x_m", "y_m"]].to_numpy())
            if e is None:
                continue
            c, w, h, a = e
            ax.add_patch(Ellipse(c, w, h, angle=a, fill=False, edgecolor=color, linewidth=1.2,
                                 label=label if first else None))
            first = False
    ax.autoscale_view()
    ax.set_title(f"Touch-point 50 % ellipses per intended key — {_cond_name(fi.condition)}")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


def build_figures(inputs: list[FigureInput], layout) -> dict[str, tuple[str, bytes]]:
    """All figures: file name -> (caption, PNG bytes)."""
    out: dict[str, tuple[str, bytes]] = {}
    out["fig-wpm.png"] = ("Per-stimulus entry rate (WPM), users beside model (cf. paper Fig. 6). "
                          "Whiskers 1.5 × IQR.",
                          render_png(box_figure(inputs, "wpm", 1.0, "WPM", "wpm", "Per-stimulus WPM")))
    out["fig-cer.png"] = ("Per-stimulus uncorrected CER, users beside model (cf. paper Fig. 7). "
                          "Whiskers 1.5 × IQR.",
                          render_png(box_figure(inputs, "cer", 100.0, "CER [%]", "cer_pct", "Per-stimulus CER")))
    out["fig-iki.png"] = ("Inter-key interval distributions.", render_png(iki_figure(inputs)))
    for fi in inputs:
        has_model = fi.model_touches is not None and len(fi.model_touches)
        has_users = fi.users_touches is not None and len(fi.users_touches)
        if not (has_model or has_users):
            continue
        who = "model and users" if has_model and has_users else ("model only: the user data has no coordinates"
                                                                 if has_model else "users only")
        name = f"fig-touches-{re.sub(r'[^A-Za-z0-9._-]+', '_', fi.condition) or 'all'}.png"
        out[name] = (f"Touch-point 50 % covariance ellipses per intended key over the layout, "
                     f"{_cond_name(fi.condition)} ({who}; cf. paper Fig. 8).",
                     render_png(ellipse_figure(fi, layout)))
    return out
