"""What every figure of tail_buffet_ros shares: matplotlib (off-screen, imported on first use:
only the plotting modules of this package import it), saving, the planform drawn under a field.
The figures are :mod:`.model_plots` (structure, aero, buffet), :mod:`.loop_plots` (designs, the
closed loop, recordings) and :mod:`.study_plots` (layouts, studies, the clearance)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path) -> Path:
    """Lay out, write (PNG, 130 dpi) and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


#: Beside a PNG whose curves are worth zooming into (PSDs, a latency histogram): their data, which
#: ``tail-buffet report`` draws as an interactive plot. Suffix of that file.
PLOT_DATA = ".plot.json"


def save_data(
    path: Path,
    series: Sequence[dict],
    x_label: str,
    y_label: str,
    log_y: bool = True,
    kind: str = "lines",
) -> Path:
    """Write the curves of the figure ``path`` (``series``: dicts of name, x, y, and optionally
    dash) to ``path`` with :data:`PLOT_DATA` for the report (``kind``: lines or bars)."""
    import json

    out = path.with_suffix(PLOT_DATA)
    data = {
        "x_label": x_label,
        "y_label": y_label,
        "log_y": log_y,
        "kind": kind,
        "series": [
            {**s, "x": np.asarray(s["x"]).tolist(), "y": np.asarray(s["y"]).tolist()}
            for s in series
        ],
    }
    out.write_text(json.dumps(data))
    return out


def planform(
    ax, outline: np.ndarray, patches: Sequence[np.ndarray], points: dict[str, tuple[float, float]]
) -> None:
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
