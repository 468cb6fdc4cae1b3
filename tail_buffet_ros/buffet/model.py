"""The buffet stage of a tail config: target cross-PSD, POD, fitted filters, modal buffet input.

:func:`build_buffet_model` is what the control and simulation stages call. The filter fit is
cached by a hash of the sections that define the target spectrum (and the file's bytes when the
spectrum is measured).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..exceptions import DataFileError
from ..io import cache
from ..config.tail import TailConfig
from ..quality import warn
from .psd_file import check_rms_force, read_cross_spectrum
from .filters import BuffetFilter, fit_filters, psd_error
from .pod import PODModes, cached_pod, pod_key
from .spectra import CrossSpectrum, synthetic_cross_spectrum

log = logging.getLogger(__name__)

#: The largest relative PSD error of the fitted filters that still stands for the target (the
#: default tail's: 3.3 %; a spectrum with its energy at one frequency fitted to 100 %).
PSD_ERROR_TOLERANCE = 0.25
#: How far (relative) a measured file's first and last frequencies may lie inside the band's
#: ends (a file written with a few digits of 2 pi f).
BAND_COVERAGE_TOL = 1e-3


@dataclass(frozen=True)
class BuffetModel:
    """Target S_FF on the band, its POD, the filters and the fit error (two-sided, rad/s)."""

    spectrum: CrossSpectrum
    modes: PODModes
    filters: BuffetFilter
    psd_rel_error: float
    #: The filters' cache key (chained from the spectrum itself: what later stages chain).
    key: str = ""

    @property
    def n_states(self) -> int:
        """Dimension of X_w."""
        return self.filters.A_w.shape[0]


def target_spectrum(config: TailConfig) -> CrossSpectrum:
    """The configured S_FF on the band grid: synthetic model or a measured file.

    A file is checked against the config too: its key points on the fin (planform, within the
    thickness) and distinct, its frequencies spanning ``buffet.band_hz`` with at least 16
    inside, and each point's rms force inside the band within the file's allowed range.
    """
    b = config.buffet
    if b.source == "synthetic":
        omega = 2 * np.pi * np.linspace(b.band_hz[0], b.band_hz[1], b.n_frequencies)
        return synthetic_cross_spectrum(
            config.geometry,
            b.synthetic,
            b.points.n_chord,
            b.points.n_span,
            config.aero.airspeed,
            config.aero.dynamic_pressure,
            omega,
        )
    spectrum = read_cross_spectrum(b.file)
    half_thickness = 0.5 * config.geometry.thickness
    for i, (x, y, z) in enumerate(spectrum.points):
        if not config.geometry.contains(x, y, tol=1e-6):
            raise DataFileError(
                f"buffet file {b.file}: key point {i} at x = {x}, y = {y} lies "
                f"outside the planform of the config; allowed: (x, y) on the planform (m)"
            )
        # (x, z, y) in aircraft axes puts every point at the root and on the planform
        if abs(z) > half_thickness + 1e-6:
            raise DataFileError(
                f"buffet file {b.file}: key point {i} at z = {z:g} m lies off the fin; "
                f"allowed: |z| <= geometry.thickness / 2 = {half_thickness:g} m"
            )
    _, first, inverse = np.unique(spectrum.points, axis=0, return_index=True, return_inverse=True)
    first_of = first[inverse.ravel()]  # the first point at each point's location
    repeated = np.flatnonzero(first_of != np.arange(spectrum.n_points))
    if repeated.size:
        j = int(repeated[0])
        i = int(first_of[j])
        raise DataFileError(
            f"buffet file {b.file}: key points {i} and {j} coincide at "
            f"{spectrum.points[j].tolist()}; allowed: distinct points"
        )
    lo, hi = 2 * np.pi * np.array(b.band_hz)
    w = spectrum.omega
    # A file that stops short of the band leaves the filters to extrapolate over modes (and is
    # how omega in Hz instead of rad/s shows: the band's top is 2 pi beyond the file's).
    if w[0] > lo * (1 + BAND_COVERAGE_TOL) or w[-1] < hi * (1 - BAND_COVERAGE_TOL):
        raise DataFileError(
            f"buffet file {b.file}: omega covers {w[0] / (2 * np.pi):.4g} .. "
            f"{w[-1] / (2 * np.pi):.4g} Hz, not all of buffet.band_hz = {list(b.band_hz)}; "
            "allowed: a file whose frequencies (rad/s) span the band, or a band within them"
        )
    inside = (w >= lo) & (w <= hi)
    if inside.sum() < 16:
        raise DataFileError(
            f"buffet file {b.file}: only {int(inside.sum())} frequencies inside "
            f"buffet.band_hz = {list(b.band_hz)}; allowed: at least 16"
        )
    # the file's rms was checked over all its frequencies, the loads are those inside the band
    check_rms_force(
        b.file, w[inside], spectrum.S[inside], f" inside buffet.band_hz = {list(b.band_hz)}"
    )
    return CrossSpectrum(
        omega=spectrum.omega[inside],
        S=spectrum.S[inside],
        points=spectrum.points,
        areas=spectrum.areas,
    )


def buffet_cache_key(spectrum: CrossSpectrum, energy_fraction: float, order: int) -> str:
    """The key of the filters: fitted to the POD modes of ``spectrum`` (its key, so a new POD
    refits them) at ``order``."""
    return cache.key("buffet", pod_key(spectrum, energy_fraction), str(order))


def _of_modes(filters: BuffetFilter, n_modes: int) -> BuffetFilter:
    """``filters`` if they have one filter per POD mode (else ValueError: rebuilt)."""
    if filters.denominators.shape[0] != n_modes:
        raise ValueError(f"{filters.denominators.shape[0]} filters for {n_modes} POD modes")
    return filters


def build_buffet_model(config: TailConfig) -> BuffetModel:
    """Target spectrum, POD and (cached) filters of ``config``."""
    b = config.buffet
    spectrum = target_spectrum(config)
    modes = cached_pod(spectrum, b.energy_fraction)
    key = buffet_cache_key(spectrum, b.energy_fraction, b.filter_order)
    filters = cache.cached(
        "buffet",
        key,
        lambda: fit_filters(modes, b.filter_order),
        BuffetFilter.to_arrays,
        lambda a: _of_modes(BuffetFilter.from_arrays(a), modes.n_modes),
    )
    with np.errstate(all="raise"):
        try:
            error = psd_error(spectrum.S, filters.cross_spectrum(spectrum.omega))
        except FloatingPointError:
            error = float("nan")
    if not np.isfinite(error):
        raise DataFileError(
            "buffet: the fitted filters' PSD error is not finite (the spectrum's level or shape "
            "is beyond what the rational fit can represent); check buffet.file or the "
            "synthetic spectrum's settings"
        )
    if error > PSD_ERROR_TOLERANCE:
        warn(
            f"buffet: the filters fit the target cross-PSD to {100 * error:.1f} % (tolerance "
            f"{100 * PSD_ERROR_TOLERANCE:.0f} %): the buffet load is not represented; raise "
            "buffet.filter_order or check the spectrum (energy at few frequencies cannot be "
            "fitted by stable rational filters)"
        )
    log.info(
        "buffet: %d key points, %d POD modes (%.1f %% energy), order-%d filters, PSD error "
        "%.2f %%",
        spectrum.n_points,
        modes.n_modes,
        100 * modes.retained_energy,
        b.filter_order,
        100 * error,
    )
    return BuffetModel(
        spectrum=spectrum, modes=modes, filters=filters, psd_rel_error=error, key=key
    )
