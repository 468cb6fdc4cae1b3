"""Hostile input on the loop, on private loopback domains: forged stamps, a rogue commander, a
foreign caller of the control switch, a flood of forged commands. Each test runs a realtime
plant and the controller as node processes and an attacker process (``ros_attack.py``); the
default tail's models are built once per module (``models`` of test_nodes)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import probe, ros_env, run_script, start_node, stop
from test_nodes import models  # noqa: F401  (the module's model fixture)

from tail_buffet_ros.nodes.message_auth import write_key
from tail_buffet_ros.nodes.ros_env import fifo_permitted

pytestmark = pytest.mark.slow

ATTACK = Path(__file__).with_name("ros_attack.py")
LIMIT_V = 600.0


def _attack(env: dict, *args: str) -> dict:
    return run_script(ATTACK, env, *args, timeout=90.0)


FIFO = fifo_permitted()


def _loop(
    tmp_path: Path, loop_rate, signed: bool, with_controller: bool = True, **controller
) -> tuple[dict, list]:
    """A realtime plant and an enabled controller on a fresh domain (signed with a new key),
    under SCHED_FIFO 50 where permitted, as ``tail-buffet sil`` runs them, at ``loop_rate``."""
    env = ros_env()
    keys = {"sched_priority": 50 * FIFO, "tail_config": loop_rate.tail_config}
    if signed:
        keys["auth_key_file"] = str(write_key(tmp_path / "loop.key"))
    procs = []
    if with_controller:
        procs.append(
            start_node(
                "controller_node", {"enabled": True, **keys, **controller}, env, tmp_path / "c.log"
            )
        )
    plant = start_node(
        "plant_node",
        {"mode": "realtime", "wait_for_controller": with_controller, **keys},
        env,
        tmp_path / "p.log",
    )
    return env, [plant, *procs]


def _values(report: dict, node: str) -> dict:
    return report["diagnostics"][node]["values"]


def test_forged_stamps_neither_reset_the_controller_nor_lock_it_out(tmp_path, loop_rate):
    """The measured faults: five old stamps in a row (then a restart was assumed and the state
    reset, and every later sample was refused), one stamp 40 periods ahead (a reset too)."""
    env, procs = _loop(tmp_path, loop_rate, signed=False)
    try:
        dt = 1.0 / loop_rate.rate_hz
        forged = [-1.0 + i * dt for i in range(5)] + [40 * dt]
        report = _attack(env, "forge-stamps", *map(str, forged))
        c = _values(report, "controller_node")
        assert int(c["resyncs"]) == 0
        assert int(c["discontinuous_samples"]) == len(forged), json.dumps(c)
        again = _attack(env, "forge-stamps")  # no forgery: is the loop still answered?
        c2, p2 = _values(again, "controller_node"), _values(again, "plant_node")
        assert int(c2["samples"]) > int(c["samples"]) + loop_rate.samples(1.0)  # control goes on
        # A locked-out controller refuses every later sample as discontinuous. Whether its
        # answers come in time is the machine's load (up to a third of the ticks under CI's
        # load), not this fault's, so the check is on what it took in.
        assert int(c2["discontinuous_samples"]) == len(forged), json.dumps(c2)
        assert int(c2["recent samples"]) > 0.9 * int(p2["recent samples"]), json.dumps(c2)
    finally:
        for p in procs:
            stop(p)


@pytest.mark.parametrize("signed", [True, False], ids=["signed", "unsigned"])
def test_a_rogue_commander_cannot_drive_the_actuators_of_a_signed_loop(
    tmp_path, signed, loop_rate
):
    """Forged 555 V commands answering every sample for 3 s (a third of them at least):
    refused and counted by a signed loop; applied by an unsigned plant (the attack works and is
    seen; with no controller there, so that no genuine answer comes first)."""
    env, procs = _loop(tmp_path, loop_rate, signed=signed, with_controller=signed)
    try:
        report = _attack(env, "rogue-commands", "3", "555")
        p = _values(report, "plant_node")
        assert report["sent"] > loop_rate.samples(1.0)
        if signed:
            assert int(p["unauthenticated_commands"]) >= 0.9 * report["sent"]
            assert report["forged_applied"] == 0
            assert p["signed"] == "True"
        else:
            assert report["forged_applied"] > loop_rate.samples(1.0)
            assert int(p["unauthenticated_commands"]) == 0
        assert report["max_applied_V"] <= LIMIT_V
    finally:
        for proc in procs:
            stop(proc)


@contextlib.contextmanager
def _bystander(env: dict, tmp_path: Path, seconds: float = 60.0):
    """A node named /bystander holding a client of the control switch, never calling it."""
    log = tmp_path / "bystander.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [sys.executable, str(ATTACK), "idle-client", str(seconds), "--name", "bystander"],
            env=env, stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 30.0
        while "holding a client" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        yield proc
    finally:
        stop(proc)


def test_the_control_switch_refuses_a_foreign_caller_and_no_bystander_blocks_it(
    tmp_path, loop_rate
):
    """The caller is the node whose client sent the request (its endpoint in the graph), not
    any node holding a client: the measured fault was a node that merely held one (never
    calling) making the controller refuse the authorised caller's every request."""
    env, procs = _loop(tmp_path, loop_rate, signed=True, control_callers="[/sil_supervisor]")
    try:
        with _bystander(env, tmp_path):
            refused = _attack(env, "switch", "false", "--name", "intruder")
            assert not refused["success"] and "/intruder may not" in refused["message"]
            c = _values(refused, "controller_node")
            assert c["enabled"] == "True" and int(c["refused_requests"]) == 1
            allowed = _attack(env, "switch", "false", "--name", "sil_supervisor")
            assert allowed["success"], allowed["message"]
            c = _values(allowed, "controller_node")
            assert c["enabled"] == "False" and int(c["refused_requests"]) == 1
    finally:
        for p in procs:
            stop(p)


def test_sil_switches_control_on_beside_a_bystander_client(tmp_path, loop_rate):
    """``tail-buffet sil`` (realtime: control on through the switch) with an idle client of the
    switch on its domain: it ran to the end, control on."""
    env = ros_env()
    cmd = [sys.executable, "-m", "tail_buffet_ros.cli.main", "sil", "--json", "-q"]
    cmd += ["--out", str(tmp_path / "sil"), "--mode", "realtime", *loop_rate.sil_args()]
    cmd += ["--open-loop-s", "1", "--closed-loop-s", "1"]
    with _bystander(env, tmp_path):
        run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    summary = json.loads(run.stdout)
    assert summary["diagnostics"]["controller_node"]["enabled"] in (True, "True"), summary


@pytest.mark.skipif(not FIFO, reason="SCHED_FIFO is not permitted here")
def test_a_flood_of_forged_commands_leaves_the_loop_at_its_rate(tmp_path, loop_rate):
    """3 s of forged commands as fast as one Python process publishes them (at least five per
    sample): the plant keeps >= 99 % of its rate, applies none of them and counts them. The
    loop runs under SCHED_FIFO (on two cores at normal priority the flooder took a core and the
    plant fell to 82 %)."""
    env, procs = _loop(tmp_path, loop_rate, signed=True)
    try:
        report = _attack(env, "flood", "3")
        pace = report["plant_seconds"] / report["plant_wall_s"]  # plant time over wall time
        p = _values(report, "plant_node")
        flood = report["sent"] / report["seconds"]
        print(f"flood: {flood:.0f} msg/s, plant at {pace:.2%} over {report['plant_wall_s']:.2f} s")
        assert flood > 5 * loop_rate.rate_hz and report["plant_wall_s"] > 2.0
        assert pace >= 0.99
        assert int(p["unauthenticated_commands"]) > 0
        assert report["forged_applied"] == 0 and report["max_applied_V"] <= LIMIT_V
        assert p["scheduling"] == "SCHED_FIFO 50"
    finally:
        for proc in procs:
            stop(proc)


def test_a_dead_controller_raises_the_plant_to_error_and_a_healthy_loop_is_ok(tmp_path, loop_rate):
    """The measured faults: a healthy realtime run reported WARN (cumulative counters), and a
    dead controller never raised the plant above WARN."""
    env, (plant, ctrl) = _loop(tmp_path, loop_rate, signed=True)
    try:
        probe(env, "/tail/sensors", "--wait-for", "plant_node", "--listen", "2")  # the start
        healthy = probe(env, "/tail/sensors", "--wait-for", "plant_node", "--listen", "3")
        # OK, or a WARN naming what happened in the last window (a late answer on this shared
        # machine), never the cumulative counts of the run.
        h = healthy["plant_node"]
        assert h["level"] == 0 or (h["level"] == 1 and "in the last 2 s" in h["message"]), h
        ctrl.kill()
        ctrl.wait()
        dead = probe(env, "/tail/sensors", "--wait-for", "plant_node", "--listen", "2.5")
        p = dead["plant_node"]
        assert p["level"] == 2 and "applying zero voltages" in p["message"]
        assert int(p["values"]["recent zeroed_samples"]) > loop_rate.samples(0.5)  # since the kill
    finally:
        for proc in (plant, ctrl):
            stop(proc)
