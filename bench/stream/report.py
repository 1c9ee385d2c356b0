#!/usr/bin/env python3
"""Prints the results of bench/stream/run.sh (one JSON object per line) as a Markdown table.

`report.py --guard N RESULT_JSON FLEET_LOOP_LINE` instead adds the daemon's guard counts (its
"fleet loop" log line at exit) to one result and prints it: the pairs the separation guard
looked at per vehicle tick. It fails, loudly, when that is more than the mission's geometry
allows: the bench's vehicles fly 6 m apart along one circle, and the broad phase's reach (at
5 m/s each, 3 s horizon) is about 70 m, so at most about 2 x 70 / 6 = 24 a side, 47 in all
whatever N; a look at every other vehicle each tick would be N - 1. The bound is PAIRS_MAX.
"""

import json
import re
import sys

PAIRS_MAX = 60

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
    ("guard pairs per tick", lambda r: pairs(r)),
    ("receiver CPU / drops", lambda r: f'{100 * r["receiver_cpu_share"]:.1f} % / {r["receiver_socket_drops"]}'),
    ("machine idle / load", lambda r: idle_load(r)),
]


def idle_load(r):
    idle = r.get("machine_idle_share")
    idle = "?" if idle is None else f"{100 * idle:.0f} %"
    load = r.get("loadavg")
    return f"{idle} / {'?' if load is None else f'{load:.1f}'}"


def pairs(r):
    p = r.get("guard_pairs_per_tick")
    return "—" if p is None else f"{p:.1f}"


def merge_guard(n, result, fleet_line):
    """The result with the guard's counts; exits 1 when the guard looked at too many pairs."""
    r = json.loads(result)
    fields = dict(re.findall(r"(\w+)=(\d+)", fleet_line))
    ticks, looked = int(fields.get("guard_ticks", 0)), int(fields.get("guard_pairs", 0))
    if ticks == 0:
        sys.exit(f"{r['label']}: no guard counts in the daemon's log ({fleet_line!r})")
    r["guard_pairs_per_tick"] = looked / ticks
    r["guard_scans"] = int(fields.get("guard_scans", 0))
    r["vehicle_ticks"] = int(fields.get("vehicle_ticks", 0))
    r["wakeups"] = int(fields.get("wakeups", 0))
    bound = PAIRS_MAX
    if r["guard_pairs_per_tick"] > bound:
        sys.exit(f"{r['label']}: THE GUARD LOOKED AT {r['guard_pairs_per_tick']:.1f} PAIRS A TICK "
                 f"among {n} vehicles (bound {bound:.0f}): its broad phase is not working")
    return json.dumps(r)


def main():
    if len(sys.argv) == 5 and sys.argv[1] == "--guard":
        print(merge_guard(int(sys.argv[2]), sys.argv[3], sys.argv[4]))
        return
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
