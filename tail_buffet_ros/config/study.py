"""The spec of a design study (``tail-buffet study --spec FILE``): a base tail, a controller mode
and the axes the study varies, validated like the tail config (:mod:`.schema`: one error naming
the key and the allowed range).

An axis is a grid (``values``) or a random distribution (``uniform: [low, high]`` or
``normal: [mean, std]``). The study's points are the Cartesian product of the grid axes, crossed
with ``samples`` draws of the random axes (seeded by ``seed``, drawn in the order of
:data:`AXES`), so a study is the same set of points wherever it runs.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from ..exceptions import ConfigError
from .schema import build, fail, spec
from ..io.yaml_reader import read_yaml


class AxisRange(NamedTuple):
    """What an axis sets and its open range (``lo_closed``: ``lo`` itself allowed)."""

    sets: str
    lo: float
    hi: float | None = None
    unit: str = ""
    lo_closed: bool = False


#: The axes a study can vary. Scale factors multiply the base model's value.
AXES: dict[str, AxisRange] = {
    "airspeed": AxisRange("aero.airspeed", 0.0, unit="m/s"),
    "air_density": AxisRange("aero.air_density", 0.0, unit="kg/m^3"),
    "mach": AxisRange("aero.mach", 0.0, 1.0, lo_closed=True),
    "cp_rms": AxisRange("buffet.synthetic.cp_rms", 0.0),
    "peak_frequency_parameter": AxisRange("buffet.synthetic.peak_frequency_parameter", 0.0),
    "stiffness_scale": AxisRange("modal stiffness K = diag(omega^2) (Eq. 15)", 0.0),
    "damping_scale": AxisRange("modal damping C = a M + b K (Eq. 8)", 0.0),
    "actuator_scale": AxisRange("every actuator's effectiveness (B of Eq. 17)", 0.0),
    "patch_scale": AxisRange("each patch's own effectiveness: s, 1/s, s, ... (Eq. 17)", 0.0),
    "sensor_scale": AxisRange("each sensor's gain: s, 1/s, s, ... (Eq. 57)", 0.0),
    "sensor_noise": AxisRange("control.sensor_noise", 0.0, unit="(m/s)^2 s"),
}
#: Most points of one study (each is a model build and a design or an evaluation).
MAX_POINTS = 100_000
#: A normal axis must keep its draws inside the axis range to this many standard deviations.
NORMAL_SIGMAS = 5.0
CONTROLLER_MODES = ("fixed", "redesign")
#: What a point reports beside, with ``compare_redesign``.
REDESIGN_METRICS = (
    "redesign_closed_loop_stable",
    "redesign_reduction_pct",
    "redesign_max_3sigma_voltage",
)
#: What each point reports (the results' columns after the axes; each patch's 3-sigma voltage
#: ``v3sigma_<patch>`` follows), see :func:`tail_buffet_ros.study.point.evaluate_point`.
POINT_METRICS = (
    "open_loop_stable",
    "max_real_open_loop",
    "flutter_speed",
    "flutter_margin",
    "divergence_speed",
    "divergence_margin",
    "closed_loop_stable",
    "max_real_eigenvalue",
    "spillover_stable",
    "rms_open",
    "rms_closed",
    "reduction_pct",
    "max_3sigma_voltage",
    "saturation_fraction",
    "delay_margin_s",
    "gain_margin_db",
    "lower_gain_margin_db",
    "disk_margin_db",
    "disk_margin_freq_hz",
    "loop_disk_margin_db",
    "loop_disk_margin_deg",
    "output_disk_margin_db",
    "rho",
)


@dataclass(frozen=True)
class Axis:
    """One axis: a grid (``values``) or a distribution (``uniform`` or ``normal``)."""

    values: tuple[float, ...] | None = spec(None, max_len=1000)
    uniform: tuple[float, float] | None = spec(None)
    normal: tuple[float, float] | None = spec(None)

    def __post_init__(self) -> None:
        given = [n for n in ("values", "uniform", "normal") if getattr(self, n) is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of values, uniform or normal (got {', '.join(given) or 'none'})"
            )
        if self.values is not None and not self.values:
            raise ValueError("values is empty; allowed: at least one value")
        if self.uniform is not None and not self.uniform[0] < self.uniform[1]:
            raise ValueError(f"uniform {list(self.uniform)}: allowed: [low, high] with low < high")
        if self.normal is not None and not self.normal[1] > 0:
            raise ValueError(f"normal {list(self.normal)}: allowed: [mean, std] with std > 0")

    @property
    def random(self) -> bool:
        """Drawn (not a grid)."""
        return self.values is None


@dataclass(frozen=True)
class Axes:
    """The axes the study varies (those not given keep the base config's value)."""

    airspeed: Axis | None = spec(None)
    air_density: Axis | None = spec(None)
    mach: Axis | None = spec(None)
    cp_rms: Axis | None = spec(None)
    peak_frequency_parameter: Axis | None = spec(None)
    stiffness_scale: Axis | None = spec(None)
    damping_scale: Axis | None = spec(None)
    actuator_scale: Axis | None = spec(None)
    patch_scale: Axis | None = spec(None)
    sensor_scale: Axis | None = spec(None)
    sensor_noise: Axis | None = spec(None)

    def given(self) -> dict[str, Axis]:
        """The axes given, in the order of :data:`AXES`."""
        return {n: getattr(self, n) for n in AXES if getattr(self, n) is not None}


@dataclass(frozen=True)
class Plots:
    """Which figures: heat maps over two grid axes, histograms of Monte Carlo metrics."""

    heatmap_axes: tuple[str, str] | None = spec(None, choices=tuple(AXES))
    histograms: tuple[str, ...] = spec(
        ("reduction_pct", "max_3sigma_voltage", "flutter_margin"),
        choices=POINT_METRICS,
    )


@dataclass(frozen=True)
class StudySpec:
    """A whole study; see the module docstring."""

    base: str | None = spec(None)  # a tail YAML relative to the spec; null: --config's tail
    controller: str = spec("fixed", choices=CONTROLLER_MODES)
    axes: Axes = spec(Axes())
    samples: int = spec(0, lo=0, hi=MAX_POINTS)
    seed: int = spec(0, lo=0)
    spillover: bool = spec(True)  # each point's design on the plant with twice the modes
    #: With ``controller: fixed``, also tune a design at each point (``redesign_*`` columns).
    compare_redesign: bool = spec(False)
    plots: Plots = spec(Plots())
    description: str = spec("", max_len=10000)

    def __post_init__(self) -> None:
        given = self.axes.given()
        random = [n for n, a in given.items() if a.random]
        if random and self.samples == 0:
            raise ValueError(f"axes {', '.join(random)} are random: give samples >= 1")
        if self.samples and not random:
            raise ValueError(f"samples = {self.samples} but no axis is random")
        if self.compare_redesign and self.controller != "fixed":
            raise ValueError("compare_redesign needs controller: fixed")
        n = self.n_points
        if n > MAX_POINTS:
            raise ValueError(f"{n} points; allowed: at most {MAX_POINTS}")
        h = self.plots.heatmap_axes
        if h is not None:
            for name in h:
                if name not in given or given[name].random:
                    raise ValueError(f"plots.heatmap_axes: {name} is not a grid axis of the study")
            if h[0] == h[1]:
                raise ValueError("plots.heatmap_axes: give two different axes")

    @property
    def n_points(self) -> int:
        """Points of the study: grid size times the samples (1 without random axes)."""
        n = math.prod(len(a.values) for a in self.axes.given().values() if not a.random)
        return n * max(self.samples, 1)


def _check_axis_ranges(axes: Axes) -> None:
    """Each grid value, uniform bound and normal range (to :data:`NORMAL_SIGMAS`) inside the
    axis's range; ConfigError naming the key."""
    for name, axis in axes.given().items():
        r = AXES[name]
        allowed = f"{r.lo:g} {'<=' if r.lo_closed else '<'} value"
        allowed += (f" < {r.hi:g}" if r.hi is not None else "") + (
            f" ({r.unit})" if r.unit else ""
        )

        def inside(v: float, r: AxisRange = r) -> bool:
            return (v >= r.lo if r.lo_closed else v > r.lo) and (r.hi is None or v < r.hi)

        path = f"study.axes.{name}"
        if axis.values is not None:
            for i, v in enumerate(axis.values):
                if not inside(v):
                    fail(f"{path}.values[{i}]", v, allowed)
        elif axis.uniform is not None:
            for i, v in enumerate(axis.uniform):
                if not inside(v):
                    fail(f"{path}.uniform[{i}]", v, allowed)
        else:
            mean, std = axis.normal
            ends = (mean - NORMAL_SIGMAS * std, mean + NORMAL_SIGMAS * std)
            if not all(inside(v) for v in ends):
                fail(
                    f"{path}.normal",
                    list(axis.normal),
                    f"[mean, std] with mean +- {NORMAL_SIGMAS:g} std within {allowed}",
                )


def parse_study_spec(raw: Any) -> StudySpec:
    """Validate a parsed YAML mapping (the top-level key ``study``) into a :class:`StudySpec`."""
    if not isinstance(raw, dict) or set(raw) != {"study"}:
        fail("spec", raw, "a mapping with the one key study")
    spec_ = build(StudySpec, raw["study"], "study")
    _check_axis_ranges(spec_.axes)
    return spec_


def load_study_spec(path: str | os.PathLike) -> StudySpec:
    """Load and validate a study spec; ``base`` resolved against the spec's folder (or a
    packaged name such as ``tail_buffet.yaml``). Every failure is one ConfigError naming the
    file and the key."""
    path = Path(path)
    try:
        out = parse_study_spec(read_yaml(path))
    except ConfigError as err:
        raise ConfigError(f"{err} (in {path})") from None
    if out.base is not None and not Path(out.base).is_absolute():
        out = dataclasses.replace(out, base=str((path.parent / out.base).resolve()))
    if out.base is not None and not Path(out.base).is_file():
        raise ConfigError(
            f"config: study.base = {out.base!r} is invalid; allowed: a tail YAML file (in {path})"
        )
    return out


def packaged_studies_dir() -> Path:
    """The shipped specs (``config/studies``), next to the packaged tail config."""
    from .tail import default_config_path

    return default_config_path().parent / "studies"


def study_points(study: StudySpec) -> list[dict[str, float]]:
    """Every point of ``study`` as {axis: value} (grid axes varying slowest, in
    :data:`AXES` order, then the samples)."""
    import itertools

    import numpy as np

    given = study.axes.given()
    grid = {n: a.values for n, a in given.items() if not a.random}
    random = {n: a for n, a in given.items() if a.random}
    rng = np.random.default_rng(study.seed)
    draws = {}
    for name, a in random.items():  # AXES order: the same draws for the same spec
        if a.uniform is not None:
            draws[name] = rng.uniform(a.uniform[0], a.uniform[1], study.samples)
        else:
            draws[name] = rng.normal(a.normal[0], a.normal[1], study.samples)
    points = []
    for combo in itertools.product(*grid.values()):
        base = dict(zip(grid, map(float, combo)))
        for s in range(max(study.samples, 1)):
            point = dict(base)
            for name, values in draws.items():
                point[name] = float(values[s])
            points.append({n: point[n] for n in AXES if n in point})
    return points
