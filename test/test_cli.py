"""The ``tail-buffet`` command: JSON on stdout only, artifacts, cache reuse, clear errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from tail_buffet_ros.aero.rfa import entry_weights, weighted_error
from tail_buffet_ros.cli.main import main
from tail_buffet_ros.structure import fe_model

from conftest import coarse_aero_yaml, coarse_control_yaml, raw_with


@pytest.fixture()
def coarse_config(tmp_path, default_raw):
    path = tmp_path / "coarse.yaml"
    path.write_text(yaml.safe_dump(raw_with(default_raw, mesh={"n_chord": 10, "n_span": 10})))
    return path


def test_model_json_and_artifacts(coarse_config, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["model", "--config", str(coarse_config), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_actuators"] == 9 and summary["n_dof"] > 0
    freqs = summary["frequencies_hz"]
    assert len(freqs) == 6
    assert all(o > s for o, s in zip(summary["frequencies_open_circuit_hz"], freqs))
    assert summary["static_tip_deflection_per_volt_m"] < 0
    for name in ("modal_model.npz", "mode_shapes.png", "static_deformation.png"):
        assert (out / name).stat().st_size > 0
    with np.load(out / "modal_model.npz") as data:
        assert data["B_piezo"].shape == (6, 9) and data["C_sensor"].shape == (4, 6)
        assert list(data["patch_names"]) == [f"P{i}" for i in range(1, 10)]


def test_second_run_reuses_the_cache(coarse_config, capsys, monkeypatch):
    assert main(["model", "--config", str(coarse_config), "--json", "-q"]) == 0
    first = json.loads(capsys.readouterr().out)

    def no_rebuild(*_, **__):
        raise AssertionError("the cached model was not reused")

    monkeypatch.setattr(fe_model, "solve_fe_model", no_rebuild)
    assert main(["model", "--config", str(coarse_config), "--json", "-q"]) == 0
    assert json.loads(capsys.readouterr().out) == first


def test_bad_config_exits_2_with_the_key(tmp_path, default_raw, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        yaml.safe_dump(raw_with(default_raw, material={"E": 40e9, "nu": 0.6, "rho": 2765.0}))
    )
    assert main(["model", "--config", str(bad), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "tail.material.nu = 0.6 is invalid; allowed: -1 < value < 0.5" in captured.err


def test_console_stdout_is_one_json_object(coarse_config):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tail_buffet_ros.cli.main",
            "model",
            "--config",
            str(coarse_config),
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert isinstance(json.loads(proc.stdout), dict)
    assert "structure:" in proc.stderr  # progress goes to stderr


def test_aero_json_and_export(tmp_path, default_raw, capsys):
    path = coarse_aero_yaml(tmp_path / "coarse_aero.yaml", default_raw)
    export = tmp_path / "exp" / "aero.npz"
    assert main(["aero", "--config", str(path), "--json", "--export", str(export)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert len(s["reduced_frequencies"]) == 12
    n_lag = s["rfa"]["n_lag"]  # 4 lags, or more until within the 2 % tolerance
    assert s["rfa"]["method"] == "minimum_state" and 4 <= n_lag <= 12
    assert 0 < s["rfa"]["rel_error"] <= 0.02 and 0 < s["roger"]["rel_error"] < 0.05
    assert s["roger"]["n_states"] == 4 * 6
    assert s["reflection_plane"] is True and s["cl_alpha_per_rad"] > 2.5
    assert s["divergence_speed_m_s"] is None and s["flutter_speed_m_s"] > 50
    assert s["warnings"] == []
    with np.load(export) as data:
        assert data["Q"].shape == (12, 6, 6) and data["R"].shape == (n_lag, n_lag)
        for key in ("k", "A0", "A1", "A2", "D", "E", "b_ref", "V", "q_dyn"):
            assert key in data.files
        # The exported coefficients are the reported fit: Eq. 21 evaluated here from the file
        # at the exported k has the reported error against the exported table (an export of
        # R with the wrong sign, or of another fit, does not).
        s_k = 1j * data["k"]
        lag = s_k[:, None] / (s_k[:, None] - np.diag(data["R"])[None, :])
        Q_fit = (
            data["A0"]
            + s_k[:, None, None] * data["A1"]
            + (s_k**2)[:, None, None] * data["A2"]
            + np.einsum("im,lm,mj->lij", data["D"], lag, data["E"])
        )
        error = weighted_error(Q_fit, data["Q"], entry_weights(data["Q"]))
        assert error == pytest.approx(s["rfa"]["rel_error"], rel=1e-9)


def test_buffet_json_and_exports(tmp_path, capsys):
    export, psd = tmp_path / "b" / "buffet.npz", tmp_path / "b" / "sff.npz"
    assert main(["buffet", "--json", "--export", str(export), "--export-psd", str(psd)]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("n_points", "retained_modes", "energy_fraction", "filter_order", "psd_rel_error"):
        assert key in s
    # energy_fraction >= its target and filters_stable hold by construction (test_buffet
    # checks both properties by other routes)
    assert s["n_points"] == 16 and s["psd_rel_error"] < 0.05
    assert 0.5 <= s["frequency_parameter"] <= 0.9
    with np.load(export) as data:
        n_w = s["retained_modes"] * s["filter_order"]
        assert data["A_w"].shape == (n_w, n_w) and data["C_w"].shape == (16, n_w)
        assert data["S_FF"].shape[1:] == (16, 16) and data["points"].shape == (16, 3)
    with np.load(psd) as data:
        assert set(data.files) >= {"omega", "S_FF", "points"}


def test_bad_buffet_file_exits_2(tmp_path, default_raw, capsys):
    raw = raw_with(default_raw)
    raw["buffet"] = dict(raw["buffet"], source="file", file="missing.npz")
    path = tmp_path / "tail.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert main(["buffet", "--config", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert "buffet file" in err and "missing.npz does not exist" in err


@pytest.fixture()
def coarse_control_config(tmp_path, default_raw):
    return coarse_control_yaml(tmp_path / "coarse_control.yaml", default_raw)


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_design_export(coarse_control_config, tmp_path, capsys, suffix):
    import scipy.io

    dynamic = {"Ac", "Bc", "Cc", "Dc", "Hc"}
    for name, keys in (("sof", {"K"}), ("lqg", dynamic), ("dlqg", dynamic | {"dt"})):
        path = tmp_path / f"{name}{suffix}"
        assert (
            main(
                [
                    "design",
                    "--config",
                    str(coarse_control_config),
                    "--controller",
                    name,
                    "--json",
                    "--export",
                    str(path),
                ]
            )
            == 0
        )
        s = json.loads(capsys.readouterr().out)
        assert s["controller"] == name and s["closed_loop_stable"] and s["meets_voltage_limit"]
        if name == "dlqg":  # designed with the loop's delay: no continuous margin
            assert s["delay_margin_s"] is None and s["continuous_reduction_pct"] is None
        else:
            assert s["delay_margin_s"] > 0 and s["continuous_reduction_pct"] > 0
        assert 0 < s["reduction_pct"] < 100
        assert len(s["least_damped_eigenvalues"]) == 8 and min(s["least_damped_ratios"]) > 0
        data = dict(np.load(path)) if suffix == ".npz" else scipy.io.loadmat(path)
        assert keys | {"A", "B_u", "B_w", "C_y", "C_A", "closed_loop_eigenvalues"} <= set(data)
        assert data["C_y"].shape[0] == 4 and data["B_u"].shape[1] == 9
        if name == "dlqg":  # a discrete-time controller at the loop's period, z-plane loop
            assert float(np.ravel(data["dt"])[0]) == pytest.approx(1e-3)
            assert np.all(np.ravel(data["closed_loop_eigenvalues"]).real < 0)


def test_simulate_json(coarse_control_config, capsys):
    assert (
        main(
            [
                "simulate",
                "--config",
                str(coarse_control_config),
                "--controller",
                "sof",
                "--duration",
                "4",
                "--seed",
                "3",
                "--json",
            ]
        )
        == 0
    )
    s = json.loads(capsys.readouterr().out)
    for key in (
        "rms_open",
        "rms_closed",
        "reduction_pct",
        "max_abs_voltage",
        "closed_loop_stable",
        "lyapunov_rms_open",
        "lyapunov_rms_closed",
        "delay_margin_s",
    ):
        assert key in s
    assert s["rms_closed"] < s["rms_open"]  # (max_abs_voltage <= 600: clipped, by construction)
    assert main(["simulate", "--config", str(coarse_control_config), "--duration", "1"]) == 2


def test_placement_two_sensors(coarse_control_config, capsys, tmp_path):
    grid = ["--chord-fractions", "0.2", "0.8", "--span-fractions", "0.7", "1.0"]
    command = ["placement", "--config", str(coarse_control_config), *grid]
    assert main([*command, "--n-sensors", "2", "--json", "--out", str(tmp_path)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert len(s["greedy"]) == 2 and len(s["candidates"]) == 4
    assert s["greedy"][1]["reduction_pct"] > 0 and (tmp_path / "placement.png").stat().st_size > 0
    assert main([*command, "--n-sensors", "5"]) == 2


def test_a_run_uses_one_blas_thread_unless_the_user_chose(monkeypatch):
    """In-process (numpy loaded) the run's BLAS has one thread and the setting comes back
    after it; a user's OMP_NUM_THREADS is left alone (the count stays as it was)."""
    import numpy  # noqa: F401  (the in-process case: OpenBLAS already loaded)
    from threadpoolctl import threadpool_info, threadpool_limits

    from tail_buffet_ros.cli.main import BLAS_THREAD_VARIABLES, one_blas_thread

    def threads() -> set[int]:
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    with threadpool_limits(2, user_api="blas"):
        for name in BLAS_THREAD_VARIABLES:
            monkeypatch.delenv(name, raising=False)
        with one_blas_thread():
            assert threads() == {1}
        assert threads() == {2}
        monkeypatch.setenv("OMP_NUM_THREADS", "2")
        with one_blas_thread():
            assert threads() == {2}
