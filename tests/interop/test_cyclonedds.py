#!/usr/bin/env python3
"""Interop with a third-party DDS stack: CycloneDDS (PyPI) as a fake PX4 v1.16 and v1.18.

Usage: python3 tests/interop/test_cyclonedds.py path/to/offboard_stream

The script re-runs itself in a network namespace that has only loopback (`unshare -n`,
or `unshare -rn` without root), with lo up and multicast on, so DDS discovery never
leaves the machine. There, with CycloneDDS and the px4_msgs types written below
(PX4's type names `px4_msgs::msg::dds_::<Type>_`, PX4's QoS: its readers BEST_EFFORT +
VOLATILE, its writers BEST_EFFORT + TRANSIENT_LOCAL), it plays PX4's side:
publishes rt/fmu/out/vehicle_status_v<N> and vehicle_control_mode, reads
rt/fmu/in/offboard_control_mode, vehicle_command and actuator_motors, answers
DO_SET_MODE(offboard) and ARM with rt/fmu/out/vehicle_command_ack and switches its state.

Run 1 (`--stall-after`): the 200 Hz gate streams, engages, and then its control loop
stops. Checks: the mode switch comes after >= 1 s of heartbeat as received here (the gate
counts from the DDS match of PX4's reader); no ActuatorMotors before
PX4 is in offboard with allocation off; every sample decodes with the expected controls
(robot r = 0.1 (r+1) on Motor r+1, NaN elsewhere); motors arrive at >= 150 Hz, the
heartbeat in flight at 15-25 Hz (with every 10th tick); nothing arrives later than 20 ms
after the last tick.
It also asks for the message formats first (message_format_request/response; the fake
answers with PX4's hash of the field lines below): all must agree.
Run 2, for v1.16 and again for v1.18 (other VehicleStatus and VehicleControlMode
layouts, vehicle_status_v4, vehicle_command_ack_v1): the fake PX4 leaves offboard (nav_state 4, allocation on) while the gate flies.
Checks: the gate reports the stop and nothing arrives later than 100 ms after the change.
Run 3: the fake answers a wrong hash for VehicleControlMode: the example must refuse
with an error naming the message, the release, both hashes, before any heartbeat.
Exit status 0 on success; an AssertionError names what failed.
"""

import json
import math
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from types import new_class

from common import rate

NETNS_FLAG = "PX4DDS_INTEROP_NETNS"
ROBOTS = 4
RATE_MIN_HZ = 150.0
# In flight the heartbeat goes with every 10th tick (px4dds::stream::FLYING_HEARTBEAT_EVERY):
# 20 Hz at the 200 Hz loop, ten times the 2 Hz PX4 asks for; before the arm step with every tick.
FLYING_HEARTBEAT_HZ = (15.0, 25.0)
STALL_SLACK_S = 0.020
LEAVE_SLACK_S = 0.100


def enter_loopback_netns():
    if os.environ.get(NETNS_FLAG) == "1":
        subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
        subprocess.run(["ip", "link", "set", "lo", "multicast", "on"], check=True)
        subprocess.run(["ip", "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)
        links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True, check=True).stdout
        names = [line.split(":")[1].strip() for line in links.splitlines()]
        assert names == ["lo"], f"the namespace must have only loopback, has {names}"
        return
    unshare = ["unshare", "-n"] if os.geteuid() == 0 else ["unshare", "-rn"]
    env = dict(os.environ, **{NETNS_FLAG: "1"})
    sys.exit(subprocess.run(unshare + [sys.executable] + sys.argv, env=env).returncode)


enter_loopback_netns()
os.environ["CYCLONEDDS_URI"] = (
    "<CycloneDDS><Domain id='any'><General><Interfaces>"
    "<NetworkInterface name='lo' multicast='true'/></Interfaces></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex><Peers><Peer address='127.0.0.1'/></Peers>"
    "</Discovery></Domain></CycloneDDS>"
)

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl import types  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader, InvalidSample  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402


# The fields of px4_msgs release/1.16 msg/*.msg, in file order: the CycloneDDS types are
# built from these lines, and the fake PX4 hashes them for message_format_response the
# way PX4's generator does (32-bit FNV-1a over "<type> <name>\n" per field).
MSG_1_16 = {
    "ActuatorMotors": """
        uint64 timestamp
        uint64 timestamp_sample
        uint16 reversible_flags
        float32[12] control""",
    "OffboardControlMode": """
        uint64 timestamp
        bool position
        bool velocity
        bool acceleration
        bool attitude
        bool body_rate
        bool thrust_and_torque
        bool direct_actuator""",
    "VehicleCommand": """
        uint64 timestamp
        float32 param1
        float32 param2
        float32 param3
        float32 param4
        float64 param5
        float64 param6
        float32 param7
        uint32 command
        uint8 target_system
        uint8 target_component
        uint8 source_system
        uint16 source_component
        uint8 confirmation
        bool from_external""",
    "VehicleCommandAck": """
        uint64 timestamp
        uint32 command
        uint8 result
        uint8 result_param1
        int32 result_param2
        uint8 target_system
        uint16 target_component
        bool from_external""",
    "VehicleStatus": """
        uint64 timestamp
        uint64 armed_time
        uint64 takeoff_time
        uint8 arming_state
        uint8 latest_arming_reason
        uint8 latest_disarming_reason
        uint64 nav_state_timestamp
        uint8 nav_state_user_intention
        uint8 nav_state
        uint8 executor_in_charge
        uint32 valid_nav_states_mask
        uint32 can_set_nav_states_mask
        uint16 failure_detector_status
        uint8 hil_state
        uint8 vehicle_type
        bool failsafe
        bool failsafe_and_user_took_over
        uint8 failsafe_defer_state
        bool gcs_connection_lost
        uint8 gcs_connection_lost_counter
        bool high_latency_data_link_lost
        bool is_vtol
        bool is_vtol_tailsitter
        bool in_transition_mode
        bool in_transition_to_fw
        uint8 system_type
        uint8 system_id
        uint8 component_id
        bool safety_button_available
        bool safety_off
        bool power_input_valid
        bool usb_connected
        bool open_drone_id_system_present
        bool open_drone_id_system_healthy
        bool parachute_system_present
        bool parachute_system_healthy
        bool rc_calibration_in_progress
        bool calibration_enabled
        bool pre_flight_checks_pass""",
    "VehicleControlMode": """
        uint64 timestamp
        bool flag_armed
        bool flag_multicopter_position_control_enabled
        bool flag_control_manual_enabled
        bool flag_control_auto_enabled
        bool flag_control_offboard_enabled
        bool flag_control_position_enabled
        bool flag_control_velocity_enabled
        bool flag_control_altitude_enabled
        bool flag_control_climb_rate_enabled
        bool flag_control_acceleration_enabled
        bool flag_control_attitude_enabled
        bool flag_control_rates_enabled
        bool flag_control_allocation_enabled
        bool flag_control_termination_enabled
        uint8 source_id""",
    "MessageFormatRequest": """
        uint64 timestamp
        uint16 protocol_version
        char[50] topic_name""",
    "MessageFormatResponse": """
        uint64 timestamp
        uint16 protocol_version
        char[50] topic_name
        bool success
        uint32 message_hash""",
}
# release/1.18 changed VehicleStatus (nav_state_display, accepts_offboard_setpoints, no
# failure_detector_status) and VehicleControlMode (no acceleration, termination, source_id).
MSG_1_18 = dict(MSG_1_16, **{
    "VehicleStatus": """
        uint64 timestamp
        uint64 armed_time
        uint64 takeoff_time
        uint8 arming_state
        uint8 latest_arming_reason
        uint8 latest_disarming_reason
        uint64 nav_state_timestamp
        uint8 nav_state_user_intention
        uint8 nav_state
        uint8 executor_in_charge
        uint8 nav_state_display
        bool accepts_offboard_setpoints
        uint32 valid_nav_states_mask
        uint32 can_set_nav_states_mask
        uint8 hil_state
        uint8 vehicle_type
        bool failsafe
        bool failsafe_and_user_took_over
        uint8 failsafe_defer_state
        bool gcs_connection_lost
        uint8 gcs_connection_lost_counter
        bool high_latency_data_link_lost
        bool is_vtol
        bool is_vtol_tailsitter
        bool in_transition_mode
        bool in_transition_to_fw
        uint8 system_type
        uint8 system_id
        uint8 component_id
        bool safety_button_available
        bool safety_off
        bool power_input_valid
        bool usb_connected
        bool open_drone_id_system_present
        bool open_drone_id_system_healthy
        bool parachute_system_present
        bool parachute_system_healthy
        bool traffic_avoidance_system_present
        bool rc_calibration_in_progress
        bool calibration_enabled
        bool pre_flight_checks_pass""",
    "VehicleControlMode": """
        uint64 timestamp
        bool flag_armed
        bool flag_multicopter_position_control_enabled
        bool flag_control_manual_enabled
        bool flag_control_auto_enabled
        bool flag_control_offboard_enabled
        bool flag_control_position_enabled
        bool flag_control_velocity_enabled
        bool flag_control_altitude_enabled
        bool flag_control_climb_rate_enabled
        bool flag_control_attitude_enabled
        bool flag_control_rates_enabled
        bool flag_control_allocation_enabled""",
})
# VehicleCommandAck kept its fields in 1.18 but went to MESSAGE_VERSION 1.
MSGS = {"1.16": MSG_1_16, "1.18": MSG_1_18}
# Topics whose MESSAGE_VERSION is not 0 carry a `_v<N>` suffix from 1.16 on.
VERSIONED = {"1.16": {"vehicle_status": 1}, "1.18": {"vehicle_status": 4, "vehicle_command_ack": 1}}
IDL = {"bool": bool, "char": types.uint8, "uint8": types.uint8, "uint16": types.uint16, "uint32": types.uint32,
       "int32": types.int32, "uint64": types.uint64, "float32": types.float32, "float64": types.float64}


def field_lines(name, release="1.16"):
    return [line.split() for line in MSGS[release][name].strip().splitlines()]


def fnv1a32(text):
    h = 0x811C9DC5
    for b in text.encode():
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h


def px4_hash(name, release="1.16"):
    return fnv1a32("".join(f"{t} {f}\n" for t, f in field_lines(name, release)))


def idl_class(name, release):
    fields = {}
    for t, f in field_lines(name, release):
        if "[" in t:
            base, n = t[:-1].split("[")
            fields[f] = types.array[IDL[base], int(n)]
        else:
            fields[f] = IDL[t]
    cls = new_class(f"{name}_", (IdlStruct,), {"typename": f"px4_msgs::msg::dds_::{name}_"},
                    lambda ns: ns.update(__annotations__=fields))
    return dataclass(cls)


# The CycloneDDS classes per release (only the layouts that differ are distinct).
CLASSES = {r: {n: idl_class(n, r) for n in MSGS[r]} for r in MSGS}
UORB = {"actuator_motors": "ActuatorMotors", "offboard_control_mode": "OffboardControlMode",
        "vehicle_command": "VehicleCommand", "vehicle_command_ack": "VehicleCommandAck",
        "vehicle_status": "VehicleStatus", "vehicle_control_mode": "VehicleControlMode"}


def out_topic(name, release):
    version = VERSIONED[release].get(name, 0)
    return f"rt/fmu/out/{name}" + (f"_v{version}" if version else "")


def status(cls, nav_state, armed):
    ann = cls.__annotations__
    fields = {f: (False if ann[f] is bool else 0) for f in ann}
    fields.update(nav_state=nav_state, nav_state_user_intention=nav_state, arming_state=2 if armed else 1)
    return cls(**fields)


def control_mode(cls, nav_state, armed):
    ann = cls.__annotations__
    fields = {f: (False if ann[f] is bool else 0) for f in ann}
    offboard = nav_state == 14
    fields.update(flag_armed=armed, flag_control_offboard_enabled=offboard)
    # PX4 turns its allocator off in offboard with direct_actuator.
    fields.update(flag_control_allocation_enabled=not offboard, flag_control_rates_enabled=not offboard)
    return cls(**fields)


class FakePx4:
    """PX4's side of the DDS face, with PX4's names and QoS."""

    def __init__(self, release="1.16", leave_after_engage_s=None, wrong_hash_for=None):
        self.release = release
        c = CLASSES[release]
        self.c = c
        dp = DomainParticipant(0)
        px4_reader = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(64))
        px4_writer = Qos(
            Policy.Reliability.BestEffort,
            Policy.Durability.TransientLocal,
            Policy.History.KeepLast(1),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )
        self.motors = DataReader(dp, Topic(dp, "rt/fmu/in/actuator_motors", c["ActuatorMotors"]), qos=px4_reader)
        self.offboard = DataReader(dp, Topic(dp, "rt/fmu/in/offboard_control_mode", c["OffboardControlMode"]), qos=px4_reader)
        self.command = DataReader(dp, Topic(dp, "rt/fmu/in/vehicle_command", c["VehicleCommand"]), qos=px4_reader)
        self.status_w = DataWriter(dp, Topic(dp, out_topic("vehicle_status", release), c["VehicleStatus"]), qos=px4_writer)
        self.mode_w = DataWriter(dp, Topic(dp, out_topic("vehicle_control_mode", release), c["VehicleControlMode"]), qos=px4_writer)
        self.ack_w = DataWriter(dp, Topic(dp, out_topic("vehicle_command_ack", release), c["VehicleCommandAck"]), qos=px4_writer)
        self.format_r = DataReader(
            dp, Topic(dp, "rt/fmu/in/message_format_request", c["MessageFormatRequest"]), qos=px4_reader
        )
        self.format_w = DataWriter(
            dp, Topic(dp, out_topic("message_format_response", release), c["MessageFormatResponse"]), qos=px4_writer
        )
        self.format_requests = []
        self.wrong_hash_for = wrong_hash_for
        self.nav_state, self.armed = 2, False  # POSCTL, disarmed
        self.leave_after_engage_s = leave_after_engage_s
        self.log = {"heartbeat": [], "motors": [], "command": []}
        self.switched_at = self.armed_at = self.left_at = None
        self.bad = []
        self.stop = threading.Event()

    def publish_state(self):
        self.status_w.write(status(self.c["VehicleStatus"], self.nav_state, self.armed))
        self.mode_w.write(control_mode(self.c["VehicleControlMode"], self.nav_state, self.armed))

    def ack(self, cmd, result):
        self.ack_w.write(
            self.c["VehicleCommandAck"](
                timestamp=0, command=cmd.command, result=result, result_param1=0, result_param2=0,
                target_system=cmd.source_system, target_component=cmd.source_component, from_external=False,
            )
        )

    def answer_format(self, q):
        """Like PX4's uxrce_dds_client: look up the name after the last '/'."""
        name = bytes(q.topic_name).split(b"\0")[0].decode()
        self.format_requests.append(name)
        msg = UORB.get(name.rsplit("/", 1)[-1])
        h = px4_hash(msg, self.release) if msg else 0
        if msg == self.wrong_hash_for:
            h ^= 1
        self.format_w.write(self.c["MessageFormatResponse"](
            timestamp=0, protocol_version=q.protocol_version, topic_name=list(q.topic_name),
            success=msg is not None, message_hash=h,
        ))

    def run(self):
        last_state = 0.0
        while not self.stop.is_set():
            now = time.time()
            for s in self.offboard.take(N=256):
                if isinstance(s, InvalidSample):  # a writer went away
                    continue
                if not s.direct_actuator or s.position or s.body_rate:
                    self.bad.append(f"offboard_control_mode {s}")
                self.log["heartbeat"].append(now)
            for m in self.motors.take(N=256):
                if isinstance(m, InvalidSample):
                    continue
                self.log["motors"].append(now)
                want = [0.1 * (r + 1) for r in range(ROBOTS)]
                ok = all(abs(a - b) < 1e-6 for a, b in zip(m.control[:ROBOTS], want))
                ok = ok and all(math.isnan(x) for x in m.control[ROBOTS:]) and len(m.control) == 12
                if not ok:
                    self.bad.append(f"actuator_motors control {list(m.control)}")
                if self.switched_at is None:
                    self.bad.append(f"actuator_motors at {now:.3f} before the switch to offboard")
            for q in self.format_r.take(N=16):
                if isinstance(q, InvalidSample):
                    continue
                self.answer_format(q)
            for c in self.command.take(N=16):
                if isinstance(c, InvalidSample):
                    continue
                self.log["command"].append((now, c.command, c.param1, c.param2, c.from_external))
                if c.command == 176 and c.param1 == 1 and c.param2 == 6 and c.from_external:
                    self.nav_state = 14
                    self.switched_at = self.switched_at or now
                    self.ack(c, 0)
                elif c.command == 400 and c.param1 == 1 and self.nav_state == 14:
                    self.armed = True
                    self.armed_at = self.armed_at or now
                    self.ack(c, 0)
                else:
                    self.ack(c, 2)
                self.publish_state()
            if self.leave_after_engage_s is not None and self.armed_at and self.left_at is None:
                if now - self.armed_at >= self.leave_after_engage_s:
                    self.nav_state = 4  # PX4's own failsafe: AUTO_LOITER, allocator on
                    self.left_at = now
                    self.publish_state()
            if now - last_state >= 0.02:  # 50 Hz, like PX4's vehicle_status at speed
                self.publish_state()
                last_state = now
            time.sleep(0.001)


def run_gate(binary, extra, fake, seconds, expect_status=0):
    thread = threading.Thread(target=fake.run, daemon=True)
    thread.start()
    cmd = [binary, "--release", fake.release, "--robots", str(ROBOTS), "--seconds", str(seconds), "--loopback"] + extra
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 30)
    time.sleep(0.5)  # anything still in flight arrives in the log
    fake.stop.set()
    thread.join()
    assert out.returncode == expect_status, f"{cmd}: status {out.returncode}: {out.stdout} {out.stderr}"
    events = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    return {e["event"]: e for e in events}, [e for e in events if e["event"] == "format"]


def check_stall(binary):
    fake = FakePx4()
    ev, formats = run_gate(binary, ["--stall-after", "4", "--check-formats"], fake, seconds=5.5)
    assert not fake.bad, fake.bad[:5]
    checked = sorted(f["message"] for f in formats)
    assert checked == sorted(UORB.values()), f"format checked for {checked}"
    assert all(f["hash"] == px4_hash(f["message"]) for f in formats), formats
    print(f"cyclonedds: message formats agree for {', '.join(checked)}")
    assert "engaged" in ev, f"the gate never engaged: {ev}, commands {fake.log['command']}"
    hb, motors = fake.log["heartbeat"], fake.log["motors"]
    first_cmd = fake.log["command"][0][0]
    before = sum(1 for t in hb if t <= first_cmd)
    print(f"cyclonedds: mode switch {first_cmd - hb[0]:.3f} s and {before} heartbeats after the first heartbeat")
    # The gate counts 1 s from the match; at 200 Hz that is 200 heartbeats (190: jitter).
    assert first_cmd - hb[0] >= 0.95, f"mode switch {first_cmd - hb[0]:.3f} s after the first heartbeat"
    assert before >= 190, f"mode switch after only {before} heartbeats (1 s at 200 Hz is 200)"
    assert motors and motors[0] >= fake.switched_at, "motors before the switch"
    last_tick = ev["stall"]["last_tick_unix_s"]
    t0, t1 = ev["engaged"]["unix_s"] + 0.2, last_tick - 0.05
    motors_hz, hb_hz = rate(motors, t0, t1), rate(hb, t0, t1)
    print(f"cyclonedds: actuator_motors {motors_hz:.1f} Hz, offboard_control_mode {hb_hz:.1f} Hz over {t1 - t0:.2f} s")
    assert motors_hz >= RATE_MIN_HZ, f"actuator_motors at {motors_hz:.1f} Hz"
    lo, hi = FLYING_HEARTBEAT_HZ
    assert lo <= hb_hz <= hi, f"offboard_control_mode at {hb_hz:.1f} Hz in flight"
    late = max(hb[-1], motors[-1]) - last_tick
    print(f"cyclonedds: last sample {1000 * late:.1f} ms after the last tick; "
          f"received {len(motors)} of {ev['summary']['motors']} motor samples, "
          f"{len(hb)} of {ev['summary']['heartbeats']} heartbeats")
    assert late <= STALL_SLACK_S, f"samples {1000 * late:.1f} ms after the control loop stopped"


def check_leave(binary, release):
    fake = FakePx4(release, leave_after_engage_s=1.0)
    ev, formats = run_gate(binary, ["--check-formats"], fake, seconds=4.0)
    assert not fake.bad, fake.bad[:5]
    assert len(formats) == 6 and all(f["hash"] == px4_hash(f["message"], release) for f in formats), formats
    assert "engaged" in ev and fake.left_at, f"no engagement or no leave: {ev}"
    assert "stopped" in ev and "left direct motor control" in ev["stopped"]["reason"], ev
    late = max(fake.log["heartbeat"][-1], fake.log["motors"][-1]) - fake.left_at
    print(f"cyclonedds: PX4 {release}: gate stopped {1000 * late:.1f} ms after PX4 left offboard ({ev['stopped']['reason']})")
    assert late <= LEAVE_SLACK_S, f"samples {1000 * late:.1f} ms after PX4 left offboard"


def check_format_mismatch(binary):
    fake = FakePx4("1.16", wrong_hash_for="VehicleControlMode")
    ev, _ = run_gate(binary, ["--check-formats"], fake, seconds=8.0, expect_status=3)
    err = ev["format_error"]["error"]
    print(f"cyclonedds: a wrong hash is refused: {err}")
    want = px4_hash("VehicleControlMode")
    for part in ["VehicleControlMode", "1.16", f"{want:#010x}", f"{want ^ 1:#010x}"]:
        assert part in err, f"`{part}` missing in: {err}"
    assert not fake.log["heartbeat"] and not fake.log["motors"], "published before the format check passed"


def main():
    binary = sys.argv[1]
    check_stall(binary)
    check_leave(binary, "1.16")
    check_leave(binary, "1.18")
    check_format_mismatch(binary)
    print("cyclonedds interop: ok")


if __name__ == "__main__":
    main()
