"""``tail-buffet aero``: GAFs, rational fits, aeroelastic state space and its stability."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any, TYPE_CHECKING

from ..config.tail import TailConfig
from .arguments import add_export

if TYPE_CHECKING:
    from ..aero.model import AeroModel

log = logging.getLogger(__name__)

#: Entries of Q plotted against the fits (the Fig. 6 analogue).
PLOT_ENTRIES = ((0, 0), (0, 1), (1, 0), (1, 1))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``aero`` beyond the common ones."""
    add_export(parser, "k, Q (DLM), A0, A1, A2, D, E, R, b_ref, V, q_dyn")


def fit_study(model: AeroModel, max_lag: int) -> list[dict[str, Any]]:
    """Fit error against the number of aerodynamic states, minimum state and Roger."""
    from ..aero.model import cached_fit

    table, r = model.table, model.config.aero.rfa
    n = table.n_modes
    rows = []
    lags = {"minimum_state": range(1, max_lag + 1), "roger": range(1, max(1, max_lag // 2) + 1)}
    for method, n_lags in lags.items():
        for n_lag in n_lags:
            fit = cached_fit(table, method, n_lag, r.match_k0)
            rows.append(
                {
                    "method": method,
                    "n_lag": n_lag,
                    "n_states": fit.n_states,
                    "rel_error": fit.rel_error,
                }
            )
    log.info("aero: fit study over %d fits (%d modes) done", len(rows), n)
    return rows


def export_aero(path: Path, model: AeroModel) -> Path:
    """The tabulated GAFs and the fit in the form of Eq. (21)."""
    import numpy as np

    from ..io.export import write_arrays

    a, fit = model.config.aero, model.rfa
    return write_arrays(
        path,
        dict(
            k=model.table.k,
            Q=model.table.Q,
            Q0=model.table.Q0,
            A0=fit.A0,
            A1=fit.A1,
            A2=fit.A2,
            D=fit.D,
            E=fit.E,
            R=np.diag(fit.R),
            b_ref=model.table.b_ref,
            V=a.airspeed,
            q_dyn=a.dynamic_pressure,
            method=fit.method,
            n_lag=fit.n_lag,
        ),
    )


def _speed(value: float | None) -> float | None:
    return None if value is None else round(float(value), 3)


def run_aero(args: argparse.Namespace) -> dict[str, Any]:
    """Build the aeroelastic model of ``args.tail``; returns the JSON summary."""
    import numpy as np

    from ..aero import checks
    from ..aero.aeroelastic import divergence_speed, pk_solution, stability_sweep
    from ..aero.gaf import fin_grid, lift_curve_slope, shared_table_inputs
    from ..aero.model import build_aero_model, cached_fit
    from ..aero.memory import check_aero_memory
    from ..structure.modal import Structure

    cfg: TailConfig = args.tail
    a = cfg.aero
    speeds = np.linspace(a.sweep.v_min, a.sweep.v_max, a.sweep.n)
    # The DLM (on every core) and the mode values at the panels first, then the check with all
    # modes on the second core while the retained modes' table, fit and checks are built here.
    check_aero_memory(cfg)  # a grid too big for this machine refused before anything
    structure = Structure.from_config(cfg)
    shared_table_inputs(cfg, structure)
    with checks.modal_truncation_ahead(cfg, speeds):
        model = build_aero_model(cfg, structure=structure)
        roger = cached_fit(model.table, "roger", a.rfa.n_lag, a.rfa.match_k0)
        sweep = stability_sweep(
            model.modal, model.rfa, a.air_density, model.table.b_ref, speeds, cached=True
        )
        pk = pk_solution(model.modal, model.table, a.air_density, speeds, cached=True)
    static_div = divergence_speed(model.modal, model.table.Q0, a.air_density)
    agreement = checks.flutter_agreement(cfg, model.table, sweep, pk, static_div)
    agreement.update(checks.modal_truncation(cfg, model.structure, pk))
    lam = model.system().eigenvalues
    osc = lam[lam.imag > np.abs(lam.real)]  # underdamped roots: the structural modes, not lags
    osc = osc[np.argsort(osc.imag)]
    summary: dict[str, Any] = {
        "reduced_frequencies": [float(k) for k in model.table.k],
        "b_ref_m": model.table.b_ref,
        "airspeed_m_s": a.airspeed,
        "q_dyn_pa": a.dynamic_pressure,
        "n_panels": fin_grid(cfg).n_real,
        "reflection_plane": a.reflection_plane,
        "k_range": [float(model.table.k.min()), float(model.table.k.max())],
        "rfa": {
            "tolerance": a.rfa.tolerance,
            "method": model.rfa.method,
            "n_lag": model.rfa.n_lag,
            "n_states": model.rfa.n_states,
            "rel_error": model.rfa.rel_error,
            "lag_roots": [float(g) for g in -model.rfa.R],
        },
        "roger": {"n_lag": roger.n_lag, "n_states": roger.n_states, "rel_error": roger.rel_error},
        "flutter_speed_m_s": _speed(sweep.flutter_speed),
        "flutter_frequency_hz": _speed(sweep.flutter_frequency_hz),
        "pk_flutter_speed_m_s": _speed(pk.flutter_speed),
        "pk_flutter_frequency_hz": _speed(pk.flutter_frequency_hz),
        "divergence_speed_m_s": _speed(sweep.divergence_speed),
        "static_divergence_speed_m_s": _speed(static_div),
        "agreement": agreement,
        "sweep_m_s": [a.sweep.v_min, a.sweep.v_max],
        "open_loop_stable": bool(np.all(lam.real < 0)),
        "aeroelastic_frequencies_hz": [round(float(abs(x)) / (2 * np.pi), 4) for x in osc],
        "aeroelastic_damping": [round(float(-x.real / abs(x)), 5) for x in osc],
        "cl_alpha_per_rad": lift_curve_slope(fin_grid(cfg), a.mach),
    }
    if args.export is not None:
        summary["export"] = str(export_aero(args.export, model))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        study = fit_study(model, a.rfa.study_max_lag)
        summary["rfa_study"] = study
        summary["artifacts"] = [str(p) for p in _plots(args.out, model, roger, study, sweep, pk)]
    return summary


def _plots(out: Path, model: AeroModel, roger, study, sweep, pk) -> list[Path]:
    import numpy as np

    from ..analysis.model_plots import plot_gaf_fit, plot_rfa_study, plot_root_locus, plot_vg

    k = model.table.k
    dense = np.geomspace(k.min(), k.max(), 300)
    fits = {
        f"minimum state ({model.rfa.n_states} states)": (dense, model.rfa.evaluate(dense)),
        f"Roger ({roger.n_states} states)": (dense, roger.evaluate(dense)),
    }
    f_max = 1.5 * model.modal.freq_hz.max()
    return [
        plot_gaf_fit(out / "gaf_fit.png", k, model.table.Q, fits, PLOT_ENTRIES),
        plot_rfa_study(out / "rfa_error.png", study),
        plot_root_locus(
            out / "root_locus.png", sweep.speeds, sweep.eigenvalues, f_max, sweep.flutter_speed
        ),
        plot_vg(out / "vg_pk.png", pk.speeds, pk.p),
    ]
