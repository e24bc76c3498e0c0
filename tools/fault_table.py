#!/usr/bin/env python3
"""The link-fault table of docs/robustness.md: fly `scratchteam demo` (SITL shim + daemon as
processes, lockstep) once per (scenario, faults file) and print what the team survived and
what the failsafe did, as a Markdown table.

    cargo build --release
    python3 tools/fault_table.py target/release/scratchteam [--out out/faults]
"""

import argparse
import json
import pathlib
import subprocess
import sys
import time

MISSION = "sitl/scenarios/l_shape_fluctuation.toml"
HOVER = "sitl/scenarios/l_shape_mocap_gap.toml"

# (scenario, faults file or None, what it is)
ROWS = [
    (MISSION, None, "no faults"),
    (MISSION, "sitl/faults/loss10.toml", "10 % loss, every stream"),
    (MISSION, "sitl/faults/loss20.toml", "20 % loss, every stream"),
    (MISSION, "sitl/faults/latency20ms.toml", "20 ms latency, every stream"),
    (MISSION, "sitl/faults/jitter20ms.toml", "0-20 ms jitter, every stream"),
    (MISSION, "sitl/faults/duplicate10.toml", "10 % duplicates, every stream"),
    (MISSION, "sitl/faults/reorder10.toml", "10 % reordered, every stream"),
    (HOVER, None, "no faults (hover over a floor)"),
    (HOVER, "sitl/faults/mocap_gap_0.3s.toml", "mocap gap 0.3 s"),
    (HOVER, "sitl/faults/mocap_gap_1s.toml", "mocap gap 1 s"),
    (HOVER, "sitl/faults/pose_gap_1s.toml", "mocap + PX4 estimate gap 1 s"),
    (HOVER, "sitl/faults/motors_gap_0.3s.toml", "motor messages gap 0.3 s"),
    (HOVER, "sitl/faults/motors_gap_1s.toml", "motor messages gap 1 s"),
]


def fly(exe, scenario, faults, out):
    cmd = [exe, "demo", "--scenario", scenario, "--out", str(out)]
    if faults:
        cmd += ["--faults", faults]
    started = time.time()
    run = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - started
    if run.returncode != 0:
        return {"error": (run.stdout + run.stderr)[-400:], "wall": wall}
    summary = json.loads((out / "summary.json").read_text())
    daemon = json.loads((out / "daemon0.json").read_text())
    sitl = json.loads((out / "sitl" / "sitl_report.json").read_text())
    last = (out / "sitl" / "timeseries.csv").read_text().strip().splitlines()[-1].split(",")
    return {
        "summary": summary,
        "daemon": daemon,
        "sitl": sitl,
        "z_end": float(last[3]),
        "wall": wall,
    }


def failsafe(daemon, sitl):
    acts = [
        f"{e['rule']} {e['action']} {e['time_s']:.2f} s"
        for e in daemon["failsafe_events"]
        if e["action"] not in ("hold", "recovered")
    ]
    holds = sum(1 for e in daemon["failsafe_events"] if e["action"] == "hold")
    if holds:
        acts.insert(0, f"{holds} hold{'s' if holds > 1 else ''}")
    if sitl.get("stream_losses"):
        acts.append(f"PX4 offboard loss, disarmed {sitl['disarmed_at_s']:.2f} s")
    return "; ".join(acts) or "none"


def main():
    p = argparse.ArgumentParser()
    p.add_argument("exe")
    p.add_argument("--out", default="out/faults")
    a = p.parse_args()
    out = pathlib.Path(a.out)
    print("| scenario | faults | survived | final error [m] | z at the end [m] | "
          "max error after the 50 s step [m] | failsafe | wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for k, (scenario, faults, what) in enumerate(ROWS):
        r = fly(a.exe, scenario, faults, out / f"{k:02d}")
        name = pathlib.Path(scenario).stem
        if "error" in r:
            print(f"| {name} | {what} | demo failed: {r['error']!r} | | | | | {r['wall']:.1f} |")
            continue
        s = r["summary"]
        survived = "yes" if s["survived"] else f"no: {s['crash_reason']} at {s['crash_time_s']:.2f} s"
        step = s.get("max_position_error_after_fluctuation_m")
        step = f"{step:.2f}" if step is not None else "-"
        print(f"| {name} | {what} | {survived} | {s['final_position_error_m']:.3f} | "
              f"{r['z_end']:.2f} | {step} | {failsafe(r['daemon'], r['sitl'])} | {r['wall']:.1f} |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
