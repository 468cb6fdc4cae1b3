"""The aerodynamic stage of a tail config: GAF table, cached rational fit, aeroelastic system.

:func:`build_aero_model` is what the later stages (buffet, control, simulation, nodes) call.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..io import cache
from ..config.tail import TailConfig
from .memory import check_aero_memory
from ..structure.modal import ModalModel, Structure
from . import checks
from .aeroelastic import AeroelasticSystem, aeroelastic_state_space
from .gaf import GAFTable, gaf_table
from .rfa import RationalApproximation, fit_rfa

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AeroModel:
    """Structure, modal model, GAF table and fit of one tail at its configured flight condition."""

    structure: Structure
    modal: ModalModel
    table: GAFTable
    rfa: RationalApproximation

    @property
    def config(self) -> TailConfig:
        """The tail config."""
        return self.structure.config

    def system(self, airspeed: float | None = None) -> AeroelasticSystem:
        """Eq. (27) at ``airspeed`` (default: the configured one)."""
        a = self.config.aero
        return aeroelastic_state_space(
            self.modal, self.rfa, airspeed or a.airspeed, a.air_density, self.table.b_ref
        )


def _table_arrays(table: GAFTable) -> tuple[np.ndarray, ...]:
    return table.k, table.Q, table.Q0, np.array(table.b_ref)


def cached_fit(table: GAFTable, method: str, n_lag: int, match_k0: bool) -> RationalApproximation:
    """Fit (or load) the rational approximation of ``table``; keyed by the table itself and the
    fit's settings, all it depends on (not by the config: a study's airspeeds share one fit of
    one table, and a scaled stiffness, which moves k_max: auto, gets its own)."""
    key = cache.key("rfa", method, str(n_lag), str(match_k0), *_table_arrays(table))
    return cache.cached(
        "rfa",
        key,
        lambda: fit_rfa(table, method, n_lag, match_k0),
        RationalApproximation.to_arrays,
        RationalApproximation.from_arrays,
    )


def configured_fit(config: TailConfig, table: GAFTable) -> RationalApproximation:
    """The configured fit: ``n_lag`` lags, raised up to ``max_lag`` until the weighted error is
    within ``tolerance``; if none is, the most accurate one (and a warning, see ``checks``)."""
    r = config.aero.rfa
    tried = []
    for n_lag in range(r.n_lag, r.max_lag + 1):
        fit = cached_fit(table, r.method, n_lag, r.match_k0)
        if fit.rel_error <= r.tolerance:
            return fit
        tried.append(fit)
    return min(tried, key=lambda f: f.rel_error)


def build_aero_model(
    config: TailConfig,
    n_modes: int | None = None,
    structure: Structure | None = None,
) -> AeroModel:
    """Structure (``structure``: already built from ``config``), GAFs and the configured fit for
    ``n_modes`` (default ``modal.n_modes``)."""
    check_aero_memory(config)  # refuse a panel grid too big for this machine, before anything
    structure = structure or Structure.from_config(config)
    n = n_modes or config.modal.n_modes
    modal = structure.modal_model(n)
    table = gaf_table(config, structure, n)
    approx = configured_fit(config, table)
    log.info(
        "aero: %s fit, %d lag states, weighted error %.2f %%",
        approx.method,
        approx.n_states,
        100 * approx.rel_error,
    )
    checks.table_coverage(config, structure.fe.freq_hz[: config.modal.n_modes], table)
    checks.fit_tolerance(config, approx)
    return AeroModel(structure=structure, modal=modal, table=table, rfa=approx)
