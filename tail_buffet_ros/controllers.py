"""The suite's controllers, in one registry: name -> how it is designed and what it needs.

Everything that lists or special-cases controllers derives from :data:`CONTROLLERS`: the tail
config's ``control.controller`` choices, the ROS controller node's ``controller`` parameter, the
CLI's ``--controller`` choices, the tuner's warm starts and :func:`synthesis.design`. Adding a
controller is one :class:`ControllerKind` here and its design function in
:mod:`.control_design.synthesis`.

A leaf: it imports nothing of the package (the config validates against it); a design function
is named here by its attribute in the synthesis module, which resolves it
(``synthesis.design``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ControllerKind:
    """One controller of the suite (the designs are in :mod:`.control_design.synthesis`)."""

    name: str
    #: What it is, for help texts (the equations are in the synthesis module's docstring).
    summary: str
    #: Attribute of the synthesis module: f(plant, rho, DesignOptions) -> Controller.
    design_function: str
    #: Feeds back the full state (a bound): not runnable from the sensor topic.
    full_state: bool = False
    #: A weight sweep starts each design from the previous weight's gain.
    warm_start: bool = False
    #: Has a weight rho to tune (``off`` has none).
    weighted: bool = True
    #: Designed for the sampled loop only (needs its ``Sampling``).
    sampled_only: bool = False
    #: Designed for the tail's uncertainty set (needs ``control_design.controller.RobustWeights``).
    robust: bool = False


CONTROLLERS: dict[str, ControllerKind] = {
    k.name: k
    for k in (
        ControllerKind(
            "suboptimal",
            "the paper's LQR gain projected onto the sensors (Eqs. 59-63)",
            "suboptimal_controller",
        ),
        ControllerKind(
            "sof",
            "optimal static output feedback (Levine-Athans)",
            "sof_controller",
            warm_start=True,
        ),
        ControllerKind("lqg", "Kalman filter and LQR gain, balanced-truncated", "lqg_controller"),
        ControllerKind(
            "dlqg",
            "discrete LQG of the sampled loop with its delay",
            "discrete_lqg_controller",
            sampled_only=True,
        ),
        ControllerKind(
            "rdlqg",
            "robust discrete LQG: dlqg with a sensitivity-weighted filter and shaped cost",
            "robust_discrete_lqg_controller",
            sampled_only=True,
            robust=True,
        ),
        ControllerKind(
            "lqr",
            "full-state LQR: the bound no output feedback beats",
            "lqr_controller",
            full_state=True,
        ),
        ControllerKind("off", "no control", "off_controller", weighted=False),
    )
}

#: The names, and those a controller node can run from the sensors (no full state).
CONTROLLER_NAMES = tuple(CONTROLLERS)
OUTPUT_CONTROLLER_NAMES = tuple(n for n, k in CONTROLLERS.items() if not k.full_state)


def controller_kind(name: str) -> ControllerKind:
    """The kind of controller ``name``; ValueError naming the allowed ones."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"controller {name!r}; allowed: {', '.join(CONTROLLER_NAMES)}") from None
