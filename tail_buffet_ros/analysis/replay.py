"""Replay analysis of a recorded SIL run (:func:`analyze`, read by :mod:`.recording`): the
segments before and after control switched on, rms and PSD reductions at the monitor point, the
commands matched to the samples they answer (losses, latency), the plant's own fractions, and
the correlation of two fins.

Times are plant (sim) time from the stamps; latencies come from the log times, i.e. when the
recorder received each message.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from .. import interface
from ..metrics import peak_reduction_pct, reduction_pct, rms
from .recording import (
    MonitorSeries,
    Recording,
    Stamped,
    first_per_stamp,
    parse_value,
)

log = logging.getLogger(__name__)

PLANT_NODE, RECORDER_NODE = interface.PLANT_NODE, interface.RECORDER_NODE

#: Shortest segment (s) whose rms is reported; a shorter one says more about its transient.
MIN_SEGMENT_S = 1.0
#: Sensor samples at the end of a record that may lack their command only because the recorder
#: stopped first; they are not counted as lost.
END_MARGIN_SAMPLES = 10
#: The first mode is the highest open-loop PSD peak below this frequency (Hz).
FIRST_MODE_MAX_HZ = 20.0
#: Welch segment length (samples), capped by the shorter of the two segments.
NPERSEG = 4096


@dataclass
class Analysis:
    """The summary of a recording and the arrays its plots need."""

    summary: dict[str, Any]
    monitor: MonitorSeries
    switch_s: float | None
    settle_s: float
    latencies_s: np.ndarray
    psd: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    first_mode_hz: float | None


# -- statistics ----------------------------------------------------------------------------------
def sample_rate(stamps_ns: np.ndarray, metadata: dict[str, str]) -> float:
    """The plant rate (Hz): metadata ``rate_hz`` when it is a positive number, else from the
    median stamp step (robust to a few gaps)."""
    value = parse_value(metadata.get("rate_hz", ""))
    if isinstance(value, float) and value > 0:
        return value
    steps = np.diff(stamps_ns)
    if steps.size == 0 or np.median(steps) <= 0:
        raise ValueError("need at least two distinct stamps to tell the sample rate")
    return 1e9 / float(np.median(steps))


def switch_time(t: np.ndarray, V: np.ndarray) -> float | None:
    """Time of the first sample whose applied voltages are not all exactly zero (control on)."""
    on = np.flatnonzero(np.any(V != 0.0, axis=1))
    return float(t[on[0]]) if on.size else None


def segments(
    t: np.ndarray, switch_s: float | None, settle_s: float
) -> tuple[np.ndarray, np.ndarray | None]:
    """Masks of the open segment [t_0 + settle, switch) and the closed one [switch + settle,
    end]; no closed segment without a switch."""
    open_mask = (t >= t[0] + settle_s) & (t < (np.inf if switch_s is None else switch_s))
    closed_mask = None if switch_s is None else t >= switch_s + settle_s
    return open_mask, closed_mask


def long_enough(mask: np.ndarray | None, rate_hz: float, label: str) -> bool:
    """Whether a segment lasts MIN_SEGMENT_S or more; a warning when it exists but is shorter."""
    if mask is None:
        return False
    duration = np.count_nonzero(mask) / rate_hz
    if duration < MIN_SEGMENT_S:
        log.warning(
            "%s segment lasts %.3g s (< %g s): its statistics are null",
            label,
            duration,
            MIN_SEGMENT_S,
        )
        return False
    return True


def missing_samples(stamps_ns: np.ndarray, rate_hz: float) -> int:
    """Sample indices k = t rate absent between the first and last received sample."""
    if stamps_ns.size == 0:
        return 0
    k = np.unique(np.round(stamps_ns * (rate_hz * 1e-9)).astype(np.int64))
    return int(k[-1] - k[0] + 1 - k.size)


#: Commands stamped this far past the last sample answer none of the run's samples.
WATCHDOG_MARGIN_NS = 1_000_000_000


def command_matching(sensors: Stamped, commands: Stamped) -> dict[str, Any]:
    """Commands against the sensor samples they answer (matched by exact stamp).

    Returns ``latencies_s``: for each answered sample, log time of its first command minus log
    time of the sample (both as the recorder saw them: a round trip through the controller);
    ``lost``: samples without a command, except the last END_MARGIN_SAMPLES; ``duplicates``:
    further commands for an answered sample (re-sent answers); ``watchdog``: commands stamped
    outside the span of the samples' stamps (the watchdog's zeros, stamped with the controller's
    own clock, answer no sample); ``unmatched``: the others whose stamp is no sensor sample
    (anomalies).
    """
    s_idx = first_per_stamp(sensors.stamps_ns, sensors.log_ns)
    c_idx = first_per_stamp(commands.stamps_ns, commands.log_ns)
    s_stamps, c_stamps = sensors.stamps_ns[s_idx], commands.stamps_ns[c_idx]
    _, i_s, i_c = np.intersect1d(s_stamps, c_stamps, assume_unique=True, return_indices=True)
    latencies = (commands.log_ns[c_idx[i_c]] - sensors.log_ns[s_idx[i_s]]) * 1e-9
    answered = np.isin(commands.stamps_ns, s_stamps)
    considered = s_stamps[: max(len(s_stamps) - END_MARGIN_SAMPLES, 0)]
    if s_stamps.size:
        outside = (commands.stamps_ns < s_stamps.min()) | (
            commands.stamps_ns > s_stamps.max() + WATCHDOG_MARGIN_NS
        )
    else:
        outside = np.ones(commands.stamps_ns.shape, dtype=bool)
    return {
        "latencies_s": latencies,
        "lost": int(np.count_nonzero(~np.isin(considered, c_stamps))),
        "duplicates": int(np.count_nonzero(answered) - i_c.size),
        "watchdog": int(np.count_nonzero(~answered & outside)),
        "unmatched": int(np.count_nonzero(~answered & ~outside)),
    }


def plant_fractions(plant: dict[str, Any]) -> dict[str, float | None]:
    """The plant's stale-command ticks (the previous command applied) and deadline misses as
    fractions of its samples, from its last diagnostics (None where it did not report them)."""
    try:
        n = float(plant["samples"])
    except (KeyError, TypeError, ValueError):
        n = 0.0
    out = {}
    for key, counter in (
        ("stale_tick_fraction", "missed_commands"),
        ("deadline_miss_fraction", "deadline_misses"),
    ):
        try:
            out[key] = float(plant[counter]) / n if n > 0 else None
        except (KeyError, TypeError, ValueError):
            out[key] = None
    return out


def welch_segments(
    z_open: np.ndarray, z_closed: np.ndarray, rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-sided Welch PSDs (m^2/Hz) of both segments with the same segment length, so their
    peaks compare at the same resolution: (f, G_open, G_closed)."""
    nperseg = min(NPERSEG, z_open.size, z_closed.size)
    f, g_open = scipy.signal.welch(z_open, fs=rate_hz, nperseg=nperseg)
    _, g_closed = scipy.signal.welch(z_closed, fs=rate_hz, nperseg=nperseg)
    return f, g_open, g_closed


def first_mode(
    f: np.ndarray, g_open: np.ndarray, max_hz: float = FIRST_MODE_MAX_HZ
) -> float | None:
    """Frequency of the highest open-loop PSD peak (a local maximum) below ``max_hz``."""
    below = f < max_hz
    peaks, _ = scipy.signal.find_peaks(g_open[below])
    return float(f[peaks[np.argmax(g_open[peaks])]]) if peaks.size else None


def _optional(x: Any) -> float | None:
    return None if x is None else float(x)


def analyze(rec: Recording, settle_s: float, switch_s: float | None = None) -> Analysis:
    """Statistics of a recording: rms at the monitor point before and after the switch to closed
    loop (after ``settle_s`` each), voltages, PSD peak of the first mode, command losses and
    round-trip latency, the nodes' last diagnostics. ``switch_s`` (plant time) overrides the
    detected switch (the first nonzero applied voltage)."""
    if not settle_s >= 0:
        raise ValueError(f"settle time {settle_s} s must be >= 0")
    m = rec.monitor
    rate = sample_rate(m.stamps_ns, rec.metadata)
    switch = switch_time(m.t, m.V) if switch_s is None else float(switch_s)
    if switch is None:
        log.info("no nonzero applied voltage: open loop only")
    open_mask, closed_mask = segments(m.t, switch, settle_s)
    has_open = long_enough(open_mask, rate, "open-loop")
    has_closed = long_enough(closed_mask, rate, "closed-loop")
    rms_open = float(rms(m.z[open_mask])) if has_open else None
    rms_closed = float(rms(m.z[closed_mask])) if has_closed else None
    psd = f1 = peak_pct = None
    if has_open and has_closed:
        psd = welch_segments(m.z[open_mask], m.z[closed_mask], rate)
        f1 = first_mode(psd[0], psd[1])
        peak_pct = None if f1 is None else peak_reduction_pct(*psd, f1)
    cmd = command_matching(rec.sensors, rec.commands)
    lat = cmd["latencies_s"]
    p50, p99 = np.percentile(lat, [50, 99]) if lat.size else (None, None)
    has_sensors = rec.sensors.stamps_ns.size > 0
    summary = {
        "file": str(rec.path),
        "rms_open": rms_open,
        "rms_closed": rms_closed,
        "reduction_pct": (
            reduction_pct(rms_open, rms_closed) if rms_open and rms_closed is not None else None
        ),
        "first_mode_hz": f1,
        "first_mode_psd_peak_reduction_pct": peak_pct,
        "max_abs_voltage": float(np.max(np.abs(m.V))),
        "monitor_point": m.point,
        "patches": m.patches,
        "rms_voltage": ([float(v) for v in rms(m.V[closed_mask], axis=0)] if has_closed else None),
        "switch_time_s": switch,
        "settle_s": float(settle_s),
        "duration_s": float(m.t[-1] - m.t[0] + 1 / rate),
        "rate_hz": rate,
        "n_samples": int(m.t.size),
        "latency_p50_s": _optional(p50),
        "latency_p99_s": _optional(p99),
        "latency_max_s": float(lat.max()) if lat.size else None,
        "answered_samples": int(lat.size),
        "lost_commands": cmd["lost"] if has_sensors else None,
        "missing_samples": missing_samples(rec.sensors.stamps_ns, rate) if has_sensors else None,
        "duplicate_commands": cmd["duplicates"],
        "watchdog_commands": cmd["watchdog"],
        "unmatched_commands": cmd["unmatched"],
        **plant_fractions(rec.diagnostics.get(PLANT_NODE, {})),
        "messages": dict(sorted(rec.messages.items())),
        "skipped_messages": int(sum(rec.skipped.values())),
        "diagnostics": rec.diagnostics,
        "diagnostic_status": rec.diagnostic_status,
        "metadata": rec.metadata,
    }
    return Analysis(summary, m, switch, float(settle_s), lat, psd, f1)


#: Lags (s) of the inter-fin cross-correlation function.
MAX_LAG_S = 0.2


def inter_fin(a: Analysis, b: Analysis) -> dict[str, Any]:
    """How two fins' responses at their monitor points go together (twin tails): over the
    samples both recorded (same plant stamps), the correlation coefficient of z in the open
    and the closed segment of ``a`` (same settle time), and the open segment's normalised
    cross-correlation r(lag) = E[z_a(t) z_b(t + lag)] / (sigma_a sigma_b) for |lag| <= 0.2 s
    (its largest value and lag: a vortex reaching one fin first shows as a lag)."""
    common, ia, ib = np.intersect1d(a.monitor.stamps_ns, b.monitor.stamps_ns, return_indices=True)
    t, za, zb = common * 1e-9, a.monitor.z[ia], b.monitor.z[ib]
    open_mask, closed_mask = segments(t, a.switch_s, a.settle_s)

    def corr(mask) -> float | None:
        if mask is None or mask.sum() < 3 or not (np.std(za[mask]) and np.std(zb[mask])):
            return None
        return float(np.corrcoef(za[mask], zb[mask])[0, 1])

    out: dict[str, Any] = {
        "common_samples": int(common.size),
        "open_loop_correlation": corr(open_mask),
        "closed_loop_correlation": corr(closed_mask),
        "lags_s": [],
        "cross_correlation": [],
    }
    x, y = za[open_mask], zb[open_mask]
    if x.size >= 3 and np.std(x) and np.std(y):
        rate = a.summary["rate_hz"]
        n_lag = min(int(MAX_LAG_S * rate), x.size - 1)
        x, y = (x - x.mean()) / x.std(), (y - y.mean()) / y.std()
        full = scipy.signal.correlate(y, x, mode="full", method="fft") / x.size
        mid = x.size - 1
        r = full[mid - n_lag : mid + n_lag + 1]
        lags = np.arange(-n_lag, n_lag + 1) / rate
        k = int(np.argmax(r))
        out.update(
            lags_s=[float(v) for v in lags],
            cross_correlation=[float(v) for v in r],
            peak_cross_correlation=float(r[k]),
            peak_lag_s=float(lags[k]),
        )
    return out
