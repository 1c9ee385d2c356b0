#!/usr/bin/env python3
"""A ground-station script for hyperpatrol, with pymavlink.

Connects to the daemon's GCS endpoint (`hyperpatrol run ... --gcs ...`), finds the daemon by
its heartbeat (component 191, an onboard controller), reads and optionally sets its HP_*
parameters, starts the patrol (MAV_CMD_MISSION_START), pauses and continues it
(MAV_CMD_DO_PAUSE_CONTINUE), and ends it with a return to launch (MAV_CMD_NAV_RETURN_TO_LAUNCH),
printing what the vehicles do all along. Every command goes to the daemon (its system id,
component 191); it answers with COMMAND_ACK and commands the vehicles itself.

    # beside `hyperpatrol run MISSION --link ... --gcs tcpin:0.0.0.0:5790`:
    python3 examples/gcs_pymavlink.py tcp:127.0.0.1:5790 --set HP_SCALE=1.5

URLs are pymavlink's: `tcp:HOST:PORT` for a daemon `--gcs tcpin:...`, `udpin:0.0.0.0:PORT` for
`--gcs udpout:...:PORT`, `udpout:HOST:PORT` for `--gcs udpin:...`. Durations are seconds of
vehicle time (the autopilot's `time_boot_ms`): wall seconds on a real vehicle, fewer wall
seconds in a sped-up simulator. Exit code 0 when every step was acknowledged and every vehicle
reached RTL, 1 otherwise.
"""

import argparse
import sys
import time

from pymavlink import mavutil

M = mavutil.mavlink
DAEMON_COMPID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER


class Gcs:
    """One pymavlink connection plus what it has heard: the daemon, each vehicle's mode,
    position and (from the daemon's STATUSTEXTs `V<id> <State>: <why>`) patrol state."""

    def __init__(self, url, timeout):
        # 255/190 is a ground station (MAV_COMP_ID_MISSIONPLANNER), as QGC or MAVProxy are.
        self.m = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.timeout = timeout
        self.daemon = None  # the daemon's system id, once heard
        self.vehicles = {}  # sysid -> {"mode", "state", "pos", "boot_s"}
        self.boot_s = None  # newest vehicle time_boot_ms, in seconds
        self.acks = {}  # command -> result of the daemon's last COMMAND_ACK
        self.param_values = {}  # the daemon's PARAM_VALUEs heard
        self.param_count = None
        self.last_print = 0.0

    def vehicle(self, sysid):
        return self.vehicles.setdefault(
            sysid, {"mode": "?", "state": "?", "pos": None, "boot_s": None}
        )

    def handle(self, msg):
        """Keeps track of the daemon and the vehicles; prints the daemon's texts."""
        kind, src, comp = msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "HEARTBEAT":
            if comp == DAEMON_COMPID and msg.type == M.MAV_TYPE_ONBOARD_CONTROLLER:
                self.daemon = src
            elif comp == 1 and msg.autopilot != M.MAV_AUTOPILOT_INVALID:
                self.vehicle(src)["mode"] = mavutil.mode_string_v10(msg)
        elif kind == "GLOBAL_POSITION_INT" and src in self.vehicles:
            v = self.vehicle(src)
            v["pos"] = (msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1e3)
            v["boot_s"] = msg.time_boot_ms / 1e3
            self.boot_s = v["boot_s"]
        elif kind == "COMMAND_ACK" and src == self.daemon:
            self.acks[msg.command] = msg.result
        elif kind == "PARAM_VALUE" and src == self.daemon:
            self.param_values[msg.param_id] = msg.param_value
            self.param_count = msg.param_count
        elif kind == "STATUSTEXT" and src == self.daemon:
            text = msg.text.rstrip("\x00")
            print(f"  daemon: {text}")
            word = text.split(" ", 2)
            if len(word) >= 2 and word[0][1:].isdigit() and word[1].endswith(":"):
                self.vehicle(int(word[0][1:]))["state"] = word[1][:-1]

    def pump(self, done, what):
        """Reads messages until `done()` is true; a status line every second. Fails after
        `timeout` wall seconds."""
        deadline = time.monotonic() + self.timeout
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out waiting for {what}")
            msg = self.m.recv_match(blocking=True, timeout=0.2)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.handle(msg)
            if time.monotonic() - self.last_print >= 1.0 and self.vehicles:
                self.last_print = time.monotonic()
                self.print_status()
        return done()

    def print_status(self):
        parts = []
        for sysid, v in sorted(self.vehicles.items()):
            where = "no position yet"
            if v["pos"] is not None:
                lat, lon, alt = v["pos"]
                where = f"{lat:.6f},{lon:.6f} {alt:5.1f} m"
            parts.append(f"V{sysid} {v['state']} {v['mode']} {where}")
        print("vehicles: " + " | ".join(parts), flush=True)

    def wait_vehicle_seconds(self, seconds, what):
        """Waits `seconds` of vehicle time (time_boot_ms of the positions)."""
        self.pump(lambda: self.boot_s is not None, "a vehicle position")
        t0 = self.boot_s
        self.pump(lambda: self.boot_s >= t0 + seconds, what)

    def command(self, cmd, *params, retry_s=0.0):
        """COMMAND_LONG to the daemon; returns its COMMAND_ACK result. With `retry_s`, a
        refusal is retried every second for that long (e.g. a start before discovery)."""
        give_up = time.monotonic() + retry_s
        while True:
            self.acks.pop(cmd, None)
            p = list(params) + [0.0] * (7 - len(params))
            self.m.mav.command_long_send(self.daemon, DAEMON_COMPID, cmd, 0, *p)
            self.pump(lambda: cmd in self.acks, f"COMMAND_ACK {cmd}")
            result = self.acks[cmd]
            if result == M.MAV_RESULT_ACCEPTED or time.monotonic() > give_up:
                return result
            self.wait_wall(1.0)

    def wait_wall(self, seconds):
        """Keeps reading (and tracking) for `seconds` of wall time."""
        until = time.monotonic() + seconds
        self.pump(lambda: time.monotonic() >= until, "a wall-clock wait")

    def params(self):
        """Every parameter of the daemon: {name: value}."""
        self.param_values.clear()
        self.param_count = None
        self.m.mav.param_request_list_send(self.daemon, DAEMON_COMPID)
        self.pump(
            lambda: self.param_count is not None and len(self.param_values) >= self.param_count,
            "the daemon's parameters",
        )
        return dict(self.param_values)

    def set_param(self, name, value):
        """PARAM_SET to the daemon; returns the value it echoes (its own, if it refused)."""
        self.param_values.pop(name, None)
        self.m.mav.param_set_send(
            self.daemon, DAEMON_COMPID, name.encode(), value, M.MAV_PARAM_TYPE_REAL32
        )
        self.pump(lambda: name in self.param_values, f"the {name} echo")
        return self.param_values[name]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("url", help="pymavlink URL of the daemon's GCS endpoint, e.g. tcp:127.0.0.1:5790")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="set a daemon parameter before the start (repeatable), e.g. HP_SCALE=1.5")
    ap.add_argument("--patrol", type=float, default=10.0, metavar="S",
                    help="vehicle seconds of patrol before the pause and after the continue (10)")
    ap.add_argument("--pause", type=float, default=5.0, metavar="S",
                    help="vehicle seconds paused (5)")
    ap.add_argument("--timeout", type=float, default=120.0, metavar="S",
                    help="wall seconds to wait for any one event before giving up (120)")
    a = ap.parse_args(argv)
    sets = []
    for s in a.set:
        name, eq, value = s.partition("=")
        try:
            sets.append((name, float(value)))
        except ValueError:
            ap.error(f"--set wants NAME=VALUE with a number, got {s!r}")
        if not eq or not name.startswith("HP_"):
            ap.error(f"--set wants an HP_* parameter, got {s!r}")

    g = Gcs(a.url, a.timeout)
    ok = True
    try:
        # 1. Find the daemon (and the vehicles it forwards).
        g.pump(lambda: g.daemon is not None and g.vehicles, "the daemon's and a vehicle's heartbeat")
        g.wait_wall(2.0)  # every vehicle heartbeats at least once a second
        print(f"daemon: system {g.daemon} component {DAEMON_COMPID}; vehicles {sorted(g.vehicles)}")

        # 2. Its parameters, and the ones asked to change.
        for name, value in sorted(g.params().items()):
            print(f"param {name} = {value:g}")
        for name, value in sets:
            echoed = g.set_param(name, value)
            print(f"param {name} set to {value:g}: the daemon now has {echoed:g}")
            ok &= echoed == value

        # 3. Start every vehicle (param1 = 0): retried while the daemon is still discovering
        #    them; the vehicles arm once their autopilots pass their pre-arm checks.
        r = g.command(M.MAV_CMD_MISSION_START, 0, retry_s=a.timeout)
        print(f"MISSION_START: {M.enums['MAV_RESULT'][r].name}")
        if r != M.MAV_RESULT_ACCEPTED:
            return 1
        ids = sorted(g.vehicles)
        g.pump(lambda: all(g.vehicle(i)["state"] == "Patrol" for i in ids), "every vehicle in Patrol")
        g.wait_vehicle_seconds(a.patrol, "the patrol")

        # 4. Pause (param1 = 0) and continue (param1 = 1); param2 = 0 is every vehicle.
        for what, p1, hold in (("pause", 0, a.pause), ("continue", 1, a.patrol)):
            r = g.command(M.MAV_CMD_DO_PAUSE_CONTINUE, p1, 0)
            print(f"{what}: {M.enums['MAV_RESULT'][r].name}")
            ok &= r == M.MAV_RESULT_ACCEPTED
            g.wait_vehicle_seconds(hold, what)

        # 5. End the patrol: every vehicle returns to launch (its autopilot's RTL mode).
        r = g.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        print(f"RTL: {M.enums['MAV_RESULT'][r].name}")
        ok &= r == M.MAV_RESULT_ACCEPTED
        g.pump(lambda: all(g.vehicle(i)["mode"] == "RTL" for i in ids), "every vehicle in RTL")
        g.print_status()
        print("every vehicle is returning to launch")
    except TimeoutError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    finally:
        g.m.close()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
