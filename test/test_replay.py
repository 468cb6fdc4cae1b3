"""``tail-buffet analyze`` (``analysis.replay``, ``analysis.recording``): replay statistics of a
synthetic recording with known answers (no DDS).

The recording mimics the nodes' contract at 1 kHz for 10 s: z_A a 10 Hz sine with amplitude A1
before the switch at 4 s and A2 after, plus seeded white noise; applied voltages zero before the
switch and c_j cos(2 pi f t') after; commands with a known set of round-trip latencies, a few lost,
repeated or unmatched; a gap in the sensor samples; one malformed message per kind.
"""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest

from tail_buffet_ros.analysis import replay
from tail_buffet_ros.analysis.recording import read_recording
from tail_buffet_ros.cli.main import main
from tail_buffet_ros.exceptions import DataFileError
from tail_buffet_ros.io.mcap_log import McapLog
from tail_buffet_ros.nodes.msg_convert import sensors_message, stamp_of, voltages_message

# ROS imports after msg_convert, which prepares the environment they need
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

RATE = 1000.0
N = 10_000  # samples: 10 s
K_SWITCH = 4000  # first sample with nonzero applied voltage (t = 4 s)
SETTLE = 1.0  # open segment [1, 4) s: 3000 samples; closed [5, 10) s: 5000 samples
F0, A1, A2, SIGMA = 10.0, 2e-3, 1e-3, 1e-4  # Hz, m, m, m
AMPLITUDES_V = 50.0 * np.arange(1, 10)  # c_j of P1..P9 (V)
SENSORS = [f"s{i}" for i in range(1, 5)]
PATCHES = [f"P{i}" for i in range(1, 10)]
GAP = range(7000, 7005)  # sensor samples never published
LOST = [1000, 2000, 3000, 5000, 6000, 8000, 9000]  # samples whose command never came
TAIL = range(N - 3, N)  # unanswered at the end: within the margin, not lost
REPEATED = [4500, 4501]  # answered twice, the second one later
LAT_STEP_NS = 100  # latencies are LAT_STEP_NS * (1, 2, ..., M) in a shuffled order
T0_NS = 1_700_000_000_000_000_000  # wall-clock log time of sample 0
LOG_STEP_NS = 1_000_000


def _ns(time_s: float) -> int:
    sec, nanosec = stamp_of(time_s)
    return sec * 1_000_000_000 + nanosec


def _monitor(z: float, volts: np.ndarray, time_s: float) -> JointState:
    msg = JointState(
        name=["A.z"] + [f"{p}.V" for p in PATCHES], position=[z] + [float(v) for v in volts]
    )
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of(time_s)
    return msg


def _diagnostics(node: str, level: bytes, values: dict[str, str]) -> DiagnosticArray:
    # level as the byte constants: rclpy serializes an int given to a byte field wrongly
    st = DiagnosticStatus(level=level, name=node, message=f"{node} level {ord(level)}")
    st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return DiagnosticArray(status=[st])


def signal() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t (s), z_A (m) and applied voltages (N x 9) of the synthetic run."""
    t = np.arange(N) / RATE
    amp = np.where(np.arange(N) < K_SWITCH, A1, A2)
    z = amp * np.sin(2 * np.pi * F0 * t) + np.random.default_rng(3).normal(0.0, SIGMA, N)
    phase = np.cos(2 * np.pi * F0 * (t - K_SWITCH / RATE))
    V = np.where((np.arange(N) >= K_SWITCH)[:, None], AMPLITUDES_V * phase[:, None], 0.0)
    return t, z, V


def answered_samples() -> list[int]:
    skip = set(GAP) | set(LOST) | set(TAIL)
    return [k for k in range(N) if k not in skip]


def write_recording(path, metadata: dict[str, str] | None = None, n: int = N) -> None:
    """The synthetic run (its first ``n`` samples) as the recorder would write it."""
    t, z, V = signal()
    answered = answered_samples()
    latency = {
        k: LAT_STEP_NS * (1 + int(j))
        for k, j in zip(answered, np.random.default_rng(5).permutation(len(answered)))
    }
    log = McapLog(path, metadata=metadata)
    for topic, type_name in (
        ("/tail/sensors", "sensor_msgs/msg/JointState"),
        ("/tail/voltage_cmd", "sensor_msgs/msg/JointState"),
        ("/tail/monitor", "sensor_msgs/msg/JointState"),
        ("/clock", "rosgraph_msgs/msg/Clock"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    ):
        log.add_channel(topic, type_name)
    for k in range(n):
        wall = T0_NS + k * LOG_STEP_NS
        log.write("/tail/monitor", serialize_message(_monitor(z[k], V[k], t[k])), wall + 50_000)
        if k % 1000 == 0:
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = stamp_of(t[k])
            log.write("/clock", serialize_message(clock), wall)
        if k in GAP:
            continue
        log.write("/tail/sensors", serialize_message(sensors_message(SENSORS, z[:4], t[k])), wall)
        if k in latency:
            cmd = voltages_message(PATCHES, V[k], *stamp_of(t[k]))
            log.write("/tail/voltage_cmd", serialize_message(cmd), wall + latency[k])
        if k in REPEATED:
            cmd = voltages_message(PATCHES, V[k], *stamp_of(t[k]))
            log.write("/tail/voltage_cmd", serialize_message(cmd), wall + 5_000_000)
    _write_oddities(log, z, V, t)
    log.close()


def _write_oddities(log: McapLog, z: np.ndarray, V: np.ndarray, t: np.ndarray) -> None:
    """Watchdog zeros, malformed messages and three rounds of diagnostics."""
    end = T0_NS + N * LOG_STEP_NS
    for k in (1000, 2000, 3000):  # commands stamped between samples: anomalies
        cmd = voltages_message(PATCHES, np.zeros(9), *stamp_of((k + 0.5) / RATE))
        log.write("/tail/voltage_cmd", serialize_message(cmd), end)
    for wall in (end, end + LOG_STEP_NS):  # the watchdog's zeros, stamped with its own clock
        cmd = voltages_message(PATCHES, np.zeros(9), *divmod(wall, 10**9))
        log.write("/tail/voltage_cmd", serialize_message(cmd), wall)
    bad_monitor = _monitor(z[10], V[10], t[10])
    bad_monitor.position = list(bad_monitor.position)[:9]  # 9 positions for 10 names
    log.write("/tail/monitor", serialize_message(bad_monitor), end)
    bad_sensor = sensors_message(SENSORS, z[:3], GAP[2] / RATE)  # in the gap: still missing
    log.write("/tail/sensors", serialize_message(bad_sensor), end)
    bad_cmd = voltages_message(PATCHES, V[LOST[0]][:5], *stamp_of(LOST[0] / RATE))
    log.write("/tail/voltage_cmd", serialize_message(bad_cmd), end)
    log.write("/tail/voltage_cmd", b"\x00\x01\x00\x00\x07", end)  # not CDR of a JointState
    rounds = [
        {
            "plant_node": (DiagnosticStatus.OK, {"deadline_misses": "3", "mode": "lockstep"}),
            "controller_node": (DiagnosticStatus.OK, {"watchdog": "ok", "rejected_samples": "0"}),
        },
        {
            "plant_node": (
                DiagnosticStatus.OK,
                {
                    "deadline_misses": "5",
                    "mode": "lockstep",
                    "samples": "4000",
                    "missed_commands": "10",
                },
            ),
            "controller_node": (
                DiagnosticStatus.WARN,
                {"watchdog": "tripped", "round_trip_p50_s": "nan"},
            ),
        },
        # After the plant's last status (the run is over): not the run's state, left out.
        {"controller_node": (DiagnosticStatus.ERROR, {"watchdog": "after the end"})},
    ]
    for r, statuses in enumerate(rounds):
        for node, (level, values) in statuses.items():
            msg = serialize_message(_diagnostics(node, level, values))
            log.write("/diagnostics", msg, end + (r + 1) * 1000)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    write_recording(path, {"rate_hz": "1000", "controller": "lqg", "seed": "1"})
    return path


@pytest.fixture(scope="module")
def summary(recording):
    return replay.analyze(read_recording(recording), SETTLE).summary


def test_rms_reduction_and_voltages(summary):
    # Over whole periods the sine's mean square is A^2/2 exactly; the noise adds SIGMA^2 with
    # a sampling error of sqrt(2 A^2 SIGMA^2 / n) on the mean square: 0.13 % (open, n = 3000)
    # and 0.2 % (closed, n = 5000) on the rms. 1 % is above 5 standard deviations.
    rms_open = math.sqrt(A1**2 / 2 + SIGMA**2)
    rms_closed = math.sqrt(A2**2 / 2 + SIGMA**2)
    assert summary["rms_open"] == pytest.approx(rms_open, rel=0.01)
    assert summary["rms_closed"] == pytest.approx(rms_closed, rel=0.01)
    # Both errors move the reduction by about 0.12 points (1 sigma).
    assert summary["reduction_pct"] == pytest.approx(100 * (1 - rms_closed / rms_open), abs=0.6)
    assert summary["switch_time_s"] == K_SWITCH / RATE
    assert summary["settle_s"] == SETTLE
    assert summary["rate_hz"] == RATE
    assert summary["duration_s"] == pytest.approx(N / RATE, rel=1e-12)
    assert summary["n_samples"] == N  # the malformed monitor message is not a sample
    # cos over 50 whole periods: rms c_j / sqrt 2 up to rounding; its peak cos(0) = 1.
    np.testing.assert_allclose(summary["rms_voltage"], AMPLITUDES_V / math.sqrt(2), rtol=1e-12)
    assert summary["max_abs_voltage"] == AMPLITUDES_V[-1]
    assert summary["patches"] == PATCHES


def test_first_mode_psd_peak(summary):
    # Same Welch segment length in both segments, so the sine's peak density scales with A^2;
    # the noise floor under the peak is ~1e-5 of it. The peak sits within one bin of F0.
    assert summary["first_mode_hz"] == pytest.approx(F0, abs=RATE / replay.NPERSEG)
    expected = 100 * (1 - (A2 / A1) ** 2)
    assert summary["first_mode_psd_peak_reduction_pct"] == pytest.approx(expected, abs=0.5)


def test_latency_losses_and_counts(summary):
    # The M answered samples have latencies LAT_STEP_NS * (1..M): numpy's linear percentile q
    # of that set is LAT_STEP_NS * (1 + q (M - 1)) exactly (up to float rounding).
    m = len(answered_samples())
    assert summary["answered_samples"] == m
    for key, q in (("latency_p50_s", 0.5), ("latency_p99_s", 0.99), ("latency_max_s", 1.0)):
        assert summary[key] == pytest.approx(LAT_STEP_NS * 1e-9 * (1 + q * (m - 1)), abs=1e-12)
    assert summary["lost_commands"] == len(LOST)
    assert summary["missing_samples"] == len(GAP)
    assert summary["duplicate_commands"] == len(REPEATED)
    assert summary["unmatched_commands"] == 3 and summary["watchdog_commands"] == 2
    assert summary["stale_tick_fraction"] == pytest.approx(10 / 4000)
    assert summary["deadline_miss_fraction"] == pytest.approx(5 / 4000)
    assert summary["skipped_messages"] == 4
    assert summary["messages"] == {
        "/clock": 10,
        "/diagnostics": 5,
        "/tail/monitor": N + 1,
        "/tail/sensors": N - len(GAP) + 1,
        "/tail/voltage_cmd": m + len(REPEATED) + 3 + 2 + 2,
    }


def test_diagnostics_and_metadata(summary):
    assert summary["diagnostics"] == {
        "plant_node": {
            "deadline_misses": 5.0,
            "mode": "lockstep",
            "samples": 4000.0,
            "missed_commands": 10.0,
        },
        "controller_node": {"watchdog": "tripped", "round_trip_p50_s": "nan"},  # NaN: kept text
    }
    assert summary["diagnostic_status"]["controller_node"] == {
        "level": 1,
        "message": "controller_node level 1",
    }
    assert summary["metadata"] == {"rate_hz": "1000", "controller": "lqg", "seed": "1"}


def test_switch_time_override(recording):
    s = replay.analyze(read_recording(recording), SETTLE, switch_s=3.0).summary
    assert s["switch_time_s"] == 3.0
    # Open [1, 3) s and closed [4, 10) s still hold one amplitude each (20 and 60 periods).
    assert s["rms_open"] == pytest.approx(math.sqrt(A1**2 / 2 + SIGMA**2), rel=0.01)
    assert s["rms_closed"] == pytest.approx(math.sqrt(A2**2 / 2 + SIGMA**2), rel=0.01)


def test_open_loop_only_short_record(tmp_path, caplog):
    path = tmp_path / "short.mcap"
    write_recording(path, n=1400)  # no metadata; ends before the switch
    with caplog.at_level(logging.WARNING):
        s = replay.analyze(read_recording(path), SETTLE).summary
    assert s["rate_hz"] == RATE  # from the stamps' median step of exactly 1 ms
    assert s["switch_time_s"] is None and s["rms_closed"] is None
    assert s["rms_open"] is None and s["reduction_pct"] is None  # 0.4 s after settling
    assert "open-loop segment lasts 0.4 s" in caplog.text
    assert s["first_mode_psd_peak_reduction_pct"] is None and s["rms_voltage"] is None
    assert s["lost_commands"] == 1  # sample 1000; the last 10 are not counted
    assert s["metadata"] == {}


def test_recording_without_controller(tmp_path):
    path = tmp_path / "plant_only.mcap"
    log = McapLog(path)
    log.add_channel("/tail/sensors", "sensor_msgs/msg/JointState")
    log.add_channel("/tail/monitor", "sensor_msgs/msg/JointState")
    t, z, _ = signal()
    for k in range(2500):
        log.write("/tail/sensors", serialize_message(sensors_message(SENSORS, z[:4], t[k])), k)
        log.write("/tail/monitor", serialize_message(_monitor(z[k], np.zeros(9), t[k])), k)
    log.close()
    s = replay.analyze(read_recording(path), SETTLE).summary
    assert s["rms_open"] == pytest.approx(math.sqrt(A1**2 / 2 + SIGMA**2), rel=0.01)  # 15 periods
    assert s["lost_commands"] == 2500 - replay.END_MARGIN_SAMPLES
    assert s["latency_p50_s"] is None and s["answered_samples"] == 0
    assert s["missing_samples"] == 0 and s["duplicate_commands"] == 0


def test_cut_recording_uses_what_precedes(recording, tmp_path, caplog):
    data = recording.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.6 * len(data))])  # as if the recorder were killed
    with caplog.at_level(logging.WARNING):
        s = replay.analyze(read_recording(cut), SETTLE).summary
    assert "ends early" in caplog.text
    assert 0 < s["n_samples"] < N


def _strict(constant: str):
    raise AssertionError(f"{constant} in the JSON output")


def test_cli_json_and_plots(recording, tmp_path, capsys):
    out = tmp_path / "plots"
    argv = ["analyze", str(recording), "--settle", str(SETTLE), "--json", "-q", "--out", str(out)]
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out, parse_constant=_strict)
    assert s["rms_open"] == pytest.approx(math.sqrt(A1**2 / 2 + SIGMA**2), rel=0.01)
    names = ["displacement_A.png", "voltages.png", "psd_A.png", "latency.png"]
    assert s["artifacts"] == [str(out / n) for n in names]
    for n in names:
        assert (out / n).stat().st_size > 0


def test_cli_rejects_a_non_mcap_file(tmp_path, capsys):
    bad = tmp_path / "notes.mcap"
    bad.write_text("not a recording at all\n")
    assert main(["analyze", str(bad), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert f"tail-buffet: error: {bad}: not a readable MCAP file" in captured.err


def test_missing_file_and_missing_monitor(tmp_path):
    with pytest.raises(DataFileError, match="no such recording file"):
        read_recording(tmp_path / "absent.mcap")
    path = tmp_path / "sensors_only.mcap"
    log = McapLog(path)
    log.add_channel("/tail/sensors", "sensor_msgs/msg/JointState")
    log.write("/tail/sensors", serialize_message(sensors_message(SENSORS, np.zeros(4), 0.0)), 1)
    log.close()
    with pytest.raises(DataFileError, match=f"{path}: no topic /tail/monitor"):
        read_recording(path)
