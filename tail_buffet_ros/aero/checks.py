"""Checks on the aerodynamic stage's results, each a :func:`~tail_buffet_ros.quality.warn` when
it fails: the GAF table covers the retained modes, the rational fit (Eq. 21) is within its
tolerance, the state-space flutter and divergence speeds (Eq. 27) agree with the p-k solution
on the tabulated GAFs and with the static divergence of K - q A0, two routes that share no fit,
and the modal truncation does not move the p-k flutter speed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..config.tail import TailConfig
from ..parallel import in_background
from ..quality import warn
from ..structure.modal import Structure
from .aeroelastic import PKResult, StabilitySweep, pk_solution
from .gaf import GAFTable, gaf_table, lowest_speed
from .rfa import RationalApproximation

#: Largest relative difference of the state-space and p-k flutter speeds (and of the two
#: divergence speeds) that is reported as agreement.
AGREEMENT = 0.03


def _k(freq_hz: float, b_ref: float, speed: float) -> float:
    return 2 * np.pi * freq_hz * b_ref / speed


def table_coverage(config: TailConfig, mode_freq_hz: np.ndarray, table: GAFTable) -> None:
    """The retained modes' reduced frequencies at the ends of the speeds of interest against
    the table's k range: the highest mode at the lowest speed, the lowest at the sweep's top."""
    v_low, v_high = lowest_speed(config), config.aero.sweep.v_max
    k_high = _k(float(np.max(mode_freq_hz)), table.b_ref, v_low)
    k_low = _k(float(np.min(mode_freq_hz)), table.b_ref, v_high)
    k_min, k_max = float(table.k.min()), float(table.k.max())
    if k_high > k_max * (1 + 1e-9):
        warn(
            f"aero: the highest retained mode ({np.max(mode_freq_hz):.1f} Hz) has k = "
            f"{k_high:.3g} at {v_low:g} m/s, above the table's k_max = {k_max:.3g}: the fit "
            "extrapolates there; set aero.reduced_frequencies.k_max to auto or raise it"
        )
    if k_low < k_min * (1 - 1e-9):
        warn(
            f"aero: the lowest mode ({np.min(mode_freq_hz):.1f} Hz) has k = {k_low:.3g} at "
            f"the sweep's {v_high:g} m/s, below the table's k_min = {k_min:.3g}; lower "
            "aero.reduced_frequencies.k_min"
        )


def fit_tolerance(config: TailConfig, fit: RationalApproximation) -> None:
    """Warn when the configured fit stayed above ``aero.rfa.tolerance``."""
    r = config.aero.rfa
    if fit.rel_error > r.tolerance:
        warn(
            f"aero: the {fit.method} fit's weighted error is {100 * fit.rel_error:.2f} % with "
            f"{fit.n_lag} lags, above aero.rfa.tolerance = {100 * r.tolerance:g} % (lags tried "
            f"{r.n_lag}-{r.max_lag}): the state space misrepresents the GAFs; raise "
            "aero.rfa.max_lag or narrow aero.reduced_frequencies"
        )


def _relative(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def flutter_agreement(
    config: TailConfig,
    table: GAFTable,
    sweep: StabilitySweep,
    pk: PKResult,
    static_divergence: float | None,
) -> dict[str, Any]:
    """Compare the state-space sweep with p-k (first instability) and with static divergence,
    and place the flutter frequency in the fitted k range; returns the numbers compared."""
    s = config.aero.sweep
    out: dict[str, Any] = {"tolerance": AGREEMENT}
    # p-k follows the oscillatory roots only: it is compared with the state space's flutter, or
    # with the speed the state space stays stable to when it diverges first or not at all.
    flutter, pk_speed = sweep.flutter_speed, pk.flutter_speed
    stable_to = sweep.divergence_speed or s.v_max
    if flutter is not None and pk_speed is not None:
        apart = out["speed_difference"] = _relative(flutter, pk_speed)
        if apart > AGREEMENT:
            warn(
                f"aero: the state space flutters at {flutter:.1f} m/s, p-k on the same GAFs "
                f"at {pk_speed:.1f} m/s ({100 * apart:.1f} % apart, more than "
                f"{100 * AGREEMENT:g} %): check the fit (aero.rfa) and the k range"
            )
    elif flutter is not None:
        warn(
            f"aero: the state space flutters at {flutter:.1f} m/s, p-k finds no flutter up to "
            f"{s.v_max:g} m/s: the two flutter methods disagree"
        )
    elif pk_speed is not None and pk_speed < stable_to:
        warn(
            f"aero: p-k finds flutter at {pk_speed:.1f} m/s, the state space none up to "
            f"{stable_to:g} m/s: the two flutter methods disagree"
        )
    if sweep.flutter_speed is not None:
        k_f = _k(sweep.flutter_frequency_hz, table.b_ref, sweep.flutter_speed)
        out["flutter_k"] = k_f
        if not table.k.min() <= k_f <= table.k.max():
            warn(
                f"aero: the flutter frequency {sweep.flutter_frequency_hz:.1f} Hz at "
                f"{sweep.flutter_speed:.1f} m/s is k = {k_f:.3g}, outside the fitted range "
                f"{table.k.min():.3g}-{table.k.max():.3g}: the fit is extrapolated there"
            )
    # The sweep stops at its first instability: divergence is comparable only below it.
    expected = (
        static_divergence
        if static_divergence is not None
        and s.v_min <= static_divergence <= s.v_max
        and (sweep.flutter_speed is None or static_divergence < sweep.flutter_speed)
        else None
    )
    if expected is not None or sweep.divergence_speed is not None:
        got = sweep.divergence_speed
        if got is not None and expected is not None:
            out["divergence_difference"] = _relative(got, expected)
        if got is None or expected is None or out["divergence_difference"] > AGREEMENT:
            warn(
                f"aero: state-space divergence at {_shown(got)}, static divergence of K - q A0 "
                f"at {_shown(static_divergence)}: they disagree"
            )
    return out


def all_modes_pk(config: TailConfig, structure: Structure, speeds: np.ndarray) -> PKResult | None:
    """p-k with every computed mode (``modal.n_modes_computed``; cached), None if those are
    the retained ones."""
    n_all = config.modal.n_modes_computed
    if n_all <= config.modal.n_modes:
        return None
    table = gaf_table(config, structure, n_all)
    modal = structure.modal_model(n_all)
    return pk_solution(modal, table, config.aero.air_density, speeds, cached=True)


def _all_modes_pk_cached(config: TailConfig, speeds: np.ndarray) -> None:
    all_modes_pk(config, Structure.from_config(config), speeds)


def modal_truncation_ahead(config: TailConfig, speeds: np.ndarray):
    """A context in which :func:`all_modes_pk` is computed in a second process
    (:func:`~..parallel.in_background`) while the retained modes' checks run."""
    return in_background(_all_modes_pk_cached, config, speeds)


def modal_truncation(config: TailConfig, structure: Structure, pk: PKResult) -> dict[str, Any]:
    """p-k flutter with every computed mode (``modal.n_modes_computed``) against the retained
    modes' ``pk``: a truncation that leaves out a mode taking part in flutter moves it."""
    full = all_modes_pk(config, structure, pk.speeds)
    if full is None:
        return {}
    n_all = config.modal.n_modes_computed
    out: dict[str, Any] = {"all_modes": n_all, "all_modes_pk_flutter_speed": full.flutter_speed}
    retained = f"the {config.modal.n_modes} retained modes"
    if full.flutter_speed is not None and pk.flutter_speed is not None:
        apart = out["modes_difference"] = _relative(pk.flutter_speed, full.flutter_speed)
        if apart > AGREEMENT:
            warn(
                f"aero: p-k flutter at {pk.flutter_speed:.1f} m/s with {retained}, at "
                f"{full.flutter_speed:.1f} m/s with all {n_all} computed modes ({100 * apart:.1f} "
                "% apart): retain more modes (modal.n_modes)"
            )
    elif (full.flutter_speed is None) != (pk.flutter_speed is None):
        warn(
            f"aero: p-k flutter at {_shown(pk.flutter_speed)} with {retained}, at "
            f"{_shown(full.flutter_speed)} with all {n_all} computed modes: retain more modes "
            "(modal.n_modes)"
        )
    return out


def _shown(speed: float | None) -> str:
    return "none in the sweep" if speed is None else f"{speed:.1f} m/s"
