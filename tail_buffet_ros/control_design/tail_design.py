"""From a tail config to a tuned controller: aeroelastic and buffet models, plant, tuning."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from ..aero.model import AeroModel, build_aero_model
from ..buffet.model import BuffetModel, build_buffet_model
from ..io import cache
from ..metrics import reduction, reduction_pct
from ..parallel import in_background
from ..config.tail import TailConfig, sections_text
from ..quality import warn
from .sampled_loop import SampledEvaluation
from .margins import SampledMargins, gain_db
from ..structure.modal import Structure
from .performance import close_loop, delay_margin
from .plant import Plant, build_plant
from ..controllers import controller_kind
from .requirements import RequirementCheck
from .synthesis import design
from .controller import Controller, RobustWeights, Sampling
from .budgets import spend_budgets
from .tuning import Tuned, hold_to, open_loop_rms, tune_to
from .uncertainty import config_errors, parameter_directions

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ControlProblem:
    """Models and plant of one tail, with its open-loop rms at A."""

    aero: AeroModel
    buffet: BuffetModel
    plant: Plant
    rms_open: float


def control_problem(
    config: TailConfig,
    n_modes: int | None = None,
    structure: Structure | None = None,
) -> ControlProblem:
    """Build the models and the plant (Eqs. 54-58) of ``config`` (``structure``: its FE model
    already built, e.g. uncached in a study)."""
    aero = build_aero_model(config, n_modes=n_modes, structure=structure)
    buffet = build_buffet_model(config)
    plant = build_plant(aero, buffet)
    rms_open = open_loop_rms(plant)
    return ControlProblem(aero=aero, buffet=buffet, plant=plant, rms_open=rms_open)


#: Config sections that define a tuned design.
DESIGN_SECTIONS = (
    "geometry",
    "material",
    "mesh",
    "piezo",
    "patches",
    "sensors",
    "monitor",
    "damping",
    "modal",
    "aero",
    "buffet",
    "control",
    "uncertainty",
)
#: Grid weights past the voltage limit in a tuned design's trade-off curve (``design --out``).
TRADEOFF_BEYOND = 3


def design_sampling(config: TailConfig) -> Sampling:
    """The sampled loop the controllers run in (``simulation.rate_hz``, ``delay_samples``)."""
    return Sampling(1.0 / config.simulation.rate_hz, config.simulation.delay_samples)


def design_evaluation(config: TailConfig) -> SampledEvaluation:
    """How designs are judged: on the sampled loop that runs (:func:`design_sampling`, the
    sensors' noise ``control.sensor_noise``)."""
    s = design_sampling(config)
    return SampledEvaluation(s.dt, s.delay_samples, config.control.sensor_noise)


def design_margins(config: TailConfig) -> SampledMargins:
    """The margins of designs on the sampled loop that runs (:func:`design_sampling`)."""
    s = design_sampling(config)
    return SampledMargins(s.dt, s.delay_samples)


def robust_weights(config: TailConfig, problem: ControlProblem) -> RobustWeights:
    """The robust design's weights (``control.robust``) for ``problem``'s plant: the directions
    of the parameters it names, with their rms errors over ``uncertainty``."""
    r = config.control.robust
    errors = config_errors(config)
    dirs = parameter_directions(problem.aero, problem.buffet, problem.plant)
    return RobustWeights(
        directions=tuple((dirs[p], errors[p]) for p in r.parameters if p in dirs),
        patch_error=errors["patch_scale"] if "patch_scale" in r.parameters else 0.0,
        correlation_time=r.correlation_time_s,
        shaping_hz=r.shaping_hz,
        shaping_weight=r.shaping_weight,
        rolloff_hz=r.rolloff_hz,
        rolloff_weight=r.rolloff_weight,
    )


def uncertain_spillover(config: TailConfig, problem: ControlProblem) -> ControlProblem | None:
    """The uncertainty set's spillover problem (``uncertainty.spillover_factor`` times the
    modes, on ``problem``'s structure), or None where there is none (a factor of 1, or not
    enough modes computed)."""
    n_big, skipped = spillover_modes(config, False)
    if skipped:
        return None
    return control_problem(config, n_modes=n_big, structure=problem.aero.structure)


def requirement_check(config: TailConfig, problem: ControlProblem) -> RequirementCheck:
    """The requirements of ``config`` for designs on ``problem`` (with its spillover plant, built
    when first needed)."""
    return RequirementCheck(config, problem, lambda: uncertain_spillover(config, problem))


def design_key(config: TailConfig, problem: ControlProblem, name: str) -> str:
    """The cache key of the tuned design ``name`` of ``config`` on ``problem``'s plant (the
    config's own ``control.controller`` left out: it names the default, not this design)."""
    s = config.simulation
    config = dataclasses.replace(
        config, control=dataclasses.replace(config.control, controller=name)
    )
    return cache.key(
        "design",
        sections_text(config, DESIGN_SECTIONS),
        problem.buffet.key,  # the load itself: a measured file's bytes are in no section
        f"{name}|{problem.plant.n_modes}|{s.rate_hz!r}|{s.delay_samples}",
    )


def design_ready(config: TailConfig, problem: ControlProblem, name: str) -> bool:
    """Whether :func:`tuned_controller` gives ``name`` without tuning it (cached, or nothing to
    tune): what a running controller node may switch to."""
    if not controller_kind(name).weighted:
        return True
    return cache.stored("design", design_key(config, problem, name))


def tuned_controller(
    config: TailConfig, problem: ControlProblem, name: str | None = None
) -> Tuned:
    """The configured controller, tuned to the voltage limit on the sampled loop that runs
    (:func:`design_evaluation`; cached by the defining sections, the rate and the delay)."""
    c = config.control
    name = name or c.controller
    evaluate = design_evaluation(config)
    if not controller_kind(name).weighted:  # nothing to tune
        ctrl = design(problem.plant, name, 1.0)
        st, rms_open = evaluate(problem.plant, ctrl), open_loop_rms(problem.plant, evaluate)
        return Tuned(ctrl, st, reduction(rms_open, st.rms_A), rms_open=rms_open)
    key = design_key(config, problem, name)
    margins = design_margins(config)

    def build() -> Tuned:
        rms_open = open_loop_rms(problem.plant, evaluate)
        kw = dict(
            hsv_tolerance=c.lqg_hsv_tolerance,
            evaluate=evaluate,
            sampling=design_sampling(config),
            margin=margins.gain_margin,
            robust=robust_weights(config, problem) if controller_kind(name).robust else None,
        )
        with spillover_fit_ahead(config, name):  # needed by the requirements, on the 2nd core
            tuned = tune_to(c, problem.plant, name, rms_open, beyond=TRADEOFF_BEYOND, **kw)
            if c.voltage_budgets == "per_patch":
                tuned = spend_budgets(
                    problem.plant, tuned, c.voltage_limit, c.sensor_noise, rms_open, **kw
                )
        if c.requirements.enforce and not controller_kind(name).full_state:
            del kw["margin"]
            tuned = hold_to(
                problem.plant,
                tuned,
                requirement_check(config, problem),
                rms_open,
                sensor_noise=c.sensor_noise,
                **kw,
            )
        log.info(
            "control: %s tuned at rho = %.3g: rms reduction %.1f %%, 3 sigma voltage %.0f V%s",
            name,
            tuned.controller.rho,
            100 * tuned.reduction,
            tuned.stats.max_3sigma_V,
            "" if tuned.feasible else " (no design met the voltage limit)",
        )
        return tuned

    tuned = cache.cached("design", key, build, Tuned.to_arrays, Tuned.from_arrays)
    return _checked(tuned, c.voltage_limit)


def _checked(tuned: Tuned, voltage_limit: float) -> Tuned:
    """Warn about a tuned controller that cannot be vouched for (cached or new)."""
    ctrl = tuned.controller
    if not tuned.feasible:
        warn(
            f"control: no {ctrl.name} design on control.rho_grid kept 3 sigma of every patch "
            f"voltage within {voltage_limit:g} V (3 sigma {tuned.stats.max_3sigma_V:.0f} V): "
            "the commands will be clipped often; widen control.rho_grid"
        )
    if tuned.bound == "unmet":
        warn(
            f"control: no {ctrl.name} design on control.rho_grid meets control.requirements "
            "(margins and stability over the uncertainty set); the lightest tried is shown: see "
            "requirements.failed in the design report"
        )
    if ctrl.name == "lqg" and ctrl.Hc is None:
        warn(
            f"control: the reduced LQG's observer form is unstable at rho {ctrl.rho:.3g}: no "
            "anti-windup (its estimator sees the unclipped commands); lower "
            "control.lqg_hsv_tolerance"
        )
    return tuned


def loop_eigenvalues(config: TailConfig, plant: Plant, controller: Controller) -> np.ndarray:
    """Closed-loop eigenvalues (1/s): of the continuous loop, or for a discrete-time design
    those of its sampled loop mapped by s = ln(z) / dt."""
    if controller.dt is None:
        return close_loop(plant, controller).eigenvalues
    from .sampled_loop import discrete_loop, discretize_controller, discretize_plant

    dt, delay = controller.dt, config.simulation.delay_samples
    loop = discrete_loop(
        discretize_plant(plant, controller, dt), discretize_controller(controller, dt), delay
    )
    z = np.linalg.eigvals(loop.Phi)
    return np.log(z[np.abs(z) > 1e-12].astype(complex)) / dt


def loop_margins(config: TailConfig, problem: ControlProblem, tuned: Tuned) -> dict[str, object]:
    """Closed-loop stability, the largest real part, the delay margin of a design (a
    discrete-time design has its loop's delay built in: no margin computed, None), and the
    sampled loop's margins (``margins``): common-mode gain margins in dB, upper
    (None: unstable; inf: beyond 40 dB) and lower (None: none, stable down to zero
    effectiveness), and the disk margins at the plant input and the sensor output
    (None: unstable)."""
    ctrl = tuned.controller
    lam = loop_eigenvalues(config, problem.plant, ctrl)
    margins = design_margins(config)
    lo, hi = margins.gain_margins(problem.plant, ctrl)
    stable = not np.isnan(hi)
    modal = problem.aero.modal
    disk = (
        margins.disk_margins(problem.plant, ctrl).summary(modal.patch_names, modal.sensor_names)
        if stable
        else None
    )
    return {
        "closed_loop_stable": bool(np.all(lam.real < 0)),
        "max_real_eigenvalue": float(np.max(lam.real)),
        "delay_margin_s": (delay_margin(problem.plant, ctrl) if ctrl.dt is None else None),
        "gain_margin_db": gain_db(hi),
        "lower_gain_margin_db": gain_db(lo) if stable and lo > 0 else None,
        "disk_margins": disk,
    }


def spillover_modes(
    config: TailConfig, full_state: bool, factor: int | None = None
) -> tuple[int, str]:
    """The spillover plant's number of modes (``factor`` times the retained, by default the
    uncertainty set's ``spillover_factor``), and why it is not evaluated ("": it is)."""
    factor = config.uncertainty.spillover_factor if factor is None else factor
    n_big = factor * config.modal.n_modes
    if factor < 2:
        return n_big, f"uncertainty.spillover_factor = {factor}: no spillover plant"
    if full_state:
        return n_big, "full-state controller"
    if n_big > config.modal.n_modes_computed:
        return n_big, f"modal.n_modes_computed = {config.modal.n_modes_computed} < {n_big}"
    return n_big, ""


def _aero_model_cached(config: TailConfig, n_modes: int) -> None:
    build_aero_model(config, n_modes=n_modes)  # leaves the fit in the cache


@contextlib.contextmanager
def spillover_fit_ahead(
    config: TailConfig, controller: str | None = None, factor: int | None = None
) -> Iterator[None]:
    """While the block runs (the tuning), the spillover plant's aerodynamic fit (the largest
    part of :func:`spillover_check` when not cached) in a second process
    (:func:`~..parallel.in_background`), so that the check after the block loads it."""
    name = controller or config.control.controller
    n_big, skipped = spillover_modes(config, controller_kind(name).full_state, factor)
    if skipped:
        yield
        return
    with in_background(_aero_model_cached, config, n_big):
        yield


def spillover_check(
    config: TailConfig,
    tuned: Tuned,
    factor: int | None = None,
    structure: Structure | None = None,
    io: Callable[[Plant], Plant] | None = None,
) -> dict[str, object]:
    """The design on a plant with ``factor`` (default: ``uncertainty.spillover_factor``) times
    as many structural modes (same aerodynamic and buffet models, fitted for those modes):
    stability and performance there, on the sampled loop (:func:`design_evaluation`), the
    continuous loop's eigenvalues beside; ``structure``: the
    FE model the design's plant was built on, if not the config's own (a study's scaled one);
    ``io``: what to apply to the plant's inputs and outputs (a study's actuator and sensor
    factors, ``uncertainty.scaled_io``).

    Full-state LQR has no meaning on a larger state vector and is not evaluated.
    """
    n_big, skipped = spillover_modes(config, tuned.controller.full_state, factor)
    if skipped:
        return {"n_modes": n_big, "evaluated": False, "reason": skipped}
    big = control_problem(config, n_modes=n_big, structure=structure)
    if io is not None:  # the point's actuator and sensor factors (a study's)
        big = dataclasses.replace(big, plant=io(big.plant))
    evaluate = design_evaluation(config)
    st = evaluate(big.plant, tuned.controller)
    rms_open = open_loop_rms(big.plant, evaluate)
    lam = loop_eigenvalues(config, big.plant, tuned.controller)
    if not st.stable:
        warn(
            f"control: the {tuned.controller.name} design is unstable on the sampled loop with "
            f"{n_big} modes (largest real eigenvalue {np.max(lam.real):.3g} 1/s): "
            "the modes it leaves out would be driven unstable (spillover)"
        )
    return {
        "n_modes": n_big,
        "evaluated": True,
        "stable": st.stable,
        "max_real_eigenvalue": float(np.max(lam.real)),
        "rms_open": rms_open,
        "rms_closed": st.rms_A,
        "reduction_pct": reduction_pct(rms_open, st.rms_A) if st.stable else None,
        "max_3sigma_voltage": st.max_3sigma_V if st.stable else None,
    }
