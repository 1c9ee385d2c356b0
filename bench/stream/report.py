#!/usr/bin/env python3
"""Prints the results of bench/stream/run.sh (one JSON object per line) as a Markdown table."""

import json
import sys

COLUMNS = [
    ("sender", lambda r: r["label"].rsplit("-", 1)[0]),
    ("vehicles", lambda r: f'{r["vehicles"]}'),
    ("setpoints/s (target)", lambda r: f'{r["setpoints_per_s"]:,.0f} ({r["vehicles"] * r["rate_hz"]:,.0f})'),
    ("slowest vehicle", lambda r: f'{r["vehicle_rate_min_hz"]:.1f} Hz'),
    ("mean interval", lambda r: f'{r["interval_mean_ms"]:.2f} ms'),
    ("jitter p50", lambda r: f'{r["jitter_ms"]["p50"]:.3f} ms'),
    ("jitter p99", lambda r: f'{r["jitter_ms"]["p99"]:.3f} ms'),
    ("jitter max", lambda r: f'{r["jitter_ms"]["max"]:.2f} ms'),
    ("sender CPU", lambda r: f'{100 * r["sender_cpu_share"]:.1f} %'),
    ("CPU per setpoint", lambda r: f'{r["cpu_us_per_setpoint"]:.1f} µs'),
    ("receiver CPU / drops", lambda r: f'{100 * r["receiver_cpu_share"]:.1f} % / {r["receiver_socket_drops"]}'),
    ("machine idle / load", lambda r: idle_load(r)),
]


def idle_load(r):
    idle = r.get("machine_idle_share")
    idle = "?" if idle is None else f"{100 * idle:.0f} %"
    load = r.get("loadavg")
    return f"{idle} / {'?' if load is None else f'{load:.1f}'}"


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: report.py RESULTS.jsonl")
    rows = []
    with open(sys.argv[1]) as f:
        for line in f:
            line = line.strip()
            if line:
                rows.append(json.loads(line))
    print("| " + " | ".join(c for c, _ in COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    for r in rows:
        print("| " + " | ".join(fmt(r) for _, fmt in COLUMNS) + " |")


if __name__ == "__main__":
    main()
