"""From a tail config to a tuned controller: aeroelastic and buffet models, plant, tuning."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..aero.model import AeroModel, build_aero_model
from ..buffet.model import BuffetModel, build_buffet_model
from ..io.config import TailConfig
from .performance import close_loop, delay_margin, statistics
from .plant import Plant, build_plant
from .synthesis import design
from .tuning import Tuned, tune

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ControlProblem:
    """Models and plant of one tail, with its open-loop rms at A."""

    aero: AeroModel
    buffet: BuffetModel
    plant: Plant
    rms_open: float


def control_problem(config: TailConfig, n_modes: int | None = None,
                    use_cache: bool = True) -> ControlProblem:
    """Build the models and the plant (Eqs. 54-58) of ``config``."""
    aero = build_aero_model(config, n_modes=n_modes, use_cache=use_cache)
    buffet = build_buffet_model(config, use_cache=use_cache)
    plant = build_plant(aero, buffet)
    rms_open = statistics(close_loop(plant, design(plant, "off", 1.0))).rms_A
    return ControlProblem(aero=aero, buffet=buffet, plant=plant, rms_open=rms_open)


def tuned_controller(config: TailConfig, problem: ControlProblem, name: str | None = None) -> Tuned:
    """The configured controller, tuned to the voltage limit."""
    c = config.control
    name = name or c.controller
    if name == "off":
        ctrl = design(problem.plant, "off", 1.0)
        return Tuned(ctrl, statistics(close_loop(problem.plant, ctrl)), 0.0)
    tuned = tune(problem.plant, name, c.voltage_limit, c.rho_grid.values(), c.sensor_noise,
                 problem.rms_open)
    log.info("control: %s tuned at rho = %.3g: rms reduction %.1f %%, 3 sigma voltage %.0f V%s",
             name, tuned.controller.rho, 100 * tuned.reduction, 3 * tuned.stats.max_rms_V,
             "" if tuned.feasible else " (no design met the voltage limit)")
    return tuned


def loop_margins(problem: ControlProblem, tuned: Tuned) -> dict[str, object]:
    """Closed-loop eigenvalues, stability and delay margin of a design."""
    loop = close_loop(problem.plant, tuned.controller)
    lam = loop.eigenvalues
    return {"closed_loop_stable": loop.stable,
            "max_real_eigenvalue": float(np.max(lam.real)),
            "delay_margin_s": delay_margin(problem.plant, tuned.controller)}


def spillover_check(config: TailConfig, tuned: Tuned, factor: int = 2,
                    use_cache: bool = True) -> dict[str, object]:
    """The design on a plant with ``factor`` times as many structural modes (same aerodynamic and
    buffet models, fitted for those modes): stability and performance there.

    Full-state LQR has no meaning on a larger state vector and is not evaluated.
    """
    n_big = factor * config.modal.n_modes
    if tuned.controller.full_state:
        return {"n_modes": n_big, "evaluated": False, "reason": "full-state controller"}
    if n_big > config.modal.n_modes_computed:
        return {"n_modes": n_big, "evaluated": False,
                "reason": f"modal.n_modes_computed = {config.modal.n_modes_computed} < {n_big}"}
    big = control_problem(config, n_modes=n_big, use_cache=use_cache)
    loop = close_loop(big.plant, tuned.controller)
    st = statistics(loop)
    return {"n_modes": n_big, "evaluated": True, "stable": loop.stable,
            "max_real_eigenvalue": float(np.max(loop.eigenvalues.real)),
            "rms_open": big.rms_open, "rms_closed": st.rms_A,
            "reduction_pct": 100 * (1 - st.rms_A / big.rms_open) if st.stable else None,
            "max_3sigma_voltage": 3 * st.max_rms_V if st.stable else None}
