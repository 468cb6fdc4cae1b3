"""The tail configuration: one YAML file describes a tail, every stage reads its own sections.

Units are SI (metres, pascals, kg/m^3, hertz, volts); angles carry ``_deg``. The planform lies in
the x-y plane (x chordwise aft, y spanwise from the clamped root at y = 0), the plate thickness
along z, the patches bonded on the +z face.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from ..exceptions import ConfigError
from ..io.bounded_load import shown
from ..io.yaml_reader import read_yaml
from .control import Control, Simulation, Uncertainty
from .piezo import RHO_RANGE, Piezo, StrainForm, StressForm  # noqa: F401  (the tail's piezo)
from .schema import build, spec

#: Most patches (and most sensors) of a tail; the overlap check is quadratic in their number.
MAX_PATCHES = 200
#: Largest plate thickness as a fraction of the smaller (root or tip) chord.
MAX_THICKNESS_TO_CHORD = 0.25
#: Taper ratios tip_chord / root_chord of a fin (a tip ten times the root chord made a plate
#: whose first mode was 0.25 Hz); rectangular (1) and mildly inverse-tapered plates included.
MIN_TAPER, MAX_TAPER = 0.05, 1.5


@dataclass(frozen=True)
class Geometry:
    """Trapezoidal fin planform, root clamped (metres, degrees)."""

    root_chord: float = spec(lo=1e-3, hi=100, unit="m")
    tip_chord: float = spec(lo=1e-3, hi=100, unit="m")
    span: float = spec(lo=1e-3, hi=100, unit="m")
    sweep_le_deg: float = spec(lo=-60, hi=75, unit="deg")
    thickness: float = spec(lo=1e-5, hi=0.5, unit="m")
    # Chord fraction over which the plate tapers linearly to a sharp leading and trailing edge
    # (bevelled wind-tunnel plates); 0: uniform thickness.
    edge_bevel: float = spec(0.0, lo=0, hi=0.5, hi_open=True)

    def __post_init__(self) -> None:
        if not MIN_TAPER <= self.tip_chord / self.root_chord <= MAX_TAPER:
            raise ConfigError(
                f"config: tail.geometry.tip_chord = {self.tip_chord!r} is invalid; allowed: "
                f"{MIN_TAPER:g} to {MAX_TAPER:g} x the root chord = "
                f"{MIN_TAPER * self.root_chord:.4g} .. {MAX_TAPER * self.root_chord:.4g} (m; a "
                "fin's taper ratio: beyond it the plate is no fin the models are validated on)"
            )
        smallest = min(self.root_chord, self.tip_chord)
        if self.thickness > MAX_THICKNESS_TO_CHORD * smallest:
            raise ConfigError(
                f"config: tail.geometry.thickness = {self.thickness!r} is invalid; allowed: "
                f"at most {MAX_THICKNESS_TO_CHORD:g} x the smaller chord = "
                f"{MAX_THICKNESS_TO_CHORD * smallest:.4g} (m; a plate, not a block)"
            )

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

    E: float = spec(lo=1e8, hi=1e12, unit="Pa")
    nu: float = spec(lo=-1, hi=0.5, lo_open=True, hi_open=True)
    rho: float = spec(lo=RHO_RANGE[0], hi=RHO_RANGE[1], unit="kg/m^3")


@dataclass(frozen=True)
class Mesh:
    """In-plane element counts of the host plate (one quadratic element through the thickness)."""

    n_chord: int = spec(lo=1, hi=400)
    n_span: int = spec(lo=1, hi=400)


#: Where a patch may sit: one face of the host, or a bimorph pair on both; a layout study tries
#: the top face and bimorph pairs (a bottom-only layout mirrors a top one).
PATCH_FACES = ("top", "bottom", "both")
LAYOUT_FACES = ("top", "both")


@dataclass(frozen=True)
class Patch:
    """One piezo patch: chordwise edges as fractions of the local chord, spanwise edges in metres.

    The chordwise edges follow lines of constant chord fraction (parallel to neither edge exactly
    on a tapered fin), so the patch conforms to the fin's mapped mesh without distorted elements.
    ``face``: bonded on the +z face (``top``), the -z face (``bottom``) or both, one command
    channel driving the two layers in antiphase (a bimorph pair). Every layer is poled along +z
    with its outer electrode driven, so a positive command bends the fin the same way on
    either face.
    """

    name: str = spec(max_len=200)
    chord_start: float = spec(lo=0, hi=1)
    chord_end: float = spec(lo=0, hi=1)
    y_start: float = spec(lo=0, unit="m")
    y_end: float = spec(lo=0, unit="m")
    face: str = spec("top", choices=PATCH_FACES)

    @property
    def faces(self) -> tuple[str, ...]:
        """The faces it covers, ``top`` and/or ``bottom``."""
        return ("top", "bottom") if self.face == "both" else (self.face,)

    def __post_init__(self) -> None:
        if not self.chord_start < self.chord_end:
            raise ValueError(
                f"patch {_label(self.name)}: chord_start ({self.chord_start}) must be < "
                f"chord_end ({self.chord_end})"
            )
        if not self.y_start < self.y_end:
            raise ValueError(
                f"patch {_label(self.name)}: y_start ({self.y_start}) must be < y_end "
                f"({self.y_end})"
            )


@dataclass(frozen=True)
class Point:
    """A named planform point (metres) on the plate mid-surface."""

    name: str = spec(max_len=200)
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
        if not self.frequencies_hz[0] < self.frequencies_hz[1]:
            raise ValueError(
                f"damping.frequencies_hz = {list(self.frequencies_hz)} must be two increasing "
                "frequencies (the ratios[0] at the lower one)"
            )


@dataclass(frozen=True)
class Panels:
    """Doublet-lattice panels on the fin (uniform in chord fraction and span)."""

    n_chord: int = spec(16, lo=1, hi=200)
    n_span: int = spec(12, lo=1, hi=200)


@dataclass(frozen=True)
class ReducedFrequencies:
    """Reduced frequencies k = omega b_R / V of the GAF table.

    ``k_max: auto`` covers the highest retained mode at ``speed_min`` (default: the configured
    airspeed) with a margin (:func:`tail_buffet_ros.aero.gaf.reduced_frequencies`).
    """

    k_min: float = spec(0.001, lo=0, lo_open=True)
    k_max: float | None = spec(None, lo=0, lo_open=True, auto=True)
    n: int = spec(24, lo=2, hi=200)
    spacing: str = spec("log", choices=("log", "linear"))
    speed_min: float | None = spec(None, lo=0, lo_open=True, unit="m/s", auto=True)

    def __post_init__(self) -> None:
        if self.k_max is not None and not self.k_min < self.k_max:
            raise ValueError(
                f"aero.reduced_frequencies.k_min ({self.k_min}) must be < k_max ({self.k_max})"
            )


@dataclass(frozen=True)
class RFA:
    """Rational function approximation of the GAFs (Eq. 21).

    The fit starts with ``n_lag`` lags and takes more, up to ``max_lag``, until its weighted
    error is at most ``tolerance``; a fit that stays above it is reported as a warning.
    """

    method: str = spec("minimum_state", choices=("minimum_state", "roger"))
    n_lag: int = spec(4, lo=1, hi=20)
    match_k0: bool = spec(True)
    study_max_lag: int = spec(8, lo=1, hi=20)
    tolerance: float = spec(0.02, lo=0, lo_open=True, hi=1)
    max_lag: int = spec(12, lo=1, hi=20)

    def __post_init__(self) -> None:
        if self.max_lag < self.n_lag:
            raise ValueError(
                f"aero.rfa.max_lag ({self.max_lag}) must be >= n_lag ({self.n_lag}); "
                "set them equal to fix the number of lags"
            )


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
class TailConfig:
    """A whole tail: geometry, materials, mesh, patches, measurement points, modal settings."""

    geometry: Geometry = spec()
    material: Material = spec()
    mesh: Mesh = spec()
    patches: tuple[Patch, ...] = spec(max_len=MAX_PATCHES)
    sensors: tuple[Point, ...] = spec(max_len=MAX_PATCHES)
    monitor: Point = spec()
    damping: Damping = spec()
    piezo: Piezo | None = spec(None)  # needed only with patches
    modal: Modal = spec(Modal())
    aero: Aero = spec(Aero())
    buffet: Buffet = spec(Buffet())
    control: Control = spec(Control())
    simulation: Simulation = spec(Simulation())
    uncertainty: Uncertainty = spec(Uncertainty())
    description: str = spec("", max_len=100000)

    def __post_init__(self) -> None:
        geo = self.geometry
        if self.patches and self.piezo is None:
            raise ConfigError(
                "config: missing key tail.piezo; allowed: the patches' piezoceramic "
                "(required when tail.patches is not empty)"
            )
        for i, patch in enumerate(self.patches):
            if patch.y_end > geo.span:
                raise ConfigError(
                    f"config: tail.patches[{i}] ({_label(patch.name)}).y_end = {patch.y_end} lies "
                    f"outside the planform; allowed: 0 <= y_start < y_end <= span "
                    f"= {geo.span} (m)"
                )
        for i, j in _overlapping_pairs(self.patches):
            a, b = self.patches[i], self.patches[j]
            raise ConfigError(
                f"config: tail.patches[{i}] ({_label(a.name)}) and patches[{j}] "
                f"({_label(b.name)}) overlap "
                f"or touch; allowed: disjoint patches with a gap between electrodes"
            )
        bevel = geo.edge_bevel
        for i, patch in enumerate(self.patches):
            if bevel and not bevel <= patch.chord_start < patch.chord_end <= 1 - bevel:
                raise ConfigError(
                    f"config: tail.patches[{i}] ({_label(patch.name)}) lies on the bevelled "
                    f"edge; allowed: {bevel:g} <= chord_start < chord_end <= {1 - bevel:g} "
                    "(the full-thickness part, geometry.edge_bevel)"
                )
        _unique_names("patches", [p.name for p in self.patches])
        _unique_names("sensors", [p.name for p in self.sensors] + [self.monitor.name])
        for key, point in [(f"sensors[{i}]", p) for i, p in enumerate(self.sensors)] + [
            ("monitor", self.monitor)
        ]:
            if not geo.contains(point.x, point.y):
                raise ConfigError(
                    f"config: tail.{key} ({_label(point.name)}) at x = {point.x}, "
                    f"y = {point.y} lies "
                    f"outside the planform; allowed: 0 <= y <= {geo.span} and "
                    f"x_le(y) <= x <= x_le(y) + chord(y) (m)"
                )
        if not self.sensors:
            raise ConfigError("config: tail.sensors = [] is invalid; allowed: at least one point")
        highest = max(self.damping.ratios) * self.uncertainty.damping_scale[1]
        if highest >= 1:
            raise ConfigError(
                f"config: tail.uncertainty.damping_scale = {list(self.uncertainty.damping_scale)}"
                f" is invalid; allowed: a high end under {1 / max(self.damping.ratios):g} (it "
                "takes damping.ratios to critical damping)"
            )


def _label(name: str) -> str:
    """A name as shown in messages: itself if short and printable, else its cut repr."""
    return name if len(name) <= 40 and name.isprintable() else shown(name, 40)


def _unique_names(key: str, names: list[str]) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise ConfigError(
                f"config: tail.{key}: name {shown(name)} is used twice; allowed: unique names"
            )
        seen.add(name)


def _overlapping_pairs(patches: Iterable[Patch]) -> list[tuple[int, int]]:
    items = list(patches)
    return [
        (i, j)
        for i in range(len(items))
        for j in range(i + 1, len(items))
        if set(items[i].faces) & set(items[j].faces)  # one on each face may overlap
        and items[i].chord_start <= items[j].chord_end
        and items[j].chord_start <= items[i].chord_end
        and items[i].y_start <= items[j].y_end
        and items[j].y_start <= items[i].y_end
    ]


def parse_config(raw: Any) -> TailConfig:
    """Validate a parsed YAML mapping into a :class:`TailConfig`."""
    return build(TailConfig, raw, "tail")


def load_config(path: str | os.PathLike | None = None) -> TailConfig:
    """Load and validate a tail YAML file (default: the packaged ``config/tail_buffet.yaml``).

    Every failure is one :class:`ConfigError` line naming the file (and the key, if the YAML
    parsed), e.g. ``config: tail.material.nu = 0.6 is invalid; allowed: -1 < value < 0.5 (in
    FILE)``.
    """
    path = Path(path) if path is not None else default_config_path()
    raw = read_yaml(path)
    try:
        config = parse_config(raw)
    except ConfigError as err:
        raise ConfigError(f"{err} (in {path})") from None
    b = config.buffet
    if b.file is not None and not Path(b.file).is_absolute():  # relative to the YAML file
        try:
            resolved = str((path.parent / b.file).resolve())
        except (OSError, RuntimeError, ValueError) as err:  # a symlink loop, a NUL
            raise ConfigError(
                f"config: tail.buffet.file = {shown(b.file)} is invalid; allowed: a path "
                f"that resolves ({type(err).__name__}) (in {path})"
            ) from None
        config = dataclasses.replace(config, buffet=dataclasses.replace(b, file=resolved))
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


def sections_text(config: TailConfig, sections: Iterable[str] | None = None) -> str:
    """The named config sections (default: all) as canonical JSON: what a cache key
    (``io.cache.key``) takes of a config."""
    whole = dataclasses.asdict(config)
    payload = whole if sections is None else {name: whole[name] for name in sections}
    return json.dumps(payload, sort_keys=True, separators=(",", ":"))
