"""Actuator layout study (``tail-buffet layout``): where the patches go, within a mass budget.

A :class:`Layout` is a rows x columns grid of equal patches in (chord fraction, span fraction)
coordinates over a rectangle of the planform, with gaps between them, on the +z face or on both
faces (bimorph pairs, one command channel each). Candidates within the constraints (added mass
at most a fraction of the fin's, a patch count) are

1. screened (:func:`screen`) by the full-state LQR at the voltage limit judged on the sampled
   loop (Eqs. 61-62, ``tail_design.design_evaluation``; the continuous gain: a third of the
   discrete LQR's time, within 1-2 % of its figure, the same ranking): the layout's FE model on
   a coarser study
   mesh, uncached and without the open-circuit frequencies; GAFs (Eq. 20) at the base config's
   reduced frequencies, so that the DLM influence matrices are the cached ones and only the mode
   shapes change; the buffet filters cached (they do not depend on the patches);
2. verified (:func:`verify`), the best few, with the configured output controller on the
   configured mesh, with the spillover plant of twice the modes.

Layouts run through a ``map``: serial, or the study engine's over a Dask cluster
(``study.cluster.cluster_map``, one BLAS thread per worker: :func:`one_blas_thread`).
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator

import numpy as np

from ..exceptions import ConfigError
from ..config.tail import LAYOUT_FACES, Patch, TailConfig
from ..quality import collected
from ..structure.fe_model import solve_fe_model
from ..structure.mesh import EDGE_THICKNESS, patch_corners, polygon_area
from ..structure.modal import Structure
from .tail_design import (
    control_problem,
    design_evaluation,
    spillover_check,
    tuned_controller,
)
from .tuning import open_loop_rms, tune_to

log = logging.getLogger(__name__)

FACES = LAYOUT_FACES
SCREEN_TOLERANCE = 2e-3  # the LQR bound's voltage boundary to 0.2 % (its reduction to 0.05 %)


@dataclass(frozen=True)
class Layout:
    """A grid of ``rows`` x ``columns`` equal patches over chord fractions ``chord`` and span
    fractions ``span``, ``chord_gap`` (chord fraction) and ``span_gap`` (span fraction) apart,
    on ``face`` (``top`` or ``both``)."""

    rows: int
    columns: int
    chord: tuple[float, float]
    span: tuple[float, float]
    face: str = "top"
    chord_gap: float = 0.02
    span_gap: float = 0.01

    def patches(self, config: TailConfig) -> tuple[Patch, ...]:
        """The patches, numbered P1.. from the root row, leading to trailing edge (the order of
        Figs. 9-11 of [1]); ValueError if they do not fit."""
        (c0, c1), (s0, s1) = self.chord, self.span
        width = (c1 - c0 - (self.columns - 1) * self.chord_gap) / self.columns
        height = (s1 - s0 - (self.rows - 1) * self.span_gap) / self.rows
        if not (0 <= c0 < c1 <= 1 and 0 <= s0 < s1 <= 1 and width > 0 and height > 0):
            raise ValueError(f"layout {self.label}: the patches do not fit with these gaps")
        span = config.geometry.span
        out = []
        for i, j in itertools.product(range(self.rows), range(self.columns)):
            xi = c0 + j * (width + self.chord_gap)
            eta = s0 + i * (height + self.span_gap)
            out.append(
                Patch(
                    name=f"P{len(out) + 1}",
                    chord_start=round(xi, 6),
                    chord_end=round(xi + width, 6),
                    y_start=round(eta * span, 6),
                    y_end=round((eta + height) * span, 6),
                    face=self.face,
                )
            )
        return tuple(out)

    @property
    def label(self) -> str:
        """One line: grid, extents, face."""
        return (
            f"{self.rows}x{self.columns} chord {self.chord[0]:g}-{self.chord[1]:g} "
            f"span {self.span[0]:g}-{self.span[1]:g} {self.face}"
        )


def fin_mass(config: TailConfig) -> float:
    """The host plate's mass (kg): planform area x thickness x density, each bevelled strip
    tapering linearly to :data:`EDGE_THICKNESS` of the plate."""
    g = config.geometry
    area = g.mean_chord * g.span
    return config.material.rho * g.thickness * area * (1 - g.edge_bevel * (1 - EDGE_THICKNESS))


def added_mass(config: TailConfig) -> float:
    """The patches' mass (kg): every layer's planform area x thickness x density."""
    if not config.patches:
        return 0.0
    p = config.piezo
    return (
        p.rho
        * p.thickness
        * sum(
            polygon_area(patch_corners(config, j)) * len(patch.faces)
            for j, patch in enumerate(config.patches)
        )
    )


def candidates(
    rows: Iterable[int],
    columns: Iterable[int],
    chord_starts: Iterable[float],
    chord_ends: Iterable[float],
    span_starts: Iterable[float],
    span_ends: Iterable[float],
    faces: Iterable[str] = FACES,
    chord_gap: float = 0.02,
    span_gap: float = 0.01,
) -> list[Layout]:
    """Every combination of the given values (each extent's start below its end)."""
    return [
        Layout(r, c, (c0, c1), (s0, s1), f, chord_gap, span_gap)
        for r, c, c0, c1, s0, s1, f in itertools.product(
            rows, columns, chord_starts, chord_ends, span_starts, span_ends, faces
        )
        if c0 < c1 and s0 < s1
    ]


def study_base(config: TailConfig) -> TailConfig:
    """``config`` with its GAF reduced frequencies fixed (``k_max`` of the config's own modes
    where it is ``auto``), so that every layout reuses the same DLM influence matrices."""
    rf = config.aero.reduced_frequencies
    if rf.k_max is not None:
        return config
    from ..aero.gaf import reduced_frequencies

    structure = Structure.from_config(config)
    k = reduced_frequencies(config, structure.fe.freq_hz[: config.modal.n_modes])
    fixed = dataclasses.replace(rf, k_max=float(k[-1]))
    return dataclasses.replace(
        config, aero=dataclasses.replace(config.aero, reduced_frequencies=fixed)
    )


def layout_config(base: TailConfig, layout: Layout, mesh: int | None = None) -> TailConfig:
    """``base`` with the layout's patches (and an ``mesh`` x ``mesh`` study mesh); ConfigError
    or ValueError where the layout breaks a rule of the config (the planform, the bevel)."""
    cfg = dataclasses.replace(base, patches=layout.patches(base))
    if mesh is not None:
        cfg = dataclasses.replace(
            cfg, mesh=dataclasses.replace(cfg.mesh, n_chord=mesh, n_span=mesh)
        )
    return cfg


@dataclass(frozen=True)
class Screened:
    """A layout's added mass (fraction of the fin's) and LQR bound (rms reduction at A at the
    voltage limit; None where no design met it or the layout failed, ``note`` says why)."""

    layout: Layout
    added_mass_fraction: float
    bound: float | None
    seconds: float
    note: str = ""
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Verified:
    """A layout on the configured mesh: the LQR bound, the configured controller's reduction
    and 3-sigma voltage, and its stability and reduction on the spillover plant (``layout``
    None: the config's own patches)."""

    layout: Layout | None
    added_mass_fraction: float
    bound: float | None
    reduction: float | None
    max_3sigma_voltage: float | None
    spillover_stable: bool | None
    spillover_reduction: float | None
    seconds: float
    warnings: list[str] = field(default_factory=list)


def _lqr_bound(cfg: TailConfig, problem) -> float | None:
    c = cfg.control
    evaluate = design_evaluation(cfg)
    rms_open = open_loop_rms(problem.plant, evaluate)
    tuned = tune_to(
        c,
        problem.plant,
        "lqr",
        rms_open,
        rho_grid=c.rho_grid.values()[::2],  # every other weight: the root-finder finds the edge
        tolerance=SCREEN_TOLERANCE,
        evaluate=evaluate,
    )
    return float(tuned.reduction) if tuned.feasible else None


def screen(base: TailConfig, layout: Layout, mesh: int | None) -> Screened:
    """The LQR bound of ``layout`` on the study mesh (module docstring)."""
    t0 = time.perf_counter()
    with collected() as warned:
        try:
            cfg = layout_config(base, layout, mesh)
            fraction = added_mass(cfg) / fin_mass(cfg)
            # Only the retained modes: the spillover plant is the verification's.
            cfg = dataclasses.replace(
                cfg, modal=dataclasses.replace(cfg.modal, n_modes_computed=cfg.modal.n_modes)
            )
            structure = Structure(cfg, solve_fe_model(cfg, n_open=0))
            bound = _lqr_bound(cfg, control_problem(cfg, structure=structure))
            note = "" if bound is not None else "no LQR design met the voltage limit"
        except (ConfigError, ValueError, np.linalg.LinAlgError) as err:
            fraction, bound, note = float("nan"), None, str(err)
    return Screened(layout, fraction, bound, time.perf_counter() - t0, note, list(warned))


def verify(base: TailConfig, layout: Layout | None) -> Verified:
    """``layout`` (None: the config's own patches) on the configured mesh with the configured
    controller (module docstring); its models are cached like the config's own."""
    t0 = time.perf_counter()
    with collected() as warned:
        cfg = base if layout is None else layout_config(base, layout)
        problem = control_problem(cfg)
        bound = _lqr_bound(cfg, problem)
        tuned = tuned_controller(cfg, problem)
        ok = tuned.feasible and tuned.stats.stable
        spill = spillover_check(cfg, tuned) if ok else {"evaluated": False}
    evaluated = spill.get("evaluated", False)
    return Verified(
        layout=layout,
        added_mass_fraction=added_mass(cfg) / fin_mass(cfg),
        bound=bound,
        reduction=float(tuned.reduction) if ok else None,
        max_3sigma_voltage=tuned.stats.max_3sigma_V if ok else None,
        spillover_stable=bool(spill["stable"]) if evaluated else None,
        spillover_reduction=(
            spill["reduction_pct"] / 100 if evaluated and spill["stable"] else None
        ),
        seconds=time.perf_counter() - t0,
        warnings=list(warned),
    )


@dataclass(frozen=True)
class Study:
    """What :func:`run_study` found: the layouts refused before any model (with the reason),
    the screened and the verified ones, the config's own layout verified, and the best layout
    (the verified one with the largest reduction that is stable on the spillover plant)."""

    refused: list[tuple[Layout, str]]
    screened: list[Screened]
    verified: list[Verified]
    config_layout: Verified
    best: Verified | None


Mapper = Callable[[Callable, Iterable], Iterator]


def run_study(
    config: TailConfig,
    layouts: Iterable[Layout],
    max_added_mass: float,
    max_patches: int,
    mesh: int | None,
    n_verify: int,
    mapper: Mapper = map,
) -> Study:
    """Refuse the layouts outside the constraints, screen the rest on ``mesh`` (through
    ``mapper``), verify the ``n_verify`` best; progress on the log."""
    base = study_base(config)
    admitted, refused = [], []
    for layout in layouts:
        if layout.rows * layout.columns > max_patches:
            refused.append((layout, f"{layout.rows * layout.columns} patches > {max_patches}"))
            continue
        try:
            cfg = layout_config(base, layout)
        except (ConfigError, ValueError) as err:
            refused.append((layout, str(err)))
            continue
        fraction = added_mass(cfg) / fin_mass(cfg)
        if fraction > max_added_mass:
            refused.append(
                (layout, f"added mass {100 * fraction:.1f} % > {100 * max_added_mass:g} %")
            )
            continue
        admitted.append(layout)
    log.info(
        "layout: %d candidates within the constraints (%d refused); screening on a %s mesh",
        len(admitted),
        len(refused),
        f"{mesh} x {mesh}" if mesh else "the configured",
    )
    screened = []
    for i, result in enumerate(mapper(_Screen(base, mesh), admitted)):
        screened.append(result)
        log.info(
            "layout: %d/%d %s: added mass %.1f %%, LQR bound %s (%.1f s)",
            i + 1,
            len(admitted),
            result.layout.label,
            100 * result.added_mass_fraction,
            "-" if result.bound is None else f"{100 * result.bound:.1f} %",
            result.seconds,
        )
    ranked = sorted((s for s in screened if s.bound is not None), key=lambda s: -s.bound)
    verified = []
    for s in ranked[:n_verify]:
        v = verify(base, s.layout)
        verified.append(v)
        log.info(
            "layout: verified %s: %s reduction %s, spillover %s (%.1f s)",
            s.layout.label,
            config.control.controller,
            "-" if v.reduction is None else f"{100 * v.reduction:.1f} %",
            {True: "stable", False: "UNSTABLE", None: "not evaluated"}[v.spillover_stable],
            v.seconds,
        )
    usable = [v for v in verified if v.reduction is not None and v.spillover_stable is not False]
    best = max(usable, key=lambda v: v.reduction) if usable else None
    return Study(refused, screened, verified, verify(base, None), best)


_LIMITS: list = []  # the worker's thread limit, kept alive


def one_blas_thread() -> None:
    """Worker initializer: one BLAS thread per process (two workers with two threads each ran
    a screening at half the speed of one worker on this 2-core machine)."""
    from threadpoolctl import threadpool_limits

    _LIMITS.append(threadpool_limits(1))


@dataclass(frozen=True)
class _Screen:
    """``screen`` bound to the base and the mesh (a picklable callable for process pools)."""

    base: TailConfig
    mesh: int | None

    def __call__(self, layout: Layout) -> Screened:
        return screen(self.base, layout, self.mesh)


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the (cost, gain) points that no other point beats in both (less cost, more
    gain), by ascending cost."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], -points[i][1]))
    front, best = [], -np.inf
    for i in order:
        if points[i][1] > best:
            front.append(i)
            best = points[i][1]
    return front
