"""The uncertainty set as plants (control_design.uncertainty), the robust discrete LQG
(sampled_synthesis.robust_discrete_lqg_controller) and the tuner held to the requirements
(tuning.hold_to, control_design.requirements), on the coarse tail."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tail_buffet_ros.control_design import uncertainty as un
from tail_buffet_ros.control_design.synthesis import design
from tail_buffet_ros.control_design.controller import RobustWeights
from tail_buffet_ros.control_design.tail_design import (
    design_evaluation,
    design_margins,
    design_sampling,
)


@pytest.fixture(scope="module")
def problem(coarse_problem):
    return coarse_problem


def test_the_nominal_point_is_the_plant(problem):
    p = un.perturbed_plant(problem.aero, problem.buffet, un.ModelError())
    for name in ("A", "B_u", "B_w", "C_y", "C_A"):
        np.testing.assert_array_equal(getattr(p, name), getattr(problem.plant, name))


def test_stiffness_and_damping_factors_are_the_studys_scaled_fe_model(problem):
    """The factors act on the modal model as a study's scaled FE model does (structure rebuilt
    from scaled natural frequencies, Rayleigh damping refitted from scaled ratios), an
    independent route to the same K, C and frequencies; the rest of the plant (aerodynamic
    lags, buffet) unchanged."""
    from tail_buffet_ros.structure.modal import Structure
    from tail_buffet_ros.study.point import point_config, scaled_fe

    cfg = problem.aero.config
    s_K, s_C = 1.08, 0.75
    study_modal = Structure(
        point_config(cfg, {"damping_scale": s_C}), scaled_fe(problem.aero.structure.fe, s_K)
    ).modal_model(problem.plant.n_modes)
    p = un.perturbed_plant(problem.aero, problem.buffet, un.ModelError(s_K, s_C))
    ours = problem.aero.modal
    n = problem.plant.n_modes
    # The velocity rows of A: -M_bar^-1 (K - q A0) and -M_bar^-1 (C - q tau A1), Eq. (23).
    A0 = problem.plant.A[n : 2 * n, :n]
    dK = study_modal.K - ours.K
    dC = study_modal.C - ours.C
    Minv = problem.aero.system().B_F[n : 2 * n]  # M_bar^-1 (B_F = [0; M_bar^-1; 0])
    np.testing.assert_allclose(p.A[n : 2 * n, :n], A0 - Minv @ dK, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(
        p.A[n : 2 * n, n : 2 * n],
        problem.plant.A[n : 2 * n, n : 2 * n] - Minv @ dC,
        rtol=1e-9,
        atol=1e-9,
    )
    np.testing.assert_array_equal(p.A[2 * n :], problem.plant.A[2 * n :])
    np.testing.assert_array_equal(p.B_w, problem.plant.B_w)


def test_actuator_patch_and_sensor_factors_scale_their_rows_and_columns(problem):
    m, s = problem.plant.B_u.shape[1], problem.plant.C_y.shape[0]
    patch = tuple(1 + 0.01 * i for i in range(m))
    sensor = tuple(1 - 0.02 * i for i in range(s))
    p = un.perturbed_plant(
        problem.aero, problem.buffet, un.ModelError(actuator=1.3, patch=patch, sensor=sensor)
    )
    np.testing.assert_allclose(p.B_u, 1.3 * problem.plant.B_u * np.array(patch), rtol=1e-15)
    np.testing.assert_allclose(p.C_y, np.array(sensor)[:, None] * problem.plant.C_y, rtol=1e-15)


def test_airspeed_factor_moves_the_divergence_free_aeroelastic_roots_as_the_aero_model_does(
    problem,
):
    V = problem.aero.config.aero.airspeed
    p = un.perturbed_plant(problem.aero, problem.buffet, un.ModelError(airspeed=1.1))
    n_a = problem.plant.n_aero_states
    np.testing.assert_allclose(p.A[:n_a, :n_a], problem.aero.system(1.1 * V).A, rtol=1e-14)


def test_corners_and_rms_errors_of_the_default_set(default_raw):
    from tail_buffet_ros.config.tail import parse_config

    u = parse_config(default_raw).uncertainty
    c = un.corners(u)
    assert (
        len(c) == 16 and len({(e.stiffness, e.damping, e.actuator, e.airspeed) for e in c}) == 16
    )
    assert {e.stiffness for e in c} == set(u.stiffness_scale)
    # Uniform on [0.9, 1.1]: standard deviation 0.2 / sqrt(12); on [0.7, 1.4] the mean 1.05
    # adds its offset: sqrt(0.7^2 / 12 + 0.05^2).
    assert un.rms_error((0.9, 1.1)) == pytest.approx(0.2 / math.sqrt(12), rel=1e-12)
    assert un.rms_error((0.7, 1.4)) == pytest.approx(math.sqrt(0.49 / 12 + 0.0025), rel=1e-12)


def test_model_derivatives_are_the_finite_difference_of_the_sampled_plant(problem):
    """d[Phi, Gamma]/ds by the block exponential against a central difference of the ZOH of
    A + s dA (the stiffness direction)."""
    from tail_buffet_ros.control_design.sampled_synthesis import _model_derivatives
    from tail_buffet_ros.control_design.discretize import zoh

    dA = un.parameter_directions(problem.aero, problem.buffet, problem.plant)["stiffness_scale"]
    plant, dt, h = problem.plant, 1e-3, 1e-5
    exact = _model_derivatives(plant, dA, dt)
    up = np.hstack(zoh(plant.A + h * dA, plant.B_u, dt))
    down = np.hstack(zoh(plant.A - h * dA, plant.B_u, dt))
    fd = (up - down) / (2 * h)
    np.testing.assert_allclose(exact, fd, rtol=1e-5, atol=1e-9 * np.abs(fd).max())


def test_rdlqg_without_its_weights_is_the_dlqg(problem):
    """With no state-dependent noise and no shaping weight, the robust design's extra state
    is unweighted and its filter is the dlqg's: the same loop statistics (to the two Riccati
    solutions' accuracy, about 1e-7 here: R = rho I is 1e-9 against Q of order 1)."""
    cfg = problem.aero.config
    s, evaluate = design_sampling(cfg), design_evaluation(cfg)
    kw = dict(sensor_noise=cfg.control.sensor_noise, sampling=s)
    plain = design(problem.plant, "dlqg", 1e-9, **kw)
    bare = design(problem.plant, "rdlqg", 1e-9, robust=RobustWeights(shaping_weight=0.0), **kw)
    a, b = evaluate(problem.plant, plain), evaluate(problem.plant, bare)
    assert a.stable and b.stable
    assert b.rms_A == pytest.approx(a.rms_A, rel=1e-6)
    np.testing.assert_allclose(b.rms_V, a.rms_V, rtol=1e-6)


def test_the_robust_weights_buy_margin_and_stability_over_the_stiffness_range(
    problem,
):
    """At the same (heavy) weight, the dlqg goes unstable within stiffness x0.9-1.1 (radius
    1.023 here) where the shaped, sensitivity-weighted design stays stable (0.996) with a
    larger gain margin (what its weights are for), at some nominal reduction (64.6 against
    61.9 %)."""
    from tail_buffet_ros.control_design.tail_design import robust_weights

    cfg = problem.aero.config
    s, evaluate, margins = design_sampling(cfg), design_evaluation(cfg), design_margins(cfg)
    kw = dict(sensor_noise=cfg.control.sensor_noise, sampling=s)
    rho = 1e-11
    plain = design(problem.plant, "dlqg", rho, **kw)
    weights = robust_weights(cfg, problem)
    robust = design(problem.plant, "rdlqg", rho, robust=weights, **kw)

    def worst(ctrl):
        return max(
            margins.spectral_radius(
                un.perturbed_plant(problem.aero, problem.buffet, un.ModelError(stiffness=k)), ctrl
            )
            for k in (0.9, 0.95, 1.05, 1.1)
        )

    gm = [margins.gain_margin(problem.plant, c) for c in (plain, robust)]
    radius = [worst(c) for c in (plain, robust)]
    red = [evaluate(problem.plant, c).rms_A for c in (plain, robust)]
    print(f"gain margins {gm}, worst radius {radius}, rms {red}")
    assert gm[1] > gm[0]
    assert radius[0] > 1.01 and radius[1] < 0.999
    assert red[1] > red[0]  # robustness costs nominal alleviation


def test_hold_to_takes_the_heaviest_weight_the_requirements_accept(problem):
    """With an acceptance that takes rho >= rho*, the held design's rho is at rho* within the
    bisection's resolution (2^(1/2^5) - 1 = 2.2 %), above it, and its reduction below the
    voltage-bounded design's."""
    from tail_buffet_ros.control_design.tuning import HOLD_STEPS, Tuned, hold_to

    cfg = problem.aero.config
    s, evaluate = design_sampling(cfg), design_evaluation(cfg)
    kw = dict(sensor_noise=cfg.control.sensor_noise, sampling=s)
    rms_open = evaluate(problem.plant, design(problem.plant, "off", 1.0)).rms_A
    start = design(problem.plant, "dlqg", 1e-10, **kw)
    st = evaluate(problem.plant, start)
    tuned = Tuned(start, st, 1 - st.rms_A / rms_open, rms_open=rms_open)
    threshold = 1e-10 * 10**0.8
    asked = []

    def accept(ctrl):
        asked.append(ctrl.rho)
        return ctrl.rho >= threshold

    held = hold_to(problem.plant, tuned, accept, rms_open, evaluate, **kw)
    assert held.bound == "requirements"
    assert threshold <= held.controller.rho <= threshold * 2 ** (1 / 2**HOLD_STEPS) * 1.0001
    assert held.reduction < tuned.reduction
    assert hold_to(problem.plant, held, accept, rms_open, evaluate, **kw) is held

    def never(ctrl):
        return False

    unmet = hold_to(problem.plant, tuned, never, rms_open, evaluate, **kw)
    assert unmet.bound == "unmet"


def test_a_corner_without_a_new_gaf_fit_is_the_studys_refitted_model(problem):
    """The set's plants keep the nominal GAF fit (the GAFs depend on the reduced frequency and
    the mode shapes, not on the stiffness); a study point rebuilds the whole model from the
    scaled FE model (structure, modal model, GAF table, fit, plant). On the coarse tail, whose
    k range is fixed, that table is the nominal one, so the two routes must agree to rounding:
    the aeroelastic roots and a design's spectral radius at the softest, least damped
    corner."""
    from tail_buffet_ros.control_design.tail_design import control_problem
    from tail_buffet_ros.io import cache
    from tail_buffet_ros.structure.modal import Structure
    from tail_buffet_ros.study.point import point_config, scaled_fe

    cfg = problem.aero.config
    error = un.ModelError(stiffness=0.9, damping=0.7)
    fast = un.perturbed_plant(problem.aero, problem.buffet, error)
    point = point_config(cfg, {"damping_scale": 0.7})
    with cache.disabled():
        study = control_problem(
            point, structure=Structure(point, scaled_fe(problem.aero.structure.fe, 0.9))
        ).plant
    n_a = problem.plant.n_aero_states
    roots = [np.linalg.eigvals(p.A[:n_a, :n_a]) for p in (fast, study)]
    osc = [np.sort_complex(r[r.imag > 1.0]) for r in roots]
    np.testing.assert_allclose(osc[0], osc[1], rtol=1e-9)
    s = design_sampling(cfg)
    ctrl = design(problem.plant, "dlqg", 3e-10, sensor_noise=cfg.control.sensor_noise, sampling=s)
    margins = design_margins(cfg)
    radius = [margins.spectral_radius(p, ctrl) for p in (fast, study)]
    print("spectral radii", radius)
    assert radius[0] == pytest.approx(radius[1], abs=1e-12)
