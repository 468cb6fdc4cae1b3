"""Per-patch voltage budgets: R = rho diag(s), every patch's weight lowered where its 3-sigma
voltage is under the limit, s_i <- s_i (3 sigma_i / limit)^(1/2), with rho re-set to the voltage
boundary after each step (:func:`spend_budgets`). For the full-state LQR this is the dual of
"least rms at A with E[V_i^2] <= (limit / 3)^2 for every i", a convex problem whose multipliers
are the weights, so the fixed point with every constraint active is its optimum; for output
feedback it is a heuristic kept only where it beats the shared weight (:mod:`.tuning`'s).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from ..metrics import three_sigma
from .controller import Controller, Sampling
from .plant import Plant
from .tuning import (
    DESIGN_FAILURES,
    STABILITY_BOUND_SLACK,
    Evaluate,
    Tuned,
    continuous,
    designed,
    keeping_margin,
)


BUDGET_STEPS = 15  # fixed-point steps of spend_budgets (converged to 1 % in about 8 here)


BUDGET_SPENT = 0.99  # every patch at 99 % of its 3-sigma budget: converged


BUDGET_PATIENCE = 1  # steps without any gain over the shared weight before giving up (where


# the first step loses, as for the reduced lqg here, later ones lose more)
#: Bisection of the voltage boundary where the secant does not find it: near the last boundary
#: first (a budget step moves it by less than that), over a factor of 100 each way if not there.
BOUNDARY_SEARCHES = ((8.0, 9), (100.0, 14))


SECANT_STEPS = 6  # secant steps on log(3 sigma V) against log rho (2-4 reach 0.2 % here)


SECANT_TOLERANCE = 2e-3  # the boundary design's largest 3 sigma voltage within 0.2 % of the limit


def _trial(
    plant, name, rho, r_scale, voltage_limit, rms_open, evaluate, kw, keeps=None
) -> tuple | None:
    """(controller, statistics, reduction, log(3 sigma max V / limit)), or None if it fails, is
    unstable or lacks the margin ``keeps`` (controller) -> bool asks for (an evaluation that
    fails counts as failed here)."""
    try:
        t = designed(plant, name, rho, rms_open, evaluate, r_scale=r_scale, **kw)
    except DESIGN_FAILURES:
        return None
    if t is None or not t[1].stable or (keeps is not None and not keeps(t[0])):
        return None
    return (*t, float(np.log(t[1].max_3sigma_V / voltage_limit)))


def _voltage_boundary(
    plant, name, rho, r_scale, voltage_limit, rms_open, evaluate=continuous, keeps=None, **kw
):
    """The design at the largest-control rho near ``rho`` whose 3 sigma voltages stay within
    the limit, as (controller, statistics, reduction); None if none does.

    The largest voltage falls smoothly with rho (about as rho^-1/2), so a secant on
    log(3 sigma V) against log rho finds the boundary in a few designs; where it does not
    (a failed or unstable design, no progress), bisection (:data:`BOUNDARY_SEARCHES`).
    """

    def trial(r):
        return _trial(plant, name, r, r_scale, voltage_limit, rms_open, evaluate, kw, keeps)

    target = np.log(1 - SECANT_TOLERANCE / 2)
    x0, t0 = np.log(rho), trial(rho)
    best = t0[:3] if t0 is not None and t0[3] <= 0 else None
    if t0 is not None:
        x1 = x0 - (target - t0[3]) / 0.5  # first step with the slope of V ~ rho^-1/2
        for _ in range(SECANT_STEPS):
            t1 = trial(float(np.exp(x1)))
            if t1 is None:
                break
            if t1[3] <= 0 and (best is None or t1[2] > best[2]):
                best = t1[:3]
            if -SECANT_TOLERANCE <= t1[3] <= 0:
                return t1[:3]
            slope = (t1[3] - t0[3]) / (x1 - x0) if x1 != x0 else 0.0
            if not slope < 0:  # not falling: leave it to the bisection
                break
            x0, t0, x1 = x1, t1, x1 + (target - t1[3]) / slope
    for factor, steps in BOUNDARY_SEARCHES:
        lo, hi, found = rho / factor, rho * factor, None
        for _ in range(steps):
            mid = float(np.sqrt(lo * hi))
            t = trial(mid)
            if t is not None and t[3] <= 0:
                found, hi = t[:3], mid
            else:
                lo = mid
        # Found inside the bracket (not pinned at its light-control end): done.
        if found is not None and found[0].rho > 1.5 * rho / factor:
            return found
    return found or best


def spend_budgets(
    plant: Plant,
    tuned: Tuned,
    voltage_limit: float,
    sensor_noise: float,
    rms_open: float,
    hsv_tolerance: float = 0.0,
    evaluate: Evaluate = continuous,
    sampling: Sampling | None = None,
    margin: Callable[[Plant, Controller], float] | None = None,
    robust=None,
) -> Tuned:
    """Per-patch voltage budgets from the shared-weight design ``tuned`` (module docstring);
    returns the better of the two, the shared one if the budgets do not help. Where stability
    bounded the shared weight (its voltage under the limit) and ``margin`` is given, the budget
    designs keep :data:`.tuning.STABILITY_BOUND_GAIN_MARGIN` too (else they would end on the edge:
    the default tail's reduced lqg at 0.2 dB)."""
    ctrl = tuned.controller
    if ctrl.rho is None or not tuned.feasible:  # nothing weighted to spend
        return tuned
    kw = dict(
        sensor_noise=sensor_noise, hsv_tolerance=hsv_tolerance, sampling=sampling, robust=robust
    )
    keeps = None
    if (
        margin is not None
        and tuned.stats.max_3sigma_V < (1 - STABILITY_BOUND_SLACK) * voltage_limit
    ):
        keeps = keeping_margin(margin, plant)
    scale = np.ones(plant.B_u.shape[1])
    best, current = tuned, (ctrl, tuned.stats, tuned.reduction)
    for step in range(BUDGET_STEPS):
        used = three_sigma(current[1].rms_V) / voltage_limit
        if np.all(used > BUDGET_SPENT):
            break
        if step >= BUDGET_PATIENCE and best.reduction == tuned.reduction:
            break  # the budgets do not help this controller (the reduced lqg here)
        scale = scale * np.sqrt(np.clip(used, 1e-3, None))
        found = _voltage_boundary(
            plant, ctrl.name, current[0].rho, scale, voltage_limit, rms_open, evaluate, keeps, **kw
        )
        if found is None:
            break
        current = found
        if current[2] > best.reduction:
            best = dataclasses.replace(
                tuned, controller=current[0], stats=current[1], reduction=current[2]
            )
    return dataclasses.replace(best, shared_reduction=tuned.reduction)
