"""Draw a layout as the paper's Fig. 2: key outlines and labels in the keyboard plane, axes in metres."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from vkbd.layout.schema import SPACE, Layout  # noqa: E402
from vkbd.files import atomic_path  # noqa: E402


def draw_layout(layout: Layout, ax=None, labels: bool = True, facecolor="white", edgecolor="black", alpha=1.0):
    """Draw the keys onto `ax` (a new figure if None); returns the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 3.2))
    for key in layout.keys:
        ax.add_patch(Polygon(key.outline(), closed=True, facecolor=facecolor, edgecolor=edgecolor,
                             linewidth=0.8, alpha=alpha))
        if labels:
            text = "space" if key.label == SPACE else key.label.upper() if key.label.isalpha() else key.label
            ax.text(key.x, key.y, text, ha="center", va="center", fontsize=8)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.04)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return ax


def image_formats() -> set[str]:
    """File endings matplotlib can write (png, svg, pdf, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return set(FigureCanvasBase.get_supported_filetypes())


def save_layout_figure(layout: Layout, path: str | Path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 3.2))
    draw_layout(layout, ax)
    ax.set_title(f"{layout.name} — {len(layout.keys)} keys, tilt {layout.pose.tilt_deg:g}°")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=150)
    plt.close(fig)
    return path
