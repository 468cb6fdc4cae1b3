"""The tail configuration: one YAML file describes a tail, every stage reads its own sections.

Units are SI (metres, pascals, kg/m^3, hertz, volts); angles carry ``_deg``. The planform lies in
the x-y plane (x chordwise aft, y spanwise from the clamped root at y = 0), the plate thickness
along z, the patches bonded on the +z face.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from ..exceptions import ConfigError
from .schema import build, spec

Matrix = tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class Geometry:
    """Trapezoidal fin planform, root clamped (metres, degrees)."""

    root_chord: float = spec(lo=0, lo_open=True, unit="m")
    tip_chord: float = spec(lo=0, lo_open=True, unit="m")
    span: float = spec(lo=0, lo_open=True, unit="m")
    sweep_le_deg: float = spec(lo=-60, hi=75, unit="deg")
    thickness: float = spec(lo=0, lo_open=True, unit="m")

    def x_leading_edge(self, y: Any) -> Any:
        """Leading-edge x at span station y."""
        return y * math.tan(math.radians(self.sweep_le_deg))

    def chord(self, y: Any) -> Any:
        """Local chord at span station y (linear taper)."""
        return self.root_chord + (self.tip_chord - self.root_chord) * y / self.span

    def contains(self, x: float, y: float, tol: float = 1e-9) -> bool:
        """True when (x, y) lies on the planform (boundary included)."""
        if not -tol <= y <= self.span + tol:
            return False
        xi = (x - self.x_leading_edge(y)) / self.chord(y)
        return -tol <= xi <= 1 + tol

    @property
    def area(self) -> float:
        """Planform area (m^2)."""
        return 0.5 * (self.root_chord + self.tip_chord) * self.span

    @property
    def mean_chord(self) -> float:
        """Mean geometric chord (m)."""
        return 0.5 * (self.root_chord + self.tip_chord)


@dataclass(frozen=True)
class Material:
    """Isotropic host material."""

    E: float = spec(lo=0, lo_open=True, unit="Pa")
    nu: float = spec(lo=-1, hi=0.5, lo_open=True, hi_open=True)
    rho: float = spec(lo=0, lo_open=True, unit="kg/m^3")


@dataclass(frozen=True)
class Mesh:
    """In-plane element counts of the host plate (one quadratic element through the thickness)."""

    n_chord: int = spec(lo=1, hi=400)
    n_span: int = spec(lo=1, hi=400)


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

    name: str = spec()
    thickness: float = spec(lo=0, lo_open=True, unit="m")
    rho: float = spec(lo=0, lo_open=True, unit="kg/m^3")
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


@dataclass(frozen=True)
class Patch:
    """One piezo patch: chordwise edges as fractions of the local chord, spanwise edges in metres.

    The chordwise edges follow lines of constant chord fraction (parallel to neither edge exactly
    on a tapered fin), so the patch conforms to the fin's mapped mesh without distorted elements.
    """

    name: str = spec()
    chord_start: float = spec(lo=0, hi=1)
    chord_end: float = spec(lo=0, hi=1)
    y_start: float = spec(lo=0, unit="m")
    y_end: float = spec(lo=0, unit="m")

    def __post_init__(self) -> None:
        if not self.chord_start < self.chord_end:
            raise ValueError(
                f"patch {self.name}: chord_start ({self.chord_start}) must be < "
                f"chord_end ({self.chord_end})"
            )
        if not self.y_start < self.y_end:
            raise ValueError(
                f"patch {self.name}: y_start ({self.y_start}) must be < y_end ({self.y_end})"
            )


@dataclass(frozen=True)
class Point:
    """A named planform point (metres) on the plate mid-surface."""

    name: str = spec()
    x: float = spec(unit="m")
    y: float = spec(unit="m")


@dataclass(frozen=True)
class Modal:
    """Modal truncation: ``n_modes`` retained, ``n_modes_computed`` solved (spillover studies)."""

    n_modes: int = spec(6, lo=1, hi=200)
    n_modes_computed: int = spec(16, lo=1, hi=200)

    def __post_init__(self) -> None:
        if self.n_modes > self.n_modes_computed:
            raise ValueError(
                f"modal.n_modes ({self.n_modes}) must be <= modal.n_modes_computed "
                f"({self.n_modes_computed})"
            )


@dataclass(frozen=True)
class Damping:
    """Rayleigh damping (Eq. 8) fitted to two damping ratios at two frequencies."""

    ratios: tuple[float, float] = spec(lo=0, hi=1, hi_open=True)
    frequencies_hz: tuple[float, float] = spec(lo=0, lo_open=True, unit="Hz")

    def __post_init__(self) -> None:
        if self.frequencies_hz[0] == self.frequencies_hz[1]:
            raise ValueError("damping.frequencies_hz must be two different frequencies")


@dataclass(frozen=True)
class Panels:
    """Doublet-lattice panels on the fin (uniform in chord fraction and span)."""

    n_chord: int = spec(16, lo=1, hi=200)
    n_span: int = spec(12, lo=1, hi=200)


@dataclass(frozen=True)
class ReducedFrequencies:
    """Reduced frequencies k = omega b_R / V of the GAF table."""

    k_min: float = spec(0.001, lo=0, lo_open=True)
    k_max: float = spec(4.0, lo=0, lo_open=True)
    n: int = spec(24, lo=2, hi=200)
    spacing: str = spec("log", choices=("log", "linear"))

    def __post_init__(self) -> None:
        if not self.k_min < self.k_max:
            raise ValueError(
                f"aero.reduced_frequencies.k_min ({self.k_min}) must be < k_max ({self.k_max})"
            )


@dataclass(frozen=True)
class RFA:
    """Rational function approximation of the GAFs (Eq. 21)."""

    method: str = spec("minimum_state", choices=("minimum_state", "roger"))
    n_lag: int = spec(4, lo=1, hi=20)
    match_k0: bool = spec(True)
    study_max_lag: int = spec(8, lo=1, hi=20)


@dataclass(frozen=True)
class FlutterSweep:
    """Airspeeds of the stability sweep (m/s)."""

    v_min: float = spec(2.0, lo=0, lo_open=True, unit="m/s")
    v_max: float = spec(250.0, lo=0, lo_open=True, unit="m/s")
    n: int = spec(125, lo=2, hi=5000)

    def __post_init__(self) -> None:
        if not self.v_min < self.v_max:
            raise ValueError(f"aero.sweep.v_min ({self.v_min}) must be < v_max ({self.v_max})")


@dataclass(frozen=True)
class Aero:
    """Flight condition and the unsteady aerodynamic model (Section III of [1])."""

    airspeed: float = spec(50.0, lo=0, lo_open=True, unit="m/s")
    mach: float = spec(0.0, lo=0, hi=1, hi_open=True)
    air_density: float = spec(1.225, lo=0, lo_open=True, unit="kg/m^3")
    b_ref: float | None = spec(None, lo=0, lo_open=True, unit="m")
    reflection_plane: bool = spec(True)
    panels: Panels = spec(Panels())
    reduced_frequencies: ReducedFrequencies = spec(ReducedFrequencies())
    rfa: RFA = spec(RFA())
    sweep: FlutterSweep = spec(FlutterSweep())
    workers: int | None = spec(None, lo=1, hi=64)

    @property
    def dynamic_pressure(self) -> float:
        """q_d = rho V^2 / 2 (Pa)."""
        return 0.5 * self.air_density * self.airspeed**2


@dataclass(frozen=True)
class KeyPoints:
    """Buffet key points: centres of an n_chord x n_span (chord fraction, span) grid."""

    n_chord: int = spec(4, lo=1, hi=50)
    n_span: int = spec(4, lo=1, hi=50)


@dataclass(frozen=True)
class Coherence:
    """Davenport-type decay: coh = exp(-omega / (2 pi V) sqrt((c_x dx)^2 + (c_y dy)^2))."""

    chordwise: float = spec(6.0, lo=0)
    spanwise: float = spec(6.0, lo=0)


@dataclass(frozen=True)
class SyntheticBuffet:
    """Synthetic buffet pressure field (see ``tail_buffet_ros.buffet.spectra``)."""

    shape: str = spec("bandpass", choices=("bandpass", "vonkarman"))
    cp_rms: float = spec(0.1, lo=0, lo_open=True)
    peak_frequency_parameter: float = spec(0.6, lo=0, lo_open=True)
    reference_chord: float = spec(1.2, lo=0, lo_open=True, unit="m")
    bandwidth: float = spec(0.5, lo=0, lo_open=True)
    coherence: Coherence = spec(Coherence())
    convection_speed_ratio: float | None = spec(None, lo=0, lo_open=True)

    def peak_frequency_hz(self, airspeed: float) -> float:
        """f_p = n V / c_ref."""
        return self.peak_frequency_parameter * airspeed / self.reference_chord


@dataclass(frozen=True)
class Buffet:
    """Random buffet loads by POD of a cross-PSD matrix (Section IV of [1])."""

    source: str = spec("synthetic", choices=("synthetic", "file"))
    file: str | None = spec(None)
    points: KeyPoints = spec(KeyPoints())
    synthetic: SyntheticBuffet = spec(SyntheticBuffet())
    band_hz: tuple[float, float] = spec((0.5, 200.0), lo=0, lo_open=True, unit="Hz")
    n_frequencies: int = spec(400, lo=16, hi=20000)
    energy_fraction: float = spec(0.99, lo=0, hi=1, lo_open=True)
    filter_order: int = spec(4, lo=1, hi=20)

    def __post_init__(self) -> None:
        if self.source == "file" and not self.file:
            raise ValueError("buffet.source = 'file' needs buffet.file (a .npz or .csv path)")
        if not self.band_hz[0] < self.band_hz[1]:
            raise ValueError(f"buffet.band_hz must be increasing; got {list(self.band_hz)}")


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
        return np.geomspace(self.min, self.max, self.n)


CONTROLLER_NAMES = ("suboptimal", "sof", "lqg", "lqr", "off")


@dataclass(frozen=True)
class Control:
    """Controller selection, voltage limit and weight tuning (Section V of [1])."""

    controller: str = spec("lqg", choices=CONTROLLER_NAMES)
    voltage_limit: float = spec(600.0, lo=0, lo_open=True, unit="V")
    sensor_noise: float = spec(1e-7, lo=0, lo_open=True, unit="(m/s)^2 s")
    lqg_hsv_tolerance: float = spec(1e-4, lo=0, hi=1, hi_open=True)
    rho_grid: WeightGrid = spec(WeightGrid())


@dataclass(frozen=True)
class Simulation:
    """Discrete-time closed-loop simulation."""

    rate_hz: float = spec(1000.0, lo=10, hi=1e5, unit="Hz")
    duration_s: float = spec(20.0, lo=0, lo_open=True, unit="s")
    settle_s: float = spec(2.0, lo=0, unit="s")
    seed: int = spec(1, lo=0)
    delay_samples: int = spec(1, lo=0, hi=1)


@dataclass(frozen=True)
class TailConfig:
    """A whole tail: geometry, materials, mesh, patches, measurement points, modal settings."""

    geometry: Geometry = spec()
    material: Material = spec()
    mesh: Mesh = spec()
    piezo: Piezo = spec()
    patches: tuple[Patch, ...] = spec()
    sensors: tuple[Point, ...] = spec()
    monitor: Point = spec()
    damping: Damping = spec()
    modal: Modal = spec(Modal())
    aero: Aero = spec(Aero())
    buffet: Buffet = spec(Buffet())
    control: Control = spec(Control())
    simulation: Simulation = spec(Simulation())
    description: str = spec("")

    def __post_init__(self) -> None:
        geo = self.geometry
        for i, patch in enumerate(self.patches):
            if patch.y_end > geo.span:
                raise ConfigError(
                    f"config: patches[{i}] ({patch.name}).y_end = {patch.y_end} lies "
                    f"outside the planform; allowed: 0 <= y_start < y_end <= span "
                    f"= {geo.span} (m)"
                )
        for i, j in _overlapping_pairs(self.patches):
            a, b = self.patches[i], self.patches[j]
            raise ConfigError(
                f"config: patches[{i}] ({a.name}) and patches[{j}] ({b.name}) overlap "
                f"or touch; allowed: disjoint patches with a gap between electrodes"
            )
        _unique_names("patches", [p.name for p in self.patches])
        _unique_names("sensors", [p.name for p in self.sensors] + [self.monitor.name])
        for key, point in [(f"sensors[{i}]", p) for i, p in enumerate(self.sensors)] + [
            ("monitor", self.monitor)
        ]:
            if not geo.contains(point.x, point.y):
                raise ConfigError(
                    f"config: {key} ({point.name}) at x = {point.x}, y = {point.y} lies "
                    f"outside the planform; allowed: 0 <= y <= {geo.span} and "
                    f"x_le(y) <= x <= x_le(y) + chord(y) (m)"
                )
        if not self.sensors:
            raise ConfigError("config: sensors = [] is invalid; allowed: at least one point")


def _unique_names(key: str, names: list[str]) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise ConfigError(f"config: {key}: name {name!r} is used twice; allowed: unique names")
        seen.add(name)


def _overlapping_pairs(patches: Iterable[Patch]) -> list[tuple[int, int]]:
    items = list(patches)
    return [
        (i, j)
        for i in range(len(items))
        for j in range(i + 1, len(items))
        if items[i].chord_start <= items[j].chord_end
        and items[j].chord_start <= items[i].chord_end
        and items[i].y_start <= items[j].y_end
        and items[j].y_start <= items[i].y_end
    ]


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``40e9`` as a float (YAML 1.1 demands a dot and a sign)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)$|^[-+]?(?:\d+\.\d*|\.\d+)$"),
    list("-+0123456789."),
)


def parse_config(raw: Any) -> TailConfig:
    """Validate a parsed YAML mapping into a :class:`TailConfig`."""
    return build(TailConfig, raw, "tail")


def load_config(path: str | os.PathLike | None = None) -> TailConfig:
    """Load and validate a tail YAML file (default: the packaged ``config/tail_buffet.yaml``)."""
    path = Path(path) if path is not None else default_config_path()
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"config: cannot read {path}: {err.strerror}") from err
    try:
        raw = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        raise ConfigError(f"config: {path} is not valid YAML: {err}") from err
    config = parse_config(raw)
    b = config.buffet
    if b.file is not None and not Path(b.file).is_absolute():  # relative to the YAML file
        config = dataclasses.replace(
            config, buffet=dataclasses.replace(b, file=str((path.parent / b.file).resolve()))
        )
    return config


def default_config_path() -> Path:
    """The packaged default tail: source tree, pip ``share/`` install, or colcon install."""
    name = Path("config") / "tail_buffet.yaml"
    candidates = [
        Path(__file__).resolve().parents[2] / name,
        Path(sys.prefix) / "share" / "tail_buffet_ros" / name,
    ]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / "tail_buffet_ros" / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ConfigError(
        "config: the packaged config/tail_buffet.yaml was not found (looked in "
        + ", ".join(str(c) for c in candidates)
        + "); pass --config PATH"
    )


def section_hash(config: TailConfig, sections: Iterable[str], salt: str = "") -> str:
    """SHA-256 of the named config sections (canonical JSON) plus ``salt`` (code/model version)."""
    whole = dataclasses.asdict(config)
    payload = {name: whole[name] for name in sections}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":")) + salt
    return hashlib.sha256(text.encode()).hexdigest()
