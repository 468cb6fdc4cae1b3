"""The uncertainty set of a tail (``uncertainty:`` in its config) as plants a design is held to.

A point of the set is a :class:`ModelError`: factors on the modal stiffness (the natural
frequencies times its square root, Eq. 15), the structural damping (Eq. 8), every actuator's
effectiveness at once and each on its own (B of Eq. 17), each sensor's gain, and the airspeed.
:func:`perturbed_plant` applies one to a tail's plant without a new FE solution or GAF fit: the
generalised aerodynamic forces are functions of the reduced frequency and the mode shapes, which
these factors leave alone (a study's ``stiffness_scale`` refits them; the stiffness moves the
fitted k range by at most its square root).

Rayleigh damping C = a M + b K moves with the stiffness too (as a study's scaled FE model's), so
C = s_C (a M + b s_K K) and K = s_K diag(omega^2).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from ..config.tail import TailConfig
from ..config.control import Uncertainty
from .plant import Plant, build_plant


@dataclass(frozen=True)
class ModelError:
    """One point of the uncertainty set (1: nominal); ``patch``/``sensor``: one factor per patch
    or sensor (None: all 1)."""

    stiffness: float = 1.0
    damping: float = 1.0
    actuator: float = 1.0
    airspeed: float = 1.0
    patch: tuple[float, ...] | None = None
    sensor: tuple[float, ...] | None = None

    def label(self) -> str:
        """Short text naming the factors that differ from 1."""
        parts = [
            f"{name} x{value:.3g}"
            for name, value in (
                ("stiffness", self.stiffness),
                ("damping", self.damping),
                ("actuators", self.actuator),
                ("airspeed", self.airspeed),
            )
            if value != 1.0
        ]
        for name, values in (("patches", self.patch), ("sensors", self.sensor)):
            if values is not None:
                parts.append(f"{name} x{min(values):.3g}-{max(values):.3g}")
        return ", ".join(parts) or "nominal"

    def summary(self) -> dict[str, object]:
        """The JSON entry."""
        return dataclasses.asdict(self)


def perturbed_plant(aero, buffet, error: ModelError, airspeed: float | None = None) -> Plant:
    """The plant of (``aero``, ``buffet``) with ``error`` applied (module docstring);
    ``airspeed``: the nominal one (default: the aero model's configured airspeed)."""
    m = aero.modal
    a, b = m.rayleigh
    K = error.stiffness * m.K
    modal = dataclasses.replace(
        m,
        K=K,
        C=error.damping * (a * m.M + b * K),
        omega=m.omega * np.sqrt(error.stiffness),
    )
    V = (airspeed or aero.config.aero.airspeed) * error.airspeed
    p = build_plant(dataclasses.replace(aero, modal=modal), buffet, airspeed=V)
    return scaled_io(p, error.actuator, error.patch, error.sensor)


def scaled_io(plant: Plant, actuator: float = 1.0, patch=None, sensor=None) -> Plant:
    """``plant`` with every actuator's effectiveness times ``actuator`` and each patch's and
    sensor's own factors (``patch``, ``sensor``: one per patch or sensor, None: all 1)."""
    B_u = actuator * plant.B_u
    if patch is not None:
        B_u = B_u * np.asarray(patch, float)[None, :]
    C_y = plant.C_y if sensor is None else np.asarray(sensor, float)[:, None] * plant.C_y
    return dataclasses.replace(plant, B_u=B_u, C_y=C_y)


def alternating(factor: float, n: int) -> tuple[float, ...]:
    """The study axes' pattern of independent gains: ``factor`` and its inverse in turn over
    ``n`` patches or sensors (half stronger, half weaker: a differential error that no
    common-mode factor undoes)."""
    return tuple(factor if i % 2 == 0 else 1.0 / factor for i in range(n))


#: The set's parameters whose corners the tuner checks, each with its ModelError field (the
#: per-patch and per-sensor gains have 2^9 and 2^4 corners: the disk margins cover them, the
#: clearance samples them).
CORNER_AXES = {
    "stiffness_scale": "stiffness",
    "damping_scale": "damping",
    "actuator_scale": "actuator",
    "airspeed_scale": "airspeed",
}


def corners(u: Uncertainty) -> list[ModelError]:
    """Every corner of the set over :data:`CORNER_AXES` (16), ranges of zero width once."""
    levels = [sorted(set(getattr(u, axis))) for axis in CORNER_AXES]
    return [
        ModelError(**dict(zip(CORNER_AXES.values(), values)))
        for values in itertools.product(*levels)
    ]


def rms_error(bounds: tuple[float, float]) -> float:
    """The rms deviation from 1 of a factor uniform over ``bounds``:
    sqrt(var + (mean - 1)^2) = sqrt((hi - lo)^2 / 12 + ((lo + hi) / 2 - 1)^2)."""
    lo, hi = bounds
    return float(np.sqrt((hi - lo) ** 2 / 12 + ((lo + hi) / 2 - 1) ** 2))


def parameter_directions(aero, buffet, nominal: Plant) -> dict[str, np.ndarray]:
    """dA/ds of the continuous plant for the stiffness and the damping factor at the nominal
    point: A is affine in each (K_bar and C_bar of Eqs. 24-25 are), so the difference to the
    plant at s = 2 is the derivative exactly."""
    out = {}
    for name, error in (
        ("stiffness_scale", ModelError(stiffness=2.0)),
        ("damping_scale", ModelError(damping=2.0)),
    ):
        out[name] = perturbed_plant(aero, buffet, error).A - nominal.A
    return out


def config_errors(config: TailConfig) -> dict[str, float]:
    """The rms error of each parameter of the set (:func:`rms_error`)."""
    u = config.uncertainty
    return {
        f.name: rms_error(getattr(u, f.name))
        for f in dataclasses.fields(u)
        if f.name.endswith("_scale")
    }
