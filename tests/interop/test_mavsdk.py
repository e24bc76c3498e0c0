#!/usr/bin/env python3
"""Interop with MAVSDK-Python 3.x, the gRPC wrapper (PyPI `mavsdk-grpc<4`, imported as
`mavsdk_grpc`, which ships mavsdk_server). PyPI's `mavsdk` name now belongs to another,
native binding with a different API, so the test names the package that keeps this one.

Usage: python3 tests/interop/test_mavsdk.py path/to/scratchteam

Starts `scratchteam sitl --realtime` with its offboard link on a free port and drives its
PX4 face with MAVSDK alone, as a PX4 SITL user would:
  * discovery (connection_state) and info.get_version (AUTOPILOT_VERSION);
  * telemetry: position (GLOBAL_POSITION_INT around the stated home), attitude_euler
    (ATTITUDE), battery (BATTERY_STATUS), flight_mode (HOLD from the heartbeat's PX4
    custom mode), armed, landed_state (EXTENDED_SYS_STATE);
  * param: get COM_OF_LOSS_T, set SYS_FAILURE_EN;
  * action.arm() in HOLD, then offboard with actuator control (set_actuator_control,
    offboard.start() -> flight mode OFFBOARD, the plant flies);
  * failure.inject(motor off) of one robot: the shim's STATUSTEXT says so, and its
    sitl_report.json holds the failure once (one socket per link: no command twice).
Exit status 0 on success; an AssertionError (status 1) names what failed.
"""

import asyncio
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import tomllib

from common import ROOT, Processes, free_port, sitl_args
from mavsdk_grpc import System
from mavsdk_grpc.failure import FailureType, FailureUnit
from mavsdk_grpc.offboard import ActuatorControl, ActuatorControlGroup
from mavsdk_grpc.telemetry import FlightMode, LandedState

SCENARIO = os.path.join(ROOT, "sitl/scenarios/rectangle_step_z.toml")
ROBOT = 3
STEP_S = 20.0


def hover_controls():
    """Per channel, the command that holds an equal share of the scenario's mass (the
    thrust curve of docs/sitl.md: T = max * (f c^2 + (1 - f) c)), as open loop as a
    stock MAVSDK script flies: the plant stays up for the few seconds of the test."""
    with open(SCENARIO, "rb") as f:
        scenario = tomllib.load(f)
    with open(os.path.join(os.path.dirname(SCENARIO), scenario["team"]), "rb") as f:
        team = tomllib.load(f)
    kinds = {k["name"]: k for k in team["robot_type"]}
    each = scenario["initial"]["mass"] * team["flight"]["g"] / len(team["robot"])
    controls = [float("nan")] * 16
    for r in team["robot"]:
        k = kinds[r["type"]]
        f, rel = k["thrust_curve"]["thr_mdl_fac"], each / k["max_thrust"]
        b = 1.0 - f
        controls[r["channel"]] = 2.0 * rel / (b + math.sqrt(b * b + 4.0 * f * rel))
    return controls


async def first(gen, what, timeout=STEP_S):
    async def get():
        async for x in gen:
            return x
    try:
        return await asyncio.wait_for(get(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"no {what} within {timeout} s") from None


async def until(gen, what, cond, timeout=STEP_S):
    async def get():
        async for x in gen:
            if cond(x):
                return x
    try:
        return await asyncio.wait_for(get(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"{what} not seen within {timeout} s") from None


async def fly(offboard_port):
    drone = System(port=free_port(socket.SOCK_STREAM))
    try:
        await flight(drone, offboard_port)
    finally:
        # The bundled mavsdk_server would outlive a failed run.
        drone._stop_mavsdk_server()


async def flight(drone, offboard_port):
    t0 = time.time()
    await drone.connect(system_address=f"udpin://127.0.0.1:{offboard_port}")
    await until(drone.core.connection_state(), "discovery", lambda s: s.is_connected)
    print(f"mavsdk: discovered the PX4 face in {time.time() - t0:.1f} s")

    version = await asyncio.wait_for(drone.info.get_version(), STEP_S)
    print(f"mavsdk: get_version {version.flight_sw_major}.{version.flight_sw_minor}."
          f"{version.flight_sw_patch}")

    pos = await first(drone.telemetry.position(), "position")
    assert abs(pos.latitude_deg - 47.397742) < 1e-3, pos
    assert abs(pos.longitude_deg - 8.545594) < 1e-3, pos
    assert abs(pos.relative_altitude_m - 1.0) < 0.05, f"the scenario starts at 1 m: {pos}"
    att = await first(drone.telemetry.attitude_euler(), "attitude_euler")
    assert abs(att.roll_deg) < 10 and abs(att.pitch_deg) < 10, att
    bat = await first(drone.telemetry.battery(), "battery")
    assert bat.voltage_v > 10 and 0.0 < bat.remaining_percent <= 100.0, bat
    mode = await first(drone.telemetry.flight_mode(), "flight_mode")
    assert mode == FlightMode.HOLD, mode
    armed = await first(drone.telemetry.armed(), "armed")
    assert armed is False, armed
    landed = await first(drone.telemetry.landed_state(), "landed_state")
    assert landed == LandedState.ON_GROUND, landed
    print(f"mavsdk: position {pos.latitude_deg:.6f}, {pos.longitude_deg:.6f}, "
          f"{pos.relative_altitude_m:.2f} m; attitude roll {att.roll_deg:.1f} pitch "
          f"{att.pitch_deg:.1f} yaw {att.yaw_deg:.1f} deg; battery {bat.voltage_v:.1f} V "
          f"{bat.remaining_percent:.0f} %; mode {mode}; armed {armed}; landed {landed}")

    loss = await asyncio.wait_for(drone.param.get_param_float("COM_OF_LOSS_T"), STEP_S)
    assert abs(loss - 0.5) < 1e-6, loss
    await asyncio.wait_for(drone.param.set_param_int("SYS_FAILURE_EN", 1), STEP_S)
    assert await drone.param.get_param_int("SYS_FAILURE_EN") == 1
    print(f"mavsdk: param COM_OF_LOSS_T = {loss}, SYS_FAILURE_EN set to 1")

    await asyncio.wait_for(drone.action.arm(), STEP_S)
    await until(drone.telemetry.armed(), "armed", lambda a: a)
    print("mavsdk: action.arm() accepted in HOLD")

    # The hover commands on the team's channels (group 0: 0..7, group 1: 8..15). PX4's
    # rule: OFFBOARD needs the setpoint stream first (MAVSDK streams it at 20 Hz once set).
    c = hover_controls()
    controls = ActuatorControl([ActuatorControlGroup(c[:8]), ActuatorControlGroup(c[8:])])
    await drone.offboard.set_actuator_control(controls)
    await asyncio.sleep(0.5)
    await asyncio.wait_for(drone.offboard.start(), STEP_S)
    await until(drone.telemetry.flight_mode(), "OFFBOARD", lambda m: m == FlightMode.OFFBOARD)
    print("mavsdk: offboard.start() accepted, flight mode OFFBOARD")
    await until(drone.telemetry.landed_state(), "IN_AIR", lambda s: s == LandedState.IN_AIR)
    await asyncio.sleep(0.5)

    texts = []

    async def collect():
        async for t in drone.telemetry.status_text():
            texts.append(t.text)
    collector = asyncio.ensure_future(collect())
    await asyncio.sleep(0.3)
    await asyncio.wait_for(
        drone.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, ROBOT), STEP_S)
    print(f"mavsdk: failure.inject(motor {ROBOT} off) accepted")
    deadline = time.time() + 5
    while f"robot {ROBOT} motor off" not in texts and time.time() < deadline:
        await asyncio.sleep(0.05)
    collector.cancel()
    assert f"robot {ROBOT} motor off" in texts, f"the shim's failure notice: {texts}"
    text = f"robot {ROBOT} motor off"
    # Open loop (no controller: MAVSDK is not the daemon), the team tips over once a motor
    # is off and the scenario ends with a crash; the shim then exits by itself.
    print(f"mavsdk: status text {text!r}; flight done in {time.time() - t0:.1f} s")


def main():
    exe = os.path.abspath(sys.argv[1])
    t_start = time.time()
    work = tempfile.mkdtemp(prefix="scratchteam-mavsdk-")
    offboard, gcs = free_port(), free_port()
    out = os.path.join(work, "sitl")
    with Processes(work, tail=30) as procs:
        sitl = procs.start("sitl", sitl_args(exe, offboard, scenario=SCENARIO) + [
            "--gcs", f"udpout:127.0.0.1:{gcs}", "--out", out])
        asyncio.run(fly(offboard))
        try:
            sitl.wait(timeout=20)
        except subprocess.TimeoutExpired:
            sitl.send_signal(signal.SIGTERM)
            sitl.wait(timeout=20)
        with open(os.path.join(out, "sitl_report.json")) as f:
            report = json.load(f)
        injected = report["injected_failures"]
        assert [(f["robot"], f["off"]) for f in injected] == [(ROBOT, True)], \
            f"one motor failure, applied once: {injected}"
        assert report["armed_at_s"] is not None, report
        assert report["motor_messages"]["applied"] > 0, report["motor_messages"]
        cmds = report["commands"]
        print(f"sitl report: {report['steps']} steps flown, commands {cmds}, "
              f"motor messages {report['motor_messages']}")
        print(f"mavsdk interop OK in {time.time() - t_start:.1f} s ({work})")


if __name__ == "__main__":
    main()
