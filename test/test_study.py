"""Design studies (``tail-buffet study``, issue 16): the spec's validation and points, one
point's derived model, and the Dask runner: the same figures from a 2-worker LocalCluster, one
worker and a serial loop; a failing point reported in its row; an interrupted study resumed with
only its missing points."""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math

import numpy as np
import pytest
import yaml

from conftest import coarse_aero_config
from tail_buffet_ros.config.study import (
    load_study_spec,
    packaged_studies_dir,
    parse_study_spec,
    study_points,
)
from tail_buffet_ros.exceptions import ConfigError


@pytest.fixture(scope="module")
def study_config(default_raw):
    """The default tail on coarse grids, 3 modes (6 computed for the spillover plant), a
    two-lag Roger fit, a 2 x 2 buffet grid and the suboptimal output feedback: a point in
    about 2 s."""
    cfg = coarse_aero_config(
        default_raw,
        rfa={"method": "roger", "n_lag": 2, "max_lag": 2, "tolerance": 1.0, "study_max_lag": 2},
    )
    b, c = cfg.buffet, cfg.control
    return dataclasses.replace(
        cfg,
        modal=dataclasses.replace(cfg.modal, n_modes=3, n_modes_computed=6),
        buffet=dataclasses.replace(
            b,
            n_frequencies=64,
            filter_order=2,
            points=dataclasses.replace(b.points, n_chord=2, n_span=2),
        ),
        control=dataclasses.replace(
            c, controller="suboptimal", rho_grid=dataclasses.replace(c.rho_grid, n=8)
        ),
    )


def _spec(**study) -> dict:
    return {"study": study}


# --- the spec -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "study, match",
    [
        ({"axes": {"airspeeed": {"values": [40.0]}}}, r"unknown key study\.axes\.airspeeed"),
        (
            {"axes": {"airspeed": {"values": [40.0, -5.0]}}},
            r"study\.axes\.airspeed\.values\[1\] = -5\.0 is invalid; allowed: 0 < value",
        ),
        ({"axes": {"mach": {"values": [0.0, 1.0]}}}, r"study\.axes\.mach\.values\[1\]"),
        (
            {"axes": {"stiffness_scale": {"normal": [1.0, 0.3]}}, "samples": 10},
            r"study\.axes\.stiffness_scale\.normal .*mean \+- 5 std",
        ),
        (
            {"axes": {"cp_rms": {"uniform": [0.05, 0.2]}}},
            r"study: axes cp_rms are random: give samples >= 1",
        ),
        (
            {"axes": {"cp_rms": {"values": [0.1], "uniform": [0.05, 0.2]}}},
            r"study\.axes\.cp_rms: give exactly one of values, uniform or normal",
        ),
        ({"controller": "adaptive"}, r"study\.controller = 'adaptive' .*'fixed', 'redesign'"),
        (
            {
                "axes": {"airspeed": {"values": [40.0]}, "cp_rms": {"uniform": [0.05, 0.2]}},
                "samples": 3,
                "plots": {"heatmap_axes": ["airspeed", "cp_rms"]},
            },
            r"heatmap_axes: cp_rms is not a grid axis",
        ),
        ({"plots": {"histograms": ["reduction"]}}, r"study\.plots\.histograms\[0\]"),
        ({"samples": 4}, r"samples = 4 but no axis is random"),
    ],
)
def test_a_bad_spec_names_its_key(study, match):
    with pytest.raises(ConfigError, match=match):
        parse_study_spec(_spec(**study))


def test_a_bad_spec_file_names_the_file_and_the_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_spec(axes={"air_density": {"values": [0.0]}})))
    with pytest.raises(ConfigError, match=r"study\.axes\.air_density\.values\[0\].*bad\.yaml"):
        load_study_spec(path)
    path.write_text(yaml.safe_dump(_spec(base="missing_tail.yaml")))
    with pytest.raises(ConfigError, match=r"study\.base = .*missing_tail\.yaml"):
        load_study_spec(path)


def test_the_cli_reports_a_bad_spec_as_one_error(tmp_path, capsys):
    from tail_buffet_ros.cli.main import EXIT_ERROR, main

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_spec(seed=-1)))
    assert main(["study", "--spec", str(path), "--out", str(tmp_path / "out"), "-q"]) == EXIT_ERROR
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("tail-buffet: error: config: study.seed = -1 is invalid")


def test_the_shipped_specs():
    envelope = load_study_spec(packaged_studies_dir() / "envelope.yaml")
    points = study_points(envelope)
    assert len(points) == 25 and envelope.controller == "fixed"
    assert {"airspeed": 50.0, "cp_rms": 0.1} in points  # through the base point
    mc = load_study_spec(packaged_studies_dir() / "monte_carlo.yaml")
    draws = study_points(mc)
    assert len(draws) == 200
    assert set(draws[0]) == {"stiffness_scale", "damping_scale", "peak_frequency_parameter"}
    scales = np.array([p["stiffness_scale"] for p in draws])
    assert abs(scales.mean() - 1.0) < 0.02 and 0.03 < scales.std() < 0.07


def test_points_grid_times_samples_reproducible_by_seed():
    raw = _spec(
        axes={"airspeed": {"values": [40.0, 50.0]}, "damping_scale": {"uniform": [0.5, 1.5]}},
        samples=3,
        seed=7,
    )
    points = study_points(parse_study_spec(raw))
    assert [p["airspeed"] for p in points] == [40.0] * 3 + [50.0] * 3
    # the same draws at each grid point, inside the range, and the seed decides them
    assert [p["damping_scale"] for p in points[:3]] == [p["damping_scale"] for p in points[3:]]
    assert all(0.5 <= p["damping_scale"] <= 1.5 for p in points)
    assert points == study_points(parse_study_spec(raw))
    raw["study"]["seed"] = 8
    assert study_points(parse_study_spec(raw))[0] != points[0]


# --- one point ------------------------------------------------------------------------------


def test_point_scales_the_modal_stiffness_and_damping(study_config):
    """K = diag(omega^2) times s_K (Eq. 15) and C = a M + b K times s_C (Eq. 8), the mode shapes
    and the piezo coupling (Eq. 17) kept."""
    from tail_buffet_ros.structure.modal import Structure
    from tail_buffet_ros.study.point import point_config, scaled_fe

    base = Structure.from_config(study_config)
    s_K, s_C = 1.21, 0.8
    cfg = point_config(study_config, {"damping_scale": s_C, "airspeed": 42.0, "cp_rms": 0.2})
    assert cfg.aero.airspeed == 42.0 and cfg.buffet.synthetic.cp_rms == 0.2
    assert cfg.damping.ratios == tuple(s_C * r for r in study_config.damping.ratios)
    m0 = base.modal_model()
    m = Structure(cfg, scaled_fe(base.fe, s_K)).modal_model()
    np.testing.assert_allclose(m.K, s_K * m0.K, rtol=1e-13)
    np.testing.assert_allclose(m.omega, math.sqrt(s_K) * m0.omega, rtol=1e-13)
    # Rayleigh coefficients fitted at fixed frequencies: a and b both scale with the ratios.
    a0, b0 = m0.rayleigh
    np.testing.assert_allclose(m.C, s_C * (a0 * m0.M + b0 * m.K), rtol=1e-12)
    np.testing.assert_array_equal(m.B_piezo, m0.B_piezo)
    np.testing.assert_array_equal(m.C_monitor, m0.C_monitor)


# --- the runner ------------------------------------------------------------------------------

#: Columns that differ from run to run by their nature.
TIMING = {"seconds"}


def _assert_same_rows(a: list[dict], b: list[dict], rtol: float = 1e-12) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert set(ra) - TIMING == set(rb) - TIMING
        for key in set(ra) - TIMING:
            x, y = ra[key], rb[key]
            if isinstance(x, float) and isinstance(y, float):
                assert x == pytest.approx(y, rel=rtol, abs=0), key
            else:
                assert x == y, key


def _csv_rows(path) -> list[dict]:
    """results.csv read back with the types of the rows (exact floats, None for empty)."""

    def value(text: str):
        if text == "":
            return None
        if text in ("True", "False"):
            return text == "True"
        try:
            return int(text) if text.isdigit() else float(text)
        except ValueError:
            return text

    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    return [
        {k: (v if k in ("error", "warnings") else value(v)) for k, v in r.items()} for r in rows
    ]


def _without_empty(rows: list[dict]) -> list[dict]:
    """Rows as the CSV holds them: no columns for values a row does not have."""
    return [{k: v for k, v in r.items() if v is not None and v != ""} for r in rows]


@pytest.mark.slow
def test_the_same_figures_from_two_workers_one_worker_and_a_serial_loop(
    study_config, tmp_path, caplog
):
    """To 1e-12: a serial loop of ``evaluate_point`` (one BLAS thread, as the workers have),
    ``run_study`` on one worker and ``tail-buffet study`` on a 2-worker LocalCluster, whose
    progress bar and shutdown log nothing from the cluster (its closing steps and the progress
    feed's cancellation were logged, as a traceback, after every study)."""
    from threadpoolctl import threadpool_limits

    from tail_buffet_ros.cli.main import main
    from tail_buffet_ros.study.point import evaluate_point
    from tail_buffet_ros.study.run import prepare_inputs, run_study
    from tail_buffet_ros.study.cluster import study_client

    raw = _spec(
        axes={"airspeed": {"values": [44.0, 56.0]}, "stiffness_scale": {"normal": [1.0, 0.05]}},
        samples=2,
        seed=3,
        plots={"heatmap_axes": None},
    )
    study = parse_study_spec(raw)
    points = study_points(study)
    with threadpool_limits(1):
        inputs = prepare_inputs(study, study_config)
        serial = [
            {"index": i, **evaluate_point(inputs.base, inputs.fe, p, inputs.fixed)}
            for i, p in enumerate(points)
        ]
    assert all(r["error"] == "" for r in serial)
    assert len({r["reduction_pct"] for r in serial}) == 4  # the points differ
    with study_client("local", 1) as client:
        one = run_study(study, study_config, tmp_path / "one", client=client, resume=False)
    assert one.n_computed == 4
    _assert_same_rows(serial, one.rows)

    tail = tmp_path / "tail.yaml"
    tail.write_text(yaml.safe_dump(json.loads(json.dumps(dataclasses.asdict(study_config)))))
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(raw))
    out = tmp_path / "two"
    argv = ["study", "--config", str(tail), "--spec", str(spec), "--out", str(out)]
    with caplog.at_level(logging.INFO):
        assert main([*argv, "--workers", "2", "--restart"]) == 0  # with the progress bar
    noise = [
        f"{r.name}: {r.getMessage()}"
        for r in caplog.records
        if r.name.startswith("distributed")
        and (r.levelno >= logging.ERROR or "Remove client" in r.getMessage())
    ]
    assert not noise, noise
    two = _csv_rows(out / "results.csv")
    _assert_same_rows(_without_empty(serial), _without_empty(two))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_points"] == 4 and summary["n_computed"] == 4 and summary["n_failed"] == 0
    assert (out / "histograms.png").is_file()


def test_a_failing_point_is_reported_and_the_study_goes_on(study_config, tmp_path):
    from tail_buffet_ros.study.run import run_study

    # damping ratios 0.02 x 60 = 1.2: beyond critical damping, the first point fails
    study = parse_study_spec(_spec(axes={"damping_scale": {"values": [60.0, 1.0]}}))
    result = run_study(study, study_config, tmp_path)
    failed, ok = result.rows
    assert "critical damping" in failed["error"] and failed.get("reduction_pct") is None
    assert ok["error"] == "" and ok["reduction_pct"] > 10 and ok["closed_loop_stable"] is True
    rows = _csv_rows(tmp_path / "results.csv")
    assert [r["index"] for r in rows] == [0, 1]
    assert "critical damping" in rows[0]["error"] and rows[1]["reduction_pct"] > 10


def test_an_interrupted_study_resumes_with_the_missing_points_only(
    study_config, tmp_path, monkeypatch
):
    import tail_buffet_ros.study.run as run

    study = parse_study_spec(_spec(axes={"airspeed": {"values": [47.0, 48.0, 49.0]}}))
    real = run.evaluate_point
    calls = []

    def interrupted(base, fe, point, *args):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(point)
        return real(base, fe, point, *args)

    monkeypatch.setattr(run, "evaluate_point", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run.run_study(study, study_config, tmp_path)
    written = _csv_rows(tmp_path / "results.csv")  # the finished rows stay
    assert [r["airspeed"] for r in written] == [47.0, 48.0]

    def counted(base, fe, point, *args):
        calls.append(point)
        return real(base, fe, point, *args)

    calls.clear()
    monkeypatch.setattr(run, "evaluate_point", counted)
    resumed = run.run_study(study, study_config, tmp_path)
    assert calls == [{"airspeed": 49.0}]
    assert (resumed.n_cached, resumed.n_computed) == (2, 1)
    assert [r["airspeed"] for r in _csv_rows(tmp_path / "results.csv")] == [47.0, 48.0, 49.0]
    _assert_same_rows(resumed.rows[:2], written, rtol=0)
    # a restart recomputes them all
    calls.clear()
    run.run_study(study, study_config, tmp_path, resume=False)
    assert len(calls) == 3


def test_saturation_fraction_is_the_gaussian_exceedance():
    from tail_buffet_ros.study.point import saturation_fraction

    # 3 sigma at the limit: 0.27 % of a Gaussian command beyond it; the most-loaded patch counts
    assert saturation_fraction(np.array([100.0, 200.0]), 600.0) == pytest.approx(2.6998e-3, 1e-4)
    assert saturation_fraction(np.array([0.0]), 600.0) == 0.0
    assert saturation_fraction(np.array([np.inf]), 600.0) == 1.0


def test_heatmap_grid_averages_the_other_axes():
    from tail_buffet_ros.study.run import heatmap_grid

    rows = [
        {"airspeed": 40.0, "cp_rms": 0.1, "reduction_pct": 60.0, "closed_loop_stable": True},
        {"airspeed": 40.0, "cp_rms": 0.1, "reduction_pct": 50.0, "closed_loop_stable": False},
        {"airspeed": 50.0, "cp_rms": 0.1, "reduction_pct": None, "closed_loop_stable": True},
        {"airspeed": 40.0, "cp_rms": 0.2, "reduction_pct": 40.0, "closed_loop_stable": True},
    ]
    xs, ys, grid = heatmap_grid(rows, "airspeed", "cp_rms", "reduction_pct")
    assert list(xs) == [40.0, 50.0] and list(ys) == [0.1, 0.2]
    np.testing.assert_array_equal(grid, [[55.0, np.nan], [40.0, np.nan]])
    _, _, stable = heatmap_grid(rows, "airspeed", "cp_rms", "closed_loop_stable")
    np.testing.assert_array_equal(stable, [[0.5, 1.0], [1.0, np.nan]])


def test_redesign_tunes_at_each_point_and_compare_puts_it_beside_the_fixed_design(
    study_config, tmp_path
):
    """``redesign``: the point's row is the design tuned on the point's own plant; ``fixed`` with
    ``compare_redesign`` gives the same redesigned figures beside the base design's."""
    from tail_buffet_ros.study.run import run_study

    axes = {"airspeed": {"values": [58.0]}, "stiffness_scale": {"values": [0.9]}}
    redesign = run_study(
        parse_study_spec(_spec(axes=axes, controller="redesign", spillover=False)),
        study_config,
        tmp_path / "redesign",
    ).rows[0]
    both = run_study(
        parse_study_spec(_spec(axes=axes, compare_redesign=True, spillover=False)),
        study_config,
        tmp_path / "fixed",
    ).rows[0]
    assert redesign["error"] == "" and both["error"] == ""
    assert redesign["rho"] != both["rho"]  # tuned again, not the base point's weight
    assert both["redesign_reduction_pct"] == pytest.approx(redesign["reduction_pct"], rel=1e-12)
    assert both["redesign_max_3sigma_voltage"] == pytest.approx(
        redesign["max_3sigma_voltage"], rel=1e-12
    )
    # tuned within the voltage limit at the point (the best static output feedback may stay
    # below it: its reduction peaks before the limit)
    assert redesign["max_3sigma_voltage"] <= study_config.control.voltage_limit * (1 + 1e-3)


def test_ctrl_c_on_a_cluster_keeps_the_finished_rows_and_leaves_nothing_running(
    study_config, tmp_path, monkeypatch
):
    """Ctrl-C while the client takes in the cluster's results (the KeyboardInterrupt raised
    where the second row is cached): the study raises it, the rows received are in results.csv,
    the points still queued or running are cancelled on the cluster, and a resumed study on the
    same cluster computes only the points not cached."""

    import tail_buffet_ros.study.run as run
    from tail_buffet_ros.study import cluster

    # airspeeds of no other test: none of these points is cached yet
    study = parse_study_spec(_spec(axes={"airspeed": {"values": [45.5, 46.5, 47.5, 48.5]}}))
    real_save, saved = run._save_point, []

    def interrupted(key, row):
        if saved:
            raise KeyboardInterrupt
        saved.append(row["airspeed"])
        real_save(key, row)

    monkeypatch.setattr(run, "_save_point", interrupted)

    def points_on_the_scheduler(dask_scheduler) -> list[str]:
        return [str(k) for k in dask_scheduler.tasks if str(k).startswith("study-point-")]

    with cluster.study_client("local", 1) as client:
        with pytest.raises(KeyboardInterrupt) as interrupt:
            run.run_study(study, study_config, tmp_path, client=client)
        # cancelled, not merely dropped: the traceback (held here) still holds the futures
        assert interrupt.traceback and not client.run_on_scheduler(points_on_the_scheduler)
        written = [r["airspeed"] for r in _csv_rows(tmp_path / "results.csv")]
        assert saved[0] in written and len(written) == 2  # the cached row and the one received
        monkeypatch.setattr(run, "_save_point", real_save)
        resumed = run.run_study(study, study_config, tmp_path, client=client)
    assert (resumed.n_cached, resumed.n_computed) == (1, 3)
    assert all(r["error"] == "" for r in resumed.rows) and len(resumed.rows) == 4


def test_a_worker_lost_mid_study_costs_its_point_a_rerun_not_the_study(
    study_config, tmp_path, monkeypatch
):
    """One of two workers killed (SIGKILL) while both compute points: Dask runs the lost point
    again (its nanny starts a new worker), and every row comes out, without error, equal to a
    serial evaluation."""
    import os
    import signal

    import tail_buffet_ros.study.run as run
    from tail_buffet_ros.study import cluster
    from tail_buffet_ros.study.point import evaluate_point

    study = parse_study_spec(_spec(axes={"airspeed": {"values": [44.0, 46.0, 48.0, 50.0]}}))
    real_save, killed = run._save_point, []
    with cluster.study_client("local", 2) as client:
        pids = list(client.run(os.getpid).values())

        def kill_one_worker(key, row):
            if not killed:  # the first row: both workers busy with the next points
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
            real_save(key, row)

        monkeypatch.setattr(run, "_save_point", kill_one_worker)
        result = run.run_study(study, study_config, tmp_path, client=client, resume=False)
        assert pids[0] not in client.run(os.getpid).values()  # it was replaced
    assert killed and len(result.rows) == 4
    assert all(r["error"] == "" for r in result.rows), [r["error"] for r in result.rows]
    inputs = run.prepare_inputs(study, study_config)
    for row in result.rows:
        point = {"airspeed": row["airspeed"]}
        fresh = evaluate_point(inputs.base, inputs.fe, point, inputs.fixed)
        assert row["reduction_pct"] == pytest.approx(fresh["reduction_pct"], rel=1e-12)


def test_where_stability_bounds_the_control_the_tuned_design_keeps_the_requirements(
    study_config,
):
    """The coarse tail's suboptimal design goes unstable before its 3-sigma voltage reaches the
    limit: a boundary search alone would end on the stability edge, where a design's figures
    jumped between 12 and 36 % reduction with the model's last digits (and, on another x86-64
    machine, its gain margin between 1.9 and 5.6). The tuned design keeps control.requirements
    (6 dB, 45 deg, radius 0.999 over the uncertainty set), within the voltage limit, and it
    does not hinge on rounding: the airspeed perturbed by 1e-9 relative gives the same
    verdicts and the same design to 1e-6."""
    from tail_buffet_ros.control_design.tail_design import (
        control_problem,
        design_margins,
        loop_margins,
        requirement_check,
        tuned_controller,
    )

    def tuned_on(cfg):
        problem = control_problem(cfg)
        tuned = tuned_controller(cfg, problem)
        return problem, tuned, requirement_check(cfg, problem).report(tuned.controller)

    problem, tuned, report = tuned_on(study_config)
    c = study_config.control
    assert report["met"], report["failed"]
    assert tuned.bound in ("stability", "requirements")
    assert tuned.feasible and tuned.stats.max_3sigma_V < 0.95 * c.voltage_limit
    assert design_margins(study_config).gain_margin(problem.plant, tuned.controller) >= 2.0
    assert 0 < tuned.reduction and loop_margins(study_config, problem, tuned)["closed_loop_stable"]

    a = study_config.aero
    nudged = dataclasses.replace(
        study_config, aero=dataclasses.replace(a, airspeed=a.airspeed * (1 + 1e-9))
    )
    _, again, report2 = tuned_on(nudged)
    print(f"reduction {tuned.reduction:.9f} / {again.reduction:.9f}, bound {tuned.bound}")
    assert (again.bound, report2["met"], report2["failed"]) == (tuned.bound, True, [])
    assert again.reduction == pytest.approx(tuned.reduction, rel=1e-6)
    assert again.controller.rho == pytest.approx(tuned.controller.rho, rel=1e-6)


def _sampled_loop(config, problem, tuned):
    from tail_buffet_ros.control_design.sampled_loop import (
        discrete_loop,
        discretize_controller,
        discretize_plant,
    )

    dt = 1 / config.simulation.rate_hz
    dplant = discretize_plant(problem.plant, tuned.controller, dt)
    return discrete_loop(
        dplant, discretize_controller(tuned.controller, dt), config.simulation.delay_samples
    )


def test_a_new_model_or_design_version_recomputes_the_points(study_config, monkeypatch):
    """A point's cache key holds the lineage of the models and designs it is built from: after
    a new buffet fit the envelope study reloaded its rows of the old one."""
    from tail_buffet_ros.io import cache
    from tail_buffet_ros.study.run import StudyInputs, point_key

    study = parse_study_spec(_spec(axes={"airspeed": {"values": [45.0]}}))
    inputs = StudyInputs(study_config, None, None)
    key = point_key(inputs, study, {"airspeed": 45.0})
    assert point_key(inputs, study, {"airspeed": 45.0}) == key
    for kind in ("buffet", "design", "structure", "pk"):
        with monkeypatch.context() as m:
            k = cache.KINDS[kind]
            m.setitem(cache.KINDS, kind, cache.Kind(k.version + "-new", k.upstream))
            assert point_key(inputs, study, {"airspeed": 45.0}) != key, kind


def test_clearance_on_two_workers_is_the_serial_one_and_a_studys_point(study_config):
    """``clearance`` on a local two-worker cluster gives the rows of the serial loop; its corners
    come first, its draws are the same for the same seed; and a point's figures are those a
    design study computes at the same stiffness and damping scale by its own route (a scaled FE
    model, the model rebuilt)."""
    from tail_buffet_ros.control_design.tail_design import control_problem, tuned_controller
    from tail_buffet_ros.control_design.uncertainty import ModelError
    from tail_buffet_ros.structure.modal import Structure
    from tail_buffet_ros.study import clearance, cluster
    from tail_buffet_ros.study.point import evaluate_point

    problem = control_problem(study_config)
    tuned = tuned_controller(study_config, problem)
    points = clearance.clearance_points(study_config, 6, seed=3)
    assert len(points) == 22 and all(p.patch is None for p in points[:16])
    assert all(p.patch is not None for p in points[16:])
    assert clearance.clearance_points(study_config, 6, seed=3) == points
    serial = clearance.run_clearance(study_config, tuned.controller, points)
    with cluster.study_client("local", 2) as client:
        parallel = clearance.run_clearance(
            study_config, tuned.controller, points, clearance.cluster_mapper(client)
        )
    assert parallel.rows == serial.rows
    summary = clearance.summarize(study_config, tuned.controller.name, serial)
    assert summary["n_points"] == 22 and summary["n_corners"] == 16
    assert summary["verdict"].startswith("suboptimal CLEARED" if summary["cleared"] else "sub")

    k, c = 0.95, 1.2
    row = clearance.evaluate_point(
        study_config, tuned.controller, ModelError(stiffness=k, damping=c)
    )
    fe = Structure.from_config(study_config).fe
    study_row = evaluate_point(
        study_config, fe, {"stiffness_scale": k, "damping_scale": c}, tuned, spillover=False
    )
    assert study_row["error"] == "", study_row["error"]
    # The two routes' modal matrices differ in their last digits (Rayleigh coefficients refitted
    # from the scaled ratios), which the Lyapunov solution of a lightly damped loop amplifies to
    # about 1e-7.
    assert row["reduction_pct"] == pytest.approx(study_row["reduction_pct"], rel=1e-6)
    assert row["gain_margin_db"] == pytest.approx(study_row["gain_margin_db"], rel=1e-6)
    assert row["disk_margin_db"] == pytest.approx(study_row["disk_margin_db"], rel=1e-6)
