"""Figures of `vkbd simulate --figures DIR` (PNG + SVG): touch ellipses (paper Fig. 8), fingertip
trajectory density for one word (Fig. 10), WPM and CER box plots per stimulus (Figs. 6-7)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from vkbd.layout.draw import draw_layout  # noqa: E402
from vkbd.layout.schema import Layout  # noqa: E402
from vkbd.files import atomic_path  # noqa: E402
from vkbd.policy.io import LoadedPolicy  # noqa: E402

CHI2_2DOF_50 = 1.3862943611198906  # 50 % quantile of chi-square with 2 degrees of freedom


def _save(fig, directory: Path, stem: str) -> list[Path]:
    out = []
    for ext in ("png", "svg"):
        path = directory / f"{stem}.{ext}"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=150 if ext == "png" else None)
        out.append(path)
    plt.close(fig)
    return out


def covariance_ellipse(points: np.ndarray, coverage_chi2: float = CHI2_2DOF_50, **kw) -> Ellipse | None:
    """The ellipse holding `coverage` of a 2-D Gaussian fitted to `points` (None with < 3 points)."""
    if len(points) < 3:
        return None
    mean = points.mean(0)
    cov = np.cov(points.T)
    vals, vecs = np.linalg.eigh(cov)
    vals = np.maximum(vals, 0)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    w, h = 2 * np.sqrt(coverage_chi2 * vals[::-1])
    return Ellipse(mean, w, h, angle=angle, **kw)


def touch_ellipses(layout: Layout, touches, ax=None, color="tab:red", label=None):
    """Per intended key: the 50 % ellipse of its touch points, over the layout."""
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 3.6))
        draw_layout(layout, ax, facecolor="none", edgecolor="0.6")
    first = True
    for _, grp in touches.groupby("intended"):
        e = covariance_ellipse(grp[["x_m", "y_m"]].to_numpy(), facecolor="none", edgecolor=color, linewidth=1.2,
                               label=label if first else None)
        if e is not None:
            ax.add_patch(e)
            first = False
    return ax


def trajectory_density(layout: Layout, paths_xy: np.ndarray, ax=None):
    """Gaussian KDE (Scott's rule) of fingertip positions projected onto the keyboard plane."""
    from scipy.stats import gaussian_kde

    if ax is None:
        _, ax = plt.subplots(figsize=(9, 3.6))
    x0, y0 = np.concatenate([k.outline() for k in layout.keys]).min(0) - 0.02
    x1, y1 = np.concatenate([k.outline() for k in layout.keys]).max(0) + 0.02
    kde = gaussian_kde(paths_xy.T, bw_method="scott")
    gx, gy = np.meshgrid(np.linspace(x0, x1, 220), np.linspace(y0, y1, 90))
    z = kde(np.vstack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    ax.contourf(gx, gy, z, levels=14, cmap="magma_r")
    draw_layout(layout, ax, facecolor="none", edgecolor="0.3", alpha=0.8)
    return ax


def box_plots(table, directory: Path) -> list[Path]:
    out = []
    per_stim = table.groupby("phrase_id")
    many = table["repeat"].max() >= 1 and per_stim.ngroups <= 40
    for metric, scale, ylabel in (("wpm", 1.0, "WPM"), ("cer", 100.0, "CER [%]")):
        fig, ax = plt.subplots(figsize=(max(4, 0.35 * per_stim.ngroups) if many else 4, 4))
        if many:
            data = [g[metric].dropna().to_numpy() * scale for _, g in per_stim]
            ax.boxplot(data, whis=1.5)
            ax.set_xlabel("stimulus (phrase id)")
            ax.set_xticks(range(1, len(data) + 1), [str(i) for i, _ in per_stim], fontsize=6)
        else:
            # one value per stimulus (mean over repeats), as the paper's per-stimulus box plots
            ax.boxplot([per_stim[metric].mean().dropna().to_numpy() * scale], whis=1.5)
            ax.set_xticks([1], [f"{table['condition'].iloc[0]} (per stimulus)"])
        ax.set_ylabel(ylabel)
        fig.tight_layout()
        out += _save(fig, directory, f"{metric}-boxplot")
    return out


def write_figures(layout: Layout, touches, table, directory: str | Path, policy: LoadedPolicy,
                  kde_word: str = "ace", kde_repeats: int = 100, seed: int = 0) -> list[Path]:
    condition = policy.condition
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    ax = touch_ellipses(layout, touches)
    ax.set_title(f"touch points, 50 % ellipses per intended key ({condition}, {len(touches)} touches)")
    ax.figure.tight_layout()
    out += _save(ax.figure, directory, "touch-ellipses")
    out += box_plots(table, directory)
    if kde_word:
        from vkbd.simulate.engine import word_trajectories

        xy = word_trajectories(layout, policy, kde_word, kde_repeats, seed)
        ax = trajectory_density(layout, xy)
        ax.set_title(f"fingertip density, '{kde_word}' typed {kde_repeats} times ({condition})")
        ax.figure.tight_layout()
        out += _save(ax.figure, directory, f"trajectory-kde-{kde_word}")
    return out
