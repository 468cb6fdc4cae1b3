"""The controller registry (``controllers.py``): every entry designs what it says, and every
list derives from it."""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.controllers import (
    CONTROLLERS,
    OUTPUT_CONTROLLER_NAMES,
    controller_kind,
)
from tail_buffet_ros.control_design.synthesis import design
from tail_buffet_ros.control_design.controller import Sampling
from tail_buffet_ros.exceptions import ConfigError
from tail_buffet_ros.config.tail import parse_config
import dataclasses

from tail_buffet_ros.nodes.parameters import ControllerParameters

from conftest import raw_with

RHO = 3e-11


@pytest.fixture(scope="module")
def plant(coarse_problem):
    return coarse_problem.plant


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_each_entry_designs_a_controller_of_its_kind(plant, name):
    """An entry naming the wrong design function, or a full-state flag that disagrees with what
    the design feeds back, fails here: the design carries the entry's name, measures the full
    state exactly when the entry says so, and (weighted ones) changes with the weight."""
    kind = controller_kind(name)
    sampling = Sampling(dt=1e-3, delay_samples=1)
    a = design(plant, name, RHO, sampling=sampling)
    assert a.name == name and a.full_state == kind.full_state
    assert a.Dc.shape[1] == (plant.n_states if kind.full_state else plant.C_y.shape[0])
    b = design(plant, name, 10 * RHO, sampling=sampling)
    gains_differ = not np.allclose(
        np.abs(a.Dc).sum() + np.abs(a.Cc).sum(), np.abs(b.Dc).sum() + np.abs(b.Cc).sum()
    )
    assert gains_differ == kind.weighted


def test_sampled_only_designs_ask_for_their_loop(plant):
    for name, kind in CONTROLLERS.items():
        if kind.sampled_only:
            with pytest.raises(ValueError, match="sampled loop"):
                design(plant, name, RHO)


def test_warm_start_reaches_the_design(plant, monkeypatch):
    """A warm start given to ``design`` is where the iteration starts (a dispatch that drops
    ``start`` fails: the sweep would restart every weight from scratch, 2 % apart in K here)."""
    from tail_buffet_ros.control_design import synthesis

    started_from = []
    original = synthesis.sof_gain

    def recording(plant, rho, K0, **kw):
        started_from.append(K0)
        return original(plant, rho, K0, **kw)

    monkeypatch.setattr(synthesis, "sof_gain", recording)
    for name, kind in CONTROLLERS.items():
        if kind.warm_start:
            start = design(plant, name, RHO).K
            design(plant, name, RHO, start=start)
            assert started_from[-1] is start


def test_config_node_and_cli_choices_come_from_the_registry(default_raw, tmp_path):
    """The config refuses a name outside the registry and names the allowed ones; the controller
    node offers the output-feedback ones only (a full-state design cannot run from the sensor
    topic)."""
    raw = raw_with(default_raw, control={**default_raw["control"], "controller": "pid"})
    with pytest.raises(ConfigError) as err:
        parse_config(raw)
    assert "control.controller" in str(err.value)
    for name in CONTROLLERS:
        assert name in str(err.value)
    field = {f.name: f for f in dataclasses.fields(ControllerParameters)}["controller"]
    choices = field.metadata["choices"]
    assert "lqr" in CONTROLLERS and "lqr" not in choices  # the full-state bound is excluded


def test_the_node_offers_exactly_the_designs_that_run_from_the_sensors(plant):
    """By what each design feeds back, not by the registry's flags: the controller node's
    choices are the designs whose input is the sensor vector."""
    field = {f.name: f for f in dataclasses.fields(ControllerParameters)}["controller"]
    sampling = Sampling(dt=1e-3, delay_samples=1)
    from_sensors = {
        name
        for name in CONTROLLERS
        if design(plant, name, RHO, sampling=sampling).Dc.shape[1] == plant.C_y.shape[0]
    }
    assert set(field.metadata["choices"]) == {"config", *from_sensors}
    assert set(OUTPUT_CONTROLLER_NAMES) == from_sensors
