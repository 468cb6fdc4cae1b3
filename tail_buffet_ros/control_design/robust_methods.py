"""Robust designs compared on one tail (``tail-buffet design --compare-robust``): reduction at A
against the simultaneous input disk margin, each family swept over its robustness knob, every
design at the voltage limit with the per-patch budgets of the voltage-limited dlqg.

- ``dlqg, lighter control``: the plain dlqg with a heavier weight rho (what holding it to the
  margins by its weight alone does; the voltage then under the limit);
- ``shaped cost``: the dlqg with the frequency-shaped control weight only (``shaping_weight``);
- ``sensitivity-weighted filter``: the dlqg whose filter carries the stiffness error's
  state-dependent noise only (``correlation_time``);
- ``rdlqg``: both, as shipped (``correlation_time`` with the configured shaping);
- ``LTR``: loop-transfer recovery at the plant input (J. C. Doyle and G. Stein, IEEE TAC 26,
  1981): fictitious input noise q Gamma Gamma^T in the filter, q swept.

Each point also says whether the design is stable at every corner of the uncertainty set (the
retained modes), so the plot shows what each method buys and what it costs.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .synthesis import RobustWeights
from .tuning import Tuned, _voltage_boundary

#: Each family's knob values.
KNOBS = {
    "dlqg, lighter control": ("rho factor", (1.0, 1.5, 2.0, 3.0, 5.0, 8.0)),
    "shaped cost": ("shaping weight", (1.0, 3.0, 6.0, 15.0, 40.0)),
    "sensitivity-weighted filter": ("tau (s)", (0.05, 0.1, 0.2, 0.4, 0.8)),
    "rdlqg": ("tau (s)", (0.0, 0.05, 0.1, 0.15, 0.25, 0.4)),
    "LTR": ("q (V^2 a sample)", (1e2, 1e3, 1e4, 1e5, 1e6)),
}


def compare(config, problem, base: Tuned, check) -> list[dict[str, Any]]:
    """Every family's designs (module docstring) from ``base`` (the voltage-limited dlqg with
    its per-patch budgets): one row each with the knob, reduction, 3-sigma voltage, upper gain
    margin, simultaneous disk margin and stability at the set's corners (``check``: a
    ``requirements.RequirementCheck``)."""
    from .tail_design import design_evaluation, design_margins, design_sampling, robust_weights

    c, plant = config.control, problem.plant
    evaluate, margins = design_evaluation(config), design_margins(config)
    kw = dict(sensor_noise=c.sensor_noise, sampling=design_sampling(config))
    rms_open, r_scale, rho0 = base.rms_open, base.controller.r_scale, base.controller.rho
    shipped = robust_weights(config, problem)
    limit = config.control.voltage_limit

    def weights_of(family: str, knob: float) -> RobustWeights:
        if family == "shaped cost":
            return dataclasses.replace(
                shipped, directions=(), patch_error=0.0, shaping_weight=knob
            )
        if family == "sensitivity-weighted filter":
            return dataclasses.replace(shipped, correlation_time=knob, shaping_weight=0.0)
        if family == "LTR":
            return RobustWeights(shaping_weight=0.0, input_noise=knob)
        return dataclasses.replace(shipped, correlation_time=knob)

    rows = []
    for family, (label, knobs) in KNOBS.items():
        for knob in knobs:
            if family == "dlqg, lighter control":
                from .synthesis import design

                ctrl = design(plant, "dlqg", rho0 * knob, r_scale=r_scale, **kw)
                st = evaluate(plant, ctrl)
                found = (ctrl, st, 1 - st.rms_A / rms_open) if st.stable else None
            else:
                found = _voltage_boundary(
                    plant,
                    "rdlqg",
                    rho0,
                    r_scale,
                    limit,
                    rms_open,
                    evaluate,
                    robust=weights_of(family, knob),
                    **kw,
                )
            if found is None:
                continue
            ctrl, st, red = found
            dm = margins.disk_margins(plant, ctrl).input_simultaneous
            gm = margins.gain_margin(plant, ctrl)
            radius = check.robust_stability(ctrl).radius
            rows.append(
                {
                    "family": family,
                    "knob": label,
                    "value": knob,
                    "reduction_pct": 100 * red,
                    "max_3sigma_voltage": st.max_3sigma_V,
                    "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) else None,
                    "disk_margin_db": dm.gain_db,
                    "worst_corner_radius": radius,
                    "corners_stable": bool(radius < 1),
                }
            )
    return rows
