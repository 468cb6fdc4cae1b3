"""The controller as a managed (lifecycle) node and its run-time controller switch, driven from
another process through the standard lifecycle and parameter services (``lifecycle_probe.py``),
on private loopback domains."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from control_helpers import lockstep_loop
from ros_helpers import ros_env, run_script, start_node, stop

from tail_buffet_ros.analysis.recording import read_recording
from tail_buffet_ros.config.tail import load_config
from tail_buffet_ros.simulation.integrate import SwitchingController, white_noise
from tail_buffet_ros.simulation.sampled_tail import (
    sampled_controller,
    sampled_plant,
    voltage_limiter,
)

pytestmark = pytest.mark.slow
PROBE = Path(__file__).with_name("lifecycle_probe.py")
RAMP = 50  # the controller node's switch_ramp_periods default


@pytest.fixture(scope="module")
def designs():
    """The default tail's sampled plant and the designs a test switches between, cached for
    the node processes (a switch takes only cached designs)."""
    cfg = load_config(None)
    problem, dplant = sampled_plant(cfg)
    ctrl = {n: sampled_controller(cfg, n, problem=problem)[1] for n in ("dlqg", "lqg", "off")}
    return cfg, dplant, ctrl


def test_every_lifecycle_transition_through_the_services(tmp_path, designs):
    """unconfigured (an early activate refused, as the standard's result: success false) ->
    configure: inactive, no command -> activate: commands -> deactivate: the last command is
    zero, then none -> cleanup -> shutdown: the process ends by itself with code 0; every
    transition on ~/transition_event; a parameter change the node cannot take is refused with
    its reason."""
    env = ros_env()
    logs = {n: tmp_path / f"{n}.log" for n in ("plant", "controller")}
    controller = start_node(
        "controller_node", {"autostart": False, "enabled": True}, env, logs["controller"]
    )
    plant = start_node("plant_node", {"mode": "realtime", "duration_s": 60.0}, env, logs["plant"])
    try:
        out = run_script(PROBE, env, "sequence", "/tail", timeout=120)
        assert controller.wait(20) == 0, logs["controller"].read_text()[-2000:]
    finally:
        stop(plant)
        stop(controller)
    assert out["states"] == [
        "unconfigured",
        "unconfigured",  # the early activate changed nothing
        "inactive",
        "active",
        "inactive",
        "unconfigured",
    ]
    assert out["activate_unconfigured"] is False
    assert all(out[k] for k in ("configure", "activate", "deactivate", "cleanup", "shutdown"))
    windows = out["windows"]
    assert windows["inactive"] == 0 and windows["deactivated"] == 0
    assert windows["active"] > 50  # answering the realtime plant's samples
    assert out["last_command_after_deactivate"] == [0.0] * 9
    assert out["events"] == [
        ["unconfigured", "configuring"],
        ["configuring", "inactive"],
        ["inactive", "activating"],
        ["activating", "active"],
        ["active", "deactivating"],
        ["deactivating", "inactive"],
        ["inactive", "cleaningup"],
        ["cleaningup", "unconfigured"],
        ["unconfigured", "shuttingdown"],
        ["shuttingdown", "finalized"],
    ]
    unknown, fixed = out["unknown_controller"], out["fixed_parameter"]
    assert not unknown["successful"] and "'dlqg'" in unknown["reason"]  # the allowed ones
    assert not fixed["successful"] and "watchdog_periods: read at configure" in fixed["reason"]
    assert "transition activate refused in state unconfigured" in logs["controller"].read_text()


def _switches(log_text: str) -> list[tuple[str, float]]:
    """(new controller, plant time) of every run-time switch the controller logged."""
    found = re.findall(r"controller \w+ -> (\w+) at plant time ([0-9.e+-]+) s", log_text)
    return [(name, float(t)) for name, t in found]


def test_runtime_switch_is_bumpless_and_equals_the_offline_loop(tmp_path, designs):
    """A lockstep run that starts on dlqg and is switched to lqg, then off, by setting the
    ``controller`` parameter while it runs: the recording equals the offline loop (the same
    plant and SwitchingController, switched at the samples the node reports) to 1e-9, and the
    largest sample-to-sample voltage change across each switch is within 1.5 times one
    sample's normal change (the 99th percentile of the steady loop's before it), and the switch
    to off made at once changes them more than its crossfade."""
    cfg, dplant, ctrl = designs
    env = ros_env()
    cmd = [sys.executable, "-m", "tail_buffet_ros.cli.main", "sil", "--out", str(tmp_path)]
    cmd += ["--json", "-q", "--mode", "lockstep", "--open-loop-s", "0", "--closed-loop-s", "6"]
    cmd += ["--controller", "dlqg"]
    sil = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        answers = run_script(PROBE, env, "switch", "/tail", "0.5:lqg", "3.0:off", timeout=180)
        stdout, stderr = sil.communicate(timeout=300)
    finally:
        if sil.poll() is None:
            sil.kill()
    assert sil.returncode == 0, stderr[-3000:]
    assert all(a["successful"] for a in answers["answers"]), answers
    summary = json.loads(stdout)
    assert summary["lost_commands"] == 0 and summary["n_samples"] == 6000
    switches = _switches((tmp_path / "logs" / "controller_node.log").read_text())
    assert [n for n, _ in switches] == ["lqg", "off"]
    rate = cfg.simulation.rate_hz
    k_switch = [int(round(t * rate)) for _, t in switches]
    # Each applied after its request, the second requested once the first took effect (the
    # probe waits for it: lockstep runs as fast as the nodes do, so how many samples pass
    # while the node loads the design depends on the machine's load and its threads' turns,
    # 3 to 2880 samples here), the last with room for its crossfade.
    assert 500 <= k_switch[0] and 3000 <= k_switch[1] < 6000 - RAMP - 10, k_switch
    assert k_switch[1] - k_switch[0] > RAMP + 50, k_switch  # a steady stretch of lqg between

    m = read_recording(tmp_path / "sil.mcap").monitor
    n = len(m.t)
    xi = white_noise(cfg.simulation.seed, n, dplant.L.shape[1])

    def offline(ramps: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """The loop switched at k_switch, with these crossfades (0: at once)."""
        loop = SwitchingController(ctrl["dlqg"], voltage_limiter(cfg), RAMP)
        plan = dict(zip(k_switch, zip((ctrl["lqg"], ctrl["off"]), ramps)))

        def command(k: int, y: np.ndarray) -> np.ndarray:
            if k in plan:
                loop.ramp = plan[k][1]
                loop.switch(plan[k][0])
            return loop.command(y)[0]

        return lockstep_loop(dplant, cfg.control.voltage_limit, n, command, lambda k: xi[k])

    z, V = offline((RAMP, RAMP))
    assert np.max(np.abs(m.z - z)) <= 1e-9 * np.max(np.abs(z))
    assert np.max(np.abs(m.V - V)) <= 1e-9 * np.max(np.abs(V))
    assert not np.any(V[k_switch[1] + RAMP + 2 :])  # off: zero after its crossfade

    def steps(v: np.ndarray, k0: int, k1: int) -> np.ndarray:
        """The largest patch's voltage change from each sample to the next over [k0, k1)."""
        return np.abs(np.diff(v[k0:k1], axis=0)).max(axis=1)

    # One sample's normal change: the 99th percentile of the steps of the loop running before
    # each switch, since the one before it ended its crossfade (the held designs differ in
    # their voltage levels: dlqg 294 V, lqg more, at 3 sigma). A crossfade's largest step is
    # the maximum of RAMP + 3 of them, which exceeds that percentile in 1 - 0.99^53 = 41 % of
    # crossfades that change nothing: bumpless is within 1.5 times it (as the watchdog's
    # ramp-in is held to; measured 1.2-1.3 times).
    starts = [max(200, k_switch[0] - 400), k_switch[0] + RAMP + 3]
    normal = {k: np.percentile(steps(m.V, k0, k + 1), 99) for k0, k in zip(starts, k_switch)}
    across = {k: steps(m.V, k, k + RAMP + 3).max() for k in k_switch}  # applied a sample later
    assert all(across[k] <= 1.5 * normal[k] for k in k_switch), (across, normal)
    # What the crossfade avoids: the switch to off made at once (the loop the same up to it)
    # drops the voltages to zero in one sample. How far depends on the voltages at that sample,
    # so the offline loop (equal to the recording, above) is switched to off at 12 samples of
    # the steady lqg stretch, at once and with the crossfade: the median step at once is the
    # larger (measured 1.45 and 2.3 times, in two runs).
    k0, k1 = k_switch[0] + RAMP + 3, k_switch[1]
    at_once, faded = [], []
    for k in np.linspace(k0, k1 - 1, 12).astype(int):
        for ramp, out in ((0, at_once), (RAMP, faded)):
            plan_k = [k_switch[0], int(k)]
            loop = SwitchingController(ctrl["dlqg"], voltage_limiter(cfg), RAMP)
            plan = dict(zip(plan_k, zip((ctrl["lqg"], ctrl["off"]), (RAMP, ramp))))

            def command(j: int, y: np.ndarray, loop=loop, plan=plan) -> np.ndarray:
                if j in plan:
                    loop.ramp = plan[j][1]
                    loop.switch(plan[j][0])
                return loop.command(y)[0]

            _, Vk = lockstep_loop(
                dplant, cfg.control.voltage_limit, int(k) + RAMP + 4, command, lambda j: xi[j]
            )
            out.append(steps(Vk, int(k), int(k) + RAMP + 3).max())
    print(
        f"largest step: steady {normal} V, crossfades {across}, off at once (median of 12) "
        f"{np.median(at_once):.0f} V against {np.median(faded):.0f} V faded"
    )
    assert np.median(at_once) > np.median(faded)
