"""Config validation: every broken input fails with one message naming the key and the range."""

from __future__ import annotations

import copy

import pytest

from tail_buffet_ros.exceptions import ConfigError
from tail_buffet_ros.config.tail import (
    default_config_path,
    load_config,
    parse_config,
    sections_text,
)

from conftest import raw_with


def test_default_config_loads_with_paper_values():
    cfg = load_config()
    assert (cfg.material.E, cfg.material.nu, cfg.material.rho) == (40e9, 0.33, 2765.0)
    assert (cfg.mesh.n_chord, cfg.mesh.n_span) == (28, 28)
    assert len(cfg.patches) == 9 and len(cfg.sensors) == 4
    assert cfg.piezo.name == "PIC141" and cfg.piezo.thickness == 0.0005


def _error(raw) -> str:
    with pytest.raises(ConfigError) as info:
        parse_config(raw)
    return str(info.value)


def _set(raw, path: str, value):
    out = copy.deepcopy(raw)
    node = out
    keys = path.split(".")
    for key in keys[:-1]:
        node = node[int(key)] if isinstance(node, list) else node[key]
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return out


@pytest.mark.parametrize(
    "path, value, expect",
    [
        (
            "geometry.thickness",
            -0.003,
            r"tail.geometry.thickness = -0.003 is invalid; allowed: 1e-05 <= value <= 0.5 (m)",
        ),
        (
            "geometry.thickness",
            "thick",
            "tail.geometry.thickness = 'thick' is invalid; allowed: a number",
        ),
        ("material.nu", 0.5, "tail.material.nu = 0.5 is invalid; allowed: -1 < value < 0.5"),
        (
            "material.E",
            0,
            "tail.material.E = 0 is invalid; allowed: 1e+08 <= value <= 1e+12 (Pa)",
        ),
        ("mesh.n_chord", 2.5, "tail.mesh.n_chord = 2.5 is invalid; allowed: an integer"),
        ("mesh.n_span", True, "tail.mesh.n_span = True is invalid; allowed: an integer"),
        (
            "piezo.voigt_order",
            "abaqus",
            "tail.piezo.voigt_order = 'abaqus' is invalid; allowed: one of 'ansys', 'ieee'",
        ),
        (
            "geometry.sweep_le_deg",
            float("nan"),
            "tail.geometry.sweep_le_deg = nan is invalid; allowed: a finite number",
        ),
        (
            "patches.0.chord_end",
            1.2,
            "tail.patches[0].chord_end = 1.2 is invalid; allowed: 0 <= value <= 1",
        ),
        (
            "damping.ratios",
            [0.02],
            "tail.damping.ratios = [0.02] is invalid; allowed: a list of 2 values",
        ),
    ],
)
def test_bad_values_name_key_and_range(default_raw, path, value, expect):
    assert expect in _error(_set(default_raw, path, value))


def test_unknown_key_is_rejected_with_allowed_keys(default_raw):
    msg = _error(_set(default_raw, "geometry.thicknes", 0.003))
    assert "unknown key tail.geometry.thicknes" in msg and "thickness" in msg
    assert "unknown key tail.aerodynamics" in _error(raw_with(default_raw, aerodynamics={}))


def test_missing_key_is_named(default_raw):
    raw = copy.deepcopy(default_raw)
    del raw["geometry"]["span"]
    assert "missing key tail.geometry.span" in _error(raw)


def test_patch_outside_planform(default_raw):
    msg = _error(_set(default_raw, "patches.8.y_end", 0.6))
    assert "patches[8] (P9).y_end = 0.6 lies outside the planform" in msg and "span = 0.5" in msg


def test_overlapping_and_touching_patches(default_raw):
    overlap = _set(default_raw, "patches.1.chord_start", 0.30)
    assert "patches[0] (P1) and patches[1] (P2) overlap or touch" in _error(overlap)
    touch = _set(default_raw, "patches.1.chord_start", 0.31)
    assert "overlap or touch" in _error(touch)


def test_patches_on_opposite_faces_may_share_the_planform(default_raw):
    raw = copy.deepcopy(default_raw)
    raw["patches"][0]["face"] = "top"
    mirror = dict(raw["patches"][0], name="P1b", face="bottom")
    raw["patches"].append(mirror)
    assert parse_config(raw).patches[-1].faces == ("bottom",)
    mirror["face"] = "both"  # a two-face patch takes the top face too
    assert "patches[0] (P1) and patches[9] (P1b) overlap" in _error(raw)
    mirror["face"] = "side"
    assert "patches[9].face = 'side' is invalid; allowed: one of 'top', 'bottom'" in _error(raw)


def test_inverted_patch_edges(default_raw):
    msg = _error(_set(default_raw, "patches.0.y_end", 0.0))
    assert "patch P1: y_start (0.0) must be < y_end (0.0)" in msg


def test_point_outside_planform(default_raw):
    msg = _error(_set(default_raw, "sensors.0", {"name": "s1", "x": 0.0, "y": 0.4}))
    assert "sensors[0] (s1) at x = 0.0, y = 0.4 lies outside the planform" in msg


def test_duplicate_names(default_raw):
    assert "name 'A' is used twice" in _error(_set(default_raw, "sensors.0.name", "A"))


def test_piezo_needs_exactly_one_form(default_raw):
    raw = copy.deepcopy(default_raw)
    raw["piezo"]["strain_form"] = {
        "s_E": [[0.0] * 6] * 6,
        "d": [[0.0] * 3] * 6,
        "eps_T": [[0.0] * 3] * 3,
    }
    assert "exactly one of piezo.stress_form" in _error(raw)
    raw = _set(default_raw, "piezo.stress_form.e", [[0.0, 0.0, 1.0]] * 5)
    assert "piezo.e must be a 6x3 matrix" in _error(raw)


def test_modal_counts_consistent(default_raw):
    msg = _error(raw_with(default_raw, modal={"n_modes": 20, "n_modes_computed": 16}))
    assert "modal.n_modes (20) must be <= modal.n_modes_computed (16)" in msg


def test_yaml_exponent_without_dot_is_a_float(tmp_path):
    text = tmp_path / "tail.yaml"
    text.write_text(default_config_path().read_text().replace("E: 40.0e9", "E: 40e9"))
    assert "E: 40e9" in text.read_text()
    assert load_config(text).material.E == 40e9


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError, match="tail = None is invalid; allowed: a mapping"):
        load_config(empty)


def test_sections_text_tracks_only_named_sections(default_raw):
    base = parse_config(default_raw)
    damped = parse_config(_set(default_raw, "damping.ratios", [0.03, 0.03]))
    thicker = parse_config(_set(default_raw, "geometry.thickness", 0.004))
    sections = ("geometry", "material", "mesh", "piezo", "patches")
    assert sections_text(base, sections) == sections_text(damped, sections)
    assert sections_text(base, sections) != sections_text(thicker, sections)
    assert sections_text(base) != sections_text(damped)  # all of them by default


@pytest.mark.parametrize(
    "path, value, expect",
    [
        (
            "uncertainty.stiffness_scale",
            [1.05, 1.2],
            "config: tail.uncertainty: uncertainty.stiffness_scale = [1.05, 1.2] must satisfy "
            "low <= 1 <= high",
        ),
        (
            "uncertainty.actuator_scale",
            [0.0, 1.4],
            "tail.uncertainty.actuator_scale[0] = 0.0 is invalid; allowed: 0 < value",
        ),
        (
            "uncertainty.damping_scale",
            [0.7, 60.0],
            "tail.uncertainty.damping_scale = [0.7, 60.0] is invalid; allowed: a high end "
            "under 50",
        ),
        (
            "control.requirements.max_spectral_radius",
            1.5,
            "tail.control.requirements.max_spectral_radius = 1.5 is invalid; allowed: "
            "0 < value <= 1",
        ),
        (
            "control.robust.parameters",
            ["mass_scale"],
            "tail.control.robust.parameters[0] = 'mass_scale' is invalid; allowed: one of "
            "'stiffness_scale', 'damping_scale', 'patch_scale'",
        ),
    ],
)
def test_bad_uncertainty_and_requirements_name_key_and_range(default_raw, path, value, expect):
    assert expect in _error(_set(default_raw, path, value))


def test_the_default_uncertainty_set_and_requirements(default_raw):
    """The issue's set (stiffness 0.9-1.1, damping 0.7-1.3, actuators 0.7-1.4, airspeed 45-55
    m/s, twice the modes) and the flight-system margins (6 dB, 45 deg, radius 0.999)."""
    cfg = parse_config(default_raw)
    u, r = cfg.uncertainty, cfg.control.requirements
    assert (u.stiffness_scale, u.damping_scale, u.actuator_scale) == (
        (0.9, 1.1),
        (0.7, 1.3),
        (0.7, 1.4),
    )
    speeds = tuple(round(s * cfg.aero.airspeed, 9) for s in u.airspeed_scale)
    assert speeds == (45.0, 55.0) and u.spillover_factor == 2
    assert (r.gain_margin_db, r.disk_margin_db, r.loop_phase_margin_deg) == (6.0, 6.0, 45.0)
    assert r.max_spectral_radius == 0.999 and r.enforce
    assert cfg.control.controller == "rdlqg"


def test_implausible_tails_are_refused_with_the_field_and_the_range(default_raw, tmp_path):
    """A tip ten times the root chord (its first mode was 0.25 Hz), reversed damping
    frequencies, a piezoceramic that couples nothing (1e-300 C/m^2), a key given twice (PyYAML
    keeps the last one silently) and a missing section (which named 'any finite value')."""
    g = dict(default_raw["geometry"], tip_chord=10 * default_raw["geometry"]["root_chord"])
    assert "tail.geometry.tip_chord = 5.0 is invalid; allowed: 0.05 to 1.5 x the root" in _error(
        raw_with(default_raw, geometry=g)
    )
    d = dict(default_raw["damping"], frequencies_hz=[100.0, 10.0])
    assert "must be two increasing frequencies" in _error(raw_with(default_raw, damping=d))
    piezo = copy.deepcopy(default_raw["piezo"])
    piezo["stress_form"]["e"] = [[v * 1e-300 for v in row] for row in piezo["stress_form"]["e"]]
    assert (
        "tail.piezo.stress_form.e is invalid; allowed: a largest entry of magnitude >= 0.01"
        in (_error(raw_with(default_raw, piezo=piezo)))
    )
    missing = {k: v for k, v in default_raw.items() if k != "geometry"}
    assert "missing key tail.geometry; allowed: a mapping with keys root_chord, tip_chord" in (
        _error(missing)
    )
    twice = tmp_path / "twice.yaml"
    twice.write_text(
        default_config_path().read_text().replace("  span: 0.50\n", "  span: 0.50\n  span: 0.9\n")
    )
    with pytest.raises(ConfigError, match=r"the key 'span' is given twice \(first on line \d+\)"):
        load_config(twice)
