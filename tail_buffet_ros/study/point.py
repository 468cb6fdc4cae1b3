"""One point of a design study: the base tail at other flight, buffet, structural and sensor
values, its open-loop aeroelastic margins and its controller's figures.

The point's config is the base one with the axes' values (``dataclasses.replace``); stiffness and
damping scale factors act on the modal model (Monte Carlo on Eqs. 8 and 15): the FE model's
natural frequencies scaled by sqrt(s_K) (K = diag(omega^2) times s_K, mass-normalised mode shapes
and the piezo coupling B_piezo of Eq. 17 held), the damping ratios of Eq. (8) by s_C (so
C = a M + b K times s_C). The base FE model is computed once and passed in (scattered to the
workers); a point solves no FE problem.

A point never raises: a failure is its row's ``error`` (the study goes on).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
import traceback
from typing import Any

import numpy as np

from ..config.tail import TailConfig
from ..control_design.tuning import Tuned, open_loop_rms
from ..structure.fe_model import FEModel


def point_config(base: TailConfig, point: dict[str, float]) -> TailConfig:
    """``base`` with the point's flight, buffet, sensor and damping values (the stiffness scale
    acts on the FE model: :func:`scaled_fe`)."""
    a, b, c, d = base.aero, base.buffet, base.control, base.damping
    aero = dataclasses.replace(
        a,
        airspeed=point.get("airspeed", a.airspeed),
        air_density=point.get("air_density", a.air_density),
        mach=point.get("mach", a.mach),
    )
    synthetic = dataclasses.replace(
        b.synthetic,
        cp_rms=point.get("cp_rms", b.synthetic.cp_rms),
        peak_frequency_parameter=point.get(
            "peak_frequency_parameter", b.synthetic.peak_frequency_parameter
        ),
    )
    s_C = point.get("damping_scale", 1.0)
    ratios = tuple(s_C * r for r in d.ratios)
    if max(ratios) >= 1:
        raise ValueError(
            f"damping_scale {s_C:g}: damping ratios {list(ratios)} reach critical damping"
        )
    return dataclasses.replace(
        base,
        aero=aero,
        buffet=dataclasses.replace(b, synthetic=synthetic),
        control=dataclasses.replace(c, sensor_noise=point.get("sensor_noise", c.sensor_noise)),
        damping=dataclasses.replace(d, ratios=ratios),
    )


def scaled_fe(fe: FEModel, stiffness_scale: float) -> FEModel:
    """The FE model with its stiffness times ``stiffness_scale``: frequencies times its square
    root, static deflections divided by it, the mass-normalised modes kept."""
    if stiffness_scale == 1.0:
        return fe
    root = math.sqrt(stiffness_scale)
    return dataclasses.replace(
        fe,
        freq_hz=fe.freq_hz * root,
        freq_open_hz=fe.freq_open_hz * root,
        static_uz=fe.static_uz / stiffness_scale,
    )


def _margin(speed: float | None, airspeed: float) -> float | None:
    """Speed margin V_crit / V - 1 (None: no instability in the sweep)."""
    return None if speed is None else speed / airspeed - 1.0


def _io_factors(cfg: TailConfig, point: dict[str, float]):
    """The point's actuator and sensor factors as a plant map (None: none given): every
    actuator times ``actuator_scale``, the patches and the sensors alternately times
    ``patch_scale`` / ``sensor_scale`` and their inverses (``uncertainty.alternating``)."""
    from ..control_design.uncertainty import alternating, scaled_io

    names = ("actuator_scale", "patch_scale", "sensor_scale")
    if not any(n in point for n in names):
        return None
    g = point.get("actuator_scale", 1.0)
    patch = alternating(point.get("patch_scale", 1.0), len(cfg.patches))
    sensor = alternating(point.get("sensor_scale", 1.0), len(cfg.sensors))
    return lambda plant: scaled_io(plant, g, patch, sensor)


def disk_margin_columns(disk: dict | None) -> dict[str, float | None]:
    """The study row's disk-margin columns from a design report's ``disk_margins`` (None:
    the loop is unstable): the simultaneous input margin (+-dB, where it is least), the
    loop-at-a-time input one (+-dB, +-deg) and the simultaneous output one (+-dB)."""
    if disk is None:
        return dict.fromkeys(
            (
                "disk_margin_db",
                "disk_margin_freq_hz",
                "loop_disk_margin_db",
                "loop_disk_margin_deg",
                "output_disk_margin_db",
            )
        )
    out_sim = disk["output_simultaneous"]
    return {
        "disk_margin_db": disk["input_simultaneous"]["gain_db"],
        "disk_margin_freq_hz": disk["input_simultaneous"]["freq_hz"],
        "loop_disk_margin_db": disk["input_loop_at_a_time"]["gain_db"],
        "loop_disk_margin_deg": disk["input_loop_at_a_time"]["phase_deg"],
        "output_disk_margin_db": None if out_sim is None else out_sim["gain_db"],
    }


def saturation_fraction(rms_V: np.ndarray, voltage_limit: float) -> float:
    """Fraction of time the most-loaded patch's Gaussian command exceeds the limit:
    P(|V| > V_lim) = erfc(V_lim / (sqrt(2) sigma))."""
    sigma = float(np.max(rms_V)) if np.size(rms_V) else 0.0
    if not np.isfinite(sigma):
        return 1.0
    return math.erfc(voltage_limit / (math.sqrt(2) * sigma)) if sigma > 0 else 0.0


#: The modules a point imports on first use (:func:`_figures`): a study worker imports them
#: as it starts (:func:`warm_up`), so its first point is not a second slower than the rest.
POINT_MODULES = (
    "tail_buffet_ros.aero.aeroelastic",
    "tail_buffet_ros.control_design.synthesis",
    "tail_buffet_ros.control_design.tail_design",
    "tail_buffet_ros.metrics",
    "tail_buffet_ros.structure.modal",
    "tail_buffet_ros.quality",
)


def warm_up() -> None:
    """Import what a point needs (:data:`POINT_MODULES`)."""
    import importlib

    for name in POINT_MODULES:
        importlib.import_module(name)


def evaluate_point(
    base: TailConfig,
    fe: FEModel,
    point: dict[str, float],
    fixed: Tuned | None,
    spillover: bool = True,
    compare: bool = False,
) -> dict[str, Any]:
    """The figures of ``point`` (``config.study.POINT_METRICS``, ``v3sigma_<patch>``,
    ``warnings``, ``error``, ``seconds``): with the controller ``fixed`` (designed at the base
    point) or, when None, one tuned at the point; ``compare``: with ``fixed``, the reduction,
    stability and voltage of a design tuned at the point beside (``redesign_*``)."""
    from ..quality import collected

    t0 = time.perf_counter()
    row: dict[str, Any] = dict(point)
    with collected() as warned:
        try:
            row.update(_figures(base, fe, point, fixed, spillover, compare))
            row["error"] = ""
        except Exception as err:  # noqa: BLE001 - a failed point is a row, not a stopped study
            last = traceback.extract_tb(err.__traceback__)[-1]
            row["error"] = f"{type(err).__name__}: {err} ({last.name}:{last.lineno})"
    row["warnings"] = " | ".join(warned)
    row["seconds"] = time.perf_counter() - t0
    return row


def _figures(
    base: TailConfig,
    fe: FEModel,
    point: dict[str, float],
    fixed: Tuned | None,
    spillover: bool,
    compare: bool,
) -> dict[str, Any]:
    from ..aero.aeroelastic import divergence_speed, stability_sweep
    from ..control_design.tail_design import (
        control_problem,
        design_evaluation,
        loop_margins,
        spillover_check,
        tuned_controller,
    )
    from ..io import cache
    from ..metrics import reduction, reduction_pct, three_sigma
    from ..structure.modal import Structure

    cfg = point_config(base, point)
    s_K = point.get("stiffness_scale", 1.0)
    structure = Structure(cfg, scaled_fe(fe, s_K))
    problem = control_problem(cfg, structure=structure)
    io = _io_factors(cfg, point)
    if io is not None:
        problem = dataclasses.replace(problem, plant=io(problem.plant))
    a, sw = problem.aero, cfg.aero.sweep
    V = cfg.aero.airspeed
    open_eig = a.system().eigenvalues
    sweep = stability_sweep(
        a.modal, a.rfa, cfg.aero.air_density, a.table.b_ref, np.linspace(sw.v_min, sw.v_max, sw.n)
    )
    V_div = divergence_speed(a.modal, a.table.Q0, cfg.aero.air_density)
    evaluate = design_evaluation(cfg)
    rms_open = open_loop_rms(problem.plant, evaluate)

    def redesigned() -> Tuned:
        # The design cache is keyed by the config, which holds neither the stiffness scale nor
        # the actuator and sensor factors.
        with cache.disabled() if s_K != 1.0 or io is not None else contextlib.nullcontext():
            return tuned_controller(cfg, problem)

    if fixed is None:
        tuned = redesigned()
    else:
        st = evaluate(problem.plant, fixed.controller)
        tuned = Tuned(fixed.controller, st, reduction(rms_open, st.rms_A), rms_open=rms_open)
    st = tuned.stats
    margins = loop_margins(cfg, problem, tuned)
    spill = spillover_check(cfg, tuned, structure=structure, io=io) if spillover else {}
    out = {
        "open_loop_stable": bool(np.all(open_eig.real < 0)),
        "max_real_open_loop": float(np.max(open_eig.real)),
        "flutter_speed": sweep.flutter_speed,
        "flutter_margin": _margin(sweep.flutter_speed, V),
        "divergence_speed": V_div,
        "divergence_margin": _margin(V_div, V),
        "closed_loop_stable": bool(margins["closed_loop_stable"] and st.stable),
        "max_real_eigenvalue": margins["max_real_eigenvalue"],
        "spillover_stable": spill["stable"] if spill.get("evaluated") else None,
        "rms_open": rms_open,
        "rms_closed": st.rms_A if st.stable else None,
        "reduction_pct": reduction_pct(rms_open, st.rms_A) if st.stable else None,
        "max_3sigma_voltage": st.max_3sigma_V if st.stable else None,
        "saturation_fraction": saturation_fraction(st.rms_V, cfg.control.voltage_limit),
        "delay_margin_s": margins["delay_margin_s"],
        "gain_margin_db": margins["gain_margin_db"],
        "lower_gain_margin_db": margins["lower_gain_margin_db"],
        **disk_margin_columns(margins["disk_margins"]),
        "rho": tuned.controller.rho,
    }
    if compare and fixed is not None:
        other = redesigned()
        ok = other.stats.stable
        out["redesign_closed_loop_stable"] = bool(
            ok and loop_margins(cfg, problem, other)["closed_loop_stable"]
        )
        out["redesign_reduction_pct"] = 100 * other.reduction if ok else None
        out["redesign_max_3sigma_voltage"] = other.stats.max_3sigma_V if ok else None
    for name, v in zip((p.name for p in cfg.patches), np.atleast_1d(st.rms_V)):
        out[f"v3sigma_{name}"] = float(three_sigma(v)) if st.stable else None
    return out
