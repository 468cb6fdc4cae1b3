"""Figures of the studies: patch layouts and their Pareto front, a study's heat maps and
histograms, fixed against redesigned controllers, the clearance and the robust methods
compared."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .figure import pyplot, save


def plot_layouts(
    path: Path,
    outline: np.ndarray,
    layouts: Sequence[Sequence[np.ndarray]],
    bounds_pct: Sequence[float],
    titles: Sequence[str],
) -> Path:
    """Screened actuator layouts on the planform, best first, patches coloured by the layout's
    LQR bound (rms reduction at A at the voltage limit)."""
    import matplotlib as mpl

    plt = pyplot()
    n = len(layouts)
    cols = min(4, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 3.1 * rows + 0.6), squeeze=False)
    norm = mpl.colors.Normalize(min(bounds_pct), max(bounds_pct) + 1e-9)
    cmap = mpl.colormaps["viridis"]
    for ax, corners, bound, title in zip(axes.flat, layouts, bounds_pct, titles):
        closed = np.vstack([outline, outline[:1]])
        ax.plot(closed[:, 0], closed[:, 1], "k-", lw=0.8)
        for c in corners:
            ax.fill(c[:, 0], c[:, 1], color=cmap(norm(bound)), ec="k", lw=0.3)
        ax.set_aspect("equal")
        ax.set_title(f"{bound:.1f} %: {title}", fontsize=7)
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.colorbar(
        mpl.cm.ScalarMappable(norm=norm, cmap=cmap),
        ax=axes,
        label="LQR bound: rms reduction at A (%)",
        shrink=0.8,
    )
    fig.suptitle("best screened layouts (sampled loop, voltage limit)", fontsize=10)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_layout_pareto(
    path: Path,
    screened: Sequence[tuple[float, float, str]],
    front: Sequence[tuple[float, float]],
    verified: Sequence[tuple[float, float]],
    config: tuple[float, float | None, float | None],
    mass_limit_pct: float,
    controller: str,
) -> Path:
    """Reduction against added mass: every screened layout's LQR bound (marker: face), the
    Pareto front, the verified layouts' output-controller reductions and the config's own."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for face, marker in (("top", "o"), ("both", "s")):
        pts = np.array([(m, b) for m, b, f in screened if f == face]).reshape(-1, 2)
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], marker, ms=4, alpha=0.6, label=f"LQR bound, {face}")
    if front:
        f = np.array(front)
        ax.plot(f[:, 0], f[:, 1], "k-", lw=1, label="Pareto front (bound)")
    if verified:
        v = np.array(verified)
        ax.plot(v[:, 0], v[:, 1], "r^", ms=7, label=f"{controller}, verified")
    mass, red, bound = config
    if red is not None:
        ax.plot(mass, red, "k*", ms=11, label=f"config layout, {controller}")
    if bound is not None:
        ax.plot(mass, bound, "kx", ms=8, label="config layout, LQR bound")
    ax.axvline(mass_limit_pct, color="grey", ls="--", lw=0.8, label="added-mass limit")
    ax.set_xlabel("added patch mass (% of the fin)")
    ax.set_ylabel("rms reduction at A (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return save(fig, path)


#: The heat maps of a design study (``tail-buffet study``: heatmaps.png), one per metric: its
#: title, colour map and limits (None: the data's).
STUDY_MAPS = {
    "reduction_pct": ("rms reduction at A (%)", "viridis", None),
    "closed_loop_stable": ("closed loop stable (fraction)", "RdYlGn", (0.0, 1.0)),
    "spillover_stable": ("stable with twice the modes (fraction)", "RdYlGn", (0.0, 1.0)),
    # green above MIL-A-8870C's 6 dB, red towards none
    "gain_margin_db": ("gain margin (dB; 6 dB: MIL-A-8870C)", "RdYlGn", (0.0, 12.0)),
    "disk_margin_db": ("simultaneous input disk margin (+-dB)", "RdYlGn", (0.0, 12.0)),
}


def plot_study_heatmaps(
    path: Path,
    x_name: str,
    y_name: str,
    grids: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
) -> Path:
    """One heat map per metric of ``grids`` ({metric: (x values, y values, grid[y, x])}) over two
    axes of a study (grey: no value, e.g. every point there failed)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(grids), figsize=(4.6 * len(grids), 4.0), squeeze=False)
    for ax, (metric, (xs, ys, grid)) in zip(axes[0], grids.items()):
        title, cmap, limits = STUDY_MAPS.get(metric, (metric, "viridis", None))
        if limits is not None:
            vmin, vmax = limits
        elif np.isfinite(grid).any():
            vmin, vmax = np.nanmin(grid), np.nanmax(grid)
        else:
            vmin, vmax = 0.0, 1.0
        ax.set_facecolor("0.85")
        im = ax.imshow(
            grid,
            origin="lower",
            aspect="auto",
            cmap=cmap,
            vmin=vmin,
            vmax=vmax,
            extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5),
        )
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(xs)), [f"{v:.4g}" for v in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{v:.4g}" for v in ys], fontsize=7)
        ax.set_xlabel(x_name)
        ax.set_ylabel(y_name)
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax)
    return save(fig, path)


def plot_study_histograms(
    path: Path, values: dict[str, Sequence[float]], percentiles: Sequence[float]
) -> Path:
    """Histograms of Monte Carlo metrics, the ``percentiles`` marked."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(values), figsize=(4.2 * len(values), 3.6), squeeze=False)
    for ax, (name, v) in zip(axes[0], values.items()):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        ax.hist(v, bins=max(5, min(40, v.size // 5)), color="0.6", edgecolor="k", lw=0.4)
        for q, p in zip(percentiles, np.percentile(v, percentiles)):
            ax.axvline(p, color="r", ls="--", lw=0.8)
            ax.annotate(
                f"p{q:g} {p:.3g}",
                (p, 0.95),
                xycoords=("data", "axes fraction"),
                rotation=90,
                fontsize=7,
                ha="right",
                va="top",
            )
        ax.set_xlabel(name)
        ax.set_ylabel("points")
        ax.set_title(f"{v.size} samples", fontsize=9)
    return save(fig, path)


def plot_fixed_vs_redesigned(
    path: Path, fixed: Sequence[float], redesigned: Sequence[float], label: str
) -> Path:
    """Each point's rms reduction with the base point's controller against a controller tuned
    at the point (the diagonal: no loss from keeping the base design)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.6, 4.4))
    f, r = np.asarray(fixed, dtype=float), np.asarray(redesigned, dtype=float)
    ax.plot(r, f, "o", ms=4, alpha=0.7)
    both = np.concatenate([f[np.isfinite(f)], r[np.isfinite(r)]])
    if both.size:
        lo, hi = both.min(), both.max()
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
    ax.set_xlabel(f"redesigned at the point: {label}")
    ax.set_ylabel(f"fixed (base design): {label}")
    ax.grid(alpha=0.3)
    return save(fig, path)


def plot_clearance(path: Path, points: Sequence, rows: Sequence[dict], requirements) -> Path:
    """A design's clearance (``study.clearance``): the spectral radius over stiffness (colour:
    the damping factor; the spillover plant's as crosses), and the distributions of the rms
    reduction, the gain margin and the simultaneous disk margin over the points."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.2))
    k = np.array([p.stiffness for p in points])
    c = np.array([p.damping for p in points])
    r = np.array([row["spectral_radius"] for row in rows])
    ax = axes[0, 0]
    sc = ax.scatter(k, r, c=c, cmap="viridis", s=14, label="retained modes")
    if "spillover_spectral_radius" in rows[0]:
        rb = np.array([row["spillover_spectral_radius"] for row in rows])
        ax.scatter(k, rb, c=c, cmap="viridis", s=14, marker="x", label="twice the modes")
    ax.axhline(requirements.max_spectral_radius, color="C3", ls="--", lw=0.8, label="required")
    ax.axhline(1.0, color="k", lw=0.8)
    fig.colorbar(sc, ax=ax, label="damping factor")
    ax.set_xlabel("stiffness factor")
    ax.set_ylabel("spectral radius of the sampled loop")
    ax.legend(fontsize=7)
    for ax, key, label, need in (
        (axes[0, 1], "reduction_pct", "rms reduction at A (%)", None),
        (
            axes[1, 0],
            "gain_margin_db",
            "upper common-mode gain margin (dB)",
            requirements.gain_margin_db,
        ),
        (
            axes[1, 1],
            "disk_margin_db",
            "simultaneous input disk margin (+-dB)",
            requirements.disk_margin_db,
        ),
    ):
        v = np.array([row.get(key) for row in rows if row.get(key) is not None], float)
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=30, color="C0", alpha=0.8)
            for q, ls in ((5, ":"), (50, "-"), (95, ":")):
                ax.axvline(np.percentile(v, q), color="k", ls=ls, lw=0.8)
        if need is not None:
            ax.axvline(need, color="C3", ls="--", lw=1.0, label=f"required {need:g} dB")
            ax.legend(fontsize=7)
        ax.set_xlabel(label + "; lines: 5/50/95 %")
        ax.set_ylabel("points")
    fig.suptitle(f"clearance over {len(rows)} points of the uncertainty set", fontsize=10)
    return save(fig, path)


def plot_robust_methods(
    path: Path, rows: Sequence[dict], required_db: float, shipped: tuple[float, float] | None
) -> Path:
    """Reduction at A against the simultaneous input disk margin (the least with the retained
    and with the spillover plant's modes), one line per robust design family
    (``control_design.robust_methods``); filled markers: stable at every corner of the
    uncertainty set; the shipped design (its per-patch budgets spent) starred."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 5))
    families = list(dict.fromkeys(r["family"] for r in rows))
    for i, fam in enumerate(families):
        pts = sorted(
            (r["least_disk_margin_db"], r["reduction_pct"], r["corners_stable"])
            for r in rows
            if r["family"] == fam
        )
        color = f"C{i}"
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", color=color, lw=1, label=fam)
        for x, y, ok in pts:
            ax.plot(x, y, "o", color=color, mfc=color if ok else "white", ms=6)
    ax.axvline(required_db, color="k", ls="--", lw=0.8, label=f"required +-{required_db:g} dB")
    if shipped is not None:
        ax.plot(*shipped, "*", color="k", ms=14, label="shipped design (per-patch budgets)")
    ax.set_xlabel("simultaneous input disk margin, the least with 6 and with 12 modes (+-dB)")
    ax.set_ylabel("rms reduction at A (%)")
    ax.set_title(
        "designs at the voltage limit, one weight for all patches; hollow: unstable at a corner "
        "of the uncertainty set",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)
