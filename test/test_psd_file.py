"""Measured cross-PSD files (:mod:`tail_buffet_ros.buffet.psd_file`): no garbage accepted.

Issue 26: each mutation of a valid file below is given to ``tail-buffet buffet --strict`` as a
user would (``buffet.source: file``) and must end in one ``tail-buffet: error:`` line naming the
array or row and what is allowed (exit 2) or in a WARNING line (exit 3), never in exit 0, a
traceback or a raw numpy RuntimeWarning (turned into errors here, so one fails the case). The
valid file is the ``--export-psd`` of a small tail (4 key points, 64 frequencies), so each case
takes a fraction of a second.
"""

from __future__ import annotations

import contextlib
import io
import re
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import yaml

from tail_buffet_ros.buffet.psd_file import read_cross_spectrum
from tail_buffet_ros.cli.main import EXIT_ERROR, EXIT_WARNINGS, main

from conftest import raw_with


@dataclass(frozen=True)
class Base:
    """The valid file's arrays and its ``.csv`` text."""

    omega: np.ndarray
    S: np.ndarray
    points: np.ndarray
    areas: np.ndarray
    csv: str


def _small_raw(raw: dict, **buffet) -> dict:
    return raw_with(
        raw,
        buffet=dict(raw["buffet"], points={"n_chord": 2, "n_span": 2}, n_frequencies=64, **buffet),
    )


@pytest.fixture(scope="module")
def base(default_raw, tmp_path_factory) -> Base:
    """The valid file, exported by the CLI from the small synthetic tail."""
    folder = tmp_path_factory.mktemp("psd_base")
    config = folder / "synthetic.yaml"
    config.write_text(yaml.safe_dump(_small_raw(default_raw)))
    for suffix in (".npz", ".csv"):
        argv = ["buffet", "--config", str(config), "-q", "--strict", "--export-psd"]
        assert main(argv + [str(folder / f"sff{suffix}")]) == 0
    s = read_cross_spectrum(folder / "sff.npz")
    assert s.areas is not None
    return Base(s.omega, s.S, s.points[:, :2], s.areas, (folder / "sff.csv").read_text())


def _npz(**arrays) -> Callable[[Base], dict]:
    """A mutation: the base arrays with some replaced (a value of None drops the array)."""

    def make(b: Base) -> dict:
        out = {"omega": b.omega, "S_FF": b.S, "points": b.points, "areas": b.areas}
        for name, f in arrays.items():
            out[name] = None if f is None else f(b)
        return {k: v for k, v in out.items() if v is not None}

    return make


def _at(a: np.ndarray, index, value) -> np.ndarray:
    a = np.array(a, copy=True)
    a[index] = value
    return a


def _spike(b: Base) -> np.ndarray:
    S = np.zeros_like(b.S)
    S[20] = 50 * b.S[20]
    return S


def _outside_band_only(b: Base, level: float = 0.0, below: bool = False) -> dict:
    """The spectrum moved above (or below) the band, ``level`` times it inside: the file still
    covers the band."""
    moved = b.omega[-1] + b.omega if not below else b.omega / 1000
    omega = np.concatenate([b.omega, moved] if not below else [moved, b.omega])
    S = [level * b.S, b.S] if not below else [b.S, level * b.S]
    return dict(omega=omega, S_FF=np.concatenate(S), points=b.points)


def _two_sided(b: Base) -> dict:
    """omega over -max .. max (a two-sided grid), S(-w) = S(w)^T."""
    S = np.concatenate([np.swapaxes(b.S, 1, 2)[::-1], b.S])
    return dict(omega=np.concatenate([-b.omega[::-1], b.omega]), S_FF=S, points=b.points)


def _welch(b: Base) -> dict:
    """A grid starting at DC, as scipy.signal.welch returns it."""
    return dict(
        omega=np.concatenate([[0.0], b.omega]),
        S_FF=np.concatenate([b.S[:1], b.S]),
        points=b.points,
    )


def _random_phase(b: Base) -> np.ndarray:
    """Each point's load given a random phase per frequency: Hermitian, non-negative, but
    incoherent from one frequency to the next (no causal filter follows it)."""
    phase = np.exp(2j * np.pi * np.random.default_rng(0).uniform(size=b.S.shape[:2]))
    return b.S * phase[:, :, None] * phase.conj()[:, None, :]


def _huge_header(b: Base) -> bytes:
    """A .npz whose S_FF header claims (10^6, 400, 400) complex (1.3e12 bytes), data absent."""
    out = io.BytesIO()
    np.savez(out, omega=b.omega, points=b.points)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<c16", "fortran_order": False, "shape": (10**6, 400, 400)}
    )
    with zipfile.ZipFile(out, "a") as archive:
        archive.writestr("S_FF.npy", header.getvalue() + b"\0" * 64)
    return out.getvalue()


def _truncated(b: Base) -> bytes:
    out = io.BytesIO()
    np.savez(out, omega=b.omega, S_FF=b.S, points=b.points)
    return out.getvalue()[: len(out.getvalue()) // 2]


def _npy_bytes(b: Base) -> bytes:
    out = io.BytesIO()
    np.save(out, b.S)
    return out.getvalue()


def _csv_rows(b: Base, edit: Callable[[list[str]], list[str]]) -> str:
    return "\n".join(edit(b.csv.splitlines())) + "\n"


def _csv_field(rows: list[str], row: int, field: int, value: str) -> list[str]:
    psd = [i for i, r in enumerate(rows) if r.startswith("psd,")]
    fields = rows[psd[row]].split(",")
    fields[field] = value
    rows[psd[row]] = ",".join(fields)
    return rows


def _csv_omega_in_hz(rows: list[str]) -> list[str]:
    out = []
    for r in rows:
        f = r.split(",")
        if f[0] == "psd":
            f[1] = repr(float(f[1]) / (2 * np.pi))
        out.append(",".join(f))
    return out


@dataclass(frozen=True)
class Case:
    """One file: what it holds (arrays, bytes or csv text), the expected outcome (``error``,
    ``warning`` or ``accepted``) and a pattern its first message line must contain."""

    name: str
    make: Callable[[Base], dict | bytes | str]
    outcome: str
    match: str
    suffix: str = ".npz"


TWO_PI = 2 * np.pi
BAND = r"buffet\.band_hz = \[0\.5, 200\.0\]"
RMS = r"rms force at point \d+ = .* N is invalid; allowed: 1e-06 \.\. 1e\+06 N"
RMS_IN_BAND = (
    rf"rms force inside {BAND} at point \d+ = .* N is invalid; allowed: 1e-06 \.\. 1e\+06"
)
COVERS = rf"omega covers .* Hz, not all of {BAND}; allowed: a file whose frequencies \(rad/s\)"
UNFITTED = r"filters fit the target cross-PSD to .* % \(tolerance 25 %\)"
CASES = [
    # non-finite values
    Case(
        "nan_in_S_FF",
        _npz(S_FF=lambda b: _at(b.S, (5, 0, 0), np.nan)),
        "error",
        r"S_FF has NaN or infinite entries; allowed: finite numbers",
    ),
    Case(
        "inf_in_S_FF",
        _npz(S_FF=lambda b: _at(b.S, (5, 0, 1), np.inf)),
        "error",
        r"S_FF has NaN or infinite entries; allowed: finite numbers",
    ),
    Case(
        "nan_in_omega",
        _npz(omega=lambda b: _at(b.omega, 3, np.nan)),
        "error",
        r"omega must be finite, > 0 and strictly increasing",
    ),
    Case(
        "inf_in_omega",
        _npz(omega=lambda b: _at(b.omega, -1, np.inf)),
        "error",
        r"omega must be finite, > 0 and strictly increasing",
    ),
    Case(
        "nan_in_points",
        _npz(points=lambda b: _at(b.points, (1, 0), np.nan)),
        "error",
        r"points has NaN or infinite entries; allowed: finite numbers",
    ),
    # not a cross-spectral matrix
    Case(
        "negative_auto_psd",
        _npz(S_FF=lambda b: _at(b.S, (7, 1, 1), -b.S[7, 1, 1])),
        "error",
        r"S_FF is not non-negative definite at omega = .* allowed: lowest >=",
    ),
    Case("negated_S_FF", _npz(S_FF=lambda b: -b.S), "error", r"S_FF is not non-negative definite"),
    Case(
        "coherence_above_one",
        _npz(S_FF=lambda b: b.S * (1 + 2 * (1 - np.eye(4)))),
        "error",
        r"S_FF is not non-negative definite",
    ),
    Case(
        "not_hermitian",
        _npz(S_FF=lambda b: _at(b.S, (9, 0, 1), 1.5 * b.S[9, 0, 1])),
        "error",
        r"S_FF is not Hermitian at omega = .* allowed: <= 1e-08",
    ),
    Case(
        "imaginary_auto_psd",
        _npz(S_FF=lambda b: _at(b.S, (9, 2, 2), b.S[9, 2, 2] * (1 + 1j))),
        "error",
        r"S_FF is not Hermitian",
    ),
    Case("random_phase", _npz(S_FF=_random_phase), "warning", UNFITTED),
    # frequency grid
    Case(
        "omega_decreasing",
        _npz(omega=lambda b: b.omega[::-1]),
        "error",
        r"omega must be finite, > 0 and strictly increasing",
    ),
    Case(
        "omega_duplicate",
        _npz(omega=lambda b: _at(b.omega, 10, b.omega[9])),
        "error",
        r"omega must be finite, > 0 and strictly increasing",
    ),
    Case("omega_two_sided", _two_sided, "error", r"omega must be finite, > 0"),
    Case("omega_from_dc", _welch, "error", r"omega must be finite, > 0"),
    Case(
        "single_frequency",
        _npz(omega=lambda b: b.omega[:1], S_FF=lambda b: b.S[:1]),
        "error",
        r"omega must be a 1-D array of at least 2 values",
    ),
    Case(
        "omega_column_vector",
        _npz(omega=lambda b: b.omega[:, None]),
        "error",
        r"omega must be a 1-D array",
    ),
    Case(
        "first_three_frequencies",
        _npz(omega=lambda b: b.omega[:3], S_FF=lambda b: b.S[:3]),
        "error",
        COVERS,
    ),
    Case(
        "ten_frequencies",
        _npz(omega=lambda b: b.omega[::7], S_FF=lambda b: b.S[::7]),
        "error",
        rf"only 10 frequencies inside {BAND}; allowed: at least 16",
    ),
    Case("omega_in_hz", _npz(omega=lambda b: b.omega / TWO_PI), "error", COVERS),
    Case("omega_times_2pi_twice", _npz(omega=lambda b: b.omega * TWO_PI), "error", COVERS),
    Case("omega_above_nyquist", _npz(omega=lambda b: b.omega * 1000), "error", COVERS),
    Case(
        "omega_near_float_max", _npz(omega=lambda b: b.omega * (1e308 / b.omega[-1])), "error", RMS
    ),
    Case("energy_above_band_only", _outside_band_only, "error", RMS_IN_BAND),
    Case(
        "energy_below_band_only", lambda b: _outside_band_only(b, below=True), "error", RMS_IN_BAND
    ),
    Case("1e-250_inside_band", lambda b: _outside_band_only(b, 1e-250), "error", RMS_IN_BAND),
    # levels
    Case("scaled_1e200", _npz(S_FF=lambda b: 1e200 * b.S), "error", RMS),
    Case("scaled_1e-300", _npz(S_FF=lambda b: 1e-300 * b.S), "error", RMS),
    Case("scaled_1e30", _npz(S_FF=lambda b: 1e30 * b.S), "error", RMS),
    Case("scaled_1e-30", _npz(S_FF=lambda b: 1e-30 * b.S), "error", RMS),
    Case(
        "scaled_to_subnormal",
        _npz(S_FF=lambda b: b.S * (1e-320 / np.abs(b.S).max())),
        "error",
        RMS,
    ),
    Case(
        "scaled_to_float_max",
        _npz(S_FF=lambda b: b.S * (1e308 / np.abs(b.S).max())),
        "error",
        r"S_FF \(largest entry .*\) over omega .* overflows the float range; "
        r"allowed: an rms force of 1e-06 \.\. 1e\+06 N",
    ),
    Case(
        "cross_psd_at_float_max",
        _npz(S_FF=lambda b: b.S + 1.5e308j * (np.eye(4, k=1) - np.eye(4, k=-1))),
        "error",
        r"S_FF \(largest entry 1\.5e\+308\) .* overflows the float range",
    ),
    Case("one_frequency_1e150", _npz(S_FF=lambda b: _at(b.S, 10, 1e150 * b.S[10])), "error", RMS),
    Case(
        "zero_everywhere",
        _npz(S_FF=lambda b: 0 * b.S),
        "error",
        r"S_FF is zero at every frequency; allowed: a non-zero spectrum",
    ),
    Case(
        "dead_channel",
        _npz(S_FF=lambda b: b.S * (np.arange(4) != 2)[:, None] * (np.arange(4) != 2)[None, :]),
        "error",
        RMS,
    ),
    Case("energy_at_one_frequency", _npz(S_FF=_spike), "warning", UNFITTED),
    Case(
        "every_other_frequency_zero",
        _npz(S_FF=lambda b: _at(b.S, slice(1, None, 2), 0)),
        "warning",
        UNFITTED,
    ),
    Case(
        "steep_as_omega_to_the_60",
        _npz(S_FF=lambda b: b.S * (b.omega / b.omega[-1])[:, None, None] ** 60),
        "error",
        r"the fitted filters' PSD error is not finite",
    ),
    # shapes and missing or extra data
    Case(
        "fewer_points_in_S_FF",
        _npz(S_FF=lambda b: b.S[:, :3, :3]),
        "error",
        r"S_FF must be \(n_omega, N, N\) = \(64, 4, 4\); got \(64, 3, 3\)",
    ),
    Case(
        "S_FF_axes_swapped",
        _npz(S_FF=lambda b: np.moveaxis(b.S, 0, -1)),
        "error",
        r"S_FF must be \(n_omega, N, N\) = \(64, 4, 4\); got \(4, 4, 64\)",
    ),
    Case(
        "re_im_last_axis",
        _npz(S_FF=lambda b: np.stack([b.S.real, b.S.imag], axis=-1)),
        "error",
        r"S_FF must be \(n_omega, N, N\)",
    ),
    Case(
        "extra_point",
        _npz(points=lambda b: np.vstack([b.points, b.points[:1]])),
        "error",
        r"areas must be \(N,\) = \(5,\), one per point; got \(4,\)",
    ),
    Case(
        "extra_point_no_areas",
        _npz(points=lambda b: np.vstack([b.points, b.points[:1]]), areas=None),
        "error",
        r"S_FF must be \(n_omega, N, N\) = \(64, 5, 5\); got \(64, 4, 4\)",
    ),
    Case(
        "points_flattened",
        _npz(points=lambda b: b.points.ravel()),
        "error",
        r"points must be \(N, 2\) or \(N, 3\)",
    ),
    Case(
        "points_in_mm",
        _npz(points=lambda b: 1000 * b.points),
        "error",
        r"key point 0 at .* outside the planform of the config; allowed: \(x, y\) on",
    ),
    Case(
        "points_in_aircraft_axes",
        _npz(points=lambda b: np.stack([b.points[:, 0], 0 * b.points[:, 0], b.points[:, 1]], 1)),
        "error",
        r"key point 0 at z = 0\.125 m lies off the fin; allowed: \|z\| <= "
        r"geometry\.thickness / 2 = 0\.0015 m",
    ),
    Case(
        "points_repeated",
        _npz(points=lambda b: b.points[[0, 1, 2, 1]]),
        "error",
        r"key points 1 and 3 coincide at \[.*\]; allowed: distinct points",
    ),
    Case(
        "missing_S_FF",
        _npz(S_FF=None),
        "error",
        r"missing arrays \['S_FF'\]; allowed: omega, S_FF, points",
    ),
    Case("missing_points", _npz(points=None), "error", r"missing arrays \['points'\]"),
    Case(
        "areas_negative",
        _npz(areas=lambda b: -b.areas),
        "error",
        r"areas\[0\] = -.* is invalid; allowed: finite, > 0",
    ),
    # types
    Case(
        "complex_omega",
        _npz(omega=lambda b: b.omega + 0j),
        "error",
        r"omega has dtype complex128; allowed: real numbers",
    ),
    Case(
        "S_FF_as_text",
        _npz(S_FF=lambda b: b.S.astype(str)),
        "error",
        r"S_FF has dtype <U\d+; allowed: a numeric array",
    ),
    Case(
        "S_FF_object_array",
        _npz(S_FF=lambda b: b.S.astype(object)),
        "error",
        r"S_FF has dtype object; allowed: a numeric array",
    ),
    Case(
        "S_FF_boolean",
        _npz(S_FF=lambda b: b.S.real > 0),
        "error",
        r"S_FF has dtype bool; allowed: a numeric array",
    ),
    # the file itself
    Case("truncated", _truncated, "error", r"is not a readable \.npz"),
    Case("empty_file", lambda b: b"", "error", r"is not a readable \.npz"),
    Case(
        "png_named_npz",
        lambda b: b"\x89PNG\r\n\x1a\n" + b"\0" * 100,
        "error",
        r"is not a readable \.npz",
    ),
    Case("npy_named_npz", _npy_bytes, "error", r"is not a readable \.npz"),
    Case(
        "huge_array_header",
        _huge_header,
        "error",
        r"S_FF of shape \(1000000, 400, 400\) needs \d+ bytes; allowed: at most",
    ),
    Case(
        "matlab_file",
        lambda b: b"MATLAB 5.0 MAT-file",
        "error",
        r"suffix '\.mat'; allowed: \.npz, \.csv",
        ".mat",
    ),
    # csv
    Case(
        "csv_nan",
        lambda b: _csv_rows(b, lambda r: _csv_field(r, 3, 4, "nan")),
        "error",
        r"line \d+: .* row of finite numbers",
        ".csv",
    ),
    Case(
        "csv_units_text",
        lambda b: _csv_rows(b, lambda r: _csv_field(r, 3, 4, "1.2e-3 N^2s")),
        "error",
        r"line \d+: .* is not a 'point,i,x,y' or 'psd,omega,i,j,re,im' row",
        ".csv",
    ),
    Case(
        "csv_missing_row",
        lambda b: _csv_rows(b, lambda r: r[:-1]),
        "error",
        r"the psd rows do not give every entry at every frequency",
        ".csv",
    ),
    Case(
        "csv_truncated_mid_row",
        lambda b: b.csv[: len(b.csv) // 2],
        "error",
        r"line \d+: .* is not a 'point,i,x,y' or 'psd,omega,i,j,re,im' row",
        ".csv",
    ),
    Case(
        "csv_semicolons",
        lambda b: b.csv.replace(",", ";"),
        "error",
        r"line 2: .* is not a 'point,i,x,y'",
        ".csv",
    ),
    Case("csv_omega_in_hz", lambda b: _csv_rows(b, _csv_omega_in_hz), "error", COVERS, ".csv"),
    Case(
        "csv_utf16",
        lambda b: b.csv.encode("utf-16"),
        "error",
        r"invalid UTF-8 at byte 0; allowed: UTF-8 text",
        ".csv",
    ),
    Case("csv_empty", lambda b: "", "error", r"point rows must number the key points", ".csv"),
]
#: Files that are no garbage, each an edge of what the checks see: accepted without a warning.
VALID = [
    Case("valid_npz", _npz(), "accepted", ""),
    Case("valid_csv", lambda b: b.csv, "accepted", "", ".csv"),
    Case(
        "valid_single_precision",
        _npz(omega=lambda b: b.omega.astype(np.float32), S_FF=lambda b: b.S.astype(np.complex64)),
        "accepted",
        "",
    ),
    Case(
        "valid_coherent_white_load", _npz(S_FF=lambda b: np.full_like(b.S, 1e-3)), "accepted", ""
    ),
    Case(
        "valid_band_within_a_wider_file",
        _npz(
            omega=lambda b: np.concatenate([b.omega[:1] / 2, b.omega, 2 * b.omega[-1:]]),
            S_FF=lambda b: np.concatenate([b.S[:1], b.S, b.S[-1:]]),
        ),
        "accepted",
        "",
    ),
]


def _write(case: Case, b: Base, folder: Path) -> Path:
    path = folder / f"{case.name}{case.suffix}"
    content = case.make(b)
    if isinstance(content, dict):
        np.savez(path, **content)
    elif isinstance(content, str):
        path.write_text(content)
    else:
        path.write_bytes(content)
    return path


def run_case(case: Case, b: Base, folder: Path, raw: dict) -> tuple[int, str]:
    """``tail-buffet buffet --strict`` on the mutated file: (exit code, stderr)."""
    data = _write(case, b, folder)
    config = folder / f"{case.name}.yaml"
    config.write_text(yaml.safe_dump(_small_raw(raw, source="file", file=str(data))))
    err = io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stderr(err):
        warnings.simplefilter("error", RuntimeWarning)
        code = main(["buffet", "--config", str(config), "-q", "--strict", "--json"])
    return code, err.getvalue()


def test_there_are_at_least_30_distinct_cases():
    names = [c.name for c in CASES + VALID]
    assert len(set(names)) == len(names) and len(CASES) >= 30


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_garbage_psd_file_is_refused_or_warned(case, base, default_raw, tmp_path, capsys):
    code, err = run_case(case, base, tmp_path, default_raw)
    capsys.readouterr()  # the --json summary of a (wrongly) accepted file
    lines = err.splitlines()
    # nothing but the command's own lines: no traceback, no numpy or other library warning
    assert lines and all(line.startswith("tail-buffet:") for line in lines), err
    if case.outcome == "error":
        assert code == EXIT_ERROR, err
        assert len(lines) == 1 and lines[0].startswith("tail-buffet: error: buffet"), err
        if case.suffix != ".mat":
            assert f"{case.name}{case.suffix}" in lines[0] or "fitted filters" in lines[0]
    else:
        assert code == EXIT_WARNINGS, err
        assert lines and all(line.startswith("tail-buffet: WARNING: buffet") for line in lines)
    assert re.search(case.match, lines[0]), lines[0]


@pytest.mark.parametrize("case", VALID, ids=[c.name for c in VALID])
def test_valid_psd_file_is_accepted(case, base, default_raw, tmp_path, capsys):
    """The controls: the unmutated file and valid edges pass --strict (so each refusal above is
    the mutation's)."""
    code, err = run_case(case, base, tmp_path, default_raw)
    assert code == 0 and "tail-buffet:" not in err, err
    assert '"warnings": []' in capsys.readouterr().out
