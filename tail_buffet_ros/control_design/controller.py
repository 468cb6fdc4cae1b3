"""What a design is and what it is asked.

A controller is the LTI map from its measurement to the voltages,
x_c' = A_c x_c + B_c y, V = C_c x_c + D_c y (static gains: V = -K y, so D_c = -K), plus the
anti-windup input H_c: x_c' = A_c x_c + B_c y + H_c (V_applied - V), zero while nothing limits V.
A discrete-time design (``Controller.dt``) holds the same matrices of
x_c,k+1 = A x_c,k + B y_k + H (V_k - raw_k), raw_k = C x_c,k + D y_k. A design is asked for
at a weight rho (:func:`weights`: Q = C_A^T C_A, R = rho I) with :class:`DesignOptions`: the
sensors' noise, a warm start, the truncation, the sampled loop it runs in (:class:`Sampling`)
and the robust design's weights (:class:`RobustWeights`). The designs are in :mod:`.synthesis`
(continuous) and :mod:`.sampled_synthesis` (the sampled loop's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .plant import Plant


#: Per-plant results by (ids of the plant's A, B_u, B_w, C_y; what else defines them) -> (those
#: arrays, result): a Kalman filter does not depend on rho, and the tuner designs tens of
#: controllers on one plant. The stored arrays keep their ids from being reused; a few are kept.
_FILTER_GAINS: dict[tuple, tuple[tuple, object]] = {}


_FILTER_PLANTS = 8


def per_plant(plant: Plant, key: tuple, solve):
    """``solve()`` of ``plant`` (a filter gain, a model's derivatives), once per plant and
    ``key``."""
    arrays = (plant.A, plant.B_u, plant.B_w, plant.C_y)
    k = (*map(id, arrays), *key)
    hit = _FILTER_GAINS.get(k)
    if hit is not None and all(a is b for a, b in zip(hit[0], arrays)):
        return hit[1]
    if len(_FILTER_GAINS) >= _FILTER_PLANTS:
        _FILTER_GAINS.pop(next(iter(_FILTER_GAINS)))
    gain = solve()
    _FILTER_GAINS[k] = (arrays, gain)
    return gain


@dataclass(frozen=True)
class Controller:
    """An LTI controller from a measurement (sensor velocities, or the full state) to V."""

    name: str
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    full_state: bool = False
    rho: float | None = None
    #: Per-patch voltage budgets: R = rho diag(r_scale) (None: R = rho I).
    r_scale: np.ndarray | None = None
    #: Anti-windup input (n_c, m): how V_applied - V enters the state. For the LQG controller
    #: the plant's B_u, so the estimator sees the voltage the plant got (the observer form of
    #: K. J. Astrom and L. Rundqwist, ACC 1989: x_c' = (A_c - H_c C_c) x_c + (B_c - H_c D_c) y
    #: + H_c V_applied); None: no state to protect, or none known (zeros).
    Hc: np.ndarray | None = None
    #: Designed in discrete time for this sample period (s); None: a continuous-time design.
    dt: float | None = None

    def __post_init__(self) -> None:
        if self.Hc is None:
            object.__setattr__(self, "Hc", np.zeros((self.Ac.shape[0], self.Cc.shape[0])))

    @property
    def is_static(self) -> bool:
        """True for a pure gain."""
        return self.Ac.shape[0] == 0

    @property
    def K(self) -> np.ndarray:
        """The static gain of V = -K y (static controllers only)."""
        if not self.is_static:
            raise ValueError(f"controller {self.name!r} is dynamic; it has no static gain")
        return -self.Dc


def static_controller(
    name: str, K: np.ndarray, full_state: bool = False, rho: float | None = None
) -> Controller:
    """V = -K y as a :class:`Controller`."""
    m, p = K.shape
    return Controller(
        name=name,
        Ac=np.zeros((0, 0)),
        Bc=np.zeros((0, p)),
        Cc=np.zeros((m, 0)),
        Dc=-K,
        full_state=full_state,
        rho=rho,
    )


def measurement(plant: Plant, controller: Controller) -> np.ndarray:
    """The rows the controller measures: the sensors, or the identity for full state."""
    return np.eye(plant.n_states) if controller.full_state else plant.C_y


def weights(plant: Plant, rho: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Q = C_A^T C_A and R = rho I, or R = diag(rho) for one weight per patch."""
    n_u = plant.B_u.shape[1]
    return plant.C_A.T @ plant.C_A, np.diag(np.broadcast_to(np.asarray(rho, float), (n_u,)))


@dataclass(frozen=True)
class Sampling:
    """The sampled loop a controller runs in: period ``dt`` (s), ``delay_samples`` (0 or 1)
    of computation delay (the command of sample k applied at sample k + 1)."""

    dt: float
    delay_samples: int


@dataclass(frozen=True, eq=False)
class RobustWeights:
    """What the robust discrete LQG (:func:`robust_discrete_lqg_controller`) needs beyond the
    dlqg's: the uncertain parameters' directions dA/ds of the continuous plant with their rms
    errors over the set, the per-patch gains' rms error, the errors' persistence tau (s), and
    the frequency-shaped control weight (corner, Hz; weight relative to R)."""

    directions: tuple[tuple[np.ndarray, float], ...] = ()
    patch_error: float = 0.0
    correlation_time: float = 0.45
    shaping_hz: float = 1.0
    shaping_weight: float = 0.0
    #: Roll-off: the voltages above this corner (Hz; V minus its first-order low-pass) weighted
    #: ``rolloff_weight`` times R (0: none), to keep the loop's gain off the modes left out.
    rolloff_hz: float = 100.0
    rolloff_weight: float = 0.0
    iterations: int = 2  # redesigns with the last design's own state covariance
    #: Loop-transfer recovery at the plant input (Doyle and Stein, IEEE TAC 26, 1981): the
    #: variance (V^2 per sample) of fictitious voltage noise the filter assumes (0: none).
    input_noise: float = 0.0


@dataclass(frozen=True)
class DesignOptions:
    """What a design function may use beyond the plant and the weight."""

    sensor_noise: float = 1e-7  # sensor noise intensity (m/s)^2 / Hz
    start: np.ndarray | None = None  # warm start (``ControllerKind.warm_start``): a gain
    hsv_tolerance: float = 0.0  # lqg: balanced truncation (relative Hankel singular value)
    sampling: Sampling | None = None  # the loop the design is for
    robust: RobustWeights | None = None  # rdlqg: its robustness weights
