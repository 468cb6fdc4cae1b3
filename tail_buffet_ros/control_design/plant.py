"""The augmented open-loop plant of Eqs. (54)-(58): aeroelastic states and buffet filter states.

    X = [X_a; X_w],   X' = A X + B_u V + B_w W_w,
    A = [[A_a, D_a Phi^T C_w], [0, A_w]],  B_u = [B_a; 0],  B_w = [0; B_w]           (Eq. 55-56)
    y = C_y X (z-velocities at the sensors, Eqs. 57-58),  z_A = C_A X,
    a_A = C_acc X + D_acc V (z-acceleration at A).

Phi here is the matrix of mode shapes at the buffet key points (N x n): the modal buffet force of
Eq. (19) is F_bs = Phi^T F_bs(key points). The buffet states are those of the filters' scaled
companion form (:meth:`BuffetFilter.scaled`), a similarity transform of Eqs. (45)-(47).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..aero.model import AeroModel
from ..buffet.model import BuffetModel


@dataclass(frozen=True)
class Plant:
    """Continuous-time plant; see the module docstring. Units: m, m/s, m/s^2, V."""

    A: np.ndarray
    B_u: np.ndarray
    B_w: np.ndarray
    C_y: np.ndarray
    C_A: np.ndarray
    C_acc: np.ndarray
    D_acc: np.ndarray
    n_modes: int
    n_aero_states: int
    n_buffet_states: int
    freq_hz: np.ndarray

    @property
    def n_states(self) -> int:
        """Dimension of X."""
        return self.A.shape[0]


def build_plant(aero: AeroModel, buffet: BuffetModel, airspeed: float | None = None) -> Plant:
    """Eqs. (54)-(58) from the aeroelastic and buffet models of one tail, at its configured
    airspeed or at ``airspeed`` (the aeroelastic part only: the buffet load stays the one it
    was built for, which leaves the loop's stability unchanged, the buffet states being driven
    by nothing the loop feeds back)."""
    sys = aero.system(airspeed)
    n = aero.modal.n_modes
    phi_k, _ = aero.structure.mode_shapes_at(buffet.spectrum.points[:, :2], n)
    n_a, n_w = sys.A.shape[0], buffet.n_states
    A_w, B_wf, C_w = buffet.filters.scaled()  # well-scaled X_w coordinates
    A = np.zeros((n_a + n_w, n_a + n_w))
    A[:n_a, :n_a] = sys.A
    A[:n_a, n_a:] = sys.B_F @ phi_k.T @ C_w  # D_a Phi^T C_w
    A[n_a:, n_a:] = A_w
    B_u = np.vstack([sys.B_V, np.zeros((n_w, sys.B_V.shape[1]))])
    B_w = np.vstack([np.zeros((n_a, B_wf.shape[1])), B_wf])
    pad = np.zeros((1, n_w))
    C_y = np.hstack([sys.C_sensor, np.zeros((sys.C_sensor.shape[0], n_w))])
    C_A = np.hstack([sys.C_monitor, pad])
    # z_A'' = C_monitor q'' and q'' is the second block row of X' (Eq. 23).
    C_acc = aero.modal.C_monitor @ A[n : 2 * n]
    D_acc = aero.modal.C_monitor @ B_u[n : 2 * n]
    return Plant(
        A=A,
        B_u=B_u,
        B_w=B_w,
        C_y=C_y,
        C_A=C_A,
        C_acc=C_acc,
        D_acc=D_acc,
        n_modes=n,
        n_aero_states=n_a,
        n_buffet_states=n_w,
        freq_hz=aero.modal.freq_hz,
    )
