"""Figures of the designs and the closed loop: the trade-off, the margins, time histories and
PSDs of a simulation or a recording, the placement, latency and the two fins of a twin run."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .figure import planform, pyplot, save, save_data


def plot_tradeoff(
    path: Path,
    curves: dict[str, Sequence],
    chosen: dict[str, tuple[float, float]],
    voltage_limit: float,
) -> Path:
    """rms reduction at A against the largest 3-sigma patch voltage, per controller."""
    plt = pyplot()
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
    return save(fig, path)


def plot_margins(path: Path, curves, required_db: float, mode_hz: np.ndarray, name: str) -> Path:
    """The sampled loop's input sensitivity sigma_max(S_i) and complementary sensitivity
    sigma_max(T_i) over frequency, and the simultaneous disk size alpha(f) with its least value
    (the disk margin) and the requirement marked (``control_design.margins.SensitivityCurves``)."""
    plt = pyplot()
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
    return save(fig, path)


def plot_displacement(
    path: Path, t: np.ndarray, open_loop: np.ndarray, closed_loop: np.ndarray
) -> Path:
    """Displacement at A, control off and on (Fig. 8 of [1])."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.plot(t, 1e3 * open_loop, lw=0.6, label="control off")
    ax.plot(t, 1e3 * closed_loop, lw=0.6, label="control on")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("z_A (mm)")
    ax.grid(alpha=0.3)
    ax.legend()
    return save(fig, path)


def plot_voltages(path: Path, t: np.ndarray, V: np.ndarray) -> Path:
    """Voltages of actuators 1-3, 4-6, 7-9 (Figs. 9-11 of [1])."""
    plt = pyplot()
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
    return save(fig, path)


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

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    series = []
    for label, z in (("open", z_open), ("closed", z_closed)):
        f, G = scipy.signal.welch(z, fs=1 / dt, nperseg=min(len(z), 4096))
        (line,) = ax.semilogy(f, G / 2, lw=0.8, label=f"{label} loop (simulated)")
        series += [
            {"name": f"{label} loop (simulated)", "x": f, "y": G / 2},
            {"name": f"{label} loop (exact)", "x": f_exact, "y": exact[label], "dash": "dash"},
        ]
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
    save_data(path, series, "frequency (Hz)", "S_zz (m^2 s/rad, two-sided)")
    return save(fig, path)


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
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    planform(ax, outline, patches, {})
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
    return save(fig, path)


def plot_replay_displacement(
    path: Path, t: np.ndarray, z: np.ndarray, switch_s: float | None, settle_s: float
) -> Path:
    """Recorded displacement at A, open and closed loop coloured, the switch marked and the
    settling intervals left out of the statistics shaded."""
    plt = pyplot()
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
    return save(fig, path)


def plot_replay_psd(
    path: Path,
    f: np.ndarray,
    spectra: dict[str, np.ndarray],
    first_mode_hz: float | None,
) -> Path:
    """Welch PSDs of the recorded z_A per segment (one-sided), the first mode marked."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for label, g in spectra.items():
        ax.semilogy(f[1:], g[1:], lw=0.8, label=label)  # no DC bin: the mean is removed
    keep = (f > 0) & (f <= 200.0)
    series = [{"name": label, "x": f[keep], "y": g[keep]} for label, g in spectra.items()]
    save_data(path, series, "frequency (Hz)", "G_zz (m^2/Hz, one-sided)")
    if first_mode_hz is not None:
        ax.axvline(
            first_mode_hz, color="grey", lw=0.8, ls=":", label=f"first mode {first_mode_hz:.2f} Hz"
        )
    ax.set_xlim(0, min(f[-1], 200.0))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("G_zz (m^2/Hz, one-sided)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save(fig, path)


def plot_latency_histogram(path: Path, latencies_s: np.ndarray, p50: float, p99: float) -> Path:
    """Histogram of round-trip latencies (log counts) with the median and 99th percentile."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    counts, edges, _ = ax.hist(1e3 * latencies_s, bins=100, log=True, color="C0")
    centres = 0.5 * (edges[1:] + edges[:-1])
    series = [{"name": "commands", "x": centres, "y": counts}]
    save_data(path, series, "sensor sample to command, as recorded (ms)", "commands", kind="bars")
    for value, label, ls in ((p50, "p50", "--"), (p99, "p99", ":")):
        ax.axvline(1e3 * value, color="k", ls=ls, lw=1.0, label=f"{label} {1e3 * value:.3g} ms")
    ax.set_xlabel("sensor sample to command, as recorded (ms)")
    ax.set_ylabel("commands")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save(fig, path)


def plot_inter_fin(path: Path, fins: dict[str, tuple[np.ndarray, np.ndarray]], pair: dict) -> Path:
    """Twin tails: each fin's z_A over plant time, and the open-loop cross-correlation of the
    two (``replay.inter_fin``) against the lag."""
    plt = pyplot()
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
    return save(fig, path)
