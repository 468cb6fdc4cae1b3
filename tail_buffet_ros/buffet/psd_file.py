"""Measured cross-PSD files of the buffet loads: format, reading with validation, writing.

Two equivalent formats (two-sided PSD in angular frequency, N^2 s/rad, so that a variance is
(1 / 2 pi) times the integral over all omega; loads are the normal forces at the key points):

``.npz`` with the arrays
    omega   (n_omega,)       rad/s, strictly increasing, > 0
    S_FF    (n_omega, N, N)  complex, Hermitian non-negative definite at every frequency
    points  (N, 2) or (N, 3) key-point coordinates on the planform (m)
    areas   (N,)             optional tributary areas (m^2), for reference

``.csv`` (comma separated, ``#`` comments, UTF-8) with tagged rows
    point,i,x,y              one per key point, i = 0 .. N-1
    psd,omega,i,j,re,im      one per frequency and matrix entry (all N x N entries)
A row repeated with the same values is accepted (read once); a repeated point or psd entry with
other values is an error naming both lines.

Reading refuses, in one line naming the file and the array or row: non-regular files (FIFO,
device, directory), files over 256 MiB (.csv: 64 MiB), truncated or foreign archives, arrays
over 1 GiB or not numeric (no pickles), complex or non-finite omega/points/areas, areas that are
not (N,) and > 0, an S_FF that is zero at every frequency, not Hermitian, not non-negative
definite, with entries that overflow the float range in these checks, or with a key point's rms
force outside :data:`RMS_FORCE_RANGE`. What a file must fit in the config (planform, band) is
checked by ``model.target_spectrum``.
"""

from __future__ import annotations

import io
import math
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from .spectra import CrossSpectrum
from ..exceptions import DataFileError
from ..io.bounded_load import read_bounded, shown

#: Relative tolerances of the Hermitian and non-negative-definite checks.
HERMITIAN_TOL = 1e-8
DEFINITE_TOL = 1e-8
#: The rms buffet force a key point may carry (N): the default fin's is 1.8 N (cp_rms 0.1 at
#: 1.5 kPa on 0.012 m^2); a fin's loads span a few decades either way, not the 1e100 N of a
#: spectrum scaled by 1e200 (whose fit overflowed) or the 1e-150 N of one scaled by 1e-300.
RMS_FORCE_RANGE = (1e-6, 1e6)
#: Largest measured file (bytes: ``.npz``, ``.csv``, whose rows cost ~250 bytes each to parse)
#: and largest array inside a ``.npz`` once loaded (bytes).
MAX_FILE_BYTES = 256 << 20
MAX_CSV_BYTES = 64 << 20
MAX_ARRAY_BYTES = 1 << 30
#: The arrays of the ``.npz`` format (others are ignored, never loaded).
ARRAYS = ("omega", "S_FF", "points", "areas")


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


def _fail(path: Path, message: str) -> DataFileError:
    return DataFileError(f"buffet file {path}: {message}")


def _npy_header(member: Any) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of one ``.npy`` member, read from its header without loading the data."""
    version = np.lib.format.read_magic(member)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(member)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(member)
    else:
        raise ValueError(f"npy format version {version}; allowed: 1.0, 2.0")
    return shape, dtype


def _read_npz(path: Path, data: bytes) -> dict[str, np.ndarray]:
    """The arrays of a ``.npz`` held in ``data``, headers checked before any array is loaded."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            headers = {}
            for name in archive.namelist():
                if not name.endswith(".npy"):
                    raise ValueError(f"member {name!r} is not an .npy array")
                with archive.open(name) as member:
                    headers[name[:-4]] = _npy_header(member)
        missing = {"omega", "S_FF", "points"} - set(headers)
        if missing:
            raise _fail(
                path,
                f"missing arrays {sorted(missing)}; allowed: omega, S_FF, points[, areas]",
            )
        for name, (shape, dtype) in headers.items():
            if name not in ARRAYS:
                continue
            if dtype.hasobject or dtype.kind not in "iufc":
                raise _fail(path, f"{name} has dtype {dtype}; allowed: a numeric array")
            size = math.prod(shape) * dtype.itemsize
            if size > MAX_ARRAY_BYTES:
                raise _fail(
                    path,
                    f"{name} of shape {shape} needs {size} bytes; allowed: at most "
                    f"{MAX_ARRAY_BYTES}",
                )
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {name: npz[name] for name in ARRAYS if name in headers}
    except DataFileError:
        raise
    except (
        OSError,
        ValueError,
        EOFError,
        KeyError,
        TypeError,
        NotImplementedError,
        zipfile.BadZipFile,
        zlib.error,
        struct.error,
    ) as err:  # a truncated, empty or foreign archive, a corrupt member
        text = " ".join(str(err).split())
        text = text if len(text) <= 120 else text[:117] + "..."
        raise DataFileError(
            f"buffet file {path} is not a readable .npz ({type(err).__name__}: {text})"
        ) from None


def _read_csv(path: Path, data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise _fail(path, f"invalid UTF-8 at byte {err.start}; allowed: UTF-8 text") from None
    points: dict[int, tuple[float, float]] = {}
    entries: dict[tuple[float, int, int], complex] = {}
    first_line: dict[tuple, int] = {}
    for line_no, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split(",")
        try:
            if fields[0] == "point" and len(fields) == 4:
                key, value = ("point", int(fields[1])), (float(fields[2]), float(fields[3]))
            elif fields[0] == "psd" and len(fields) == 6:
                key = ("psd", float(fields[1]), int(fields[2]), int(fields[3]))
                value = (float(fields[4]), float(fields[5]))
            else:
                raise ValueError("unknown row")
            if not all(math.isfinite(v) for v in value + key[1:]):
                raise ValueError("a value is NaN or infinite")
        except ValueError as err:
            reason = " ".join(str(err).split())[:80]
            raise _fail(
                path,
                f"line {line_no}: {shown(line)} is not a 'point,i,x,y' or "
                f"'psd,omega,i,j,re,im' row of finite numbers ({reason})",
            ) from None
        # A repeated row must repeat the same values: identical duplicates (e.g. files joined
        # with their point rows twice) are accepted, conflicting ones refused.
        if key in first_line:
            old = points[key[1]] if key[0] == "point" else entries[key[1:]]
            old = old if key[0] == "point" else (old.real, old.imag)
            if old != value:
                raise _fail(
                    path,
                    f"line {line_no}: {shown(line)} conflicts with line {first_line[key]} "
                    f"(same {'point' if key[0] == 'point' else 'omega, i, j'}, other values); "
                    f"allowed: one value per entry",
                )
            continue
        first_line[key] = line_no
        if key[0] == "point":
            points[key[1]] = value
        else:
            entries[key[1:]] = complex(*value)
    N = len(points)
    if sorted(points) != list(range(N)) or N == 0:
        raise _fail(path, "point rows must number the key points 0 .. N-1")
    omega = np.unique([w for w, _, _ in entries])
    bad = next(((i, j) for _, i, j in entries if not (0 <= i < N and 0 <= j < N)), None)
    if bad is not None:
        raise _fail(path, f"psd entry {bad} outside 0 .. {N - 1}")
    if omega.size == 0 or len(entries) != omega.size * N * N:  # checked before allocating
        raise _fail(path, "the psd rows do not give every entry at every frequency")
    S = np.empty((len(omega), N, N), dtype=complex)
    index = {w: k for k, w in enumerate(omega)}
    for (w, i, j), v in entries.items():
        S[index[w], i, j] = v
    return omega, S, np.array([points[i] for i in range(N)])


def _real_array(path: Path, name: str, value: Any) -> np.ndarray:
    """``value`` as a float array; complex (even with zero imaginary parts) or text refused."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise _fail(path, f"{name} has dtype {arr.dtype}; allowed: real numbers")
    return arr.astype(float)


def file_digest(path: str | Path) -> str:
    """SHA-256 of a cross-PSD file's bytes (read bounded, as :func:`read_cross_spectrum` does):
    what a cache key takes of a measured load, which no config section holds."""
    import hashlib

    path = Path(path)
    limit = MAX_FILE_BYTES if path.suffix == ".npz" else MAX_CSV_BYTES
    return hashlib.sha256(read_bounded(path, limit, DataFileError, "buffet file")).hexdigest()


def read_cross_spectrum(path: str | Path) -> CrossSpectrum:
    """Read and validate a cross-PSD file (module docstring); errors name the file and field.

    Regular files of at most :data:`MAX_FILE_BYTES` only; ``.npz`` arrays are loaded without
    pickles and only after their headers (dtype, shape) passed.
    """
    path = Path(path)
    if path.suffix not in (".npz", ".csv"):
        raise _fail(path, f"suffix {path.suffix!r}; allowed: .npz, .csv")
    limit = MAX_FILE_BYTES if path.suffix == ".npz" else MAX_CSV_BYTES
    data = read_bounded(path, limit, DataFileError, "buffet file")
    areas = None
    if path.suffix == ".npz":
        arrays = _read_npz(path, data)
        omega, S, points = arrays["omega"], arrays["S_FF"], arrays["points"]
        areas = arrays.get("areas")
    else:
        omega, S, points = _read_csv(path, data)
    if np.asarray(S).dtype.kind not in "iufc":
        raise _fail(path, f"S_FF has dtype {np.asarray(S).dtype}; allowed: complex numbers")
    return validate_cross_spectrum(
        path,
        _real_array(path, "omega", omega),
        np.asarray(S, dtype=complex),
        _real_array(path, "points", points),
        None if areas is None else _real_array(path, "areas", areas),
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
    if points.ndim != 2 or points.shape[1] not in (2, 3) or N == 0:
        raise DataFileError(
            f"buffet file {path}: points must be (N, 2) or (N, 3) with N >= 1; got {points.shape}"
        )
    if not np.all(np.isfinite(points)):
        raise DataFileError(
            f"buffet file {path}: points has NaN or infinite entries; allowed: finite numbers (m)"
        )
    if areas is not None:
        if areas.shape != (N,):
            raise DataFileError(
                f"buffet file {path}: areas must be (N,) = ({N},), one per point; got "
                f"{areas.shape}"
            )
        if not np.all(np.isfinite(areas)) or np.any(areas <= 0):
            k = int(np.flatnonzero(~(np.isfinite(areas) & (areas > 0)))[0])
            raise DataFileError(
                f"buffet file {path}: areas[{k}] = {areas[k]:g} is invalid; allowed: finite, "
                f"> 0 (m^2)"
            )
    if S.shape != (omega.size, N, N):
        raise DataFileError(
            f"buffet file {path}: S_FF must be (n_omega, N, N) = "
            f"({omega.size}, {N}, {N}); got {S.shape}"
        )
    if not np.all(np.isfinite(S)):
        raise DataFileError(
            f"buffet file {path}: S_FF has NaN or infinite entries; allowed: finite numbers"
        )
    # Entries near the float maximum overflow the checks' sums: said as such, not as a numpy
    # RuntimeWarning followed by a verdict on inf or NaN.
    with np.errstate(over="raise", invalid="raise"):
        try:
            _check_matrices(path, omega, S)
            check_rms_force(path, omega, S)
        except FloatingPointError:
            largest = max(np.abs(S.real).max(), np.abs(S.imag).max())
            raise DataFileError(
                f"buffet file {path}: S_FF (largest entry {largest:.3g}) over omega (up to "
                f"{omega[-1]:.3g} rad/s) overflows the float range; allowed: an rms force of "
                f"{RMS_FORCE_RANGE[0]:g} .. {RMS_FORCE_RANGE[1]:g} N at every key point"
            ) from None
    pts = np.hstack([points, np.zeros((N, 1))]) if points.shape[1] == 2 else points
    return CrossSpectrum(
        omega=omega, S=S, points=pts, areas=None if areas is None else np.asarray(areas)
    )


def _check_matrices(path, omega, S) -> None:
    """S_FF not zero everywhere, Hermitian and non-negative definite at every frequency."""
    scale = np.max(np.abs(S), axis=(1, 2))
    if not np.any(scale > 0):
        raise DataFileError(
            f"buffet file {path}: S_FF is zero at every frequency; allowed: a non-zero spectrum"
        )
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


def check_rms_force(path, omega, S, where: str = "") -> None:
    """Each key point's rms force within :data:`RMS_FORCE_RANGE` over ``omega`` (``where``
    names a sub-band in the message)."""
    # The variance of a two-sided PSD in rad/s over the given band: (1/pi) int_0^inf S_ii.
    diag = np.real(np.diagonal(S, axis1=1, axis2=2))
    rms = np.sqrt(np.maximum(np.trapezoid(diag, omega, axis=0), 0.0) / np.pi)
    lo, hi = RMS_FORCE_RANGE
    bad = np.flatnonzero((rms < lo) | (rms > hi))
    if bad.size:
        k = int(bad[np.argmax(np.abs(np.log10(np.maximum(rms[bad], 1e-300))))])
        raise DataFileError(
            f"buffet file {path}: S_FF's rms force{where} at point {k} = {rms[k]:.3g} N is "
            f"invalid; allowed: {lo:g} .. {hi:g} N (a fin's buffet load at a key point)"
        )
