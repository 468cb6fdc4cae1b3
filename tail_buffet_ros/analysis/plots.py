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


def _save(fig, path: Path) -> Path:
    """Lay out, write (PNG, 130 dpi) and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _planform(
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
    plt = _pyplot()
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
        _planform(ax, outline, patches, points)
        ax.set_title(titles[k], fontsize=9)
    return _save(fig, path)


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
    plt = _pyplot()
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
    return _save(fig, path)


def plot_rfa_study(path: Path, rows: Sequence[dict]) -> Path:
    """Weighted relative fit error against the number of aerodynamic states, per method."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for method, marker in (("minimum_state", "o-"), ("roger", "s--")):
        pts = sorted((r["n_states"], r["rel_error"]) for r in rows if r["method"] == method)
        if pts:
            ax.semilogy(*zip(*pts), marker, label=method.replace("_", " "))
    ax.set_xlabel("aerodynamic lag states")
    ax.set_ylabel("weighted relative error")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return _save(fig, path)


def plot_root_locus(
    path: Path,
    speeds: np.ndarray,
    eigenvalues: np.ndarray,
    f_max_hz: float,
    flutter_speed: float | None,
) -> Path:
    """Eigenvalues of A_a over airspeed (colour), frequency against real part."""
    plt = _pyplot()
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
    return _save(fig, path)


def plot_vg(path: Path, speeds: np.ndarray, p: np.ndarray, label: str = "p-k") -> Path:
    """Damping ratio and frequency of each mode against airspeed (V-g diagram)."""
    plt = _pyplot()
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
    return _save(fig, path)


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
    plt = _pyplot()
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
    return _save(fig, path)


def plot_pod(
    path: Path, omega: np.ndarray, eigenvalues: np.ndarray, energy_share: np.ndarray
) -> Path:
    """POD eigenvalues lambda_i(omega) of the retained modes, with their band-energy shares."""
    plt = _pyplot()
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
    return _save(fig, path)


def plot_tradeoff(
    path: Path,
    curves: dict[str, Sequence],
    chosen: dict[str, tuple[float, float]],
    voltage_limit: float,
) -> Path:
    """rms reduction at A against the largest 3-sigma patch voltage, per controller."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for name, pts in curves.items():
        ok = [
            (p.max_3sigma_V, 100 * p.reduction)
            for p in pts
            if p.stable and np.isfinite(p.reduction)
        ]
        if ok:
            v, r = zip(*sorted(ok))
            (line,) = ax.plot(v, r, ".-", label=name)
            if name in chosen:
                ax.plot(
                    chosen[name][1], chosen[name][0], "o", color=line.get_color(), ms=8, mfc="none"
                )
    ax.axvline(voltage_limit, color="k", ls="--", lw=0.8, label=f"limit {voltage_limit:.0f} V")
    ax.set_xscale("log")
    ax.set_xlabel("largest 3-sigma patch voltage (V)")
    ax.set_ylabel("rms reduction of z_A (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_margins(path: Path, curves, required_db: float, mode_hz: np.ndarray, name: str) -> Path:
    """The sampled loop's input sensitivity sigma_max(S_i) and complementary sensitivity
    sigma_max(T_i) over frequency, and the simultaneous disk size alpha(f) with its least value
    (the disk margin) and the requirement marked (``control_design.margins.SensitivityCurves``)."""
    plt = _pyplot()
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7.5, 6.2), sharex=True)
    f = curves.freq_hz
    ax.semilogx(f, 20 * np.log10(curves.S_max), label="sigma_max(S_i), input sensitivity")
    ax.semilogx(f, 20 * np.log10(curves.T_max), label="sigma_max(T_i), complementary")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_ylabel("dB")
    ax.set_title(f"{name}: sampled loop broken at the actuators", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    from ..control_design.margins import DiskMargin, margin_alpha

    i = int(np.argmin(curves.alpha))
    least = DiskMargin(float(curves.alpha[i]), float(f[i]))
    bx.semilogx(f, curves.alpha, color="C2", label="alpha(f) = 1 / mu(S_i - I/2)")
    bx.plot(
        f[i],
        least.alpha,
        "o",
        color="C3",
        label=f"disk margin {least.alpha:.3f}: +-{least.gain_db:.1f} dB at {f[i]:.3g} Hz",
    )
    bx.axhline(
        margin_alpha(required_db), color="k", ls="--", lw=0.8, label=f"required {required_db:g} dB"
    )
    for fm in mode_hz:
        for axis in (ax, bx):
            axis.axvline(fm, color="0.7", lw=0.6, ls=":")
    bx.set_ylim(0, max(2.5, float(np.percentile(curves.alpha, 5)) * 1.2))
    bx.set_xlabel("frequency (Hz); dotted: retained natural frequencies")
    bx.set_ylabel("simultaneous disk size")
    bx.legend(fontsize=8, loc="upper right")
    bx.grid(alpha=0.3, which="both")
    return _save(fig, path)


def plot_displacement(
    path: Path, t: np.ndarray, open_loop: np.ndarray, closed_loop: np.ndarray
) -> Path:
    """Displacement at A, control off and on (Fig. 8 of [1])."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.plot(t, 1e3 * open_loop, lw=0.6, label="control off")
    ax.plot(t, 1e3 * closed_loop, lw=0.6, label="control on")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("z_A (mm)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_voltages(path: Path, t: np.ndarray, V: np.ndarray) -> Path:
    """Voltages of actuators 1-3, 4-6, 7-9 (Figs. 9-11 of [1])."""
    plt = _pyplot()
    groups = [range(i, min(i + 3, V.shape[1])) for i in range(0, V.shape[1], 3)]
    fig, axes = plt.subplots(
        len(groups), 1, figsize=(9, 2.6 * len(groups)), sharex=True, squeeze=False
    )
    for ax, g in zip(axes[:, 0], groups):
        for j in g:
            ax.plot(t, V[:, j], lw=0.5, label=f"actuator {j + 1}")
        ax.set_ylabel("V (V)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path)


def plot_psd_open_closed(
    path: Path,
    z_open: np.ndarray,
    z_closed: np.ndarray,
    dt: float,
    f_exact: np.ndarray,
    exact: dict[str, np.ndarray],
    natural_hz: Sequence[float],
) -> Path:
    """PSD of z_A open and closed loop: Welch of the simulation and the exact sampled-loop PSD."""
    import scipy.signal

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for label, z in (("open", z_open), ("closed", z_closed)):
        f, G = scipy.signal.welch(z, fs=1 / dt, nperseg=min(len(z), 4096))
        (line,) = ax.semilogy(f, G / 2, lw=0.8, label=f"{label} loop (simulated)")
        ax.semilogy(
            f_exact,
            exact[label],
            "--",
            color=line.get_color(),
            lw=1.0,
            label=f"{label} loop (exact)",
        )
    for fn in natural_hz:
        ax.axvline(fn, color="grey", lw=0.6, ls=":")
    ax.set_xlim(0, f_exact.max())
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("S_zz (m^2 s/rad, two-sided)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_placement(
    path: Path,
    outline: np.ndarray,
    patches: Sequence[np.ndarray],
    candidates: np.ndarray,
    first_round: np.ndarray,
    chosen: Sequence[tuple],
    reductions: Sequence[float],
    current: np.ndarray,
) -> Path:
    """Sensor candidates (colour: sof reduction with that one sensor), greedy choice, defaults."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    _planform(ax, outline, patches, {})
    for corners in patches:
        c = np.vstack([corners, corners[:1]])
        ax.plot(c[:, 0], c[:, 1], "k-", lw=0.4)
    sc = ax.scatter(candidates[:, 0], candidates[:, 1], c=100 * first_round, cmap="viridis", s=60)
    fig.colorbar(sc, ax=ax, label="sof reduction with this sensor alone (%)")
    for k, ((x, y), r) in enumerate(zip(chosen, reductions)):
        ax.annotate(
            f"{k + 1}: {100 * r:.1f} %",
            (x, y),
            textcoords="offset points",
            xytext=(6, -10),
            fontsize=8,
            color="r",
        )
        ax.plot(x, y, "r+", ms=12)
    ax.plot(current[:, 0], current[:, 1], "kx", ms=8, label="config sensors")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("greedy sensor placement (cumulative sof reduction)", fontsize=10)
    return _save(fig, path)


def plot_replay_displacement(
    path: Path, t: np.ndarray, z: np.ndarray, switch_s: float | None, settle_s: float
) -> Path:
    """Recorded displacement at A, open and closed loop coloured, the switch marked and the
    settling intervals left out of the statistics shaded."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    on = np.zeros(t.shape, bool) if switch_s is None else t >= switch_s
    ax.plot(t[~on], 1e3 * z[~on], lw=0.6, color="C0", label="control off")
    if on.any():
        ax.plot(t[on], 1e3 * z[on], lw=0.6, color="C1", label="control on")
    starts = [t[0]] + ([] if switch_s is None else [switch_s])
    for k, start in enumerate(starts):
        ax.axvspan(
            start, start + settle_s, color="grey", alpha=0.15, label="settling" if k == 0 else None
        )
    if switch_s is not None:
        ax.axvline(switch_s, color="k", ls="--", lw=0.8, label=f"switch at {switch_s:.3f} s")
    ax.set_xlabel("plant time (s)")
    ax.set_ylabel("z_A (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return _save(fig, path)


def plot_replay_psd(
    path: Path,
    f: np.ndarray,
    spectra: dict[str, np.ndarray],
    first_mode_hz: float | None,
) -> Path:
    """Welch PSDs of the recorded z_A per segment (one-sided), the first mode marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for label, g in spectra.items():
        ax.semilogy(f[1:], g[1:], lw=0.8, label=label)  # no DC bin: the mean is removed
    if first_mode_hz is not None:
        ax.axvline(
            first_mode_hz, color="grey", lw=0.8, ls=":", label=f"first mode {first_mode_hz:.2f} Hz"
        )
    ax.set_xlim(0, min(f[-1], 200.0))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("G_zz (m^2/Hz, one-sided)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_latency_histogram(path: Path, latencies_s: np.ndarray, p50: float, p99: float) -> Path:
    """Histogram of round-trip latencies (log counts) with the median and 99th percentile."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.hist(1e3 * latencies_s, bins=100, log=True, color="C0")
    for value, label, ls in ((p50, "p50", "--"), (p99, "p99", ":")):
        ax.axvline(1e3 * value, color="k", ls=ls, lw=1.0, label=f"{label} {1e3 * value:.3g} ms")
    ax.set_xlabel("sensor sample to command, as recorded (ms)")
    ax.set_ylabel("commands")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_inter_fin(path: Path, fins: dict[str, tuple[np.ndarray, np.ndarray]], pair: dict) -> Path:
    """Twin tails: each fin's z_A over plant time, and the open-loop cross-correlation of the
    two (``replay.inter_fin``) against the lag."""
    plt = _pyplot()
    fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [2.2, 1]})
    for name, (t, z) in fins.items():
        ax.plot(t, 1e3 * z, lw=0.5, label=name)
    ax.set_xlabel("plant time (s)")
    ax.set_ylabel("z_A (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    if pair["lags_s"]:
        ax_r.plot(1e3 * np.asarray(pair["lags_s"]), pair["cross_correlation"], color="C2")
        ax_r.axvline(0, color="grey", lw=0.6)
        r0 = pair["open_loop_correlation"]
        ax_r.set_title(f"open loop: r(0) = {r0:.3f}", fontsize=9)
    ax_r.set_xlabel("lag (ms)")
    ax_r.set_ylabel("cross-correlation of z_A")
    ax_r.set_ylim(-1.05, 1.05)
    ax_r.grid(alpha=0.3)
    return _save(fig, path)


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

    plt = _pyplot()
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
    plt = _pyplot()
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
    return _save(fig, path)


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
    plt = _pyplot()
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
    return _save(fig, path)


def plot_study_histograms(
    path: Path, values: dict[str, Sequence[float]], percentiles: Sequence[float]
) -> Path:
    """Histograms of Monte Carlo metrics, the ``percentiles`` marked."""
    plt = _pyplot()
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
    return _save(fig, path)


def plot_fixed_vs_redesigned(
    path: Path, fixed: Sequence[float], redesigned: Sequence[float], label: str
) -> Path:
    """Each point's rms reduction with the base point's controller against a controller tuned
    at the point (the diagonal: no loss from keeping the base design)."""
    plt = _pyplot()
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
    return _save(fig, path)


def plot_clearance(path: Path, points: Sequence, rows: Sequence[dict], requirements) -> Path:
    """A design's clearance (``study.clearance``): the spectral radius over stiffness (colour:
    the damping factor; the spillover plant's as crosses), and the distributions of the rms
    reduction, the gain margin and the simultaneous disk margin over the points."""
    plt = _pyplot()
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
    return _save(fig, path)


def plot_robust_methods(
    path: Path, rows: Sequence[dict], required_db: float, shipped: tuple[float, float] | None
) -> Path:
    """Reduction at A against the simultaneous input disk margin (the least with the retained
    and with the spillover plant's modes), one line per robust design family
    (``control_design.robust_methods``); filled markers: stable at every corner of the
    uncertainty set; the shipped design (its per-patch budgets spent) starred."""
    plt = _pyplot()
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
    return _save(fig, path)
