"""Figures of the model stages: FE fields, the GAF fit and its study, root locus, V-g, the
buffet spectra and their POD."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .figure import planform, pyplot, save


def plot_fields(
    path: Path,
    xy: np.ndarray,
    fields: np.ndarray,
    titles: Sequence[str],
    outline: np.ndarray,
    patches: Sequence[np.ndarray],
    points: dict[str, tuple[float, float]],
    colorbar_label: str,
    ncols: int = 3,
) -> Path:
    """Contour plots of scalar fields on the planform, one panel per column of ``fields``.

    Parameters
    ----------
    xy : (n, 2) planform points of the field values
    fields : (n, n_fields)
    outline : (4, 2) planform corners; patches : list of (4, 2) corners
    points : named markers (sensors, monitor point)
    """
    plt = pyplot()
    n = fields.shape[1]
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(
        nrows, min(ncols, n), figsize=(4.2 * min(ncols, n), 3.9 * nrows), squeeze=False
    )
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        f = fields[:, k]
        lim = np.max(np.abs(f)) or 1.0
        cs = ax.tricontourf(
            xy[:, 0], xy[:, 1], f, levels=np.linspace(-lim, lim, 25), cmap="RdBu_r"
        )
        fig.colorbar(
            cs,
            ax=ax,
            shrink=0.8,
            label=colorbar_label,
            format="%.2g",
            ticks=np.linspace(-lim, lim, 5),
        )
        planform(ax, outline, patches, points)
        ax.set_title(titles[k], fontsize=9)
    return save(fig, path)


def plot_gaf_fit(
    path: Path,
    k: np.ndarray,
    Q: np.ndarray,
    fits: dict[str, tuple[np.ndarray, np.ndarray]],
    entries: Sequence[tuple[int, int]],
) -> Path:
    """Tabulated GAF entries (circles) against fitted curves (lines): Fig. 6 of [1].

    ``fits`` maps a label to (k_dense, Q_fit(k_dense)).
    """
    plt = pyplot()
    fig, axes = plt.subplots(2, len(entries), figsize=(3.3 * len(entries), 5.6), squeeze=False)
    for col, (i, j) in enumerate(entries):
        for row, (part, name) in enumerate(((np.real, "Re"), (np.imag, "Im"))):
            ax = axes[row, col]
            ax.plot(k, part(Q[:, i, j]), "o", mfc="none", color="k", ms=4, label="DLM")
            for label, (kd, Qd) in fits.items():
                ax.plot(kd, part(Qd[:, i, j]), "-", lw=1.2, label=label)
            ax.set_xscale("log")
            ax.set_title(f"{name} Q[{i + 1},{j + 1}]", fontsize=9)
            ax.set_xlabel("reduced frequency k")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    return save(fig, path)


def plot_rfa_study(path: Path, rows: Sequence[dict]) -> Path:
    """Weighted relative fit error against the number of aerodynamic states, per method."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for method, marker in (("minimum_state", "o-"), ("roger", "s--")):
        pts = sorted((r["n_states"], r["rel_error"]) for r in rows if r["method"] == method)
        if pts:
            ax.semilogy(*zip(*pts), marker, label=method.replace("_", " "))
    ax.set_xlabel("aerodynamic lag states")
    ax.set_ylabel("weighted relative error")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return save(fig, path)


def plot_root_locus(
    path: Path,
    speeds: np.ndarray,
    eigenvalues: np.ndarray,
    f_max_hz: float,
    flutter_speed: float | None,
) -> Path:
    """Eigenvalues of A_a over airspeed (colour), frequency against real part."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 5))
    V = np.repeat(speeds, eigenvalues.shape[1])
    lam = eigenvalues.ravel()
    keep = (lam.imag > np.abs(lam.real)) & (lam.imag / (2 * np.pi) < f_max_hz)  # modes, not lags
    sc = ax.scatter(lam.real[keep], lam.imag[keep] / (2 * np.pi), c=V[keep], s=6, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="airspeed (m/s)")
    ax.axvline(0.0, color="k", lw=0.8)
    title = "root locus of A_a" + (
        f", flutter at {flutter_speed:.1f} m/s" if flutter_speed else ""
    )
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("Re(lambda) (1/s)")
    ax.set_ylabel("Im(lambda) / 2 pi (Hz)")
    ax.grid(alpha=0.3)
    return save(fig, path)


def plot_vg(path: Path, speeds: np.ndarray, p: np.ndarray, label: str = "p-k") -> Path:
    """Damping ratio and frequency of each mode against airspeed (V-g diagram)."""
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for j in range(p.shape[1]):
        zeta = -p[:, j].real / np.abs(p[:, j])
        ax1.plot(speeds, zeta, label=f"mode {j + 1}")
        ax2.plot(speeds, np.abs(p[:, j].imag) / (2 * np.pi))
    ax1.axhline(0.0, color="k", lw=0.8)
    ax1.set_ylabel("damping ratio")
    ax1.set_title(f"{label} solution on the tabulated GAFs", fontsize=10)
    ax1.legend(fontsize=7, ncol=3)
    ax2.set_xlabel("airspeed (m/s)")
    ax2.set_ylabel("frequency (Hz)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    return save(fig, path)


def plot_spectra(
    path: Path,
    omega: np.ndarray,
    S: np.ndarray,
    pairs: Sequence[tuple[int, int]],
    natural_hz: Sequence[float],
    fitted: np.ndarray | None = None,
    title: str = "",
) -> Path:
    """Auto-spectra S_ii (two-sided, rad/s) and coherences |S_ij|^2 / (S_ii S_jj) against hertz.

    ``fitted`` (same shape as S) is drawn dashed over the target; natural frequencies are marked.
    """
    plt = pyplot()
    f = omega / (2 * np.pi)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    points = sorted({i for pair in pairs for i in pair})
    for i in points:
        (line,) = ax1.semilogy(f, S[:, i, i].real, label=f"point {i}")
        if fitted is not None:
            ax1.semilogy(f, fitted[:, i, i].real, "--", color=line.get_color())
    for i, j in pairs:
        coh = np.abs(S[:, i, j]) ** 2 / (S[:, i, i].real * S[:, j, j].real)
        (line,) = ax2.plot(f, coh, label=f"points {i}-{j}")
        if fitted is not None:
            cf = np.abs(fitted[:, i, j]) ** 2 / (fitted[:, i, i].real * fitted[:, j, j].real)
            ax2.plot(f, cf, "--", color=line.get_color())
    for ax in (ax1, ax2):
        for fn in natural_hz:
            ax.axvline(fn, color="grey", lw=0.6, ls=":")
        ax.set_xlabel("frequency (Hz)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax1.set_ylabel("S_ii (N^2 s/rad, two-sided)")
    ax2.set_ylabel("coherence |S_ij|^2 / (S_ii S_jj)")
    ax2.set_ylim(0, 1.05)
    fig.suptitle(title + ("  (dashed: filters H H*)" if fitted is not None else ""), fontsize=10)
    return save(fig, path)


def plot_pod(
    path: Path, omega: np.ndarray, eigenvalues: np.ndarray, energy_share: np.ndarray
) -> Path:
    """POD eigenvalues lambda_i(omega) of the retained modes, with their band-energy shares."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for i in range(eigenvalues.shape[1]):
        ax.semilogy(
            omega / (2 * np.pi), eigenvalues[:, i], label=f"{i + 1}: {100 * energy_share[i]:.1f} %"
        )
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("lambda_i (N^2 s/rad)")
    ax.set_title("POD eigenvalues of S_FF (band-energy share)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    return save(fig, path)
