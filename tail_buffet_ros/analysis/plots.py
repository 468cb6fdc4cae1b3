"""All figures of tail_buffet_ros (the only module that imports matplotlib)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _planform(ax, outline: np.ndarray, patches: Sequence[np.ndarray],
              points: dict[str, tuple[float, float]]) -> None:
    closed = np.vstack([outline, outline[:1]])
    ax.plot(closed[:, 0], closed[:, 1], "k-", lw=0.8)
    for corners in patches:
        c = np.vstack([corners, corners[:1]])
        ax.plot(c[:, 0], c[:, 1], "w-", lw=0.6)
    for name, (x, y) in points.items():
        ax.plot(x, y, "k^" if name.lower().startswith("s") else "r*", ms=5)
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_fields(path: Path, xy: np.ndarray, fields: np.ndarray, titles: Sequence[str],
                outline: np.ndarray, patches: Sequence[np.ndarray],
                points: dict[str, tuple[float, float]], colorbar_label: str, ncols: int = 3) -> Path:
    """Contour plots of scalar fields on the planform, one panel per column of ``fields``.

    Parameters
    ----------
    xy : (n, 2) planform points of the field values
    fields : (n, n_fields)
    outline : (4, 2) planform corners; patches : list of (4, 2) corners
    points : named markers (sensors, monitor point)
    """
    plt = _pyplot()
    n = fields.shape[1]
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, min(ncols, n), figsize=(4.2 * min(ncols, n), 3.9 * nrows),
                             squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        f = fields[:, k]
        lim = np.max(np.abs(f)) or 1.0
        cs = ax.tricontourf(xy[:, 0], xy[:, 1], f, levels=np.linspace(-lim, lim, 25), cmap="RdBu_r")
        fig.colorbar(cs, ax=ax, shrink=0.8, label=colorbar_label, format="%.2g",
                     ticks=np.linspace(-lim, lim, 5))
        _planform(ax, outline, patches, points)
        ax.set_title(titles[k], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
