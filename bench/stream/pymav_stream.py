#!/usr/bin/env python3
"""The baseline of bench/stream/run.sh: a plain pymavlink loop streaming setpoints.

It sends, at RATE Hz, one SET_POSITION_TARGET_LOCAL_NED per vehicle (the same positions,
velocities, accelerations and yaw the daemon would send, preloaded from
`hyperpatrol plan MISSION --format csv`), from component 191 of system --sysid like the daemon, as
MAVLink 2. Ticks are scheduled on absolute deadlines (next += 1/rate) with time.sleep, the
usual way to write such a loop. It reads nothing back. It stops after --duration seconds.
"""

import argparse
import csv
import json
import math
import os
import sys
import time

# MAVLink 2 like the daemon (pymavlink reads this at import time).
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

YAW_RATE_IGNORE = 2048  # POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE, as the daemon sends


def enu_to_ned(x, y, z):
    return y, x, -z


def load(csv_path, homes, n):
    """Per vehicle (index sysid-1), a list of setpoint tuples in local NED of its home."""
    plans = [[] for _ in range(n)]
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            sysid = int(row["vehicle"])
            if not 1 <= sysid <= n:
                continue
            hx, hy, hz = homes[str(sysid)]
            x, y, z = enu_to_ned(
                float(row["x"]) - hx, float(row["y"]) - hy, float(row["z"]) - hz
            )
            vx, vy, vz = enu_to_ned(float(row["vx"]), float(row["vy"]), float(row["vz"]))
            ax, ay, az = enu_to_ned(float(row["ax"]), float(row["ay"]), float(row["az"]))
            # ENU yaw (0 = east, anticlockwise) -> NED yaw (0 = north, clockwise).
            yaw = math.remainder(math.pi / 2 - float(row["yaw"]), 2 * math.pi)
            plans[sysid - 1].append((x, y, z, vx, vy, vz, ax, ay, az, yaw))
    missing = [i + 1 for i, p in enumerate(plans) if not p]
    if missing:
        sys.exit(f"pymav_stream: no plan rows for vehicles {missing[:10]}")
    return plans


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--vehicles", type=int, required=True)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--plan-csv", required=True, help="hyperpatrol plan --format csv at --rate")
    ap.add_argument("--homes", required=True, help="JSON {sysid: [x, y, z]} (mission ENU)")
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--sysid", type=int, default=199, help="our system id (the daemon's)")
    a = ap.parse_args()
    if not (a.rate > 0 and a.duration > 0 and 1 <= a.vehicles <= 255):
        sys.exit("pymav_stream: bad --rate/--duration/--vehicles")
    with open(a.homes) as f:
        homes = json.load(f)
    plans = load(a.plan_csv, homes, a.vehicles)

    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{a.port}", source_system=a.sysid, source_component=191
    )
    mav = conn.mav
    frame = mavutil.mavlink.MAV_FRAME_LOCAL_NED
    period = 1.0 / a.rate
    start = time.monotonic()
    deadline = start + a.duration
    nxt = start
    tick = 0
    while True:
        now = time.monotonic()
        if now >= deadline:
            break
        boot_ms = int((now - start) * 1000) & 0xFFFFFFFF
        for i, plan in enumerate(plans):
            x, y, z, vx, vy, vz, ax, ay, az, yaw = plan[min(tick, len(plan) - 1)]
            mav.set_position_target_local_ned_send(
                boot_ms, i + 1, 1, frame, YAW_RATE_IGNORE,
                x, y, z, vx, vy, vz, ax, ay, az, yaw, 0.0,
            )
        tick += 1
        nxt += period
        delay = nxt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    conn.close()


if __name__ == "__main__":
    main()
