#!/usr/bin/env python3
"""Writes the N-vehicle mission of bench/stream/run.sh and the vehicles' homes.

One circle of radius max(50, N) m at 15 m, 2·N stations, the vehicles spread evenly round it
(the mission's default phases: 2 stations, about 6 m, apart), small chaotic offsets
(scale 0.5 m). Each vehicle's home is put right under its first setpoint, so the fake
autopilot (which starts 15 m above home) is already on the trajectory and the transit is
short. Homes do not change the plan, so the mission is planned once with placeholder homes,
then rewritten. Separation policy "warn": the check is reported, never fatal.
"""

import argparse
import csv
import io
import json
import subprocess
import sys


def mission_text(n, rate, homes):
    radius = max(50.0, float(n))
    lines = [
        f'name = "stream-{n}"',
        f'description = "streaming benchmark: {n} vehicles on a {radius:.0f} m circle"',
        "",
        "[origin]",
        'frame = "local"',
        "",
        "[contour]",
        'kind = "circle"',
        f"radius = {radius}",
        "z = 15.0",
        f"steps = {2 * n}",
        "",
        "[map]",
        'kind = "ndmh"',
        "scale = 0.5",
        "",
        "[timing]",
        'mode = "smooth"',
        "cruise_speed = 5.0",
        "max_speed = 8.0",
        "max_accel = 3.0",
        "",
        "[stream]",
        f"rate_hz = {rate}",
        'yaw = "face_axis"',
        "",
        "[safety]",
        "min_separation = 2.0",
        'separation_policy = "warn"',
        f"max_radius = {radius + 20.0}",
        "min_alt = 2.0",
        "max_alt = 40.0",
        "max_tracking_error = 5.0",
        "link_timeout = 3.0",
        'end_action = "hold"',
        "takeoff = false",
        "",
    ]
    for i in range(1, n + 1):
        x, y, z = homes.get(i, (0.0, 0.0, 0.0))
        # Initial states 0.1..0.9: the default step (0.01 per vehicle) diverges past ~90.
        s0 = 0.1 + 0.8 * (i - 1) / max(n - 1, 1)
        lines += [
            "[[vehicle]]",
            f"id = {i}",
            f"initial = [{s0!r}, {s0!r}]",
            f"home = [{x!r}, {y!r}, {z!r}]",
            "",
        ]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hyperpatrol", required=True, help="path of the hyperpatrol binary")
    ap.add_argument("--vehicles", type=int, required=True)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--out", required=True, help="mission TOML to write")
    ap.add_argument("--homes-out", required=True, help="homes JSON to write")
    a = ap.parse_args()
    if not 1 <= a.vehicles <= 255:
        sys.exit("gen_mission: --vehicles must be 1..255")
    with open(a.out, "w") as f:
        f.write(mission_text(a.vehicles, a.rate, {}))
    first = subprocess.run(
        [a.hyperpatrol, "plan", a.out, "--duration", "0", "--format", "csv"],
        check=True, capture_output=True, text=True, timeout=300,
    )
    homes = {}
    for row in csv.DictReader(io.StringIO(first.stdout)):
        homes[int(row["vehicle"])] = (float(row["x"]), float(row["y"]), 0.0)
    if len(homes) != a.vehicles:
        sys.exit(f"gen_mission: planned {len(homes)} vehicles, wanted {a.vehicles}")
    with open(a.out, "w") as f:
        f.write(mission_text(a.vehicles, a.rate, homes))
    with open(a.homes_out, "w") as f:
        json.dump({str(k): v for k, v in homes.items()}, f)


if __name__ == "__main__":
    main()
