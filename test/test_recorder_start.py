"""A recorder started by hand after the plant records the whole run, from sample 0.

The suite's writers offer TRANSIENT_LOCAL and keep their last ``runtime.HISTORY_DEPTH`` samples;
the recorder asks for that history, the loop's own readers (the plant's commands, the
controller's samples) stay VOLATILE. Before, a recorder that came up after the plant's first
sample lost everything before its subscriptions matched (12,609 of 14,000 samples recorded in
the issue; 12,263 of 14,000 here with the recorder started 3 s after the plant). The nodes are
started as separate processes with their default parameters (the plant: ``mode:=realtime``
and a duration only), the controller and the recorder once the plant has published its first
sample, so the controller joins late too: it must answer only what it was sent live, never the
history.

And ``wait_for_recorder`` waits for the recorder on the controller's commands too, once a command
publisher is in the graph: the recorder subscribes to a topic only when it sees a publisher of
it, and in 10 of 106 faulted runs here (test_link_faults' settings) it saw the controller's
2.6-2.9 s after the controller was configured, after the plant's first sample, and lost the
loop's first commands; in one of them also the first 78 answers after the fault (the recovery
it records).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_helpers import ros_env, start_node, stop, wait_for_log

from tail_buffet_ros.analysis.recording import read_recording
from tail_buffet_ros.nodes import runtime

pytestmark = pytest.mark.slow

DURATION_S = 8.0  # plant time: still running when the recorder joins (1-4 s after its start here)
#: An answer this long after its sample was published came from the history, not the loop
#: (the controller starts over a second after the plant's first sample).
HISTORY_AGE_S = 0.5


@pytest.fixture(scope="module")
def models(default_models):
    """Built before the first node starts (:func:`conftest.default_models`)."""
    return default_models


def test_the_qos_keeps_history_only_for_the_recorder():
    """The writers keep history; the loop's inputs never ask for it (no answer to an old
    sample); the kept history covers the recorder's start-up (1-2 s here) at 1 kHz."""
    from rclpy.qos import DurabilityPolicy

    for qos in runtime.QOS.values():
        assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert runtime.QOS["data"].depth == runtime.HISTORY_DEPTH >= 5000
    assert runtime.LOOP_INPUT_QOS.durability == DurabilityPolicy.VOLATILE


def test_a_recorder_started_after_the_plant_records_every_sample(tmp_path, models):
    env = ros_env()
    out = tmp_path / "run.mcap"
    logs = {n: tmp_path / f"{n}.log" for n in ("plant", "controller", "recorder")}
    # What a user types, in this order, each in its own shell: the plant with its defaults
    # but the mode and a duration (wait_for_recorder and wait_for_controller false).
    plant = start_node(
        "plant_node", {"mode": "realtime", "duration_s": DURATION_S}, env, logs["plant"]
    )
    procs = [plant]
    try:
        wait_for_log(logs["plant"], "started: sample 0 published", plant)
        started_ns = time.time_ns()
        procs.append(start_node("controller_node", {}, env, logs["controller"]))
        procs.append(start_node("recorder_node", {"output": str(out)}, env, logs["recorder"]))
        assert plant.wait(DURATION_S + 60) == 0, logs["plant"].read_text()
        time.sleep(0.3)  # the last commands reach the recorder
        assert stop(procs[2], signal.SIGINT) == 0, logs["recorder"].read_text()
    finally:
        for p in procs:
            stop(p)
    rec = read_recording(out)
    n = int(rec.diagnostics["plant_node"]["samples"])
    assert n == int(round(DURATION_S * 1000))
    expected = np.arange(n) * 1_000_000  # the stamps of samples 0 .. n-1 at 1 kHz
    first_log_s = 1e-9 * (int(rec.sensors.log_ns.min()) - started_ns)
    sensors, monitor = np.unique(rec.sensors.stamps_ns), np.unique(rec.monitor.stamps_ns)
    print(
        f"recorder joined {first_log_s:.2f} s after the plant's first sample; recorded "
        f"{sensors.size} of {n} sensor samples, {monitor.size} monitor samples"
    )
    assert sensors.size == n and np.array_equal(sensors, expected), (sensors.size, n)
    assert monitor.size == n and np.array_equal(monitor, expected), (monitor.size, n)
    # Every command the plant took (fresh answers) is recorded: the controller's whole run.
    answers = np.unique(rec.commands.stamps_ns[np.isin(rec.commands.stamps_ns, expected)])
    assert answers.size >= int(rec.diagnostics["plant_node"]["commands"]) > 0
    recorder_log = logs["recorder"].read_text()
    assert "subscribed to /tail/sensors (sensor_msgs/msg/JointState, transient local)" in (
        recorder_log
    ), recorder_log
    # The controller, started after the plant, answered only samples sent to it live.
    ages = _answer_ages_s(out)
    assert ages.size and ages.max() < HISTORY_AGE_S, ages.max()


def _answer_ages_s(path) -> np.ndarray:
    """For each command answering a recorded sample: its publish time minus its sample's (s,
    the senders' clocks: one machine)."""
    sent: dict[int, int] = {}
    answered: list[tuple[int, int]] = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(
            topics=["/tail/sensors", "/tail/voltage_cmd"]
        ):
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if channel.topic == "/tail/sensors":
                sent.setdefault(stamp, message.publish_time)
            else:
                answered.append((stamp, message.publish_time))
    return np.array([1e-9 * (t - sent[s]) for s, t in answered if s in sent])


#: A stand-in recorder (subscribed to the plant's topics, the commands only with ``commands``)
#: beside a stand-in controller's command publisher, for ``seconds``.
STAND_IN = """
import sys, time
from tail_buffet_ros.nodes import runtime  # the environment before rclpy
import rclpy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

rclpy.init()
node = rclpy.create_node("stand_in")
subs = [node.create_subscription(JointState, t, lambda m: None, runtime.DATA_QOS, raw=True)
        for t in ("/tail/sensors", "/tail/monitor")]
subs.append(node.create_subscription(Clock, "/clock", lambda m: None, runtime.STATUS_QOS))
if sys.argv[1] == "commands":
    subs.append(node.create_subscription(
        JointState, "/tail/voltage_cmd", lambda m: None, runtime.DATA_QOS, raw=True))
pub = node.create_publisher(JointState, "/tail/voltage_cmd", runtime.DATA_QOS)
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    for s in subs:
        runtime.drain(s)
    time.sleep(0.01)
rclpy.shutdown()
"""


@pytest.mark.parametrize("commands", [False, True], ids=["commands-not-taken", "commands-taken"])
def test_wait_for_recorder_waits_for_the_recorder_on_the_commands(tmp_path, models, commands):
    """With a command publisher in the graph, ``wait_for_recorder`` holds the first sample until
    a recorder subscribes to the commands too (the plant's writers cannot see that): a recorder
    that found the controller seconds after the plant did (one participant discovered at the
    other's next announcement) lost the loop's first commands, and in one faulted run the
    answers after the fault."""
    env = ros_env()
    script = tmp_path / "stand_in.py"
    script.write_text(STAND_IN)
    timeout_s = 4.0
    stand_in = subprocess.Popen(
        [sys.executable, str(script), "commands" if commands else "plant-only", "40"],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert stand_in.stdout.readline().strip() == "ready"
        log = tmp_path / "plant.log"
        params = {"mode": "realtime", "duration_s": 0.2, "wait_for_recorder": True}
        plant = start_node("plant_node", {**params, "start_timeout_s": timeout_s}, env, log)
        assert plant.wait(60) == 0, log.read_text()
    finally:
        stand_in.kill()
        stand_in.wait(10)
    text = log.read_text()
    assert "started: sample 0 published" in text, text
    assert ("starting without the controller or recorder subscriptions" in text) != commands, text
