"""Truncated, damped modal model of the tail (Eqs. 8 and 15-17).

    M q'' + C q' + K q = F_u - B_piezo V                                               (Eq. 15)

with mass-normalised modes (M = I, K = diag(omega^2)), Rayleigh damping C = a M + b K (Eq. 8), and
B_piezo = Phi^T K_u_phi T_v (Eq. 17, per volt). Sensor rows give the z-velocity at the sensor
points
(y = C_sensor q'), the monitor row the z-displacement at point A (z_A = C_monitor q).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ..config.tail import TailConfig
from ..io import cache
from .fe_model import FEModel, load_fe_model

if TYPE_CHECKING:
    from .point_values import PointEvaluator


def rayleigh_coefficients(
    ratios: tuple[float, float], freqs_hz: tuple[float, float]
) -> tuple[float, float]:
    """(a, b) of Eq. (8) such that zeta(omega) = a / (2 omega) + b omega / 2 hits both targets."""
    w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
    A = np.column_stack([1 / (2 * w), w / 2])
    a, b = np.linalg.solve(A, np.asarray(ratios, dtype=float))
    return float(a), float(b)


@dataclass(frozen=True)
class ModalModel:
    """Modal matrices of Eqs. (15)-(17) and the output rows; see the module docstring.

    Attributes
    ----------
    omega : (n,) rad/s
    M, C, K : (n, n)
    B_piezo : (n, n_patches) N/V (modal force per volt, enters as -B_piezo V)
    C_sensor : (n_sensors, n) z-velocity rows (multiply q')
    C_monitor : (1, n) z-displacement row at the monitor point (multiply q)
    rayleigh : (a, b)
    patch_names, sensor_names, monitor_name
    """

    omega: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    B_piezo: np.ndarray
    C_sensor: np.ndarray
    C_monitor: np.ndarray
    rayleigh: tuple[float, float]
    patch_names: tuple[str, ...]
    sensor_names: tuple[str, ...]
    monitor_name: str

    @property
    def n_modes(self) -> int:
        """Number of retained modes."""
        return len(self.omega)

    @property
    def freq_hz(self) -> np.ndarray:
        """Natural frequencies (Hz)."""
        return self.omega / (2 * np.pi)

    def truncated(self, n: int) -> "ModalModel":
        """The first ``n`` modes only."""
        return replace(
            self,
            omega=self.omega[:n],
            M=self.M[:n, :n],
            C=self.C[:n, :n],
            K=self.K[:n, :n],
            B_piezo=self.B_piezo[:n],
            C_sensor=self.C_sensor[:, :n],
            C_monitor=self.C_monitor[:, :n],
        )


def _value_and_slope(a: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return a["value"], a["dx"]


class Structure:
    """The tail's structural model: the cached FE solution plus point evaluation and truncation."""

    def __init__(self, config: TailConfig, fe: FEModel) -> None:
        self.config = config
        self.fe = fe

    @cached_property
    def evaluator(self) -> PointEvaluator:
        """The FE basis at planform points (built on first use: skfem and its element finder
        cost a second that a run on cached models never needs)."""
        from .point_values import PointEvaluator

        return PointEvaluator(self.fe.mesh_p, self.fe.mesh_t)

    @classmethod
    def from_config(cls, config: TailConfig) -> "Structure":
        """Load (or build and cache) the FE model of ``config``."""
        return cls(config, load_fe_model(config))

    def mode_shapes_at(
        self, xy: np.ndarray, n_modes: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """z-displacement and its chordwise slope d/dx of each mode at planform points.

        Returns two (n_points, n_modes) arrays (m and 1 per unit modal coordinate).
        """
        n = n_modes or self.config.modal.n_modes
        modes = self.fe.uz_modes  # every computed mode: one entry serves tables of any size
        xy = np.asarray(xy, dtype=float)

        def build() -> tuple[np.ndarray, np.ndarray]:
            val, dx = self.evaluator.operators(xy)
            return val @ modes, dx @ modes

        # Cached by the mesh, the modes and the points themselves, so an FE model solved
        # uncached (a layout study's) never meets another's values.
        key = cache.key("points", self.fe.mesh_p, self.fe.mesh_t, modes, xy)
        value, dx = cache.cached(
            "points", key, build, lambda r: {"value": r[0], "dx": r[1]}, _value_and_slope
        )
        return value[:, :n], dx[:, :n]

    def modal_model(self, n_modes: int | None = None) -> ModalModel:
        """Eqs. (15)-(17) with ``n_modes`` (default ``modal.n_modes``) and Rayleigh damping."""
        cfg = self.config
        n = n_modes or cfg.modal.n_modes
        if n > len(self.fe.freq_hz):
            raise ValueError(
                f"n_modes = {n} exceeds the {len(self.fe.freq_hz)} computed modes; "
                f"raise modal.n_modes_computed"
            )
        omega = 2 * np.pi * self.fe.freq_hz[:n]
        a, b = rayleigh_coefficients(cfg.damping.ratios, cfg.damping.frequencies_hz)
        K = np.diag(omega**2)
        M = np.eye(n)
        points = np.array([[p.x, p.y] for p in cfg.sensors] + [[cfg.monitor.x, cfg.monitor.y]])
        w, _ = self.mode_shapes_at(points, n)
        return ModalModel(
            omega=omega,
            M=M,
            C=a * M + b * K,
            K=K,
            B_piezo=self.fe.B_modal[:n],
            C_sensor=w[:-1],
            C_monitor=w[-1:],
            rayleigh=(a, b),
            patch_names=tuple(p.name for p in cfg.patches),
            sensor_names=tuple(p.name for p in cfg.sensors),
            monitor_name=cfg.monitor.name,
        )

    def static_deflection(self, voltages: np.ndarray) -> np.ndarray:
        """Static z-displacement (m) at the N scalar DOFs for constant patch voltages (V)."""
        return self.fe.static_uz @ np.asarray(voltages, dtype=float)

    def static_deflection_at(self, xy: np.ndarray, voltages: np.ndarray) -> np.ndarray:
        """Static z-displacement (m) at planform points for constant patch voltages (V)."""
        val, _ = self.evaluator.operators(xy)
        return val @ self.static_deflection(voltages)
