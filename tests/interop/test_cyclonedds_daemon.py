#!/usr/bin/env python3
"""A CycloneDDS subscriber (PyPI, not the project's code) listens to a flying daemon.

Usage: python3 tests/interop/test_cyclonedds_daemon.py path/to/scratchteam

Inside a network namespace with only loopback (set up by importing test_cyclonedds,
which re-runs this script there), three processes and a third-party reader:

- `scratchteam sitl --px4 dds --realtime`: the plant, PX4's DDS face (vehicle_status,
  vehicle_control_mode, acks; ActuatorMotors in) and the MAVLink sensor/mocap streams;
- `scratchteam fly --px4 dds --clock link`: the daemon, ticking on the shim's 200 Hz IMU;
- a ground station (pymavlink) that arms the daemon over MAVLink;
- CycloneDDS readers of rt/fmu/in/actuator_motors and rt/fmu/in/offboard_control_mode
  with PX4's type names and reader QoS.

Checks: once armed, actuator_motors samples of type px4_msgs::msg::dds_::ActuatorMotors_
arrive at >= 150 Hz and decode (10 robots on Motor 1..10 in [0, 1], Motor 11 and 12 NaN),
and the heartbeat at 15-25 Hz (with every 10th tick in flight). Then the shim is stopped (SIGSTOP): the daemon's control loop
has no tick any more, and within one tick (5 ms, plus 15 ms for the reader's polling and
the scheduler) neither heartbeat nor motors arrive. First, a daemon for PX4 1.18 against
the shim's 1.16 face must refuse at start-up (message_format_request/response: the hash
of a message that changed). Last, the daemon itself is frozen (SIGSTOP): the shim, as PX4
would, leaves offboard and disarms when the last heartbeat is COM_OF_LOSS_T (0.3 s here)
old. Exit status 0 on success.
"""

import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

import test_cyclonedds as px4  # (enters the loopback namespace)
from common import command_until_ack, fly_args, free_port, rate, sitl_args

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.sub import DataReader, InvalidSample  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

ROBOTS = 10
TICK_S = 0.005
STOP_SLACK_S = 0.015
MEASURE_S = 3.0
COM_OF_LOSS_T = 0.3
# The shim checks the stream every control period in flight; the status goes out at once.
LOSS_SLACK_S = 0.1


class Listener:
    """The third-party subscriber: receipt times and every motor sample's controls."""

    def __init__(self):
        c = px4.CLASSES["1.16"]
        dp = DomainParticipant(0)
        qos = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(64))
        self.motors = DataReader(dp, Topic(dp, "rt/fmu/in/actuator_motors", c["ActuatorMotors"]), qos=qos)
        self.heartbeat = DataReader(dp, Topic(dp, "rt/fmu/in/offboard_control_mode", c["OffboardControlMode"]), qos=qos)
        self.status = DataReader(dp, Topic(dp, "rt/fmu/out/vehicle_status_v1", c["VehicleStatus"]), qos=qos)
        self.log = {"motors": [], "heartbeat": [], "status": []}
        self.bad = []
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            now = time.time()
            for m in self.motors.take(N=256):
                if isinstance(m, InvalidSample):
                    continue
                self.log["motors"].append(now)
                ours, rest = m.control[:ROBOTS], m.control[ROBOTS:]
                nan_off = all(math.isnan(x) for x in ours)  # the stop sample: every motor NaN
                if not nan_off and not (all(0.0 <= x <= 1.0 for x in ours) and all(math.isnan(x) for x in rest)):
                    self.bad.append(list(m.control))
            for st in self.status.take(N=256):
                if not isinstance(st, InvalidSample):
                    self.log["status"].append((now, st.nav_state, st.arming_state))
            for h in self.heartbeat.take(N=256):
                if isinstance(h, InvalidSample):
                    continue
                self.log["heartbeat"].append(now)
                if not h.direct_actuator:
                    self.bad.append(f"heartbeat without direct_actuator: {h}")
            time.sleep(0.0005)


def arm(gcs_port, deadline_s):
    """Arms the daemon as a ground station would; returns the time of the ACCEPTED ack."""
    _, gcs = command_until_ack(gcs_port, 400, [1], deadline_s, done=lambda ack: ack.result == 0)
    return time.time(), gcs


def check_release_mismatch(binary):
    """A daemon for 1.18 against a PX4 (the shim) of 1.16 refuses at start-up."""
    px4_port = free_port()
    shim = subprocess.Popen(
        sitl_args(binary, px4_port, skip_scenario_failures=False)
        + ["--px4", "dds", "--px4-release", "1.16"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        fly = subprocess.run(
            fly_args(binary, px4_port)
            + ["--clock", "link", "--px4", "dds", "--px4-release", "1.18"],
            capture_output=True, text=True, timeout=30)
    finally:
        shim.send_signal(signal.SIGINT)
        shim.wait(timeout=10)
    err = fly.stderr.strip().splitlines()[-1] if fly.stderr.strip() else ""
    print(f"cyclonedds: a daemon for another release refuses: {err}")
    assert fly.returncode != 0, "the daemon started against another release's layouts"
    assert "does not match" in err and "PX4 1.18" in err, err


class Session:
    """The shim (realtime, DDS face), the daemon (DDS, link clock) and the listener."""

    def __init__(self, binary, name, shim_extra=()):
        self.out = tempfile.mkdtemp(prefix=f"cyclonedds_daemon_{name}_")
        px4_port, self.gcs_port = free_port(), free_port()
        dds = ["--px4", "dds", "--px4-release", "1.16"]
        self.listener = Listener()
        self.thread = threading.Thread(target=self.listener.run, daemon=True)
        self.thread.start()
        self.daemon = subprocess.Popen(
            fly_args(binary, px4_port, self.gcs_port) + ["--clock", "link"] + dds,
            stdout=open(os.path.join(self.out, "daemon.log"), "w"), stderr=subprocess.STDOUT)
        time.sleep(0.3)
        self.shim = subprocess.Popen(
            sitl_args(binary, px4_port) + dds + list(shim_extra),
            stdout=open(os.path.join(self.out, "sitl.log"), "w"), stderr=subprocess.STDOUT)

    def close(self):
        self.listener.stop.set()
        self.thread.join()
        for p in (self.daemon, self.shim):
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
                p.send_signal(signal.SIGINT)
        for p in (self.daemon, self.shim):
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        print(f"cyclonedds: logs in {self.out}")


def check_rate_and_stop(binary):
    s = Session(binary, "rate")
    try:
        armed_at, _gcs = arm(s.gcs_port, deadline_s=30.0)
        log = s.listener.log
        t0 = armed_at + 0.3
        time.sleep(0.3 + MEASURE_S)
        t1 = time.time()
        motors_hz, hb_hz = rate(log["motors"], t0, t1), rate(log["heartbeat"], t0, t1)
        print(f"cyclonedds: from the flying daemon, actuator_motors {motors_hz:.1f} Hz, "
              f"offboard_control_mode {hb_hz:.1f} Hz over {t1 - t0:.2f} s")
        assert not s.listener.bad, f"samples that do not decode as expected: {s.listener.bad[:3]}"
        assert motors_hz >= px4.RATE_MIN_HZ, f"actuator_motors at {motors_hz:.1f} Hz"
        lo, hi = px4.FLYING_HEARTBEAT_HZ
        assert lo <= hb_hz <= hi, f"offboard_control_mode at {hb_hz:.1f} Hz in flight"

        # The tick source goes away: the daemon's control loop has nothing to run on.
        os.kill(s.shim.pid, signal.SIGSTOP)
        stopped_at = time.time()
        time.sleep(1.0)
        assert s.daemon.poll() is None, "the daemon must still be running (only its loop lost its ticks)"
        late = max(log["heartbeat"][-1], log["motors"][-1]) - stopped_at
        after = sum(1 for t in log["heartbeat"] if t > stopped_at)
        print(f"cyclonedds: last sample {1000 * late:.1f} ms after the tick source stopped "
              f"({after} heartbeat(s) after it)")
        assert late <= TICK_S + STOP_SLACK_S, f"samples {1000 * late:.1f} ms after the control loop lost its ticks"
    finally:
        s.close()


def check_offboard_loss(binary):
    """The daemon freezes (SIGSTOP): the shim, like PX4, leaves offboard and disarms once
    the last heartbeat is COM_OF_LOSS_T old."""
    s = Session(binary, "loss", shim_extra=["--com-of-loss-t", str(COM_OF_LOSS_T)])
    try:
        arm(s.gcs_port, deadline_s=30.0)
        time.sleep(1.0)
        log = s.listener.log
        os.kill(s.daemon.pid, signal.SIGSTOP)
        time.sleep(COM_OF_LOSS_T + 1.0)
        last_hb = log["heartbeat"][-1]
        left = [t for t, nav, armed in log["status"] if t > last_hb and (nav != 14 or armed != 2)]
        assert left, f"the shim stayed in offboard, armed, after the heartbeat stopped: {log['status'][-3:]}"
        after = left[0] - last_hb
        print(f"cyclonedds: the shim left offboard {after:.3f} s after the last heartbeat "
              f"(COM_OF_LOSS_T {COM_OF_LOSS_T} s)")
        assert COM_OF_LOSS_T <= after <= COM_OF_LOSS_T + LOSS_SLACK_S, f"offboard loss after {after:.3f} s"
    finally:
        s.close()


def main():
    binary = os.path.abspath(sys.argv[1])
    check_release_mismatch(binary)
    check_rate_and_stop(binary)
    check_offboard_loss(binary)
    print("cyclonedds daemon interop: ok")


if __name__ == "__main__":
    main()
