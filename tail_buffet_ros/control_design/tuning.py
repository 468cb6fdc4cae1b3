"""Weight tuning: the largest rms reduction at A whose 3-sigma voltage stays within the limit.

The paper chose R-bar and Q-bar by trial and error. Here Q = C_A^T C_A and R = rho I, and rho is
swept on a log grid from light to heavy control, each design evaluated exactly (Lyapunov), up to
the first design over the limit; the voltage boundary (3 sigma of the largest patch voltage at
the limit), where the reduction is largest since both grow with the control, is then found by a
root-finder on the smooth, falling curve log(3 sigma V) against log rho (:func:`tune`). The
``sof`` iteration is continued from the previous, lighter design.

Per-patch budgets spend the voltage the shared weight leaves unused (:mod:`.budgets`).

Every design is judged by ``evaluate`` (plant, controller) -> :class:`Statistics`: the continuous
loop by default (:func:`continuous`); ``tail_design`` passes the sampled loop that runs, with its
rate, delay and sensor noise (``sampled_loop.SampledEvaluation``), so that the voltage
limit and the reduction hold where the controller runs.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..metrics import reduction, three_sigma
from ..quality import warn
from .performance import Statistics, close_loop, statistics
from .plant import Plant
from ..controllers import controller_kind
from .synthesis import design
from .controller import Controller, Sampling

Evaluate = Callable[[Plant, Controller], Statistics]
log = logging.getLogger(__name__)


def continuous(plant: Plant, controller: Controller) -> Statistics:
    """Lyapunov statistics of the continuous closed loop (Eqs. 54-58 with the controller)."""
    return statistics(close_loop(plant, controller))


def open_loop_rms(plant: Plant, evaluate: Evaluate = continuous) -> float:
    """rms of z_A without control as ``evaluate`` judges it: the baseline of every reduction."""
    return evaluate(plant, design(plant, "off", 1.0)).rms_A


@dataclass(frozen=True)
class TradeoffPoint:
    """One design of the sweep."""

    rho: float
    stable: bool
    reduction: float  # 1 - rms_A(closed) / rms_A(open)
    max_rms_V: float

    @property
    def max_3sigma_V(self) -> float:
        """The largest patch voltage judged against the rating (:func:`metrics.three_sigma`)."""
        return float(three_sigma(self.max_rms_V))


@dataclass(frozen=True)
class Tuned:
    """The chosen design of one controller kind and its sweep."""

    controller: Controller
    stats: Statistics
    reduction: float
    curve: list[TradeoffPoint] = field(default_factory=list)
    feasible: bool = True
    shared_reduction: float | None = None  # with per-patch budgets: the shared weight's
    rms_open: float | None = None  # the open-loop rms at A of the loop that judged it
    #: What ended the control: ``voltage`` (the limit), ``stability`` (the 6 dB rule of
    #: :func:`_margin_bounded`), ``requirements`` (:func:`hold_to`) or ``unmet`` (no design on
    #: the grid meets the requirements: the lightest shown); a design with nothing to tune
    #: keeps the default.
    bound: str = "voltage"

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The design, its statistics and its sweep as named arrays (the cache's entry)."""
        c, st = self.controller, self.stats
        return {
            "name": np.array(c.name),
            "Ac": c.Ac,
            "Bc": c.Bc,
            "Cc": c.Cc,
            "Dc": c.Dc,
            "Hc": c.Hc,
            "full_state": np.array(c.full_state),
            "rho": np.array(c.rho),
            "r_scale": np.array([] if c.r_scale is None else c.r_scale),
            "dt": np.array(np.nan if c.dt is None else c.dt),
            "shared_reduction": np.array(
                np.nan if self.shared_reduction is None else self.shared_reduction
            ),
            "stable": np.array(st.stable),
            "rms_A": np.array(st.rms_A),
            "rms_V": st.rms_V,
            "reduction": np.array(self.reduction),
            "feasible": np.array(self.feasible),
            "rms_open": np.array(self.rms_open),
            "bound": np.array(self.bound),
            "curve": np.array(
                [[p.rho, p.stable, p.reduction, p.max_rms_V] for p in self.curve]
            ).reshape(-1, 4),
        }

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> Tuned:
        """Inverse of :meth:`to_arrays`."""
        ctrl = Controller(
            name=str(a["name"]),
            Ac=a["Ac"],
            Bc=a["Bc"],
            Cc=a["Cc"],
            Dc=a["Dc"],
            Hc=a["Hc"],
            full_state=bool(a["full_state"]),
            rho=float(a["rho"]),
            r_scale=a["r_scale"] if a["r_scale"].size else None,
            dt=None if np.isnan(a["dt"]) else float(a["dt"]),
        )
        shared = float(a["shared_reduction"])
        curve = [
            TradeoffPoint(float(r), bool(s), float(red), float(v)) for r, s, red, v in a["curve"]
        ]
        return cls(
            ctrl,
            Statistics(bool(a["stable"]), float(a["rms_A"]), a["rms_V"]),
            float(a["reduction"]),
            curve,
            bool(a["feasible"]),
            None if np.isnan(shared) else shared,
            float(a["rms_open"]),
            str(a["bound"]),
        )


#: What a design that cannot be made at a weight raises: slycot's Riccati solvers raise
#: SlycotArithmeticError (an ArithmeticError: "Hamiltonian has less than n stable eigenvalues")
#: where the weight puts the Hamiltonian's eigenvalues at the imaginary axis; that ended a
#: study point's redesign instead of bounding its sweep.
DESIGN_FAILURES = (ValueError, np.linalg.LinAlgError, ArithmeticError)


def designed(plant, name, rho, rms_open, evaluate, **design_kw) -> tuple | None:
    """(controller, statistics, reduction; nan when unstable) of the design at ``rho``, judged
    by ``evaluate``; None if the design fails."""
    try:
        ctrl = design(plant, name, rho, **design_kw)
    except DESIGN_FAILURES:
        return None
    st = evaluate(plant, ctrl)
    return ctrl, st, reduction(rms_open, st.rms_A) if st.stable else np.nan


#: Sweep skipping: from a design at (rho, V) the sweep goes on at the heaviest grid weight
#: above rho V / (SKIP_MARGIN limit). The largest voltage grows at most about as 1/rho (light
#: control: K = R^-1 B^T P with P nearly fixed; heavier, more slowly), so the weights skipped
#: keep V below SKIP_MARGIN of the limit: none of them can be the best feasible design.
SKIP_MARGIN = 0.5
#: The boundary refinement stops once the feasible design's largest 3 sigma voltage is within
#: this fraction below the limit (the reduction then within about 0.02 % of the boundary's here:
#: it grows as about 0.2 log V there), or after REFINE_STEPS designs.
BOUNDARY_TOLERANCE = 5e-4
REFINE_STEPS = 16


def tune(
    plant: Plant,
    name: str,
    voltage_limit: float,
    rho_grid: np.ndarray,
    sensor_noise: float,
    rms_open: float,
    tolerance: float = BOUNDARY_TOLERANCE,
    hsv_tolerance: float = 0.0,
    evaluate: Evaluate = continuous,
    sampling: Sampling | None = None,
    beyond: int = 0,
    margin: Callable[[Plant, Controller], float] | None = None,
    robust=None,
) -> Tuned:
    """The feasible design of ``rho_grid``'s range with the largest reduction, each design
    judged by ``evaluate`` against ``rms_open`` (the same loop's open-loop rms at A);
    ``sampling``: the loop the designs are for (:func:`synthesis.design`).

    The grid is swept from the lightest control (:data:`SKIP_MARGIN` skips the weights far from
    the limit) up to the first design that fails it (over the limit, unstable or not designed);
    the voltage boundary between the last feasible weight and that one is then found by
    regula falsi (Illinois) on log(3 sigma V / limit) against log rho, bisection where the
    heavier end is unstable, to ``tolerance`` below the limit (:data:`BOUNDARY_TOLERANCE`).
    ``Tuned.curve`` holds every design made, lightest first; ``beyond``: that many more grid
    weights past the first design over the limit, for the curve only (what more voltage buys).

    Where stability, not the voltage, ends the feasible range (the first heavier design is
    unstable or fails) and ``margin`` (plant, controller) -> upper gain margin is given, the
    boundary is that of :data:`STABILITY_BOUND_GAIN_MARGIN` instead (:func:`_margin_bounded`):
    the edge of stability itself is no design to fly.
    """
    kind = controller_kind(name)
    kw = dict(
        sensor_noise=sensor_noise, hsv_tolerance=hsv_tolerance, sampling=sampling, robust=robust
    )
    curve: list[TradeoffPoint] = []

    def attempt(rho: float, start: np.ndarray | None = None) -> tuple | None:
        t = designed(plant, name, rho, rms_open, evaluate, start=start, **kw)
        if t is None:
            curve.append(TradeoffPoint(rho, False, np.nan, np.nan))
        else:
            curve.append(TradeoffPoint(rho, t[1].stable, t[2], t[1].max_rms_V))
        return t

    def excess(t: tuple | None) -> float | None:
        """log(3 sigma max V / limit) of a stable design (> 0: over the limit), else None."""
        if t is None or not t[1].stable:
            return None
        return float(np.log(t[1].max_3sigma_V / voltage_limit))

    rhos = np.sort(rho_grid)[::-1]
    best = over = start = None
    i = 0
    while i < len(rhos):
        t = attempt(float(rhos[i]), start)
        f = excess(t)
        if f is None or f > 0:
            over = t, float(rhos[i]), f
            _beyond(attempt, rhos[i + 1 : i + 1 + beyond], t, kind.warm_start)
            break
        best = t
        if kind.warm_start:
            start = t[0].K  # the next, heavier design continues from this one
        reach = rhos[i] * t[1].max_3sigma_V / (SKIP_MARGIN * voltage_limit)
        i = max(i + 1, int(np.searchsorted(-rhos, -reach, side="right")) - 1)
    if best is None:  # the lightest design, reported as not meeting the limit
        if over[0] is None:
            raise ValueError(f"controller {name!r}: the design failed at the lightest weight")
        return Tuned(*over[0], _by_weight(curve), False, rms_open=rms_open)
    bound = "voltage"
    if over is not None and kind.weighted:
        if over[2] is None and margin is not None:
            keeps = keeping_margin(margin, plant)
            best = _margin_bounded(attempt, excess, keeps, best, over[1], rhos, kind.warm_start)
            bound = "stability"
        else:
            best = _refined(attempt, excess, best, over, tolerance, kind.warm_start)
    return Tuned(*best, _by_weight(curve), True, rms_open=rms_open, bound=bound)


def tune_to(control, plant: Plant, name: str, rms_open: float, rho_grid=None, **kw) -> Tuned:
    """:func:`tune` to a tail's ``control`` settings (its voltage limit, sensor noise and, unless
    ``rho_grid`` is given, its weight grid)."""
    grid = control.rho_grid.values() if rho_grid is None else rho_grid
    return tune(plant, name, control.voltage_limit, grid, control.sensor_noise, rms_open, **kw)


#: The upper gain margin (factor on the actuators' effectiveness) a design keeps where stability
#: bounds the control before the voltage limit: +6 dB, the aeroservoelastic gain margin of
#: MIL-A-8870C. The plain boundary search ends on the stability edge there, where a design's
#: figures jump with the model's last digits (the coarse study tail's suboptimal design: 12-36 %
#: reduction, 226-590 V, between runs whose FE frequencies differed by 1e-7; a 5.5 dB margin
#: and a loop pole less damped than any open-loop one). With the margin: 19.7 %, 413 V, 6.7 dB.
STABILITY_BOUND_GAIN_MARGIN = 2.0
STABILITY_BOUND_GAIN_MARGIN_DB = 20 * float(np.log10(STABILITY_BOUND_GAIN_MARGIN))
MARGIN_STEPS = 8  # bisections of log rho between a design with the margin and one without
#: A tuned design this fraction or more under the voltage limit was bounded by stability (a
#: voltage-bounded one is within BOUNDARY_TOLERANCE of it).
STABILITY_BOUND_SLACK = 10 * BOUNDARY_TOLERANCE


def keeping_margin(margin, plant: Plant) -> Callable[[Controller], bool]:
    """Whether a controller keeps :data:`STABILITY_BOUND_GAIN_MARGIN` on ``plant``, by
    ``margin`` (plant, controller) -> upper gain margin."""
    return lambda ctrl: margin(plant, ctrl) >= STABILITY_BOUND_GAIN_MARGIN


def _margin_bounded(attempt, excess, keeps, best, rho_over, rhos, warm_start) -> tuple:
    """The heaviest design within the voltage limit that ``keeps`` the gain margin, below
    ``rho_over`` (unstable or not designed): from ``best`` (the heaviest feasible grid design)
    or, if it lacks the margin, the next lighter grid weight that has it, by bisection of
    log rho (:data:`MARGIN_STEPS`). Where no grid design has it, ``best``, with a warning."""

    def ok(t) -> bool:
        f = excess(t)
        return f is not None and f <= 0 and keeps(t[0])

    x_hi = np.log(rho_over)
    lo = best
    if not ok(lo):
        start = best[0].K if warm_start else None
        for rho in np.sort(rhos[rhos > best[0].rho]):  # lighter and lighter
            x_hi, t = np.log(lo[0].rho), attempt(float(rho), start)
            if ok(t):
                lo = t
                break
            lo = t if t is not None else lo
        else:
            warn(
                f"control: no {best[0].name} design on control.rho_grid keeps a "
                f"{STABILITY_BOUND_GAIN_MARGIN_DB:.0f} dB gain margin; the one "
                f"chosen (rho = {best[0].rho:.3g}) is near its stability edge"
            )
            return best
    lo = _bisect_log_rho(
        lambda rho, good: attempt(rho, good[0].K if warm_start else None),
        lambda t, good: ok(t) and t[2] >= good[2],
        lo,
        np.log(lo[0].rho),
        x_hi,
        MARGIN_STEPS,
    )
    log.info(
        "control: %s: stability bounds the control before the voltage limit; tuned to a "
        "%.0f dB gain margin at rho = %.3g",
        lo[0].name,
        STABILITY_BOUND_GAIN_MARGIN_DB,
        lo[0].rho,
    )
    return lo


def _bisect_log_rho(attempt, takes, good, x_good: float, x_bad: float, steps: int) -> tuple:
    """The heaviest design that ``takes`` (t, good) accepts between the weights exp(x_good)
    (``good``, accepted) and exp(x_bad) (refused), by bisection of log rho ``steps`` times;
    ``attempt`` (rho, good) designs at rho (warm-started from ``good`` where it may). The one
    search of both the margin bound (:func:`_margin_bounded`) and :func:`hold_to`."""
    for _ in range(steps):
        x = 0.5 * (x_good + x_bad)
        t = attempt(float(np.exp(x)), good)
        if takes(t, good):
            good, x_good = t, x
        else:
            x_bad = x
    return good


def _beyond(attempt, rhos, over, warm_start) -> None:
    """Designs at ``rhos`` past the limit for the trade-off curve, from the first design over
    it (none if that one failed or is unstable) until one is unstable."""
    if over is None or not over[1].stable:
        return
    start = over[0].K if warm_start else None
    for rho in rhos:
        t = attempt(float(rho), start)
        if t is None or not t[1].stable:
            return
        start = t[0].K if warm_start else None


def _refined(attempt, excess, best, over, tolerance, warm_start) -> tuple:
    """The voltage boundary between the feasible design ``best`` and ``over`` = (design or
    None, rho, excess or None) by regula falsi with the Illinois halving (:func:`tune`)."""
    x_lo, f_lo = np.log(best[0].rho), excess(best)  # f_lo, f_hi: the chord's end values
    _, rho_hi, f_hi = over
    x_hi, side = np.log(rho_hi), 0
    for _ in range(REFINE_STEPS):
        if excess(best) >= np.log1p(-tolerance):
            break
        if f_hi is None:  # the heavier end unstable: bisect
            x = 0.5 * (x_lo + x_hi)
        else:  # f falls with x: the root of the chord
            x = x_lo + (x_hi - x_lo) * f_lo / (f_lo - f_hi)
        t = attempt(float(np.exp(x)), best[0].K if warm_start else None)
        f = excess(t)
        if f is not None and f <= 0 and t[2] >= best[2]:
            best, x_lo, f_lo = t, x, f
            if side == -1 and f_hi is not None:
                f_hi *= 0.5  # Illinois: the same end kept twice, halve the other's value
            side = -1
        else:
            x_hi, f_hi = x, f
            if side == 1:
                f_lo *= 0.5
            side = 1
    return best


def _by_weight(curve: list[TradeoffPoint]) -> list[TradeoffPoint]:
    """The designs from the lightest control (largest rho) on."""
    return sorted(curve, key=lambda p: -p.rho)


HOLD_STEPS = 5  # bisections of log rho between a design that meets the requirements and one
# that does not: the boundary to 2.2 % in rho (the reduction then within about 0.1 point)
HOLD_REACH = 2.0**12  # how much lighter than the voltage-bounded design the search may go


def hold_to(
    plant: Plant,
    tuned: Tuned,
    accept: Callable[[Controller], bool],
    rms_open: float,
    evaluate: Evaluate = continuous,
    steps: int = HOLD_STEPS,
    **design_kw,
) -> Tuned:
    """``tuned`` if ``accept`` (the requirements, :mod:`.requirements`) takes its controller;
    else the heaviest control that it takes with the same per-patch budgets (``r_scale``):
    lighter and lighter weights (x2) until one is taken, then bisection of log rho
    (``steps``). The voltages only fall on the way (they grow with the control), so the
    design stays within the limit. Where no weight within :data:`HOLD_REACH` is taken, the
    lightest tried, with ``bound`` = ``unmet`` (the caller warns)."""
    ctrl = tuned.controller
    if ctrl.rho is None or accept(ctrl):
        return tuned
    name, r_scale = ctrl.name, ctrl.r_scale

    def attempt(rho: float):
        t = designed(plant, name, rho, rms_open, evaluate, r_scale=r_scale, **design_kw)
        return t if t is not None and t[1].stable else None

    x_bad, found, lightest = np.log(ctrl.rho), None, None
    x = x_bad
    while x < np.log(ctrl.rho * HOLD_REACH):
        x += np.log(2.0)
        t = attempt(float(np.exp(x)))
        if t is None:
            continue
        lightest = t
        if accept(t[0]):
            found = (x, t)
            break
        x_bad = x
    if found is None:
        if lightest is None:
            return dataclasses.replace(tuned, bound="unmet")
        return dataclasses.replace(
            tuned, controller=lightest[0], stats=lightest[1], reduction=lightest[2], bound="unmet"
        )
    x_ok, best = found
    best = _bisect_log_rho(
        lambda rho, good: attempt(rho),
        lambda t, good: t is not None and accept(t[0]),
        best,
        x_ok,
        x_bad,
        steps,
    )
    log.info(
        "control: %s held to the requirements at rho = %.3g: %.1f %% (the voltage limit's "
        "design: %.1f %%)",
        name,
        best[0].rho,
        100 * best[2],
        100 * tuned.reduction,
    )
    return dataclasses.replace(
        tuned, controller=best[0], stats=best[1], reduction=best[2], bound="requirements"
    )
