"""What the interop scripts share: the repository's paths, free loopback ports, the
command lines of `scratchteam fly` and `scratchteam sitl`, a ground station's command
until its ACK, rates of receipt times, and the processes of one test with their logs.

The scripts run as `python3 tests/interop/test_<name>.py ...` (.ci/run), so this folder is
first on `sys.path` and `import common` finds this file.
"""

import os
import socket
import subprocess
import sys
import time

os.environ.setdefault("MAVLINK20", "1")  # the daemon speaks MAVLink 2 only

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENARIO = os.path.join(ROOT, "sitl/scenarios/l_shape_fluctuation.toml")
CONFIG = os.path.join(ROOT, "config/l_shape.toml")
# The scenario names no gain file: the team config's sibling (as ScenarioFile does).
GAINS = os.path.join(ROOT, "config/l_shape.gains.toml")


def free_port(kind=socket.SOCK_DGRAM):
    """A loopback port nobody holds right now (UDP unless `kind` says otherwise)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly_args(exe, *udpin_ports):
    """`scratchteam fly` for the L-shape team, one `udpin` MAVLink link per port."""
    args = [exe, "fly", "--config", CONFIG, "--gains", GAINS]
    for port in udpin_ports:
        args += ["--mavlink", f"udpin:127.0.0.1:{port}"]
    return args


def sitl_args(exe, offboard_port, scenario=SCENARIO, skip_scenario_failures=True):
    """`scratchteam sitl --realtime` with its offboard link to `udpout` `offboard_port`."""
    args = [exe, "sitl", "--scenario", scenario, "--realtime"]
    if skip_scenario_failures:
        args.append("--skip-scenario-failures")
    return args + ["--mavlink", f"udpout:127.0.0.1:{offboard_port}"]


def command_until_ack(port, command, params, deadline_s, done=lambda ack: True):
    """A ground station (255/190) on `udpout` `port`: a heartbeat and COMMAND_LONG
    `command` (`params`, up to 7) to the daemon 1/191 every second, until an ACK for it
    that `done` accepts; (that ACK, the connection)."""
    from pymavlink import mavutil

    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    p = list(params) + [0] * (7 - len(params))
    end = time.time() + deadline_s
    while time.time() < end:
        gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                               mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        gcs.mav.command_long_send(1, 191, command, 0, *p)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if ack is not None and ack.command == command and done(ack):
            return ack, gcs
    raise AssertionError(f"no ACK for command {command} within {deadline_s} s")


def rate(times, t0, t1):
    """How many of `times` fall in [t0, t1), per second."""
    return sum(1 for t in times if t0 <= t < t1) / (t1 - t0)


class Processes:
    """The processes of one test, each writing to `<work>/<name>.log`. Used as a context:
    on an error the tail of every log goes to stderr, and on the way out whatever still
    runs is killed."""

    def __init__(self, work, tail=25):
        self.work, self.tail = work, tail
        self.logs, self.procs = {}, []

    def log(self, name):
        """The path of `name`'s log."""
        return os.path.join(self.work, name + ".log")

    def start(self, name, args, **popen):
        f = open(self.log(name), "w")
        self.logs[name] = f
        p = subprocess.Popen(args, stdout=f, stderr=subprocess.STDOUT, **popen)
        self.procs.append(p)
        return p

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        if kind is not None:
            for name, f in self.logs.items():
                f.flush()
                print(f"---- {name}.log (tail)", file=sys.stderr)
                with open(self.log(name)) as log:
                    print("".join(log.readlines()[-self.tail:]), file=sys.stderr)
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        return False
