"""Clearance of a design over its tail's uncertainty set and airspeed range, on the study engine.

What a flight-control clearance asks of a fixed design (the tuned one, not redesigned): is the
loop stable, with what margins and what alleviation, wherever the real tail may be within the
stated uncertainty (``uncertainty:`` of the config)?

Points (:func:`clearance_points`): the 16 corners of stiffness, damping, common-mode actuator
effectiveness and airspeed, and ``n_random`` draws of a Latin hypercube (seeded: the same on
every machine) over every parameter of the set, each patch's and each sensor's own gain
included. The airspeed of a draw is one of :data:`AIRSPEED_LEVELS` across its range, whose
buffet loads (the spectrum scales with the dynamic pressure and the frequency parameter) are
built once each. Every point is evaluated on the plant of the retained modes (stability,
spectral radius, rms reduction at A against the same plant's open loop, 3-sigma voltages,
the upper common-mode gain margin, the simultaneous input disk margin) and on the spillover
plant (stability and spectral radius).

The verdict: CLEARED when every point is stable with a spectral radius within
``control.requirements.max_spectral_radius`` on both plants; else a warning names the worst
point.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Iterator

import numpy as np

from ..config.tail import TailConfig

#: Airspeed levels across ``uncertainty.airspeed_scale`` (fractions of its range).
AIRSPEED_LEVELS = 5
#: The figures of a point (one column each in ``clearance.csv``).
POINT_FIGURES = (
    "stable",
    "spectral_radius",
    "spillover_stable",
    "spillover_spectral_radius",
    "reduction_pct",
    "max_3sigma_voltage",
    "gain_margin_db",
    "disk_margin_db",
    "disk_margin_freq_hz",
)


def _levels(bounds: tuple[float, float], n: int) -> np.ndarray:
    lo, hi = bounds
    return np.unique(np.linspace(lo, hi, n)) if hi > lo else np.array([lo])


def clearance_points(config: TailConfig, n_random: int, seed: int) -> list:
    """The corners and ``n_random`` Latin-hypercube draws of the set (module docstring), as
    ``uncertainty.ModelError``s."""
    from scipy.stats import qmc

    from ..control_design.uncertainty import ModelError, corners

    u = config.uncertainty
    points = list(corners(u))
    n_p, n_s = len(config.patches), len(config.sensors)
    if n_random <= 0:
        return points
    dims = 4 + n_p + n_s
    x = qmc.LatinHypercube(d=dims, seed=seed).random(n_random)

    def scaled(column: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
        lo, hi = bounds
        return lo + (hi - lo) * column

    speeds = _levels(u.airspeed_scale, AIRSPEED_LEVELS)
    for row in x:
        level = speeds[min(int(row[3] * len(speeds)), len(speeds) - 1)]
        points.append(
            ModelError(
                stiffness=float(scaled(row[0], u.stiffness_scale)),
                damping=float(scaled(row[1], u.damping_scale)),
                actuator=float(scaled(row[2], u.actuator_scale)),
                airspeed=float(level),
                patch=tuple(float(v) for v in scaled(row[4 : 4 + n_p], u.patch_scale)),
                sensor=tuple(float(v) for v in scaled(row[4 + n_p :], u.sensor_scale)),
            )
        )
    return points


class _Models:
    """The models a worker evaluates points on, built (or loaded from the cache) once per
    process and config: the tail's aero model, its spillover aero model, and the buffet model
    of each airspeed level."""

    _built: dict[str, "_Models"] = {}

    def __init__(self, config: TailConfig) -> None:
        from ..control_design.tail_design import control_problem, uncertain_spillover

        self.config = config
        self.problem = control_problem(config)
        self.big = uncertain_spillover(config, self.problem)
        self._buffet: dict[float, Any] = {1.0: self.problem.buffet}

    @classmethod
    def of(cls, config: TailConfig) -> "_Models":
        from ..config.tail import sections_text

        key = sections_text(config)
        if key not in cls._built:
            cls._built.clear()
            cls._built[key] = cls(config)
        return cls._built[key]

    def buffet(self, airspeed_factor: float):
        """The buffet model at the configured airspeed times ``airspeed_factor``."""
        from ..buffet.model import build_buffet_model

        if airspeed_factor not in self._buffet:
            a = self.config.aero
            cfg = dataclasses.replace(
                self.config, aero=dataclasses.replace(a, airspeed=a.airspeed * airspeed_factor)
            )
            self._buffet[airspeed_factor] = build_buffet_model(cfg)
        return self._buffet[airspeed_factor]


def evaluate_point(config: TailConfig, controller, error) -> dict[str, Any]:
    """The figures (:data:`POINT_FIGURES`) of ``controller`` at the model error ``error``."""
    from ..control_design.tuning import open_loop_rms
    from ..control_design.tail_design import design_evaluation, design_margins
    from ..control_design.uncertainty import perturbed_plant
    from ..metrics import reduction_pct
    from ..control_design.margins import gain_db

    models = _Models.of(config)
    buffet = models.buffet(error.airspeed)
    margins, evaluate = design_margins(config), design_evaluation(config)
    plant = perturbed_plant(models.problem.aero, buffet, error)
    radius = margins.spectral_radius(plant, controller)
    row: dict[str, Any] = {"stable": bool(radius < 1), "spectral_radius": radius}
    if radius < 1:
        st = evaluate(plant, controller)
        rms_open = open_loop_rms(plant, evaluate)
        dm = margins.disk_margins(plant, controller, output=False).input_simultaneous
        row.update(
            reduction_pct=reduction_pct(rms_open, st.rms_A),
            max_3sigma_voltage=st.max_3sigma_V,
            gain_margin_db=gain_db(margins.gain_margin(plant, controller)),
            disk_margin_db=dm.gain_db,
            disk_margin_freq_hz=dm.freq_hz,
        )
    if models.big is not None:
        big = perturbed_plant(models.big.aero, models.big.buffet, error)
        r_big = margins.spectral_radius(big, controller)
        row.update(spillover_stable=bool(r_big < 1), spillover_spectral_radius=r_big)
    return row


@dataclass(frozen=True)
class Clearance:
    """The points and their figures."""

    points: list
    rows: list[dict[str, Any]]


#: How a clearance's points are evaluated: (config, controller, errors) -> rows in order.
Evaluator = Callable[[TailConfig, Any, list], Iterator[dict[str, Any]]]


def _in_process(config: TailConfig, controller, errors: list) -> Iterator[dict[str, Any]]:
    return (evaluate_point(config, controller, e) for e in errors)


def _scattered_point(error, config=None, controller=None) -> dict[str, Any]:
    return evaluate_point(config, controller, error)


def cluster_mapper(client) -> Evaluator:
    """An evaluator for :func:`run_clearance` on ``client``'s workers: the config and the
    controller scattered to every worker once (a point ships only its factors), results in
    order, the rest cancelled on Ctrl-C or an error."""
    import uuid

    from .cluster import results_in_order

    def evaluate(config: TailConfig, controller, errors: list) -> Iterator[dict[str, Any]]:
        if not errors:
            return iter(())
        cfg_f, ctrl_f = client.scatter([config, controller], broadcast=True)
        run = uuid.uuid4().hex[:8]
        futures = client.map(
            _scattered_point,
            errors,
            config=cfg_f,
            controller=ctrl_f,
            key=[f"clearance-{run}-{i}" for i in range(len(errors))],
        )
        return results_in_order(client, futures)

    return evaluate


def run_clearance(
    config: TailConfig,
    controller,
    points: list,
    mapper: Evaluator = _in_process,
    progress: Callable[[int, int], None] | None = None,
) -> Clearance:
    """Evaluate ``controller`` at ``points`` through ``mapper`` (a Dask cluster's,
    :func:`cluster_mapper`, or in this process), ``progress(done, total)`` after each."""
    rows = []
    for i, row in enumerate(mapper(config, controller, list(points))):
        rows.append(row)
        if progress is not None:
            progress(i + 1, len(points))
    return Clearance(points=points, rows=rows)


def _percentiles(values: list[float]) -> dict[str, float] | None:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if not v.size:
        return None
    p5, p50, p95 = (float(x) for x in np.percentile(v, [5, 50, 95]))
    return {"min": float(v.min()), "p5": p5, "p50": p50, "p95": p95, "max": float(v.max())}


def _pct(fraction: float) -> str:
    """A fraction as a percentage that never rounds a miss to 100 %."""
    return "100 %" if fraction == 1.0 else f"{min(100 * fraction, 99.9):.1f} %"


def summarize(config: TailConfig, name: str, result: Clearance) -> dict[str, Any]:
    """Counts, fractions, worst points and percentiles; ``cleared`` and the verdict line."""
    req = config.control.requirements
    rows, points = result.rows, result.points
    n = len(rows)
    radius = np.array([r["spectral_radius"] for r in rows])
    worst = int(np.argmax(radius))
    out: dict[str, Any] = {
        "controller": name,
        "n_points": n,
        "n_corners": sum(1 for p in points if p.patch is None),
        "stable_fraction": float(np.mean([r["stable"] for r in rows])),
        "within_radius_fraction": float(np.mean(radius <= req.max_spectral_radius)),
        "max_spectral_radius_required": req.max_spectral_radius,
        "worst_spectral_radius": float(radius[worst]),
        "worst_point": points[worst].label(),
    }
    ok = out["within_radius_fraction"] == 1.0
    if "spillover_spectral_radius" in rows[0]:
        big = np.array([r["spillover_spectral_radius"] for r in rows])
        wb = int(np.argmax(big))
        out.update(
            spillover_stable_fraction=float(np.mean(big < 1)),
            spillover_within_radius_fraction=float(np.mean(big <= req.max_spectral_radius)),
            spillover_worst_spectral_radius=float(big[wb]),
            spillover_worst_point=points[wb].label(),
        )
        ok = ok and out["spillover_within_radius_fraction"] == 1.0
    for key in ("reduction_pct", "max_3sigma_voltage", "gain_margin_db", "disk_margin_db"):
        out[key] = _percentiles([r.get(key) for r in rows])
    v = [r.get("max_3sigma_voltage") for r in rows if r.get("max_3sigma_voltage") is not None]
    out["over_voltage_limit_fraction"] = float(
        np.mean(np.asarray(v) > config.control.voltage_limit) if v else 0.0
    )
    gm = [r.get("gain_margin_db") for r in rows if r.get("gain_margin_db") is not None]
    dm = [r.get("disk_margin_db") for r in rows if r.get("disk_margin_db") is not None]
    out["gain_margin_met_fraction"] = float(np.mean(np.asarray(gm) >= req.gain_margin_db))
    out["disk_margin_met_fraction"] = float(np.mean(np.asarray(dm) >= req.disk_margin_db))
    out["cleared"] = bool(ok)
    red = out["reduction_pct"]
    worst = f"worst {out['worst_spectral_radius']:.5f} at {out['worst_point']}"
    spill = ""
    if "spillover_within_radius_fraction" in out:
        spill = (
            f"; {_pct(out['spillover_within_radius_fraction'])} with "
            f"{config.uncertainty.spillover_factor}x the modes (worst "
            f"{out['spillover_worst_spectral_radius']:.5f} at {out['spillover_worst_point']})"
        )
    out["verdict"] = (
        f"{name} {'CLEARED' if ok else 'NOT CLEARED'} over {n} points of the uncertainty set: "
        f"{_pct(out['within_radius_fraction'])} within spectral radius "
        f"{req.max_spectral_radius:g} ({worst}){spill}; reduction "
        + (f"{red['min']:.1f}-{red['max']:.1f} % (median {red['p50']:.1f} %)" if red else "none")
        + f"; at these points the gain margin is >= {req.gain_margin_db:g} dB at "
        f"{100 * out['gain_margin_met_fraction']:.0f} %, the disk margin >= "
        f"{req.disk_margin_db:g} dB at {100 * out['disk_margin_met_fraction']:.0f} %"
    )
    return out


def write_table(path, result: Clearance) -> None:
    """``clearance.csv``: one row a point, its factors and figures."""
    import csv

    n_p = max((len(p.patch) for p in result.points if p.patch is not None), default=0)
    n_s = max((len(p.sensor) for p in result.points if p.sensor is not None), default=0)
    head = ["stiffness", "damping", "actuator", "airspeed"]
    head += [f"patch_{i + 1}" for i in range(n_p)] + [f"sensor_{i + 1}" for i in range(n_s)]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head + list(POINT_FIGURES))
        for p, r in zip(result.points, result.rows):
            factors = [p.stiffness, p.damping, p.actuator, p.airspeed]
            factors += list(p.patch or [1.0] * n_p) + list(p.sensor or [1.0] * n_s)
            w.writerow([repr(float(x)) for x in factors] + [r.get(k, "") for k in POINT_FIGURES])
