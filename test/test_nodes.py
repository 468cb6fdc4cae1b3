"""The ROS 2 node suite on private loopback domains: lockstep equality with the offline
simulation, a realtime run at the rate the machine sustains, watchdog, malformed input, recorder
finalisation, parameter errors. Each test starts real node processes (``python -m
tail_buffet_ros.nodes.<node>``) on the default tail (its models are cached for the session after
the first build)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from control_helpers import enabled_from, lockstep_loop
from ros_helpers import probe, ros_env, start_node, stop, wait_for_log

from tail_buffet_ros.analysis.recording import read_recording
from tail_buffet_ros.config.tail import load_config
from tail_buffet_ros.simulation.windowed import WindowedLoop
from tail_buffet_ros.simulation.integrate import ControllerStepper, simulate, white_noise
from tail_buffet_ros.control_design.sampled_loop import discrete_loop
from tail_buffet_ros.simulation.sampled_tail import (
    sampled_controller,
    sampled_plant,
    voltage_limiter,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", autouse=True)
def models():
    """Models, sampled plant and controller of the default tail, built here once so that every
    node process finds them in the session's cache (else each would build them: a minute)."""
    cfg = load_config(None)
    problem, dplant = sampled_plant(cfg)
    tuned, dctrl = sampled_controller(cfg, problem=problem)
    return cfg, dplant, dctrl


def _sil(tmp_path, env, *args: str) -> dict:
    cmd = [sys.executable, "-m", "tail_buffet_ros.cli.main", "sil", "--out", str(tmp_path)]
    out = subprocess.run(
        [*cmd, "--json", "-q", *args], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


def _decoded(path: Path, topic: str, field: str) -> np.ndarray:
    """``field`` of every message of ``topic``, the first of each stamp, in stamp order."""
    rows = {}
    for m in read_ros2_messages(str(path), topics=[topic]):
        stamp = m.ros_msg.header.stamp
        rows.setdefault(stamp.sec * 10**9 + stamp.nanosec, list(getattr(m.ros_msg, field)))
    return np.array([rows[k] for k in sorted(rows)])


def test_lockstep_commands_never_exceed_the_rating(tmp_path, models):
    """The controller limits what it publishes (the plant's clamp is not the actuators'
    protection) and its state sees the limited voltage: over 12 s in which the gains asked for
    more than the rating, the recorded commands stay within it and the whole run (commands,
    z_A and applied voltages) is the offline simulation with limiting and anti-windup."""
    cfg, dplant, dctrl = models
    _sil(tmp_path, ros_env(), "--mode", "lockstep", "--open-loop-s", "0", "--closed-loop-s", "12")
    ys = _decoded(tmp_path / "sil.mcap", "/tail/sensors", "velocity")
    commands = _decoded(tmp_path / "sil.mcap", "/tail/voltage_cmd", "effort")
    limit = cfg.control.voltage_limit
    assert np.max(np.abs(commands)) <= limit  # on the topic, as an amplifier would get them
    unlimited = ControllerStepper(dctrl)
    wanted = np.array([unlimited.command(y)[0] for y in ys])
    assert np.max(np.abs(wanted)) > limit  # the gains did ask for more
    m = read_recording(tmp_path / "sil.mcap").monitor
    xi = white_noise(cfg.simulation.seed, len(m.t), dplant.L.shape[1])
    offline = simulate(dplant, dctrl, xi, limit, cfg.simulation.delay_samples)
    assert offline.saturated_samples > 10
    assert np.max(np.abs(m.z - offline.z_A)) <= 1e-9 * np.max(np.abs(offline.z_A))
    assert np.max(np.abs(m.V - offline.V)) <= 1e-9 * limit
    n = min(len(commands), len(ys))
    assert n >= len(ys) - 1
    # The command answering y_k is what the plant applies over sample k + 1 (one-sample delay).
    np.testing.assert_allclose(commands[: n - 1], offline.V[1:n], atol=1e-9 * limit)


def test_lockstep_run_equals_the_offline_simulation(tmp_path, models):
    cfg, dplant, dctrl = models
    summary = _sil(
        tmp_path, ros_env(), "--mode", "lockstep", "--open-loop-s", "0", "--closed-loop-s", "2"
    )
    m = read_recording(tmp_path / "sil.mcap").monitor
    n = int(round(2.0 * cfg.simulation.rate_hz))
    assert len(m.t) == n and summary["missing_samples"] == 0 and summary["lost_commands"] == 0
    np.testing.assert_allclose(m.t, np.arange(n) / cfg.simulation.rate_hz, atol=1e-12)
    xi = white_noise(cfg.simulation.seed, n, dplant.L.shape[1])
    limit, delay = cfg.control.voltage_limit, cfg.simulation.delay_samples
    reference = simulate(dplant, dctrl, xi, limit, delay)  # the steppers, sample by sample
    windowed = WindowedLoop(discrete_loop(dplant, dctrl, delay)).run(xi, limit)  # `simulate`
    for offline in (reference, windowed):
        scale_z, scale_V = np.max(np.abs(offline.z_A)), np.max(np.abs(offline.V))
        assert np.max(np.abs(m.z - offline.z_A)) <= 1e-9 * scale_z
        assert np.max(np.abs(m.V - offline.V)) <= 1e-9 * scale_V
    assert scale_V > 100.0  # the controller really acted (hundreds of volts)
    plant = summary["diagnostics"]["plant_node"]
    assert plant["lockstep_timeouts"] == 0 and plant["rejected_commands"] == 0


def test_lockstep_switch_at_a_sample_equals_the_offline_loop(tmp_path, models):
    """Open loop, then control on from rest at plant time 0.5 s (``enable_at_s``): the same
    recursion run here with the steppers, switching at that sample."""
    cfg, dplant, dctrl = models
    s = _sil(
        tmp_path, ros_env(), "--mode", "lockstep", "--open-loop-s", "0.5", "--closed-loop-s", "1.0"
    )
    m = read_recording(tmp_path / "sil.mcap").monitor
    rate = cfg.simulation.rate_hz
    n, k_on = int(round(1.5 * rate)), int(round(0.5 * rate))
    assert len(m.t) == n and s["lost_commands"] == 0
    xi = white_noise(cfg.simulation.seed, n, dplant.L.shape[1])
    ctrl = ControllerStepper(dctrl, voltage_limiter(cfg))
    on = enabled_from(ctrl, k_on)
    z, V = lockstep_loop(dplant, cfg.control.voltage_limit, n, on, lambda k: xi[k])
    assert np.max(np.abs(m.z - z)) <= 1e-9 * np.max(np.abs(z))
    assert np.max(np.abs(m.V - V)) <= 1e-9 * np.max(np.abs(V))
    assert not np.any(m.V[: k_on + 1]) and np.all(np.any(m.V[k_on + 2 :] != 0, axis=1))


def test_realtime_run_switches_control_on(tmp_path, loop_rate):
    """At the rate this machine sustains (``loop_rate``: 1 kHz where it does)."""
    n = loop_rate.samples(4.0)
    args = ("--mode", "realtime", "--open-loop-s", "1.5", "--closed-loop-s", "2.5")
    s = _sil(tmp_path, ros_env(), *args, *loop_rate.sil_args())
    assert s["messages"]["/tail/sensors"] == n and s["missing_samples"] == 0
    # A sample without an answer is one the controller skipped for a newer one it answered, or
    # found too late to answer, or one after its last report (up to 1 s before the plant's).
    c = {k: int(float(v)) for k, v in s["diagnostics"]["controller_node"].items() if "sampl" in k}
    assert s["lost_commands"] <= c["skipped_samples"] + c["late_samples"] + n - c["samples"]
    assert s["lost_commands"] <= 0.02 * n
    assert 1.5 <= s["switch_time_s"] < 1.7  # switched through the service at plant time 1.5 s
    rec = read_recording(tmp_path / "sil.mcap")
    span_s = 1e-9 * (rec.sensors.log_ns.max() - rec.sensors.log_ns.min())
    assert (n - 1) / span_s > 0.9 * loop_rate.rate_hz  # the rate sustained (late ticks caught up)
    plant = s["diagnostics"]["plant_node"]
    assert plant["mode"] == "realtime" and plant["commands"] >= 0.98 * n
    assert s["latency_p50_s"] < 0.005
    assert {"displacement_A.png", "voltages.png", "latency.png"} <= {
        p.rsplit("/", 1)[-1] for p in s["artifacts"]
    }


def test_watchdog_zeroes_the_voltages_when_the_plant_stops_and_resumes(tmp_path, loop_rate):
    env, tail = ros_env(), loop_rate.node_params()
    ctrl = start_node(
        "controller_node",
        {"enabled": True, "watchdog_periods": 50, **tail},
        env,
        tmp_path / "c.log",
    )
    plant_params = {"mode": "realtime", "wait_for_controller": True, **tail}
    plant = start_node("plant_node", plant_params, env, tmp_path / "p.log")
    try:
        before = probe(
            env, "/tail/sensors", "--wait-for", "plant_node", "controller_node", "--listen", "2.5"
        )
        assert before["controller_node"]["values"]["watchdog"] == "ok"
        plant.kill()  # no clean shutdown: samples just stop
        plant.wait()
        tripped = probe(
            env,
            "/tail/sensors",
            "--wait-for",
            "controller_node",
            "--listen",
            "2",
            "--echo",
            "/tail/voltage_cmd",
        )
        assert "echo" in tripped, f"no command on /tail/voltage_cmd while tripped: {tripped}"
        assert tripped["echo"]["effort"] == [0.0] * 9  # zeros on the command topic
        c = tripped["controller_node"]
        assert c["values"]["watchdog"] == "tripped" and c["level"] == 2  # ERROR
        trips = int(c["values"]["watchdog_trips"])  # a loaded machine may trip it earlier too
        assert trips > int(before["controller_node"]["values"]["watchdog_trips"])
        assert int(c["values"]["zero_commands"]) > 0
        plant = start_node("plant_node", plant_params, env, tmp_path / "p2.log")
        # The resync (at the new plant's first sample) is a WARN for health_window_s (2 s), then
        # the level is OK again: listened to from the first sample on, for longer than that (a
        # new plant process takes 1-3 s to start, so a fixed wait after its start is not enough).
        wait_for_log(tmp_path / "p2.log", "started: sample 0", plant)
        resumed = probe(
            env, "/tail/sensors", "--wait-for", "plant_node", "controller_node", "--listen", "3.5"
        )
        assert resumed["controller_node"]["values"]["watchdog"] == "ok"
        # as healthy as the same loop before the fault (an absolute OK failed beside two busy
        # processes: skipped samples of the loaded machine, not of the resync)
        level = resumed["controller_node"]["level"]
        assert level <= before["controller_node"]["level"], resumed["controller_node"]["message"]
        assert int(resumed["controller_node"]["values"]["resyncs"]) >= 1
    finally:
        for p in (plant, ctrl):
            stop(p)
        subprocess.run([str(_fastdds()), "shm", "clean"], capture_output=True)


def _fastdds():
    return Path(sys.executable).parent / "fastdds"


def test_malformed_messages_are_rejected_and_counted_not_fatal(tmp_path, loop_rate):
    env, tail = ros_env(), loop_rate.node_params()
    ctrl = start_node("controller_node", {"enabled": True, **tail}, env, tmp_path / "c.log")
    plant = start_node(
        "plant_node",
        {"mode": "realtime", "wait_for_controller": True, **tail},
        env,
        tmp_path / "p.log",
    )
    try:
        for _ in range(5):  # the loop runs once the plant has its models and its subscribers
            running = probe(
                env,
                "/tail/sensors",
                "--wait-for",
                "controller_node",
                "plant_node",
                "--listen",
                "1",
            )
            if int(running["controller_node"]["values"]["samples"]) > 0:
                break
        assert int(running["controller_node"]["values"]["samples"]) > 0
        bad = ["short", "nan", "inf", "huge", "names"]
        stamps = ["future", "negative"]  # valid content, absurd stamps: rejected too
        seen = probe(
            env, "/tail/sensors", *bad, *stamps, "--wait-for", "controller_node", "plant_node"
        )
        c = seen["controller_node"]["values"]
        assert int(c["rejected_samples"]) == len(bad) + 1  # the stamp before plant time 0
        assert "before plant time 0" in c["last_rejection"]
        assert int(c["discontinuous_samples"]) >= 1  # the far future stamp: dropped, no reset
        assert int(c["resyncs"]) == 0
        seen = probe(env, "/tail/voltage_cmd", *bad, "--wait-for", "plant_node", "controller_node")
        assert int(seen["plant_node"]["values"]["rejected_commands"]) == len(bad)
        assert ctrl.poll() is None and plant.poll() is None  # both still running
        commands = int(seen["plant_node"]["values"]["commands"])
        assert commands > loop_rate.samples(1.0)  # and still in the loop
    finally:
        for p in (plant, ctrl):
            stop(p)


def _channel_counts(path):
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None  # the summary section: the file was finalised
    counts = summary.statistics.channel_message_counts
    return {summary.channels[c].topic: n for c, n in counts.items()}, summary


def test_sigterm_mid_stream_leaves_a_complete_recording(tmp_path):
    env = ros_env()
    out = tmp_path / "run.mcap"
    rec = start_node("recorder_node", {"output": str(out)}, env, tmp_path / "r.log")
    plant = start_node(
        "plant_node", {"mode": "realtime", "wait_for_recorder": True}, env, tmp_path / "p.log"
    )
    try:
        deadline = time.monotonic() + 60
        while "started" not in (tmp_path / "p.log").read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(2.0)  # about 2000 samples into the recording, chunks open
        assert stop(rec, signal.SIGTERM) == 0
    finally:
        stop(plant)
    counts, summary = _channel_counts(out)
    assert (
        counts["/tail/sensors"] > 1000
        and abs(counts["/tail/monitor"] - counts["/tail/sensors"]) <= 2
    )
    schemas = {s.name for s in summary.schemas.values()}
    assert {"sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock"} <= schemas
    rec_log = (tmp_path / "r.log").read_text()
    assert f"wrote {sum(counts.values())} messages" in rec_log


def test_bag_folder_after_sigterm(tmp_path):
    env = ros_env()
    out = tmp_path / "bag"
    rec = start_node(
        "recorder_node", {"output": str(out), "bag_directory": True}, env, tmp_path / "r.log"
    )
    plant = start_node(
        "plant_node",
        {"mode": "realtime", "wait_for_recorder": True, "duration_s": 2.0},
        env,
        tmp_path / "p.log",
    )
    assert plant.wait(60) == 0
    assert stop(rec, signal.SIGTERM) == 0
    counts, _ = _channel_counts(out / "bag_0.mcap")
    assert counts["/tail/sensors"] == 2000 and counts["/tail/monitor"] == 2000
    assert counts["/clock"] == 200  # clock_rate_hz 100
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["relative_file_paths"] == ["bag_0.mcap"]
    by_topic = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert {t: n for t, n in by_topic.items() if n} == counts  # MCAP omits empty channels
    assert info["message_count"] == sum(counts.values())
    qos = yaml.safe_load(
        next(
            t["topic_metadata"]["offered_qos_profiles"]
            for t in info["topics_with_message_count"]
            if t["topic_metadata"]["name"] == "/tail/sensors"
        )
    )
    assert qos and qos[0]["reliability"] == 1  # the plant's reliable writer


@pytest.mark.parametrize(
    "node, param, value, expected",
    [
        ("plant_node", "mode", "fast", "parameter plant_node.mode = 'fast' is invalid"),
        ("plant_node", "lockstep_timeout_s", "-1.0", "0.001 <= value <= 60"),
        (
            "controller_node",
            "controller",
            "lqr",
            "one of 'config', 'suboptimal', 'sof', 'lqg', 'dlqg', 'rdlqg', 'off'",
        ),
        ("controller_node", "watchdog_periods", "0", "controller_node.watchdog_periods"),
        ("recorder_node", "metadata", "'[1, 2]'", "a JSON object of strings"),
    ],
)
def test_bad_parameters_end_the_node_with_a_clear_error(tmp_path, node, param, value, expected):
    log = tmp_path / "n.log"
    proc = start_node(
        node,
        {param: value, "output": str(tmp_path / "x.mcap")}
        if node == "recorder_node"
        else {param: value},
        ros_env(),
        log,
    )
    assert proc.wait(60) == 2
    assert expected in log.read_text()


def test_plant_node_without_controller_times_out_counted(tmp_path):
    """Lockstep without any controller, parameters from the packaged nodes.yaml with overrides:
    the start handshake gives up after start_timeout_s, then each sample waits
    lockstep_timeout_s (counted) and the run still ends."""
    log = tmp_path / "p.log"
    params = {
        "mode": "lockstep",
        "duration_s": 0.02,
        "start_delay_s": 0.0,
        "start_timeout_s": 0.2,
        "lockstep_timeout_s": 0.01,
    }
    t0 = time.monotonic()
    nodes_yaml = Path(__file__).resolve().parents[1] / "config" / "nodes.yaml"
    proc = start_node("plant_node", params, ros_env(), log, "--params-file", str(nodes_yaml))
    assert proc.wait(60) == 0
    assert time.monotonic() - t0 < 30
    assert "done: 20 samples" in log.read_text()


def test_a_namespace_moves_the_whole_suite(tmp_path, models):
    """``sil --namespace /left/fin``: the nodes' topics and the control switch all move (the
    names are relative), the ROS-wide /clock and /diagnostics stay, the run is whole, and an
    analysis that looks in the default namespace says where the topics are."""
    summary = _sil(
        tmp_path,
        ros_env(),
        *("--mode", "lockstep", "--open-loop-s", "0.5", "--closed-loop-s", "0.5"),
        *("--namespace", "/left/fin"),
    )
    with open(tmp_path / "sil.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    moved = {f"/left/fin/{t}" for t in ("sensors", "voltage_cmd", "monitor")}
    assert moved | {"/clock", "/diagnostics"} <= topics and not any("/tail/" in t for t in topics)
    assert summary["n_samples"] == 1000 and summary["lost_commands"] == 0
    assert summary["switch_time_s"] == pytest.approx(0.5, abs=0.0015)  # control came on
    out = subprocess.run(
        [sys.executable, "-m", "tail_buffet_ros.cli.main", "analyze", str(tmp_path / "sil.mcap")],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (
        out.returncode != 0 and "/tail/monitor" in out.stderr and "/left/fin/monitor" in out.stderr
    )


def test_twin_tails_run_both_fins_with_the_configured_noise(tmp_path, models):
    """``sil --tails left,right`` with simulation.fin_coherence 0.5: one recording with both
    fins' topics (and the second plant's clock in its namespace), every sample answered on each
    fin, each fin's recording equal to its offline loop driven by its FinNoise stream (the
    shared buffet stream of the seed, its own of seed + 1 + index), and the reported open-loop
    correlation of their responses the one of those offline loops."""
    from tail_buffet_ros.simulation.integrate import FinNoise

    SETTLE_S = 0.5
    cfg, dplant, dctrl = models
    text = (Path(__file__).resolve().parents[1] / "config" / "tail_buffet.yaml").read_text()
    assert "  fin_coherence: 0.0\n" in text
    config = tmp_path / "twin.yaml"
    assert "  settle_s: 2.0 " in text
    text = text.replace("  fin_coherence: 0.0\n", "  fin_coherence: 0.5\n")
    config.write_text(text.replace("  settle_s: 2.0 ", f"  settle_s: {SETTLE_S} "))  # shorter
    open_s, closed_s = 1.6, 0.3
    s = _sil(
        tmp_path / "out",
        ros_env(),
        *("--config", str(config), "--mode", "lockstep", "--tails", "left,right"),
        *("--open-loop-s", str(open_s), "--closed-loop-s", str(closed_s)),
    )
    rate = cfg.simulation.rate_hz
    n, k_on = int(round((open_s + closed_s) * rate)), int(round(open_s * rate))
    with open(tmp_path / "out" / "sil.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    for fin in ("left", "right"):
        assert {f"/{fin}/{t}" for t in ("sensors", "voltage_cmd", "monitor")} <= topics
        assert s["fins"][fin]["n_samples"] == n and s["fins"][fin]["lost_commands"] == 0
    assert {"/clock", "/right/clock", "/diagnostics"} <= topics
    z_fins = {}
    for index, fin in enumerate(("left", "right")):
        m = read_recording(tmp_path / "out" / "sil.mcap", f"/{fin}").monitor
        seed = cfg.simulation.seed
        noise = FinNoise(seed, seed + 1 + index, dplant.L.shape[1], dplant.n_sensor_noise, 0.5)
        on = enabled_from(ControllerStepper(dctrl, voltage_limiter(cfg)), k_on)
        z, V = lockstep_loop(dplant, cfg.control.voltage_limit, n, on, lambda k: noise.draw())
        assert np.max(np.abs(m.z - z)) <= 1e-9 * np.max(np.abs(z)), fin
        assert np.max(np.abs(m.V - V)) <= 1e-9 * np.max(np.abs(V)), fin
        z_fins[fin] = z
    # The open segment of the analysis: from the settling time to the first applied voltage.
    switch = int(round(s["fins"]["left"]["switch_time_s"] * rate))
    assert switch == k_on + 1  # the command answering sample k_on is applied over the next
    settled = slice(int(round(SETTLE_S * rate)), switch)
    r = np.corrcoef(z_fins["left"][settled], z_fins["right"][settled])[0, 1]
    assert s["inter_fin"]["open_loop_correlation"] == pytest.approx(r, abs=1e-9)
    assert 0.2 < r < 0.95  # correlated, not the same load


def test_a_remapped_topic_carries_the_loop(tmp_path, models):
    """``--ros-args -r voltage_cmd:=piezo_cmd`` on the three nodes: the commands go over
    /tail/piezo_cmd (recorded there, none on /tail/voltage_cmd) and the lockstep loop runs
    whole: every sample answered, no lockstep timeout."""
    env = ros_env()
    remap = ("-r", "voltage_cmd:=piezo_cmd")
    mcap = tmp_path / "remapped.mcap"
    recorder = start_node("recorder_node", {"output": str(mcap)}, env, tmp_path / "r.log", *remap)
    ctrl = start_node("controller_node", {"enabled": True}, env, tmp_path / "c.log", *remap)
    plant_params = {
        "mode": "lockstep",
        "duration_s": 0.5,
        "wait_for_controller": True,
        "wait_for_recorder": True,
    }
    plant = start_node("plant_node", plant_params, env, tmp_path / "p.log", *remap)
    try:
        assert plant.wait(120) == 0, (tmp_path / "p.log").read_text()[-2000:]
    finally:
        for p in (recorder, ctrl, plant):
            stop(p)
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = {
        c.topic: summary.statistics.channel_message_counts.get(i, 0)
        for i, c in summary.channels.items()
    }
    assert counts.get("/tail/piezo_cmd", 0) >= 500 and "/tail/voltage_cmd" not in counts
    plant_status = read_recording(mcap).diagnostics["plant_node"]
    assert plant_status["commands"] == 500 and plant_status["lockstep_timeouts"] == 0
