"""Stability margins of the sampled loop that runs: common-mode gain margins and disk margins.

The loop is the one of :func:`sampled_loop.discrete_loop`: the plant sampled at dt (exact ZOH), the
controller's ZOH equivalent (or its discrete design) and ``delay_samples`` of computation delay,
V = K(z) y, y = G(z) z^-d V. Broken at the plant input (the nine actuators) its return ratio is
L_i = -K G z^-d, at the sensor output L_o = -G z^-d K; S = (I + L)^-1.

- **Common-mode gain margins** (:func:`gain_margins`): the factors on every actuator's
  effectiveness at once (the plant's input matrix times g, the controller unchanged) at which
  the loop stops being stable, below and above 1: what a piezo batch or its temperature moves.
- **Disk margins** (balanced skew, Blight, Dailey and Gangsaas, Int. J. Control 1994; Seiler,
  Packard and Gahinet, IEEE CSM 2020): the largest alpha such that every gain-phase change
  f in the disk |(f - 1) / (f + 1)| < alpha / 2 keeps the loop stable, alpha(w) = 1 / mu(S - I/2)
  at each frequency and the margin its minimum over the Nyquist band; gain margin
  (1 + alpha/2) / (1 - alpha/2) both ways and phase margin 2 atan(alpha/2) (alpha = 2/3: +-6 dB,
  +-36.9 deg). *Loop-at-a-time*: one channel perturbed, the others closed, whose sensitivity is
  S's diagonal entry; *simultaneous*: every channel at once, independently (diagonal complex
  perturbations), mu by its upper bound (slycot's AB13MD, as ``control.disk_margins``).

Written here rather than called from ``control.disk_margins`` because the design loop needs the
input and the output side, loop-at-a-time and simultaneous from one frequency response, the
frequency of each minimum refined beyond a grid, and the sampled loop's delay as it runs;
``test_margins.py`` checks it against ``control.disk_margins`` on the same loops.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .sampled_loop import (
    DiscreteController,
    DiscretePlant,
    discrete_loop,
    discretize_controller,
    discretize_plant,
    frequency_response,
)

#: Gain margins are searched to this factor (40 dB) above 1 and its inverse below; beyond, inf.
GAIN_MARGIN_MAX = 100.0
_GAIN_SCAN = 1.25  # the scan's step before the root-finding: a conditionally stable band of a
# narrower width in log gain would be missed


def spectral_radius(dplant: DiscretePlant, dctrl: DiscreteController, delay_samples: int) -> float:
    """Largest |z| of the sampled closed loop (< 1: stable)."""
    loop = discrete_loop(dplant, dctrl, delay_samples)
    return float(np.max(np.abs(np.linalg.eigvals(loop.Phi))))


def _crossing(excess, direction: float) -> float:
    """exp(x) at the first root of ``excess`` from x = 0 along ``direction`` (+1 up, -1 down),
    scanned in steps of :data:`_GAIN_SCAN` and found by Brent's method (scipy) to 1e-6 in log
    g; inf (up) or 0 (down) if none within :data:`GAIN_MARGIN_MAX`."""
    from scipy.optimize import brentq

    step, lo = direction * float(np.log(_GAIN_SCAN)), 0.0
    while excess(lo + step) < 0:
        lo += step
        if abs(lo) >= np.log(GAIN_MARGIN_MAX):
            return float("inf") if direction > 0 else 0.0
    a, b = sorted((lo, lo + step))
    return float(np.exp(brentq(excess, a, b, xtol=1e-6)))


def gain_margins(
    dplant: DiscretePlant, dctrl: DiscreteController, delay_samples: int
) -> tuple[float, float]:
    """(lower, upper) common-mode gain margins: the factors g < 1 and g > 1 on the plant's input
    matrix nearest 1 at which the sampled loop's spectral radius reaches 1 (0 and inf: none
    within :data:`GAIN_MARGIN_MAX`); (nan, nan) if the loop is unstable as it is.

    A scan brackets each crossing and Brent's method finds it: 9 spectral radii for the
    default dlqg's upper margin, where a 30-step bisection took 34."""
    excess = _radius_excess(dplant, dctrl, delay_samples)
    if excess(0.0) >= 0:
        return float("nan"), float("nan")
    return _crossing(excess, -1.0), _crossing(excess, 1.0)


def _radius_excess(dplant: DiscretePlant, dctrl: DiscreteController, delay_samples: int):
    """log g -> spectral radius - 1 of the loop with the plant's input matrix times g."""

    def excess(log_g: float) -> float:
        p = replace(dplant, Gamma=np.exp(log_g) * dplant.Gamma)
        return spectral_radius(p, dctrl, delay_samples) - 1.0

    return excess


def gain_margin(dplant: DiscretePlant, dctrl: DiscreteController, delay_samples: int) -> float:
    """The upper common-mode gain margin alone (:func:`gain_margins`, one search)."""
    excess = _radius_excess(dplant, dctrl, delay_samples)
    if excess(0.0) >= 0:
        return float("nan")
    return _crossing(excess, 1.0)


def gain_db(g: float) -> float | None:
    """20 log10 g (inf for inf, -inf for 0), None for nan (an unstable loop has no margin)."""
    if np.isnan(g):
        return None
    with np.errstate(divide="ignore"):
        return float(20 * np.log10(g))


@dataclass(frozen=True)
class DiskMargin:
    """One disk margin: alpha, its gain (+-dB) and phase (+-deg) margins, and the frequency (Hz)
    where it is least (nan when the loop has no gain there at all)."""

    alpha: float
    freq_hz: float

    @property
    def gain_db(self) -> float:
        """+-dB: (1 + alpha/2) / (1 - alpha/2); inf from alpha = 2 on."""
        a = self.alpha / 2
        return float("inf") if a >= 1 else float(20 * np.log10((1 + a) / (1 - a)))

    @property
    def phase_deg(self) -> float:
        """+-deg: 2 atan(alpha / 2)."""
        return float(np.degrees(2 * np.arctan(self.alpha / 2)))

    def summary(self) -> dict[str, float | None]:
        """The JSON entry (inf as None would lose the verdict: kept as a large number)."""
        return {
            "alpha": _finite(self.alpha),
            "gain_db": _finite(self.gain_db),
            "phase_deg": _finite(self.phase_deg),
            "freq_hz": None if np.isnan(self.freq_hz) else float(self.freq_hz),
        }


def _finite(x: float) -> float:
    """JSON has no infinity: an unbounded margin as 1e308 (larger than any requirement)."""
    return float(min(x, 1e308))


def margin_alpha(gain_db: float) -> float:
    """The disk size alpha whose gain margin is +-``gain_db``: 2 (g - 1) / (g + 1)."""
    g = 10 ** (gain_db / 20)
    return 2 * (g - 1) / (g + 1)


def phase_alpha(phase_deg: float) -> float:
    """The disk size alpha whose phase margin is +-``phase_deg``: 2 tan(phase / 2)."""
    return float(2 * np.tan(np.radians(phase_deg) / 2))


@dataclass(frozen=True)
class LoopMargins:
    """Disk margins of the sampled loop at the plant input and at the sensor output; the
    loop-at-a-time ones are the least over the channels, ``*_channel`` saying which."""

    input_simultaneous: DiskMargin
    input_loop_at_a_time: DiskMargin
    input_channel: int
    output_simultaneous: DiskMargin | None  # None: not computed (a full-state controller)
    output_loop_at_a_time: DiskMargin | None
    output_channel: int

    def summary(self, input_names=None, output_names=None) -> dict[str, object]:
        """JSON entry: each margin's alpha, +-dB, +-deg, frequency; the limiting channels."""

        def name(names, i):
            return names[i] if names is not None else int(i)

        out = {
            "input_simultaneous": self.input_simultaneous.summary(),
            "input_loop_at_a_time": {
                **self.input_loop_at_a_time.summary(),
                "channel": name(input_names, self.input_channel),
            },
            "output_simultaneous": None,
            "output_loop_at_a_time": None,
        }
        if self.output_simultaneous is not None:
            out["output_simultaneous"] = self.output_simultaneous.summary()
            out["output_loop_at_a_time"] = {
                **self.output_loop_at_a_time.summary(),
                "channel": name(output_names, self.output_channel),
            }
        return out


def frequency_grid(dt: float, n: int = 600, f_min: float = 0.02) -> np.ndarray:
    """Log-spaced frequencies (Hz) from ``f_min`` to just below Nyquist."""
    return np.geomspace(f_min, 0.999 * 0.5 / dt, n)


def _responses(dplant: DiscretePlant, dctrl: DiscreteController, delay: int, f: np.ndarray):
    """(G z^-d, K) at the frequencies ``f`` (Hz): (n_f, p, m) and (n_f, m, p)
    (:func:`sampled_loop.frequency_response`)."""
    z = np.exp(2j * np.pi * np.asarray(f, float) * dplant.dt)
    G = frequency_response(dplant.Phi, dplant.Gamma, dplant.C_meas, z)
    G = G * (z**-delay)[:, None, None]
    K = frequency_response(dctrl.Ad, dctrl.Bd, dctrl.Cd, z, dctrl.Dd)
    return G, K


def _mu_diagonal(M: np.ndarray) -> float:
    """Upper bound of mu over diagonal complex scalar perturbations (slycot AB13MD)."""
    from slycot import ab13md

    n = M.shape[0]
    return float(ab13md(np.asarray(M, complex), np.ones(n, int), 2 * np.ones(n, int))[0])


def _mu_curve(S: np.ndarray) -> np.ndarray:
    """mu (:func:`_mu_diagonal`) of each matrix of ``S`` (n_f, n, n) where it can be the
    largest, else its upper bound sigma_max(D S D^-1) (D: one pass of diagonal balancing):
    mu <= that bound, so the frequencies are taken from the highest bound down and mu solved
    until the next bound is under the largest mu found. The maximum is exact; AB13MD's 1.4 ms
    a frequency is spent at a few of them."""
    mag = np.abs(S)
    d = np.sqrt((mag.sum(axis=1) + 1e-300) / (mag.sum(axis=2) + 1e-300))  # row/column balance
    scaled = S * d[:, :, None] / d[:, None, :]
    bound = np.linalg.svd(scaled, compute_uv=False)[:, 0]
    out = bound.copy()
    best = 0.0
    for i in np.argsort(-bound):
        if bound[i] <= best:
            break
        out[i] = _mu_diagonal(S[i])
        best = max(best, out[i])
    return out


def _sides(G: np.ndarray, K: np.ndarray):
    """The balanced sensitivities S - I/2 at the input (m x m) and the output (p x p)."""
    m, p = K.shape[1], G.shape[1]
    Li = -K @ G  # (n_f, m, m)
    Lo = -G @ K  # (n_f, p, p)
    Si = np.linalg.inv(np.eye(m) + Li) - 0.5 * np.eye(m)
    So = np.linalg.inv(np.eye(p) + Lo) - 0.5 * np.eye(p)
    return Si, So


def loop_margins(
    dplant: DiscretePlant,
    dctrl: DiscreteController,
    delay_samples: int,
    freq_hz: np.ndarray | None = None,
    refine: int = 24,
    output: bool = True,
) -> LoopMargins:
    """Disk margins (module docstring) of the sampled loop over ``freq_hz`` (default
    :func:`frequency_grid`), each minimum refined on ``refine`` points between its grid
    neighbours (a lightly damped loop's peak falls between grid points).

    The loop must be stable: a disk margin measures how far a stable loop is from instability.
    """
    f = frequency_grid(dplant.dt) if freq_hz is None else np.asarray(freq_hz, float)
    G, K = _responses(dplant, dctrl, delay_samples, f)
    Si, So = _sides(G, K)

    def worst(curve_of, grid_values):
        """(largest value, its frequency): the grid's, or finer between its neighbours."""
        i = int(np.argmax(grid_values))
        fine = np.geomspace(f[max(i - 1, 0)], f[min(i + 1, len(f) - 1)], refine)
        values = curve_of(fine)
        j = int(np.argmax(values))
        if values[j] > grid_values[i]:
            return float(values[j]), float(fine[j])
        return float(grid_values[i]), float(f[i])

    def sensitivity(fs, side):
        g, k = _responses(dplant, dctrl, delay_samples, fs)
        return _sides(g, k)[side]

    def simultaneous(side, S):
        peak, fk = worst(lambda fs: _mu_curve(sensitivity(fs, side)), _mu_curve(S))
        return DiskMargin(1.0 / peak if peak > 0 else float("inf"), fk)

    def loop_at_a_time(side, S):
        diag = np.abs(np.diagonal(S, axis1=1, axis2=2))  # (n_f, channels)
        ch = int(np.argmax(diag.max(axis=0)))
        peak, fk = worst(
            lambda fs: np.abs(np.diagonal(sensitivity(fs, side), axis1=1, axis2=2))[:, ch],
            diag[:, ch],
        )
        return DiskMargin(1.0 / peak if peak > 0 else float("inf"), fk), ch

    in_one, in_ch = loop_at_a_time(0, Si)
    if output:
        out_one, out_ch = loop_at_a_time(1, So)
        out_sim = simultaneous(1, So)
    else:  # a full-state controller's "sensors" are the states: no output to perturb
        out_one, out_ch, out_sim = None, -1, None
    return LoopMargins(
        input_simultaneous=simultaneous(0, Si),
        input_loop_at_a_time=in_one,
        input_channel=in_ch,
        output_simultaneous=out_sim,
        output_loop_at_a_time=out_one,
        output_channel=out_ch,
    )


@dataclass(frozen=True)
class SensitivityCurves:
    """Largest singular values of the input sensitivity S_i and complementary sensitivity
    T_i = I - S_i over frequency, and the simultaneous input disk size alpha(f)."""

    freq_hz: np.ndarray
    S_max: np.ndarray
    T_max: np.ndarray
    alpha: np.ndarray


def sensitivity_curves(
    dplant: DiscretePlant, dctrl: DiscreteController, delay_samples: int, freq_hz: np.ndarray
) -> SensitivityCurves:
    """What the margin plot shows (:func:`analysis.loop_plots.plot_margins`)."""
    balanced, _ = _sides(*_responses(dplant, dctrl, delay_samples, freq_hz))
    m = balanced.shape[1]
    S = balanced + 0.5 * np.eye(m)
    T = np.eye(m) - S
    alpha = np.array([1.0 / _mu_diagonal(s) for s in balanced])
    return SensitivityCurves(
        freq_hz=np.asarray(freq_hz, float),
        S_max=np.linalg.svd(S, compute_uv=False)[:, 0],
        T_max=np.linalg.svd(T, compute_uv=False)[:, 0],
        alpha=alpha,
    )


class SampledMargins:
    """The margins of designs on the sampled loop at ``dt`` with ``delay_samples``, the plant and
    the controller sampled as :class:`sampled_loop.SampledEvaluation` samples them (the margins are
    those of the loop's dynamics: no sensor-noise register)."""

    def __init__(self, dt: float, delay_samples: int) -> None:
        self.dt, self.delay_samples = dt, delay_samples

    def sampled(self, plant, controller) -> tuple[DiscretePlant, DiscreteController]:
        """(plant, controller) sampled at ``dt``."""
        return (
            discretize_plant(plant, controller, self.dt),
            discretize_controller(controller, self.dt),
        )

    def gain_margin(self, plant, controller) -> float:
        """The upper common-mode gain margin (:func:`gain_margin`)."""
        return gain_margin(*self.sampled(plant, controller), self.delay_samples)

    def gain_margins(self, plant, controller) -> tuple[float, float]:
        """(lower, upper) common-mode gain margins (:func:`gain_margins`)."""
        return gain_margins(*self.sampled(plant, controller), self.delay_samples)

    def disk_margins(self, plant, controller, output: bool = True) -> LoopMargins:
        """Input and, with ``output``, output disk margins (:func:`loop_margins`; the input
        side only for a full-state controller)."""
        return loop_margins(
            *self.sampled(plant, controller),
            self.delay_samples,
            output=output and not controller.full_state,
        )

    def spectral_radius(self, plant, controller) -> float:
        """Largest |z| of the sampled closed loop."""
        return spectral_radius(*self.sampled(plant, controller), self.delay_samples)

    def sensitivity_curves(self, plant, controller, freq_hz: np.ndarray) -> SensitivityCurves:
        """What the margin plot shows (:func:`sensitivity_curves`)."""
        return sensitivity_curves(*self.sampled(plant, controller), self.delay_samples, freq_hz)
