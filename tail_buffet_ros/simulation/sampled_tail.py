"""The sampled plant and controller of a tail config, as the ROS nodes run them.

The same models and discretisation as ``tail-buffet simulate`` (cached models, ZOH, Van Loan), so
a lockstep ROS run reproduces the offline simulation. Only output-feedback controllers can run
over the sensor topic: a full-state design (``lqr``) is refused with the alternatives.
"""

from __future__ import annotations


import numpy as np

from ..control_design.tail_design import ControlProblem, control_problem, tuned_controller
from ..control_design.synthesis import design
from ..control_design.tuning import Tuned
from ..exceptions import ConfigError
from ..controllers import OUTPUT_CONTROLLER_NAMES
from ..config.tail import TailConfig
from .integrate import VoltageLimiter
from ..control_design.sampled_loop import (
    DiscreteController,
    DiscretePlant,
    discretize_controller,
    discretize_plant,
)


def actuator_rating(cfg: TailConfig) -> tuple[float, float]:
    """(voltage limit in V, slew rate limit in V/s, inf when not limited) of the patches."""
    c = cfg.control
    return c.voltage_limit, np.inf if c.slew_rate_limit is None else c.slew_rate_limit


def voltage_limiter(cfg: TailConfig) -> VoltageLimiter:
    """The limiter of one command stream at the tail's sample rate (``control`` ratings)."""
    return VoltageLimiter(*actuator_rating(cfg), 1.0 / cfg.simulation.rate_hz)


def sampled_plant(cfg: TailConfig) -> tuple[ControlProblem, DiscretePlant]:
    """The plant (Eqs. 54-58) and its sampled form at ``simulation.rate_hz``, measuring the
    sensors with their noise (``control.sensor_noise``)."""
    problem = control_problem(cfg)
    sensors_only = design(problem.plant, "off", 1.0)
    dt = 1.0 / cfg.simulation.rate_hz
    return problem, discretize_plant(problem.plant, sensors_only, dt, cfg.control.sensor_noise)


def sampled_controller(
    cfg: TailConfig,
    name: str | None = None,
    problem: ControlProblem | None = None,
) -> tuple[Tuned, DiscreteController]:
    """The tuned output controller ``name`` (default: ``control.controller``), sampled
    (``problem``: the models of ``cfg`` when already built)."""
    name = name or cfg.control.controller
    if name not in OUTPUT_CONTROLLER_NAMES:
        raise ConfigError(
            f"config: controller {name!r} needs the full state, which the sensor topic does not "
            f"carry; allowed: one of {', '.join(OUTPUT_CONTROLLER_NAMES)}"
        )
    problem = problem or control_problem(cfg)
    tuned = tuned_controller(cfg, problem, name)
    return tuned, discretize_controller(tuned.controller, 1.0 / cfg.simulation.rate_hz)
