"""The report's figures as PNG bytes: per-key error maps side by side, and the paired differences."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Normalize, TwoSlopeNorm  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from vkbd.compare.analysis import METRICS, Comparison  # noqa: E402
from vkbd.layout.schema import SPACE  # noqa: E402
from vkbd.score.figures import render_png  # noqa: E402

PAIRED_COLOR = "#d62728"
UNPAIRED_COLOR = "#7f7f7f"


def _key_map(ax, layout, values: dict[str, float], norm, cmap, title: str, fmt: str) -> None:
    """Keys coloured by `values` (grey: no touch aimed at the key), each labelled with its value."""
    for key in layout.keys:
        v = values.get(key.label, np.nan)
        face = cmap(norm(v)) if np.isfinite(v) else "#dddddd"
        ax.add_patch(Polygon(key.outline(), closed=True, facecolor=face, edgecolor="black", linewidth=0.5))
        name = "space" if key.label == SPACE else key.label
        dark = np.isfinite(v) and (norm(v) > 0.6 if cmap.name == "Reds" else abs(norm(v) - 0.5) > 0.3)
        ink = "white" if dark else "black"
        ax.text(key.x, key.y + 0.003, name, ha="center", va="center", fontsize=6, color=ink)
        if np.isfinite(v):
            ax.text(key.x, key.y - 0.004, format(v, fmt), ha="center", va="center", fontsize=5, color=ink)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.03)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8)


def key_maps(cmp: Comparison, condition: str) -> bytes:
    """Error rate per key on every keyboard (one colour scale), then each later keyboard minus the first."""
    kbs = cmp.plan.keyboards
    rates = cmp.key_rates[cmp.key_rates.condition == condition]
    per_kb = {kb.label: dict(zip(rates.loc[rates.keyboard == kb.label, "key"],
                                 100.0 * rates.loc[rates.keyboard == kb.label, "error_rate"])) for kb in kbs}
    keys = cmp.keys[cmp.keys.condition == condition]
    diffs = {kb.label: dict(zip(keys.loc[keys.keyboard == kb.label, "key"], keys.loc[keys.keyboard == kb.label,
                                                                                  "difference_pt"])) for kb in kbs[1:]}
    panels = len(kbs) + len(diffs)
    cols = min(panels, 2)
    rows = -(-panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 2.4 * rows), squeeze=False)
    top = max([v for d in per_kb.values() for v in d.values() if np.isfinite(v)] + [1.0])
    norm, cmap = Normalize(0.0, top), plt.get_cmap("Reds")
    flat = list(axes.flat)
    for ax, kb in zip(flat, kbs):
        _key_map(ax, kb.layout, per_kb[kb.label], norm, cmap, f"{kb.label}: error rate [%]", ".0f")
    span = max([abs(v) for d in diffs.values() for v in d.values() if np.isfinite(v)] + [1.0])
    dnorm, dcmap = TwoSlopeNorm(0.0, -span, span), plt.get_cmap("RdBu_r")
    for ax, kb in zip(flat[len(kbs):], kbs[1:]):
        _key_map(ax, kb.layout, diffs[kb.label], dnorm, dcmap, f"{kb.label} − {kbs[0].label}: error rate [pt]", "+.0f")
    for ax in flat[panels:]:
        ax.axis("off")
    fig.suptitle(f"Per-key error rates, {condition} (grey: no touch aimed at the key)", fontsize=9)
    fig.tight_layout()
    return render_png(fig)


def difference_plot(cmp: Comparison, condition: str) -> bytes:
    """Per metric: each later keyboard's per-phrase differences from the first (dots), their mean with the
    paired 95 % interval (red) and, beneath, the interval the same runs give unpaired (grey)."""
    kbs = [kb.label for kb in cmp.plan.keyboards[1:]]
    s = cmp.summary[cmp.summary.condition == condition]
    here = cmp.phrases[cmp.phrases.condition == condition]
    fig, axes = plt.subplots(1, len(METRICS), figsize=(10.5, 0.9 + 0.75 * len(kbs)), squeeze=False)
    rng = np.random.default_rng(0)
    for ax, (name, m) in zip(axes[0], METRICS.items()):
        for i, label in enumerate(kbs):
            d = here.loc[here.keyboard == label, m.diff_column].to_numpy(float) * m.scale
            d = d[np.isfinite(d)]
            ax.plot(d, i + 0.22 + rng.uniform(-0.08, 0.08, len(d)), ".", color="#1f77b4", alpha=0.35, ms=3)
            r = s[(s.keyboard == label) & (s.metric == name)]
            if len(r):
                r = r.iloc[0]
                ax.errorbar(r.difference, i, xerr=[[r.difference - r.ci_low], [r.ci_high - r.difference]], fmt="o",
                            color=PAIRED_COLOR, capsize=3, label="paired 95 % CI" if i == 0 else None)
                ax.errorbar(r.difference, i - 0.22, xerr=[[r.difference - r.unpaired_ci_low],
                                                          [r.unpaired_ci_high - r.difference]],
                            fmt="none", ecolor=UNPAIRED_COLOR, capsize=3, label="unpaired" if i == 0 else None)
        ax.axvline(0.0, color="black", linewidth=0.6)
        ax.set_yticks(range(len(kbs)), kbs if ax is axes[0][0] else [""] * len(kbs), fontsize=7)
        ax.set_ylim(-0.6, len(kbs) - 0.4)
        ax.set_xlabel(f"{m.label}{' [' + m.unit.strip() + ']' if m.unit else ''}, − {cmp.plan.keyboards[0].label}",
                      fontsize=7)
        ax.tick_params(axis="x", labelsize=7)
    axes[0][0].legend(fontsize=6, loc="lower left")
    fig.suptitle(f"Differences from {cmp.plan.keyboards[0].label}, {condition} (dots: phrases)", fontsize=9)
    fig.tight_layout()
    return render_png(fig)


def build_figures(cmp: Comparison) -> dict[str, tuple[str, bytes]]:
    """name -> (caption, PNG bytes)."""
    out = {}
    for c in cmp.plan.conditions:
        if not (cmp.phrases.condition == c).any():
            continue
        out[f"differences-{c}.png"] = (f"{c}: paired differences from {cmp.plan.keyboards[0].label} per metric; "
                                       "red the paired 95 % interval, grey the unpaired one of the same runs",
                                       difference_plot(cmp, c))
        out[f"key-errors-{c}.png"] = (f"{c}: error rate per key, keyboards side by side, then the differences",
                                      key_maps(cmp, c))
    return out
