"""Constitutive matrices: isotropic host, piezo conversion (Eq. 5), Voigt orders, tensor forms.

Internally every 6-vector is in IEEE/Voigt order [xx, yy, zz, yz, xz, xy] with engineering shear
strains. The paper's PIC141 data (Eqs. 64-66) are in ANSYS order [xx, yy, zz, xy, yz, xz].
The piezo matrix ``e`` is 6x3 as in Eqs. (3)-(4): sigma = c^E S - e E, D = e^T S + eps^S E.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.piezo import Piezo

#: IEEE index i takes the ANSYS row ANSYS_TO_IEEE[i].
ANSYS_TO_IEEE = np.array([0, 1, 2, 4, 5, 3])

#: Voigt index of the tensor pair (a, i), IEEE order.
VOIGT = np.array([[0, 5, 4], [5, 1, 3], [4, 3, 2]])


@dataclass(frozen=True)
class PiezoStress:
    """Piezo constants in the stress form (IEEE order): c^E (Pa), e (C/m^2, 6x3), eps^S (F/m)."""

    c_E: np.ndarray
    e: np.ndarray
    eps_S: np.ndarray


@dataclass(frozen=True)
class PiezoStrain:
    """Manufacturer form (IEEE order): s^E (1/Pa), d (m/V, 6x3), eps^sigma (F/m), Eqs. (1)-(2)."""

    s_E: np.ndarray
    d: np.ndarray
    eps_T: np.ndarray


def strain_to_stress(m: PiezoStrain) -> PiezoStress:
    """Convert manufacturer data to the stress form, Eq. (5) of [1].

    c^E = (s^E)^-1,  e = (s^E)^-1 d,  eps^S = eps^sigma - d^T (s^E)^-1 d.
    """
    c_E = np.linalg.inv(m.s_E)
    e = c_E @ m.d
    eps_S = m.eps_T - m.d.T @ c_E @ m.d
    return PiezoStress(c_E=_sym(c_E), e=e, eps_S=_sym(eps_S))


def stress_to_strain(m: PiezoStress) -> PiezoStrain:
    """Inverse of Eq. (5): s^E = (c^E)^-1, d = s^E e, eps^sigma = eps^S + e^T s^E e."""
    s_E = np.linalg.inv(m.c_E)
    d = s_E @ m.e
    eps_T = m.eps_S + m.e.T @ s_E @ m.e
    return PiezoStrain(s_E=_sym(s_E), d=d, eps_T=_sym(eps_T))


def _sym(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + a.T)


def reorder_voigt(matrix: np.ndarray, order: str) -> np.ndarray:
    """Reorder 6-index rows (and columns of 6x6 matrices) from ``order`` to IEEE order."""
    if order == "ieee":
        return np.array(matrix, dtype=float)
    if order != "ansys":
        raise ValueError(f"voigt order {order!r}; allowed: 'ansys', 'ieee'")
    m = np.array(matrix, dtype=float)
    m = m[ANSYS_TO_IEEE]
    return m[:, ANSYS_TO_IEEE] if m.shape[1] == 6 else m


def piezo_stress_form(piezo: Piezo) -> PiezoStress:
    """The patch material of a config in the stress form, IEEE order (converting by Eq. 5)."""
    order = piezo.voigt_order
    if piezo.stress_form is not None:
        f = piezo.stress_form
        return PiezoStress(
            c_E=reorder_voigt(f.c_E, order),
            e=reorder_voigt(f.e, order),
            eps_S=np.array(f.eps_S, dtype=float),
        )
    f = piezo.strain_form
    return strain_to_stress(
        PiezoStrain(
            s_E=reorder_voigt(f.s_E, order),
            d=reorder_voigt(f.d, order),
            eps_T=np.array(f.eps_T, dtype=float),
        )
    )


def isotropic_stiffness(E: float, nu: float) -> np.ndarray:
    """6x6 isotropic elasticity matrix (IEEE order, engineering shear strains)."""
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    c = np.zeros((6, 6))
    c[:3, :3] = lam
    c[np.arange(3), np.arange(3)] += 2 * mu
    c[np.arange(3, 6), np.arange(3, 6)] = mu
    return c


def stiffness_tensor(c: np.ndarray) -> np.ndarray:
    """c_{aibj} (3x3x3x3) from a 6x6 Voigt matrix."""
    return c[VOIGT[:, :, None, None], VOIGT[None, None, :, :]]


def coupling_tensor(e: np.ndarray) -> np.ndarray:
    """e_{k,ai} (3x3x3: field index k, strain pair ai) from the 6x3 Voigt matrix of Eq. (3)."""
    return np.transpose(e[VOIGT], (2, 0, 1))
