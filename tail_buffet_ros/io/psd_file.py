"""Measured cross-PSD files of the buffet loads: format, reading with validation, writing.

Two equivalent formats (two-sided PSD in angular frequency, N^2 s/rad, so that a variance is
(1 / 2 pi) times the integral over all omega; loads are the normal forces at the key points):

``.npz`` with the arrays
    omega   (n_omega,)       rad/s, strictly increasing, > 0
    S_FF    (n_omega, N, N)  complex, Hermitian non-negative definite at every frequency
    points  (N, 2) or (N, 3) key-point coordinates on the planform (m)
    areas   (N,)             optional tributary areas (m^2), for reference

``.csv`` (comma separated, ``#`` comments) with tagged rows
    point,i,x,y              one per key point, i = 0 .. N-1
    psd,omega,i,j,re,im      one per frequency and matrix entry (all N x N entries)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..buffet.spectra import CrossSpectrum
from ..exceptions import DataFileError

#: Relative tolerances of the Hermitian and non-negative-definite checks.
HERMITIAN_TOL = 1e-8
DEFINITE_TOL = 1e-8


def write_cross_spectrum(path: Path, spectrum: CrossSpectrum) -> Path:
    """Write ``spectrum`` as ``.npz`` or ``.csv`` (by suffix)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".npz":
        extra = {} if spectrum.areas is None else {"areas": spectrum.areas}
        np.savez(path, omega=spectrum.omega, S_FF=spectrum.S, points=spectrum.points, **extra)
    elif path.suffix == ".csv":
        N = spectrum.n_points
        with path.open("w") as f:
            f.write(
                "# tail_buffet_ros cross-PSD of key-point loads: two-sided, rad/s, N^2 s/rad\n"
            )
            for i, p in enumerate(spectrum.points):
                f.write(f"point,{i},{float(p[0]):.17g},{float(p[1]):.17g}\n")
            ii, jj = np.meshgrid(np.arange(N), np.arange(N), indexing="ij")
            for w, S in zip(spectrum.omega, spectrum.S):
                for i, j, v in zip(ii.ravel(), jj.ravel(), S.ravel()):
                    f.write(f"psd,{float(w):.17g},{i},{j},{v.real:.17g},{v.imag:.17g}\n")
    else:
        raise DataFileError(f"buffet file {path}: suffix {path.suffix!r}; allowed: .npz, .csv")
    return path


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    points, psd = {}, []
    for line_no, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split(",")
        try:
            if fields[0] == "point" and len(fields) == 4:
                points[int(fields[1])] = (float(fields[2]), float(fields[3]))
            elif fields[0] == "psd" and len(fields) == 6:
                psd.append(
                    (
                        float(fields[1]),
                        int(fields[2]),
                        int(fields[3]),
                        float(fields[4]),
                        float(fields[5]),
                    )
                )
            else:
                raise ValueError("unknown row")
        except ValueError as err:
            raise DataFileError(
                f"buffet file {path}, line {line_no}: {line!r} is not a 'point,i,x,y' "
                f"or 'psd,omega,i,j,re,im' row ({err})"
            ) from None
    N = len(points)
    if sorted(points) != list(range(N)) or N == 0:
        raise DataFileError(f"buffet file {path}: point rows must number the key points 0 .. N-1")
    omega = np.unique([r[0] for r in psd])
    S = np.full((len(omega), N, N), np.nan + 0j)
    index = {w: k for k, w in enumerate(omega)}
    for w, i, j, re, im in psd:
        if not (0 <= i < N and 0 <= j < N):
            raise DataFileError(f"buffet file {path}: psd entry ({i}, {j}) outside 0 .. {N - 1}")
        S[index[w], i, j] = re + 1j * im
    if np.isnan(S).any():
        raise DataFileError(
            f"buffet file {path}: the psd rows do not give every entry at every frequency"
        )
    return omega, S, np.array([points[i] for i in range(N)])


def read_cross_spectrum(path: str | Path) -> CrossSpectrum:
    """Read and validate a cross-PSD file (module docstring); errors name the file and field."""
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"buffet file {path} does not exist")
    areas = None
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = {"omega", "S_FF", "points"} - set(data.files)
                if missing:
                    raise DataFileError(
                        f"buffet file {path}: missing arrays {sorted(missing)}; "
                        f"allowed: omega, S_FF, points[, areas]"
                    )
                omega, S, points = data["omega"], data["S_FF"], data["points"]
                areas = data["areas"] if "areas" in data.files else None
        except (OSError, ValueError) as err:
            raise DataFileError(f"buffet file {path} is not a readable .npz ({err})") from err
    elif path.suffix == ".csv":
        omega, S, points = _read_csv(path)
    else:
        raise DataFileError(f"buffet file {path}: suffix {path.suffix!r}; allowed: .npz, .csv")
    return validate_cross_spectrum(
        path,
        np.asarray(omega, dtype=float),
        np.asarray(S, dtype=complex),
        np.asarray(points, dtype=float),
        areas,
    )


def validate_cross_spectrum(path, omega, S, points, areas=None) -> CrossSpectrum:
    """Shape, finiteness, increasing frequencies, Hermitian and non-negative definite checks."""
    if omega.ndim != 1 or omega.size < 2:
        raise DataFileError(f"buffet file {path}: omega must be a 1-D array of at least 2 values")
    if not np.all(np.isfinite(omega)) or omega[0] <= 0 or np.any(np.diff(omega) <= 0):
        raise DataFileError(
            f"buffet file {path}: omega must be finite, > 0 and strictly increasing (rad/s)"
        )
    N = points.shape[0] if points.ndim == 2 else -1
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise DataFileError(
            f"buffet file {path}: points must be (N, 2) or (N, 3); got {points.shape}"
        )
    if S.shape != (omega.size, N, N):
        raise DataFileError(
            f"buffet file {path}: S_FF must be (n_omega, N, N) = "
            f"({omega.size}, {N}, {N}); got {S.shape}"
        )
    if not np.all(np.isfinite(S)):
        raise DataFileError(f"buffet file {path}: S_FF has NaN or infinite entries")
    scale = np.max(np.abs(S), axis=(1, 2))
    asym = np.max(np.abs(S - np.conj(np.swapaxes(S, 1, 2))), axis=(1, 2))
    bad = np.flatnonzero(asym > HERMITIAN_TOL * np.maximum(scale, 1e-300))
    if bad.size:
        k = bad[0]
        raise DataFileError(
            f"buffet file {path}: S_FF is not Hermitian at omega = {omega[k]:g} rad/s "
            f"(max |S - S^*| / max |S| = {asym[k] / scale[k]:.2e}); allowed: "
            f"<= {HERMITIAN_TOL:g}"
        )
    lam = np.linalg.eigvalsh(0.5 * (S + np.conj(np.swapaxes(S, 1, 2))))
    bad = np.flatnonzero(lam[:, 0] < -DEFINITE_TOL * np.maximum(lam[:, -1], 1e-300))
    if bad.size:
        k = bad[0]
        raise DataFileError(
            f"buffet file {path}: S_FF is not non-negative definite at omega = "
            f"{omega[k]:g} rad/s (lowest eigenvalue {lam[k, 0]:.3e}, highest "
            f"{lam[k, -1]:.3e}); allowed: lowest >= -{DEFINITE_TOL:g} x highest"
        )
    pts = np.hstack([points, np.zeros((N, 1))]) if points.shape[1] == 2 else points
    return CrossSpectrum(
        omega=omega, S=S, points=pts, areas=None if areas is None else np.asarray(areas)
    )
