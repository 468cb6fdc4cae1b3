"""The patch material of a tail config (``tail.piezo``) and the plausibility of its constants.

The constants come in the stress form of Eqs. (3)-(4) or the manufacturer's strain form of
Eqs. (1)-(2); :mod:`tail_buffet_ros.structure.materials` converts them (Eq. 5). What is
checked here is config validation: a matrix that no piezoelectric has is refused with the field
and the allowed range when the config is read.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..exceptions import ConfigError
from .schema import spec

if TYPE_CHECKING:
    import numpy as np

Matrix = tuple[tuple[float, ...], ...]
#: Plausible densities of solids (kg/m^3): aerogels excepted, nothing denser than osmium.
RHO_RANGE = (10.0, 25000.0)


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
    import numpy as np  # here: reading a config (tail-buffet --help too) loads no numpy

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
    import numpy as np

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


@dataclass(frozen=True)
class StressForm:
    """Piezo constants in the stress form of Eqs. (3)-(4): c^E (6x6), e (6x3), eps^S (3x3)."""

    c_E: Matrix = spec(unit="Pa")
    e: Matrix = spec(unit="C/m^2")
    eps_S: Matrix = spec(unit="F/m")


@dataclass(frozen=True)
class StrainForm:
    """Manufacturer constants of Eqs. (1)-(2): s^E (6x6), d (6x3), eps^sigma (3x3); see Eq. (5)."""

    s_E: Matrix = spec(unit="1/Pa")
    d: Matrix = spec(unit="m/V")
    eps_T: Matrix = spec(unit="F/m")


@dataclass(frozen=True)
class Piezo:
    """Patch material and thickness; poled along z (thickness), bottom electrode grounded."""

    name: str = spec(max_len=200)
    thickness: float = spec(lo=1e-6, hi=0.05, unit="m")
    rho: float = spec(lo=RHO_RANGE[0], hi=RHO_RANGE[1], unit="kg/m^3")
    voigt_order: str = spec(choices=("ansys", "ieee"))
    stress_form: StressForm | None = spec(None)
    strain_form: StrainForm | None = spec(None)

    def __post_init__(self) -> None:
        if (self.stress_form is None) == (self.strain_form is None):
            raise ValueError(
                "give exactly one of piezo.stress_form (c_E, e, eps_S) or "
                "piezo.strain_form (s_E, d, eps_T)"
            )
        shapes = {
            "c_E": (6, 6),
            "e": (6, 3),
            "eps_S": (3, 3),
            "s_E": (6, 6),
            "d": (6, 3),
            "eps_T": (3, 3),
        }
        form = self.stress_form or self.strain_form
        for fld in dataclasses.fields(form):
            value = getattr(form, fld.name)
            rows, cols = shapes[fld.name]
            if len(value) != rows or any(len(r) != cols for r in value):
                raise ValueError(
                    f"piezo.{fld.name} must be a {rows}x{cols} matrix (list of {rows} "
                    f"rows of {cols} numbers)"
                )
        # Plausibility of the constants (symmetric positive-definite c_E/s_E and permittivities,
        # bounded coupling, Eq. 5 giving a positive-definite eps_S).
        check_piezo_constants(self)
