"""The figures the suite reports, each defined once: the command voltage checked against the
actuator rating, the rms reduction and the first-mode PSD peak reduction (Section V, Figs. 9-11
of [1]). Model-based (Lyapunov, exact PSD) and measured (simulation, recordings) figures go
through the same functions, so they are the same figure.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


#: Voltages are judged at 3 sigma: a Gaussian command exceeds it 0.27 % of the time.
SIGMA = 3.0
#: Half-width of the band around the first mode where the PSD peaks are compared (fraction of
#: f1: the closed-loop peak moves a little in frequency).
FIRST_MODE_BAND = 0.3


def three_sigma(rms_V):
    """The voltage judged against the rating: SIGMA times the rms."""
    return SIGMA * rms_V


def rms(x: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Root mean square of measured values (about zero, as the paper's statistics): the
    simulated and the recorded responses and voltages."""
    import numpy as np

    return np.sqrt(np.mean(np.square(x), axis=axis))


def reduction(rms_open: float, rms_closed: float) -> float:
    """Fractional rms reduction at the monitor point, 1 - closed / open."""
    return 1.0 - rms_closed / rms_open


def reduction_pct(rms_open: float, rms_closed: float) -> float:
    """:func:`reduction` in percent, as every report gives it."""
    return 100.0 * reduction(rms_open, rms_closed)


def first_mode_band(f1: float, n: int = 121) -> np.ndarray:
    """``n`` frequencies (Hz) over the first-mode band of :func:`peak_reduction_pct`."""
    import numpy as np

    return np.linspace((1 - FIRST_MODE_BAND) * f1, (1 + FIRST_MODE_BAND) * f1, n)


def peak_reduction_pct(
    f: np.ndarray, g_open: np.ndarray, g_closed: np.ndarray, f1: float
) -> float:
    """Reduction (%) of the PSD maximum within +-FIRST_MODE_BAND of the first mode ``f1``, from
    PSDs on the frequencies ``f`` (an exact PSD on :func:`first_mode_band`, or Welch's)."""
    import numpy as np

    band = np.abs(f - f1) <= FIRST_MODE_BAND * f1 * (1 + 1e-12)  # the band's own edges in
    return float(100 * (1 - g_closed[band].max() / g_open[band].max()))


#: The real-time loop's targets (the plant's figures over a run): a tick applying the previous
#: command instead of the answer to its own sample (stale) at most 0.1 % of ticks, a command
#: missing its deadline at most 0.05 %.
#: Keyed as the SIL summary's figures: (what it is, the largest fraction allowed).
REALTIME_TARGETS = {
    "stale_tick_fraction": ("stale ticks", 1e-3),
    "deadline_miss_fraction": ("deadline misses", 5e-4),
}
