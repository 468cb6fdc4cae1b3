"""Robust designs compared on one tail (``tail-buffet design --compare-robust``): reduction at A
against the simultaneous input disk margin (the least of it with the retained and with the
spillover plant's modes), each family swept over its robustness knob, every design tuned to the
voltage limit with one weight for all patches.

- ``dlqg, lighter control``: the plain dlqg with a heavier weight rho (what holding it to the
  margins by its weight alone does; the voltage then under the limit);
- ``shaped cost``: the dlqg with the frequency-shaped control weights only (the quasi-static
  weight ``shaping_weight`` swept, the configured roll-off);
- ``sensitivity-weighted filter``: the dlqg whose filter carries the stiffness error's
  state-dependent noise only (``correlation_time``), no shaping;
- ``rdlqg``: both, as shipped (``correlation_time`` swept with the configured shaping);
- ``LTR``: loop-transfer recovery at the plant input (J. C. Doyle and G. Stein, IEEE TAC 26,
  1981): fictitious input noise q Gamma Gamma^T in the filter, q swept.

Each point also says whether the design is stable at every corner of the uncertainty set (the
retained modes), so the plot shows what each method buys and what it costs.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .synthesis import design
from .controller import RobustWeights
from .tuning import Tuned, open_loop_rms

#: Each family's knob values.
KNOBS = {
    "dlqg, lighter control": ("rho factor", (1.0, 2.0, 4.0, 8.0)),
    "shaped cost": ("shaping weight", (3.0, 8.0, 20.0, 50.0)),
    "sensitivity-weighted filter": ("tau (s)", (0.1, 0.2, 0.45, 0.9)),
    "rdlqg": ("tau (s)", (0.1, 0.2, 0.45, 0.9)),
    "LTR": ("q (V^2 a sample)", (1e4, 1e5, 1e6, 1e7)),
}


def compare(config, problem, check) -> list[dict[str, Any]]:
    """Every family's designs (module docstring), each tuned to the voltage limit with one
    weight for all patches (R = rho I: the same for every family; the shipped design spends
    per-patch budgets on top): one row each with the knob, reduction, 3-sigma voltage, upper
    gain margin, the simultaneous input disk margin, the least of it on the design's and the
    spillover plant (what the requirements hold), and the worst spectral radius at the set's
    corners (``check``: a ``requirements.RequirementCheck``)."""
    from .tail_design import design_evaluation, design_margins, design_sampling, robust_weights
    from .tuning import tune_to

    c, plant = config.control, problem.plant
    evaluate, margins = design_evaluation(config), design_margins(config)
    sampling = design_sampling(config)
    rms_open = open_loop_rms(plant, evaluate)
    shipped = robust_weights(config, problem)
    big = check.spillover_problem()

    def tuned(name: str, robust: RobustWeights | None) -> Tuned:
        return tune_to(
            c,
            plant,
            name,
            rms_open,
            evaluate=evaluate,
            sampling=sampling,
            robust=robust,
        )

    def weights_of(family: str, knob: float) -> RobustWeights:
        if family == "shaped cost":
            return dataclasses.replace(
                shipped, directions=(), patch_error=0.0, shaping_weight=knob
            )
        if family == "sensitivity-weighted filter":
            return dataclasses.replace(
                shipped, correlation_time=knob, shaping_weight=0.0, rolloff_weight=0.0
            )
        if family == "LTR":
            return RobustWeights(shaping_weight=0.0, input_noise=knob)
        return dataclasses.replace(shipped, correlation_time=knob)

    plain = tuned("dlqg", None)
    rows = []
    for family, (label, knobs) in KNOBS.items():
        for knob in knobs:
            if family == "dlqg, lighter control":
                ctrl = design(
                    plant,
                    "dlqg",
                    plain.controller.rho * knob,
                    sensor_noise=c.sensor_noise,
                    sampling=sampling,
                )
                st = evaluate(plant, ctrl)
                if not st.stable:
                    continue
                red = 1 - st.rms_A / rms_open
            else:
                t = tuned("rdlqg", weights_of(family, knob))
                if not t.feasible:
                    continue
                ctrl, st, red = t.controller, t.stats, t.reduction
            dm = margins.disk_margins(plant, ctrl, output=False).input_simultaneous.gain_db
            dm_big = (
                margins.disk_margins(big.plant, ctrl, output=False).input_simultaneous.gain_db
                if big is not None
                else dm
            )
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
                    "disk_margin_db": dm,
                    "least_disk_margin_db": min(dm, dm_big),
                    "worst_corner_radius": radius,
                    "corners_stable": bool(radius < 1),
                }
            )
    return rows
