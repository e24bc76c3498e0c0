#!/usr/bin/env python3
"""Interop with a third-party MAVLink stack (pymavlink, PyPI).

Usage: python3 tests/interop/test_pymavlink.py path/to/scratchteam

Starts `scratchteam fly` (monotonic clock) and `scratchteam sitl --realtime` on free
ports, then, with pymavlink only:
  * on the shim's ground-station port: HEARTBEAT of the PX4 face (autopilot PX4, 1/1) and
    the ATTITUDE_QUATERNION and LOCAL_POSITION_NED streams;
  * on the daemon's ground-station port: its HEARTBEAT (1/191: the team as one PX4
    vehicle, autopilot PX4, DECAROTOR for the L-shape's ten robots, mode HOLD), ARM
    -> COMMAND_ACK ACCEPTED (offboard handshake with the shim), MAV_CMD_INJECT_FAILURE
    (motor, off, robot 7) -> COMMAND_ACK ACCEPTED;
  * after about 10 s the daemon is disarmed and stopped (SIGTERM) and its .tlog is read with
    pymavlink's mavlogdump: HEARTBEAT and motor-message counts must match the rates
    (daemon 1 Hz per link, PX4 1 Hz, motor messages 200 Hz per actuator group).
Exit status 0 on success; an AssertionError (status 1) names what failed.
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter

from common import Processes, fly_args, free_port, sitl_args
from pymavlink import mavutil

FLIGHT_S = 10.0
ROBOT = 7


def wait_msg(conn, types, timeout, cond=lambda m: True):
    deadline = time.time() + timeout
    while time.time() < deadline:
        m = conn.recv_match(type=types, blocking=True, timeout=0.2)
        if m is not None and cond(m):
            return m
    raise AssertionError(f"no {types} within {timeout} s")


def command(conn, cmd, p1=0, p2=0, p3=0, timeout=8.0):
    conn.mav.command_long_send(1, 191, cmd, 0, p1, p2, p3, 0, 0, 0, 0)
    ack = wait_msg(conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd)
    return ack.result


def dump_counts(tlog):
    """Message counts per (type, source) and per actuator group, from mavlogdump."""
    out = subprocess.run(
        [sys.executable, "-m", "pymavlink.tools.mavlogdump", "--format", "json", "--show-source", tlog],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "MAVLINK20": "1"},
    ).stdout
    counts = Counter()
    stamps = []
    for line in out.splitlines():
        line = line.strip()
        if not line.startswith("{"):
            continue
        rec = json.loads(line)
        meta, data = rec["meta"], rec["data"]
        src = (meta.get("srcSystem"), meta.get("srcComponent"))
        counts[(meta["type"], src)] += 1
        stamps.append(meta["timestamp"])
        if meta["type"] == "SET_ACTUATOR_CONTROL_TARGET":
            counts[("group", data["group_mlx"])] += 1
    return counts, (max(stamps) - min(stamps)) if stamps else 0.0


def main():
    exe = os.path.abspath(sys.argv[1])
    t_start = time.time()
    work = tempfile.mkdtemp(prefix="scratchteam-interop-")
    offboard, daemon_gcs, shim_gcs = free_port(), free_port(), free_port()
    tlog = os.path.join(work, "flight.tlog")
    csv = os.path.join(work, "controller.csv")
    shim_tlog = os.path.join(work, "sitl.tlog")
    with Processes(work) as procs:
        daemon = procs.start("daemon", fly_args(exe, offboard, daemon_gcs) + [
            "--clock", "monotonic", "--tlog", tlog, "--controller-csv", csv,
            "--summary", os.path.join(work, "daemon.json")])
        # The GCS links first, so nothing the shim sends is missed.
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{shim_gcs}", source_system=255,
                                         source_component=190)
        dgcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{daemon_gcs}", source_system=255,
                                          source_component=190)
        time.sleep(1.0)  # the daemon's start-up checks, then it binds its ports
        sitl = procs.start("sitl", sitl_args(exe, offboard) + [
            "--gcs", f"udpout:127.0.0.1:{shim_gcs}",
            "--out", os.path.join(work, "sitl"), "--tlog", shim_tlog])

        # --- the shim's ground-station face
        hb = wait_msg(gcs, "HEARTBEAT", 10,
                      lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4, hb
        att = wait_msg(gcs, "ATTITUDE_QUATERNION", 5)
        assert abs(att.q1 ** 2 + att.q2 ** 2 + att.q3 ** 2 + att.q4 ** 2 - 1) < 1e-3, att
        pos = wait_msg(gcs, "LOCAL_POSITION_NED", 5)
        assert abs(pos.z + 2.0) < 0.5, f"hovering at 2 m (NED z = -2): {pos}"
        print(f"shim: HEARTBEAT autopilot PX4, ATTITUDE_QUATERNION, LOCAL_POSITION_NED z={pos.z:.2f}")

        # --- the daemon's ground-station link (udpin on its side: speak first)
        deadline = time.time() + 10
        hb = None
        while hb is None and time.time() < deadline:
            dgcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = dgcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.2)
            if hb is not None and hb.get_srcComponent() != 191:
                hb = None
        assert hb is not None, "no daemon HEARTBEAT"
        assert hb.type == mavutil.mavlink.MAV_TYPE_DECAROTOR, hb
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4, hb
        assert mavutil.mode_string_v10(hb) == "LOITER", hb  # PX4's HOLD, not flying
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 191, hb
        print("daemon: HEARTBEAT 1/191, a PX4 DECAROTOR in HOLD")

        r = command(dgcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, p1=1, timeout=10)
        assert r == mavutil.mavlink.MAV_RESULT_ACCEPTED, f"ARM: result {r}"
        print("daemon: ARM accepted (offboard handshake done)")
        # Fly 2 s on all robots before the failure, so the record shows both.
        t_fly = time.time()
        while time.time() - t_fly < 2.0:
            dgcs.recv_match(blocking=True, timeout=0.2)
        r = command(dgcs, mavutil.mavlink.MAV_CMD_INJECT_FAILURE, p1=101, p2=1, p3=ROBOT)
        assert r == mavutil.mavlink.MAV_RESULT_ACCEPTED, f"INJECT_FAILURE: result {r}"
        print(f"daemon: INJECT_FAILURE robot {ROBOT} accepted")

        # Fly on to about FLIGHT_S of daemon lifetime, keeping the GCS link alive.
        while time.time() - t_start < FLIGHT_S + 1.0:
            dgcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            gcs.recv_match(blocking=True, timeout=0.5)
            dgcs.recv_match(blocking=True, timeout=0.5)
        # Disarm first: SIGTERM in flight lands the team before the daemon exits
        # (docs/safety.md); on the ground it stops at once. In the air a plain DISARM is
        # refused (the payload would fall); PX4's force flag (param2 21196) overrides it.
        r = command(dgcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, p1=0)
        assert r == mavutil.mavlink.MAV_RESULT_DENIED, f"DISARM in the air: result {r}"
        r = command(dgcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, p1=0, p2=21196)
        assert r == mavutil.mavlink.MAV_RESULT_ACCEPTED, f"forced DISARM: result {r}"
        print("daemon: DISARM denied in the air, forced DISARM accepted")
        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=10) == 0, "daemon exit status"
        sitl.send_signal(signal.SIGTERM)
        sitl.wait(timeout=10)

        # --- the daemon's tlog, read by mavlogdump
        counts, span = dump_counts(tlog)
        daemon_hb = counts[("HEARTBEAT", (1, 191))]
        px4_hb = counts[("HEARTBEAT", (1, 1))]
        motor = counts[("SET_ACTUATOR_CONTROL_TARGET", (1, 191))]
        groups = sorted(k[1] for k in counts if k[0] == "group")
        odom = counts[("ODOMETRY", (200, 197))]
        print(f"tlog: {span:.1f} s, daemon HEARTBEAT {daemon_hb}, PX4 HEARTBEAT {px4_hb}, "
              f"SET_ACTUATOR_CONTROL_TARGET {motor} (groups {groups}: "
              f"{[counts[('group', g)] for g in groups]}), ODOMETRY {odom}, "
              f"COMMAND_LONG {sum(v for k, v in counts.items() if k[0] == 'COMMAND_LONG')}, "
              f"COMMAND_ACK {sum(v for k, v in counts.items() if k[0] == 'COMMAND_ACK')}")
        assert 8.0 <= span <= 15.0, f"tlog spans {span:.1f} s"
        # The shim starts ~1 s after the daemon; the PX4 link then lasts span - ~1 s.
        px4_s = span - 1.0
        # 1 Hz on each of the 2 links (the GCS link from its first heartbeat on).
        assert 0.7 * 2 * px4_s <= daemon_hb <= 2 * span + 3, f"daemon heartbeats {daemon_hb}"
        # 1 Hz plus one per change of armed flag / mode.
        assert 0.8 * px4_s <= px4_hb <= span + 6, f"PX4 heartbeats {px4_hb}"
        assert len(groups) == 2, f"10 robots, 8 controls per group: groups {groups}"
        for g in groups:
            n = counts[("group", g)]
            assert 150 * (px4_s - 0.5) <= n <= 205 * span, f"group {g}: {n} motor messages"
        assert odom >= 150 * (px4_s - 0.5), f"ODOMETRY {odom}"
        assert counts[("COMMAND_LONG", (255, 190))] >= 2, "the GCS commands are recorded"

        # --- the controller record: rows while flying, robot 7 failed after the injection
        with open(csv) as f:
            header = f.readline().strip().split(",")
            rows = [line.strip().split(",") for line in f if line.strip()]
        assert len(rows) > 200 * 3, f"controller.csv: {len(rows)} rows"
        fi = header.index(f"failed_{ROBOT}")
        assert rows[-1][fi] == "1" and rows[0][fi] == "0", "failed flag of robot 7"
        print(f"controller.csv: {len(rows)} rows, {len(header)} columns")
        # The shim's own tlog is readable too.
        scounts, sspan = dump_counts(shim_tlog)
        print(f"sitl tlog: {sspan:.1f} s, {sum(scounts.values())} messages")
        assert scounts[("HEARTBEAT", (1, 1))] >= 5
        print(f"interop OK in {time.time() - t_start:.1f} s ({work})")


if __name__ == "__main__":
    main()
