"""Faults between the nodes of a realtime run: a cut network link, a paused controller, a paused
plant. Each test records the run (recorder next to the plant) and checks, from the recording,
that the fault was real and that the loop recovers as it should:

- link cut (two network namespaces joined by a veth pair, ``netns.py``): plant and recorder in
  namespace a, controller in b, DDS over the veth only (UDPv4, no shared memory). The link goes
  down for 1 s at plant time ~2 s. During the cut the plant gets no command (the proof that the
  link carries the loop); within 100 ms of the link's return the controller answers the new
  samples again, and it answers every sample up to the end; no voltage beyond the limit,
  commanded or applied;
- SIGSTOP of the controller for 1 s (one machine, private loopback domain): after SIGCONT it
  answers the newest samples within 100 ms and does not work off a backlog of old ones;
- SIGSTOP of the plant for 1 s: the controller's watchdog trips (zeros on the command topic),
  and control resumes after SIGCONT;
- the controller killed and started again: never a command beyond the rating, control again
  to the end.

Wall-clock event times (``time.time_ns()``) are compared with the recorder's log times (DDS
reception, same clock); plant times are the sample stamps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from control_helpers import RAMP_IN_S
from netns import NetnsPair, delete_leftovers, list_namespaces, netns_available
from ros_helpers import ros_env, run_script, stop

from tail_buffet_ros.analysis.recording import Recording, read_recording
from tail_buffet_ros.nodes.ros_env import LOOP_PROFILE

pytestmark = pytest.mark.slow

DURATION_S = 6.0  # plant time of a run
FAULT_AT_S = 2.0  # wall time after the plant's start at which the fault begins
FAULT_S = 1.0  # how long it lasts
RESUME_S = 0.1  # the controller answers again within this much after the fault
BACKLOG_PERIODS = 20  # answers to samples older than the fault's end by this: a backlog
MAX_BACKLOG = 2  # answers to such old samples tolerated after the fault
# Control goes on to the end: of the samples of the last second, this fraction of the share the
# same run answered in its steady second before the fault (the controller answers only the
# newest of the samples that queued up while it was busy, and a shared machine drops some:
# 90-99 % measured at 1 kHz), and no run of unanswered ones lasts longer than the controller's
# watchdog time (its watchdog_periods) or twice the steady second's longest.
ANSWERED_AT_END = 0.8
MAX_GAP_AT_END_PERIODS = 50
START_TIMEOUT_S = 60.0
LIFECYCLE_PROBE = Path(__file__).with_name("lifecycle_probe.py")
# Bumpless after a fault (issue 26): the first answer out of the zeros within half the steady
# loop's 99th-percentile one-sample step, the largest step of the RAMP_CHECK_S after it within
# 1.5 times it (a ramp's largest of its steps may exceed that percentile, as a
# crossfade's does: test_lifecycle).
OUT_OF_ZEROS = 0.5
LARGEST_AFTER = 1.5
RAMP_CHECK_S = 0.5

# DDS over UDPv4 only: without this Fast DDS could move data through shared memory, which the
# two namespaces share (/dev/shm), and a link cut would not cut it. The suite's own profile
# (ros_env.LOOP_PROFILE: the writers' heartbeat period) with these transports added.
UDP_ONLY = """
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udpv4_only</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="udpv4_only" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udpv4_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
"""


def udp_only_profile() -> str:
    text = LOOP_PROFILE.read_text()
    at = text.index(">", text.index("<profiles")) + 1
    return text[:at] + UDP_ONLY + text[at:]


@pytest.fixture(scope="module", autouse=True)
def models(default_models):
    """Built before the first node starts (:func:`conftest.default_models`)."""
    return default_models


# -- processes -----------------------------------------------------------------------------------
def _node_argv(name: str, params: dict[str, object]) -> list[str]:
    args = [a for k, v in params.items() for a in ("-p", f"{k}:={_value(v)}")]
    return [sys.executable, "-m", f"tail_buffet_ros.nodes.{name}", "--ros-args", *args]


def _value(v: object) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


@dataclass
class Nodes:
    """The recorder, controller and plant of one run, started in that order, and their logs."""

    out: Path
    loop_params: dict  # the loop nodes' (``loop_rate.node_params``)
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)

    def start(self, name: str, params: dict, env: dict, prefix: list[str] | None = None) -> None:
        if name != "recorder_node":
            params = {**self.loop_params, **params}
        log = open(self.out / f"{name}.log", "w")
        with log:
            self.procs[name] = subprocess.Popen(
                [*(prefix or []), *_node_argv(name, params)],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
            )

    def log(self, name: str) -> str:
        return (self.out / f"{name}.log").read_text()

    def wait_started(self) -> None:
        """Until the plant has published its first sample (bounded)."""
        deadline = time.monotonic() + START_TIMEOUT_S
        while "started: sample 0" not in self.log("plant_node"):
            for name, p in self.procs.items():
                assert p.poll() is None, f"{name} ended ({p.returncode}):\n{self.log(name)}"
            assert time.monotonic() < deadline, "the plant did not start:\n" + self.log(
                "plant_node"
            )
            time.sleep(0.02)

    def finish(self) -> None:
        """Let the plant run to its end, then stop the recorder (finalised) and controller."""
        assert self.procs["plant_node"].wait(DURATION_S + 30) == 0, self.log("plant_node")
        time.sleep(0.3)  # the last commands and diagnostics reach the recorder
        assert stop(self.procs["recorder_node"], signal.SIGINT) == 0, self.log("recorder_node")
        stop(self.procs["controller_node"], signal.SIGINT)

    def cleanup(self) -> None:
        """Every process gone, whatever happened (a stopped one is continued first)."""
        for p in self.procs.values():
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
                p.send_signal(signal.SIGINT)
        for p in self.procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)
        assert all(p.poll() is not None for p in self.procs.values())


PLANT = {"mode": "realtime", "duration_s": DURATION_S, "wait_for_controller": True,
         "wait_for_recorder": True}  # fmt: skip
CONTROLLER = {"enabled": True}


# -- reading the recording -----------------------------------------------------------------------
@dataclass
class Run:
    """What a recorded run tells about a fault [start_ns, end_ns] (wall clock)."""

    rec: Recording
    rate_hz: float
    start_ns: int
    end_ns: int
    statuses: list[tuple[int, str, dict[str, str]]]  # (log time, node, values)
    limit: float
    # Every command on /tail/voltage_cmd in the order the recorder got them (one publisher at
    # a time: its publishing order): log times, stamps, voltages.
    stream_log_ns: np.ndarray
    stream_stamps_ns: np.ndarray
    stream_V: np.ndarray
    faults: list[tuple[int, int]] = field(default_factory=list)  # all of the run's (wall ns)

    @property
    def zero_commands_ns(self) -> np.ndarray:
        """Log times of the all-zero commands."""
        return self.stream_log_ns[~self.stream_V.any(axis=1)]

    @property
    def max_command(self) -> float:
        """The largest |V| published on /tail/voltage_cmd."""
        return float(np.abs(self.stream_V).max(initial=0.0))

    @property
    def sensor_stamps(self) -> np.ndarray:
        return self.rec.sensors.stamps_ns

    def first_sample_after(self, wall_ns: int) -> int:
        """Stamp (ns) of the first sensor sample the recorder got at or after ``wall_ns``."""
        s = self.rec.sensors
        later = s.log_ns >= wall_ns
        assert later.any(), "no sensor sample after the fault"
        return int(s.stamps_ns[later][np.argmin(s.log_ns[later])])

    def answers(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps, log times) of the commands that answer a recorded sensor sample."""
        c = self.rec.commands
        keep = np.isin(c.stamps_ns, self.sensor_stamps)
        return c.stamps_ns[keep], c.log_ns[keep]

    def commands_logged(self, lo_ns: int, hi_ns: int) -> int:
        c = self.rec.commands
        return int(np.count_nonzero((c.log_ns > lo_ns) & (c.log_ns < hi_ns)))

    def resume_delay_s(self) -> float:
        """Wall time from the fault's end to the first command answering a sample published
        after it (inf: none)."""
        t_end = self.first_sample_after(self.end_ns)
        stamps, logs = self.answers()
        new = stamps >= t_end
        return (logs[new].min() - self.end_ns) * 1e-9 if new.any() else float("inf")

    def applied_again_s(self) -> float:
        """Plant time from the fault's end (its first sample after it) to the first sample over
        which the plant applied a voltage again (inf: none): the loop's own resume, where the
        plant had applied zeros through the fault. (The recorder's log times of the commands,
        :meth:`resume_delay_s`, add its own repair of what it missed across a cut link.)"""
        t_end = self.first_sample_after(self.end_ns)
        m = self.rec.monitor
        on = (m.stamps_ns >= t_end) & np.any(m.V != 0, axis=1)
        return (m.stamps_ns[on].min() - t_end) * 1e-9 if on.any() else float("inf")

    def backlog(self) -> int:
        """Commands received after the fault's end that answer samples stamped more than
        BACKLOG_PERIODS before the plant time at its end."""
        t_end = self.first_sample_after(self.end_ns)
        stamps, logs = self.answers()
        old = stamps < t_end - int(BACKLOG_PERIODS / self.rate_hz * 1e9)
        return int(np.count_nonzero(old & (logs > self.end_ns)))

    def _last_second(self) -> np.ndarray:
        """Stamps of the sensor samples of the run's last second, but its last 10."""
        s = np.unique(self.sensor_stamps)
        return s[(s >= s[-1] - 1_000_000_000) & (s <= s[-11])]

    def _steady_second(self) -> np.ndarray:
        """Stamps of the samples the recorder got in the second before the first fault, but
        its last 0.1 s: the same run unfaulted."""
        t0 = (self.faults or [(self.start_ns, self.end_ns)])[0][0]
        s = self.rec.sensors
        near = (s.log_ns > t0 - 1_100_000_000) & (s.log_ns < t0 - 100_000_000)
        return np.unique(s.stamps_ns[near])

    def _answered(self, stamps: np.ndarray) -> float:
        return float(np.mean(np.isin(stamps, self.answers()[0]))) if stamps.size else 0.0

    def _longest_unanswered_s(self, stamps: np.ndarray) -> float:
        answered = stamps[np.isin(stamps, self.answers()[0])]
        if not answered.size:
            return float(stamps[-1] - stamps[0]) * 1e-9 if stamps.size else float("inf")
        edges = np.concatenate(([stamps[0]], answered, [stamps[-1]]))
        return float(np.max(np.diff(edges))) * 1e-9

    def answered_in_last_second(self) -> float:
        """Fraction of the samples of the last second answered by a command."""
        return self._answered(self._last_second())

    def answered_before_the_fault(self) -> float:
        """Fraction of the samples of the steady second before the fault answered."""
        return self._answered(self._steady_second())

    def longest_unanswered_in_last_second_s(self) -> float:
        """Plant time (s) of the longest stretch of the last second with no answered sample."""
        return self._longest_unanswered_s(self._last_second())

    def longest_unanswered_before_the_fault_s(self) -> float:
        return self._longest_unanswered_s(self._steady_second())

    def status(
        self, node: str, key: str, before_ns: int | None = None, after_ns: int | None = None
    ):
        """``key`` of ``node``'s last status logged before ``before_ns`` or first after
        ``after_ns``."""
        rows = [(t, v) for t, n, v in self.statuses if n == node and key in v]
        if before_ns is not None:
            rows = [r for r in rows if r[0] < before_ns][-1:]
        if after_ns is not None:
            rows = [r for r in rows if r[0] > after_ns][:1]
        assert rows, f"no {node} status with {key} there"
        return rows[0][1][key]

    def max_abs_voltage(self) -> float:
        """The largest |V| commanded (on the topic) or applied (the plant's monitor)."""
        return max(self.max_command, float(np.max(np.abs(self.rec.monitor.V))))

    def bumpless(self, faults: list[tuple[int, int]]) -> list[dict[str, float]]:
        """Per fault (start, end: wall ns; end before the first answer that can follow it):
        the step out of the zeros (the first answer to a sample published after the fault,
        from the zeros the plant applied or the watchdog published) and the largest one-sample
        step of the answers in the RAMP_CHECK_S after it, each over the steady loop's: the
        99th percentile of the one-sample steps between answers in the second before the
        first fault. A step is the largest patch's change from one answer to the next, per
        sample period between the samples they answer (the controller answers only the
        newest of two samples that came together: one step over two periods)."""
        answers = np.isin(self.stream_stamps_ns, self.sensor_stamps)
        log, k, V = (
            self.stream_log_ns[answers],
            self.stream_stamps_ns[answers],
            self.stream_V[answers],
        )
        periods = np.maximum(np.round(np.diff(k) * self.rate_hz * 1e-9), 1.0)
        steps = np.abs(np.diff(V, axis=0)).max(axis=1) / periods  # steps[i]: into answer i + 1
        t0 = faults[0][0]
        steady = (log[1:] > t0 - 1_100_000_000) & (log[1:] < t0 - 100_000_000)
        assert np.count_nonzero(steady) > self.rate_hz / 2, "no steady stretch before the fault"
        normal = float(np.percentile(steps[steady], 99))
        out = []
        for _, end in faults:
            after = np.flatnonzero(k >= self.first_sample_after(end))
            assert after.size, "no answer after the fault"
            i = after[0]
            window = np.flatnonzero((log > log[i]) & (log <= log[i] + RAMP_CHECK_S * 1e9))
            out.append(
                {
                    "out_of_zeros": float(np.abs(V[i]).max()) / normal,
                    "largest_after": float(steps[window - 1].max()) / normal,
                    "steady_p99_V": normal,
                }
            )
        return out

    def summary(self) -> str:
        """The measured numbers, for assertion messages and the test report."""
        gap_ms = self.longest_unanswered_in_last_second_s() * 1e3
        return (
            f"resume {self.resume_delay_s():.3f} s (applied at the plant after "
            f"{self.applied_again_s():.3f} s), backlog {self.backlog()}, "
            f"answered in the last second {self.answered_in_last_second():.3f} (before the "
            f"fault {self.answered_before_the_fault():.3f}) "
            f"(longest stretch without {gap_ms:.0f} ms), "
            f"max |V| {self.max_abs_voltage():.1f} V"
        )


def _read_run(path: Path, start_ns: int, end_ns: int, limit: float, rate_hz: float) -> Run:
    (path.parent / "fault.json").write_text(json.dumps({"start_ns": start_ns, "end_ns": end_ns}))
    statuses, stream = [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(
            topics=["/diagnostics", "/tail/voltage_cmd"]
        ):
            if channel.topic == "/diagnostics":
                for st in msg.status:
                    values = {kv.key: kv.value for kv in st.values}
                    statuses.append((message.log_time, st.name, values))
            elif len(msg.effort):
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                stream.append((message.log_time, stamp, np.asarray(msg.effort, dtype=float)))
    return Run(
        rec=read_recording(path),
        rate_hz=rate_hz,
        start_ns=start_ns,
        end_ns=end_ns,
        statuses=statuses,
        limit=limit,
        stream_log_ns=np.array([t for t, _, _ in stream], dtype=np.int64),
        stream_stamps_ns=np.array([k for _, k, _ in stream], dtype=np.int64),
        stream_V=np.array([v for _, _, v in stream]),
        faults=[(start_ns, end_ns)],
    )


# -- the link cut --------------------------------------------------------------------------------
def _namespace_env(profile: Path) -> dict[str, str]:
    """Inside a namespace: discovery on its subnet (only lo and the veth are there), UDPv4
    only; the test's random domain."""
    env = ros_env()
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
    env.pop("ROS_STATIC_PEERS", None)
    return env


def test_link_cut_between_namespaces(tmp_path, models, loop_rate):
    ok, why = netns_available()
    if not ok:
        pytest.skip(why)
    delete_leftovers()
    profile = tmp_path / "udpv4_only.xml"
    profile.write_text(udp_only_profile())
    env = _namespace_env(profile)
    nodes, pair = Nodes(tmp_path, loop_rate.node_params()), NetnsPair.create()
    out = tmp_path / "run.mcap"
    try:
        side = {name: pair.command(ns, []) for name, ns in (("a", "a"), ("b", "b"))}
        nodes.start("recorder_node", {"output": str(out)}, env, side["a"])
        nodes.start("controller_node", CONTROLLER, env, side["b"])
        nodes.start("plant_node", PLANT, env, side["a"])
        nodes.wait_started()
        time.sleep(FAULT_AT_S)
        down_ns = time.time_ns()
        pair.link("down", "b")  # the controller's end: namespace a keeps its own traffic
        assert pair.link_state("a") != "UP" and pair.link_state("b") == "DOWN"
        time.sleep(FAULT_S)
        asked_ns = time.time_ns()
        pair.link("up", "b")
        up_ns = pair.wait_up(down_at_ns=asked_ns)  # the link's return, as the kernel did it
        print(f"link up {(up_ns - asked_ns) * 1e-9:.3f} s after it was set up")
        nodes.finish()
    finally:
        nodes.cleanup()
        pair.delete()
        assert not pair.exists() and not set(pair.ns.values()) & set(list_namespaces())
    # the plant found the controller across the link before it started (else every check below
    # fails for a reason they do not name)
    assert "starting without" not in nodes.log("plant_node"), nodes.log("plant_node")
    run = _read_run(out, down_ns, up_ns, models.control.voltage_limit, loop_rate.rate_hz)
    # (i) the link carries the loop: no command at the plant's side during the cut, the plant
    # counted the misses, and held then zeroed its voltages.
    assert run.commands_logged(down_ns + 20_000_000, up_ns) == 0
    missed = float(run.status("plant_node", "missed_commands", after_ns=up_ns)) - float(
        run.status("plant_node", "missed_commands", before_ns=down_ns)
    )
    assert missed >= loop_rate.samples(0.9 * FAULT_S), missed
    t_down, t_up = run.first_sample_after(down_ns), run.first_sample_after(up_ns)
    m = run.rec.monitor
    cut = (m.stamps_ns > t_down + 50_000_000) & (m.stamps_ns < t_up)
    assert np.count_nonzero(cut) > loop_rate.samples(0.8) and not np.any(m.V[cut])
    assert run.rec.messages["/tail/sensors"] == loop_rate.samples(DURATION_S)  # a's side: intact
    # (ii) the plant applies answers again within 100 ms of the link's return, (iii) never beyond
    # the voltage limit, (iv) answers up to the end
    _check_recovery(run, at_the_plant=True)


# -- pauses on one machine -----------------------------------------------------------------------
def _faulted_run(
    tmp_path: Path, fault, limit: float, loop_rate, duration_s: float = DURATION_S
) -> Run:
    """A run of ``duration_s`` on one machine with ``fault(nodes, env)`` at FAULT_AT_S; it
    returns the fault's (start, end) wall times in ns."""
    env = ros_env()
    nodes = Nodes(tmp_path, loop_rate.node_params())
    out = tmp_path / "run.mcap"
    try:
        nodes.start("recorder_node", {"output": str(out)}, env)
        nodes.start("controller_node", CONTROLLER, env)
        nodes.start("plant_node", {**PLANT, "duration_s": duration_s}, env)
        nodes.wait_started()
        time.sleep(FAULT_AT_S)
        faults = fault(nodes, env)
        nodes.finish()
    finally:
        nodes.cleanup()
    faults = faults if isinstance(faults, list) else [faults]
    run = _read_run(out, faults[-1][0], faults[-1][1], limit, loop_rate.rate_hz)
    run.faults = faults
    return run


def _paused_run(
    tmp_path: Path, paused: str, limit: float, loop_rate, pauses: int = 1, duration_s=DURATION_S
) -> Run:
    """``paused`` stopped (SIGSTOP) for FAULT_S, ``pauses`` times, FAULT_AT_S apart."""

    def pause(nodes: Nodes, env: dict) -> list[tuple[int, int]]:
        pid, faults = nodes.procs[paused].pid, []
        for n in range(pauses):
            if n:
                time.sleep(FAULT_AT_S)
            stop_ns = time.time_ns()
            os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(FAULT_S)
            finally:
                cont_ns = time.time_ns()
                os.kill(pid, signal.SIGCONT)
            faults.append((stop_ns, cont_ns))
        return faults

    return _faulted_run(tmp_path, pause, limit, loop_rate, duration_s)


def test_paused_controller_answers_only_the_newest_samples(tmp_path, models, loop_rate):
    run = _paused_run(tmp_path, "controller_node", models.control.voltage_limit, loop_rate)
    # the pause was real: no answer came while the controller was stopped
    assert run.commands_logged(run.start_ns + 20_000_000, run.end_ns) == 0
    _check_recovery(run, backlog=True)
    # Bumpless: from the zeros the plant applied, the voltages ramp in; no step of the applied
    # voltages over the ramp beyond the largest of the steady loop's second before the pause
    # (the backlog once used the ramp up: 0 V to 600 V in one sample, against 246 V). Max
    # against max: the ramp's largest of ~30 steps exceeds the steady 99th percentile in about
    # a quarter of ramps that change nothing (one CI-like run: 106 V against 99 V).
    m, dt_ns = run.rec.monitor, int(1e9 / run.rate_hz)
    steps = np.abs(np.diff(m.V, axis=0)).max(axis=1)
    t_stop, t_end = run.first_sample_after(run.start_ns), run.first_sample_after(run.end_ns)
    stamps = m.stamps_ns[1:]
    steady = steps[(stamps > t_stop - 1_000_000_000) & (stamps < t_stop - 10 * dt_ns)]
    ramp = steps[
        (stamps >= t_end - 5 * dt_ns)
        & (stamps <= t_end + (round(RAMP_IN_S * run.rate_hz) + 10) * dt_ns)
    ]
    normal = float(steady.max())
    print(f"applied-voltage steps: steady largest {normal:.0f} V (99th percentile "
          f"{np.percentile(steady, 99):.0f} V), after the pause {ramp.max():.0f} V")  # fmt: skip
    assert ramp.max() <= normal, (ramp.max(), normal)


def test_paused_plant_trips_the_watchdog_and_control_resumes(tmp_path, models, loop_rate):
    """Three 1 s plant pauses in one run: each trips the watchdog (zeros on the command topic,
    its diagnostics say so), and each time the samples return the voltages ramp in out of the
    zeros (the measured fault: 0 -> 443 V and 0 -> 600 V in one sample)."""
    run = _paused_run(
        tmp_path, "plant_node", models.control.voltage_limit, loop_rate, pauses=3, duration_s=9.0
    )
    assert len(run.faults) == 3
    s = run.rec.sensors
    for start, end in run.faults:
        # no sample while the plant was stopped; the controller put zeros on the command topic
        assert not np.any((s.log_ns > start + 20_000_000) & (s.log_ns < end))
        zeros = (run.zero_commands_ns > start + 100_000_000) & (run.zero_commands_ns < end)
        assert np.count_nonzero(zeros) >= loop_rate.samples(0.5 * FAULT_S), run.summary()
        during = [
            v["watchdog"]
            for t, n, v in run.statuses
            if n == "controller_node" and "watchdog" in v and start < t < end + 500_000_000
        ]
        assert "tripped" in during, during  # its diagnostics said so while the plant was stopped
    assert run.status("controller_node", "watchdog", after_ns=run.end_ns + 1_000_000_000) == "ok"
    _check_recovery(run)


def test_lifecycle_deactivate_and_activate_ramp_in(tmp_path, models, loop_rate):
    """Deactivate the running controller through its lifecycle service, activate it 1 s later:
    the voltages go to zero and come back ramped in, control to the end."""

    def cycle(nodes: Nodes, env: dict) -> tuple[int, int]:
        out = run_script(LIFECYCLE_PROBE, env, "cycle", "/tail", str(FAULT_S), timeout=120)
        assert out["deactivate"] and out["activate"], out
        return out["deactivating_ns"], out["activating_ns"]

    run = _faulted_run(tmp_path, cycle, models.control.voltage_limit, loop_rate, 9.0)
    inactive = (run.stream_log_ns > run.start_ns + 300_000_000) & (run.stream_log_ns < run.end_ns)
    assert not np.any(run.stream_V[inactive]), "commands while inactive"  # the fault was real
    _check_recovery(run)


def test_a_restarted_controller_never_commands_beyond_the_rating(tmp_path, models, loop_rate):
    """The controller killed (SIGKILL) mid-run and started again 0.5 s later: the new one
    starts from rest, with its output ramped in, so no command beyond the rating reaches the
    topic (816 V were recorded after a restart when the plant alone clipped), and it controls
    again to the end."""

    def kill_and_restart(nodes: Nodes, env: dict) -> tuple[int, int]:
        kill_ns = time.time_ns()
        nodes.procs["controller_node"].kill()
        nodes.procs["controller_node"].wait(10)
        time.sleep(0.5)
        restart_ns = time.time_ns()
        nodes.start("controller_node", CONTROLLER, env)
        return kill_ns, restart_ns

    # A new controller process takes 1-3.3 s to start (measured): the run lasts long enough
    # for it to control over several seconds.
    run = _faulted_run(tmp_path, kill_and_restart, models.control.voltage_limit, loop_rate, 10.0)
    assert run.commands_logged(run.start_ns + 20_000_000, run.end_ns) == 0  # the kill was real
    checks = {
        "within the voltage limit": run.max_abs_voltage() <= run.limit * (1 + 1e-12),
        **_answered_as_before(run),
        **_bumpless_checks(run),  # the new process ramps in from the zeros the plant applied
    }
    _assert_all(run, checks)


def _check_recovery(
    run: Run, backlog: bool = False, bumpless: bool = True, at_the_plant: bool = False
) -> None:
    """After the fault: answers within RESUME_S (``at_the_plant``: applied by the plant, as
    :meth:`Run.applied_again_s` tells), (optionally) no backlog, the last second answered as the
    same run's steady second before the fault was (``_answered_as_before``), never beyond the
    voltage limit, and (``bumpless``) out of every fault's zeros without a bump; all checked,
    failures listed."""
    resume = run.applied_again_s() if at_the_plant else run.resume_delay_s()
    checks = {
        f"resumed within {RESUME_S:g} s": resume <= RESUME_S,
        **_answered_as_before(run),
        "within the voltage limit": run.max_abs_voltage() <= run.limit * (1 + 1e-12),
    }
    if backlog:
        checks[f"backlog <= {MAX_BACKLOG}"] = run.backlog() <= MAX_BACKLOG
    if bumpless:
        checks.update(_bumpless_checks(run))
    _assert_all(run, checks)


def _answered_as_before(run: Run) -> dict[str, bool]:
    """Control goes on to the end as it went before the fault: of the last second's samples at
    least ANSWERED_AT_END of the fraction the steady second before the fault had answered, and
    no unanswered stretch longer than the watchdog time (MAX_GAP_AT_END_PERIODS) or, on a
    loaded machine, twice the steady second's longest. Judged against the same run, not an
    absolute health line, so that a slower or busier machine tests the same thing."""
    before = run.answered_before_the_fault()
    max_gap_s = max(
        MAX_GAP_AT_END_PERIODS / run.rate_hz, 2 * run.longest_unanswered_before_the_fault_s()
    )
    return {
        f"answered >= {ANSWERED_AT_END:g} x {before:.3f} of the last second": (
            run.answered_in_last_second() >= ANSWERED_AT_END * before
        ),
        f"no stretch of the last second > {max_gap_s:g} s unanswered": (
            run.longest_unanswered_in_last_second_s() <= max_gap_s
        ),
    }


def _bumpless_checks(run: Run) -> dict[str, bool]:
    """Each fault's step out of the zeros and the largest step after it (:meth:`Run.bumpless`)."""
    checks = {}
    for n, b in enumerate(run.bumpless(run.faults), 1):
        p99 = b["steady_p99_V"]
        print(f"fault {n}: out of the zeros {b['out_of_zeros']:.2f}, largest step after "
              f"{b['largest_after']:.2f} x the steady p99 step {p99:.0f} V")  # fmt: skip
        checks[f"fault {n} out of the zeros {b['out_of_zeros']:.2f} <= {OUT_OF_ZEROS:g} x p99"] = (
            b["out_of_zeros"] <= OUT_OF_ZEROS
        )
        checks[f"fault {n} largest step {b['largest_after']:.2f} <= {LARGEST_AFTER:g} x p99"] = (
            b["largest_after"] <= LARGEST_AFTER
        )
    return checks


def _assert_all(run: Run, checks: dict[str, bool]) -> None:
    """Every check true, else one failure listing those that are not, with the measurements."""
    print(f"measured: {run.summary()}")  # shown with pytest -s / -rA
    failed = [what for what, ok in checks.items() if not ok]
    assert not failed, f"not {', not '.join(failed)}: {run.summary()}"
