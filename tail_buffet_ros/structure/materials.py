"""Constitutive matrices: isotropic host, piezo conversion (Eq. 5), Voigt orders, tensor forms.

Internally every 6-vector is in IEEE/Voigt order [xx, yy, zz, yz, xz, xy] with engineering shear
strains. The paper's PIC141 data (Eqs. 64-66) are in ANSYS order [xx, yy, zz, xy, yz, xz].
The piezo matrix ``e`` is 6x3 as in Eqs. (3)-(4): sigma = c^E S - e E, D = e^T S + eps^S E.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import ConfigError
from ..config.tail import Piezo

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


#: Plausibility ranges of piezo constants (SI), checked when a config is built
#: (:func:`check_piezo_constants`). Eigenvalues of c^E of real piezoceramics, crystals and
#: polymers lie within 1e9-3e11 Pa and permittivities within 2e-11-3e-7 F/m (relaxor crystals).
C_E_EIGENVALUES = (1e8, 1e13)  # Pa; s^E gets the reciprocal range
PERMITTIVITY_EIGENVALUES = (1e-12, 1e-6)  # F/m, eps^S and eps^sigma
MAX_ABS_E = 100.0  # C/m^2 (PZT: ~25, PMN-PT: ~30)
MAX_ABS_D = 1e-8  # m/V (PMN-PT: ~3e-9)
#: The largest coupling entry of a piezoelectric at least (PVDF: e ~0.05 C/m^2, d ~2e-11 m/V):
#: below it the patches drive nothing, and every design asks for unbounded voltages.
MIN_MAX_ABS_E = 1e-2  # C/m^2
MIN_MAX_ABS_D = 1e-12  # m/V
#: Relative asymmetry |A - A^T| / max|A| accepted for a symmetric matrix (rounded data).
SYMMETRY_TOL = 1e-6


def _spd_problem(a: np.ndarray, lo: float, hi: float, unit: str) -> str | None:
    """Why ``a`` is not symmetric positive definite with eigenvalues in [lo, hi], or None.

    The eigenvalues are computed on ``a`` scaled to unit size, so entries up to 1e308 do not
    overflow.
    """
    scale = float(np.max(np.abs(a)))
    if scale == 0.0:
        return "all entries are zero"
    b = a / scale
    asym = np.abs(b - b.T)
    if asym.max() > SYMMETRY_TOL:
        i, j = np.unravel_index(np.argmax(asym), asym.shape)
        return f"not symmetric: [{i}][{j}] = {a[i, j]:.4g}, [{j}][{i}] = {a[j, i]:.4g}"
    lam = np.linalg.eigvalsh(0.5 * (b + b.T)) * scale
    if lam[0] <= 0:
        return f"smallest eigenvalue {lam[0]:.4g} {unit}"
    if lam[0] < lo:
        return f"smallest eigenvalue {lam[0]:.4g} {unit}, below {lo:g}"
    if lam[-1] > hi:
        return f"largest eigenvalue {lam[-1]:.4g} {unit}, above {hi:g}"
    return None


def check_piezo_constants(piezo: Piezo) -> None:
    """Refuse non-physical piezo constants of a config (one ConfigError naming the matrix).

    c^E (or s^E) and the permittivity must be symmetric positive definite with eigenvalues in
    :data:`C_E_EIGENVALUES` (reciprocal for s^E) and :data:`PERMITTIVITY_EIGENVALUES`; entries of
    e (d) at most :data:`MAX_ABS_E` (:data:`MAX_ABS_D`) in magnitude. The strain form must also
    convert (Eq. 5) to a positive-definite eps^S = eps^sigma - d^T (s^E)^-1 d (coupling factors
    below one); the stress form's eps^sigma = eps^S + e^T s^E e then is positive definite too.
    The checks are invariant to the Voigt order (a symmetric permutation).
    """
    c_lo, c_hi = C_E_EIGENVALUES
    p_lo, p_hi = PERMITTIVITY_EIGENVALUES
    if piezo.stress_form is not None:
        form, key = piezo.stress_form, "tail.piezo.stress_form"
        stiff = ("c_E", np.array(form.c_E, dtype=float), c_lo, c_hi, "Pa")
        coupling = ("e", np.array(form.e, dtype=float), MAX_ABS_E, "C/m^2", MIN_MAX_ABS_E)
        perm = ("eps_S", np.array(form.eps_S, dtype=float))
    else:
        form, key = piezo.strain_form, "tail.piezo.strain_form"
        stiff = ("s_E", np.array(form.s_E, dtype=float), 1 / c_hi, 1 / c_lo, "1/Pa")
        coupling = ("d", np.array(form.d, dtype=float), MAX_ABS_D, "m/V", MIN_MAX_ABS_D)
        perm = ("eps_T", np.array(form.eps_T, dtype=float))
    name, a, lo, hi, unit = stiff
    problem = _spd_problem(a, lo, hi, unit)
    if problem:
        raise ConfigError(
            f"config: {key}.{name} is invalid; allowed: a symmetric positive-definite 6x6 "
            f"matrix, eigenvalues {lo:g} .. {hi:g} {unit} ({problem})"
        )
    name, m, bound, unit, least = coupling
    worst = float(np.max(np.abs(m)))
    if worst < least:
        raise ConfigError(
            f"config: {key}.{name} is invalid; allowed: a largest entry of magnitude >= "
            f"{least:g} {unit} (its largest is {worst:.4g}: a piezoelectric that couples "
            "nothing)"
        )
    if worst > bound:
        i, j = np.unravel_index(np.argmax(np.abs(m)), m.shape)
        raise ConfigError(
            f"config: {key}.{name} is invalid; allowed: entries of magnitude <= {bound:g} "
            f"{unit} ({name}[{i}][{j}] = {m[i, j]:.4g})"
        )
    name, eps = perm
    problem = _spd_problem(eps, p_lo, p_hi, "F/m")
    if problem:
        raise ConfigError(
            f"config: {key}.{name} is invalid; allowed: a symmetric positive-definite 3x3 "
            f"matrix, eigenvalues {p_lo:g} .. {p_hi:g} F/m ({problem})"
        )
    if piezo.strain_form is not None:
        f = piezo.strain_form
        s_E, d = np.array(f.s_E, dtype=float), np.array(f.d, dtype=float)
        eps_S = eps - d.T @ np.linalg.solve(0.5 * (s_E + s_E.T), d)
        problem = _spd_problem(eps_S, p_lo, p_hi, "F/m")
        if problem:
            raise ConfigError(
                f"config: {key}.d is invalid; allowed: coupling with eps_S = eps_T - d^T "
                f"(s_E)^-1 d (Eq. 5) positive definite, eigenvalues {p_lo:g} .. {p_hi:g} F/m "
                f"(eps_S: {problem})"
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
