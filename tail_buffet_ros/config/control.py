"""The control and simulation sections of a tail config: the controller and its weight grid
(``control``), the requirements a design is held to and the robust design's weights
(``control.requirements``, ``control.robust``), the uncertainty set (``uncertainty``) and the
sampled loop (``simulation``). :class:`~.tail.TailConfig` holds them beside the tail's own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..controllers import CONTROLLER_NAMES
from .schema import spec

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class WeightGrid:
    """Log grid of the control weight rho (R = rho I) swept by the tuning."""

    min: float = spec(1e-13, lo=0, lo_open=True)
    max: float = spec(1e-6, lo=0, lo_open=True)
    n: int = spec(22, lo=2, hi=500)

    def __post_init__(self) -> None:
        if not self.min < self.max:
            raise ValueError(f"control.rho_grid.min ({self.min}) must be < max ({self.max})")

    def values(self) -> np.ndarray:
        """The grid (ascending)."""
        import numpy as np

        return np.geomspace(self.min, self.max, self.n)


def _nominal_inside(path: str, bounds: tuple[float, float]) -> None:
    """A scale range must hold the nominal model (1) and be ordered."""
    lo, hi = bounds
    if not lo <= 1.0 <= hi:
        raise ValueError(f"{path} = {list(bounds)} must satisfy low <= 1 <= high")


@dataclass(frozen=True)
class Uncertainty:
    """The model errors a design must tolerate: ranges of factors on the nominal model, each
    holding 1, and the spillover plant's modes.

    The tuner holds every design to ``control.requirements`` at this set's corners (stiffness,
    damping, common-mode actuator effectiveness and airspeed; with the modes retained and with
    ``spillover_factor`` times as many); ``tail-buffet clearance`` checks a design over the whole
    set, the independent patch and sensor gains included.
    """

    #: Modal stiffness K = diag(omega^2) times the factor (natural frequencies times its root):
    #: an FE model of a real fin is typically 5-10 % off in frequency before a ground test.
    stiffness_scale: tuple[float, float] = spec((0.9, 1.1), lo=0, lo_open=True)
    #: Structural damping ratios (Eq. 8) times the factor.
    damping_scale: tuple[float, float] = spec((0.7, 1.3), lo=0, lo_open=True)
    #: Every patch's effectiveness at once (piezo batch, temperature, bond).
    actuator_scale: tuple[float, float] = spec((0.7, 1.4), lo=0, lo_open=True)
    #: Each patch's effectiveness on its own, on top of the common mode.
    patch_scale: tuple[float, float] = spec((0.9, 1.1), lo=0, lo_open=True)
    #: Each velocity sensor's gain on its own.
    sensor_scale: tuple[float, float] = spec((0.95, 1.05), lo=0, lo_open=True)
    #: Airspeed times the factor (the configured one is nominal; the buffet load's too).
    airspeed_scale: tuple[float, float] = spec((0.9, 1.1), lo=0, lo_open=True)
    #: The spillover plant: this many times the retained modes (1: none).
    spillover_factor: int = spec(2, lo=1, hi=8)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name.endswith("_scale"):
                _nominal_inside(f"uncertainty.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class Requirements:
    """What a tuned design must keep, besides the voltage limit: the margins a flight system is
    held to (MIL-F-9490D, MIL-A-8870C: 6 dB and 45 deg) on the sampled loop that runs, and
    stability over the uncertainty set. With ``enforce`` the tuner accepts no design that
    misses one (it takes lighter control instead, and warns where none meets them); without,
    they are only reported."""

    #: Common-mode gain margin, each way (every actuator's effectiveness at once).
    gain_margin_db: float = spec(6.0, lo=0, hi=40, unit="dB")
    #: Simultaneous disk margin at the plant input (every patch at once, independently).
    disk_margin_db: float = spec(6.0, lo=0, hi=40, unit="dB")
    #: Loop-at-a-time disk margins at the plant input.
    loop_gain_margin_db: float = spec(6.0, lo=0, hi=40, unit="dB")
    loop_phase_margin_deg: float = spec(45.0, lo=0, hi=89, unit="deg")
    #: Largest |z| of the sampled loop at every corner of the uncertainty set.
    max_spectral_radius: float = spec(0.999, lo=0, lo_open=True, hi=1)
    enforce: bool = spec(True)


@dataclass(frozen=True)
class RobustDesign:
    """The robust discrete LQG (``rdlqg``, ``control_design.synthesis``): how hard its Kalman
    filter distrusts the uncertain model and how much its cost penalises quasi-static control."""

    #: The persistence (s) of the parameter errors the filter's state-dependent noise stands
    #: for: its intensity is 2 sigma^2 tau for a parameter of rms error sigma over the set.
    correlation_time_s: float = spec(0.45, lo=0, hi=100, unit="s")
    #: Parameters whose errors the filter carries (of the uncertainty set).
    parameters: tuple[str, ...] = spec(
        ("stiffness_scale",), choices=("stiffness_scale", "damping_scale", "patch_scale")
    )
    #: Frequency-shaped control weight: the voltages' first-order low-pass at this corner is
    #: weighted by ``shaping_weight`` times R (0: none).
    shaping_hz: float = spec(1.0, lo=0, lo_open=True, unit="Hz")
    shaping_weight: float = spec(8.0, lo=0, hi=1e6)
    #: Roll-off: the voltages above this corner (a first-order high-pass) weighted
    #: ``rolloff_weight`` times R (0: none), keeping the loop's gain off the modes left out.
    rolloff_hz: float = spec(100.0, lo=0, lo_open=True, unit="Hz")
    rolloff_weight: float = spec(3.0, lo=0, hi=1e6)


@dataclass(frozen=True)
class Control:
    """Controller selection, voltage limit and weight tuning (Section V of [1])."""

    controller: str = spec("lqg", choices=CONTROLLER_NAMES)
    voltage_limit: float = spec(600.0, lo=0, lo_open=True, unit="V")
    #: The amplifiers' slew rate; None: not limited. The controller never commands faster.
    slew_rate_limit: float | None = spec(None, lo=0, lo_open=True, unit="V/s")
    sensor_noise: float = spec(1e-7, lo=0, lo_open=True, unit="(m/s)^2 s")
    lqg_hsv_tolerance: float = spec(1e-4, lo=0, hi=1, hi_open=True)
    rho_grid: WeightGrid = spec(WeightGrid())
    #: ``shared``: R = rho I; ``per_patch``: R = rho diag(s), every patch's budget spent where
    #: that helps (``control_design.budgets.spend_budgets``).
    voltage_budgets: str = spec("shared", choices=("shared", "per_patch"))
    requirements: Requirements = spec(Requirements())
    robust: RobustDesign = spec(RobustDesign())


@dataclass(frozen=True)
class Simulation:
    """Discrete-time closed-loop simulation."""

    rate_hz: float = spec(1000.0, lo=10, hi=1e5, unit="Hz")
    duration_s: float = spec(20.0, lo=0, lo_open=True, unit="s")
    settle_s: float = spec(2.0, lo=0, unit="s")
    seed: int = spec(1, lo=0)
    delay_samples: int = spec(1, lo=0, hi=1)
    #: Twin tails (``sil --tails``): coherence of the two fins' buffet loads (0: independent).
    fin_coherence: float = spec(0.0, lo=0, hi=1)
