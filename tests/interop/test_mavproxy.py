#!/usr/bin/env python3
"""Interop with MAVProxy (PyPI), non-interactive: it connects to the daemon and arms it.

Usage: python3 tests/interop/test_mavproxy.py path/to/scratchteam

Starts `scratchteam fly` (monotonic clock) and `scratchteam sitl --realtime` on free ports,
then the recipe of docs/operations.md:

    mavproxy.py --master=udpout:127.0.0.1:<daemon gcs port> --mav20 --source-system=255 \
        --target-system=1 --target-component=191 --non-interactive --cmd="arm throttle"

MAVProxy must see the daemon's heartbeat (1/191) and get COMMAND_ACK ACCEPTED for the ARM
(the daemon's offboard handshake with the shim behind it); its telemetry log must hold the
daemon's heartbeat armed and ACTIVE (MAV_MODE_FLAG_SAFETY_ARMED while it flies). Then
MAVProxy is stopped and pymavlink, on the shim's ground-station port, fails robot 7's motor
at the shim (PX4's MAV_CMD_INJECT_FAILURE): the daemon, which still commands that robot,
must report it from PX4's ESC telemetry (STATUSTEXT "robot 7: motor at 0 rpm while
commanded ...", once, and `dead_motor_reports` in its flight report). A plain DISARM in
the air is refused. Then the flight modes as a PX4 user sets them: the daemon's heartbeat
is a PX4 vehicle's, so pymavlink knows PX4's modes, and `set_mode("LOITER")` (PX4's HOLD)
holds the team and `set_mode("LAND")` lands it, while a MAVProxy on the daemon's port
shows "Mode LOITER", "Mode LAND", then (landed, disarmed) "Mode LOITER" again. The
pymavlink station heartbeats throughout and so is the operator, the one the daemon ACKs;
MAVProxy, started after it, is a listener that gets the daemon's heartbeats. The shim's
summary has no crash. (MAVProxy 1.8.75's own `mode LAND` cannot be the sender: with
pymavlink 2.4.50 it fails in the client for any PX4 vehicle, "ERROR in command ['LAND']:
required argument is not a float", as its mode table's tuple goes out as param1.) The
daemon exits cleanly on SIGTERM.
Exit status 0 on success; an AssertionError (status 1) names what failed.
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import time

from common import Processes, command_until_ack, fly_args, free_port, sitl_args
from pymavlink import mavutil

ROBOT = 7


def wait_for(path, words, timeout):
    """Until the file at `path` holds every one of `words`; its text."""
    deadline = time.time() + timeout
    text = ""
    while time.time() < deadline:
        with open(path) as f:
            text = f.read()
        if all(w in text for w in words):
            return text
        time.sleep(0.2)
    raise AssertionError(f"{words} not all in {path} within {timeout} s")


def fail_at_the_shim(port, robot):
    """As a ground station on the shim's port: MAV_CMD_INJECT_FAILURE (motor off) to the
    PX4 face 1/1, its result."""
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
    assert hb is not None and hb.get_srcSystem() == 1, f"the shim's heartbeat: {hb}"
    gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_INJECT_FAILURE, 0,
                              101, 1, robot, 0, 0, 0, 0)
    deadline = time.time() + 5
    while time.time() < deadline:
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack is not None and ack.command == mavutil.mavlink.MAV_CMD_INJECT_FAILURE:
            return ack.result
    raise AssertionError("no ACK for the shim's failure injection")


def disarm(port):
    """A one-shot pymavlink ground station: a plain DISARM, its ACK's result."""
    ack, _ = command_until_ack(port, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                               [0, 0], deadline_s=10)
    return ack.result


class Operator:
    """A pymavlink ground station on the daemon's port that stays the operator: it sends
    a GCS heartbeat every 0.5 s from a thread of its own, so it keeps the link's reply
    peer (where the daemon's ACKs go; a station heard within 2 s keeps it) while another
    ground station, here a MAVProxy showing the modes, only listens (docs/security.md,
    "Where a link sends: the peer rule")."""

    def __init__(self, port):
        import threading
        self.gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                              source_component=190)
        self.stop = threading.Event()
        self.beat = threading.Thread(target=self._beat, daemon=True)
        self.beat.start()

    def _beat(self):
        while not self.stop.is_set():
            self.gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.stop.wait(0.5)

    def wait_for_vehicle(self, timeout=10):
        """Until the daemon's heartbeat, a PX4 vehicle's, is in."""
        deadline = time.time() + timeout
        px4 = mavutil.mavlink.MAV_AUTOPILOT_PX4
        while True:
            assert time.time() < deadline, "no PX4 vehicle heartbeat from the daemon"
            hb = self.gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.get_srcComponent() == 191 and hb.autopilot == px4:
                break
        self.gcs.target_system, self.gcs.target_component = 1, 191
        assert self.gcs.field("HEARTBEAT", "autopilot") == px4  # pymavlink takes PX4's modes

    def set_mode(self, mode, timeout=10):
        """`set_mode(mode)` by PX4's mode name, as MAVProxy's `mode` means to send it
        (MAV_CMD_DO_SET_MODE, custom main and sub mode); the ACK's result."""
        self.gcs.set_mode(mode)
        deadline = time.time() + timeout
        while time.time() < deadline:
            ack = self.gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if ack is not None and ack.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE:
                return ack.result
        raise AssertionError(f"no ACK for set_mode({mode})")

    def close(self):
        self.stop.set()
        self.beat.join()
        self.gcs.close()


def main():
    exe = os.path.abspath(sys.argv[1])
    t_start = time.time()
    work = tempfile.mkdtemp(prefix="scratchteam-mavproxy-")
    offboard, daemon_gcs, shim_gcs = free_port(), free_port(), free_port()
    with Processes(work) as procs:
        daemon = procs.start("daemon", fly_args(exe, offboard, daemon_gcs) + [
            "--clock", "monotonic", "--summary", os.path.join(work, "daemon.json")])
        time.sleep(1.0)  # the daemon's start-up checks, then it binds its ports
        sitl = procs.start("sitl", sitl_args(exe, offboard) + [
            "--gcs", f"udpout:127.0.0.1:{shim_gcs}", "--out", os.path.join(work, "sitl")])

        recipe = ["mavproxy.py", f"--master=udpout:127.0.0.1:{daemon_gcs}", "--mav20",
                  "--source-system=255", "--target-system=1", "--target-component=191",
                  "--non-interactive", f"--state-basedir={work}", "--cmd=arm throttle"]
        mavproxy = procs.start("mavproxy", recipe, stdin=subprocess.DEVNULL, cwd=work)
        text = wait_for(procs.log("mavproxy"), ["COMPONENT_ARM_DISARM: ACCEPTED"], 30)
        lines = [ln for ln in text.splitlines() if "ARM" in ln]
        print(f"mavproxy: {lines}")
        t_armed = time.time() - t_start
        time.sleep(2.5)  # two more daemon heartbeats into MAVProxy's telemetry log
        mavproxy.send_signal(signal.SIGTERM)
        try:
            mavproxy.wait(timeout=10)
        except subprocess.TimeoutExpired:
            mavproxy.kill()
            mavproxy.wait()
        print(f"mavproxy: armed the daemon {t_armed:.1f} s after start")
        # The daemon's heartbeat as MAVProxy recorded it: armed and ACTIVE while it flies.
        tlog = mavutil.mavlink_connection(os.path.join(work, "mav.tlog"))
        beats = []
        while True:
            m = tlog.recv_match(type="HEARTBEAT")
            if m is None:
                break
            if (m.get_srcSystem(), m.get_srcComponent()) == (1, 191):
                beats.append((m.base_mode, m.system_status))
        armed = [b for b in beats
                 if b[0] & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                 and b[1] == mavutil.mavlink.MAV_STATE_ACTIVE]
        print(f"mavproxy tlog: {len(beats)} daemon heartbeats, {len(armed)} armed + ACTIVE")
        assert armed, f"the daemon's heartbeat says armed while flying: {beats}"

        r = fail_at_the_shim(shim_gcs, ROBOT)
        assert r == mavutil.mavlink.MAV_RESULT_ACCEPTED, f"shim INJECT_FAILURE: result {r}"
        t_fail = time.time()
        notice = f"robot {ROBOT}: motor at 0 rpm while commanded"
        wait_for(procs.log("daemon"), [notice], 5)
        print(f"daemon: noticed the shim's motor failure of robot {ROBOT} after "
              f"{time.time() - t_fail:.2f} s")

        # In the air a plain DISARM is refused (it would drop the payload).
        r = disarm(daemon_gcs)
        assert r == mavutil.mavlink.MAV_RESULT_DENIED, f"DISARM in the air: result {r}"

        # The flight modes, as on PX4: HOLD, then LAND, shown by MAVProxy. The operator
        # takes the reply peer once the one-shot DISARM station has been silent for the
        # 2 s hold; MAVProxy then starts as a listener.
        operator = Operator(daemon_gcs)
        operator.wait_for_vehicle()
        time.sleep(2.5)
        recipe[-1] = "--cmd=status"
        recipe[-2] = f"--state-basedir={os.path.join(work, 'modes')}"
        os.makedirs(os.path.join(work, "modes"))
        shown = procs.start("mavproxy_modes", recipe, stdin=subprocess.DEVNULL, cwd=work)
        wait_for(procs.log("mavproxy_modes"), ["Mode OFFBOARD"], 30)
        r = operator.set_mode("LOITER")
        assert r == mavutil.mavlink.MAV_RESULT_ACCEPTED, f"mode HOLD: result {r}"
        wait_for(procs.log("mavproxy_modes"), ["Mode LOITER"], 5)
        t_land = time.time()
        r = operator.set_mode("LAND")
        assert r == mavutil.mavlink.MAV_RESULT_ACCEPTED, f"mode LAND: result {r}"
        wait_for(procs.log("mavproxy_modes"), ["Mode LAND"], 5)
        wait_for(procs.log("daemon"), ["landed at z", "PX4 acknowledged the disarm"], 20)
        print(f"daemon: landed and disarmed {time.time() - t_land:.1f} s after mode LAND")
        time.sleep(1.5)  # a heartbeat on the ground
        operator.close()
        shown.send_signal(signal.SIGTERM)
        shown.wait(timeout=10)
        modes = [ln.strip() for ln in open(procs.log("mavproxy_modes")) if "Mode " in ln]
        print(f"mavproxy showed: {modes}")
        assert modes[-1].endswith("Mode LOITER"), f"HOLD on the ground: {modes}"
        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=10) == 0, "daemon exit status"
        with open(os.path.join(work, "daemon.json")) as f:
            dead = json.load(f)["dead_motor_reports"]
        assert dead == {str(ROBOT): 1}, f"dead_motor_reports: {dead}"
        sitl.send_signal(signal.SIGTERM)
        sitl.wait(timeout=10)
        with open(os.path.join(work, "sitl", "summary.json")) as f:
            summary = json.load(f)
        assert summary["survived"], f"the shim's summary: {summary}"
        print(f"mavproxy interop OK in {time.time() - t_start:.1f} s ({work})")


if __name__ == "__main__":
    main()
