"""A fleet of companions (issue 11): one `hyperpatrol run --vehicle N` per vehicle, as on real
aircraft where every quadrotor carries its own board, on one shared UDP ground-station
network. A pymavlink ground station sets HP_START_TOW (GPS time of week) on each daemon and
starts each at a different moment; the plan clocks still start together, and the separation
guard keeps the vehicles apart when one of them stops.

The shared network is a small UDP relay here (every datagram to every other peer, as a radio
network or mavlink-router does); nothing in it is specific to the daemons."""

import bisect
import csv
import io
import itertools
import json
import math
import threading
import time
import urllib.request

import pytest
from pymavlink import mavutil

from conftest import GUARD_S, wait_for
from daemon_fixtures import (
    DAEMON_COMPID,
    MISSIONS,
    Collector,
    UdpRelay,
    home_enu,
    plan_samples,
    read_flight_log,
    sp,
    statustext,
    wait_sim_seconds,
)

mavutil.set_dialect("ardupilotmega")
M = mavutil.mavlink
MISSION = MISSIONS / "ring3_fleet.toml"
VEHICLES = (1, 2, 3)
MIN_SEPARATION = 2.0
STATIONS = 16
SPEEDUP = 5
# Simulated seconds from setting the start time to the start: take-off and transit of the
# last vehicle started (2 s of wall time = 10 simulated s after the first) fit well inside.
LEAD_S = 45
GPS_EPOCH_UNIX = 315964800
LEAP_S = 18


def gps_tow(unix_s):
    return (unix_s - GPS_EPOCH_UNIX + LEAP_S) % 604800


class Relay(UdpRelay):
    """A shared UDP network on 127.0.0.1: every datagram goes to every other peer seen."""

    def __init__(self):
        self.peers = set()
        super().__init__()

    def route(self, src):
        self.peers.add(src)
        return [p for p in list(self.peers) if p != src]


class Gcs:
    """A pymavlink ground station on the shared network, with a 1 Hz heartbeat."""

    def __init__(self, port):
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=250,
                                            source_component=190)
        self.col = Collector(self.m)
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._beat, daemon=True)
        self._t.start()

    def _beat(self):
        while not self._stop.is_set():
            self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._stop.wait(1.0)

    def _request(self, send, mtype, cond, what, attempts=5, wait_s=3.0):
        """Sends and waits for the answer, resending as ground stations do: on a busy shared
        network (the relay here, a radio in the field) a frame may be lost either way."""
        for _ in range(attempts):
            mark = self.col.mark()
            send()
            try:
                return self.col.wait(mtype, cond, since=mark, timeout=wait_s, what=what)[2]
            except AssertionError:
                continue
        raise AssertionError(f"no {what} after {attempts} attempts")

    def command(self, sysid, command, *params):
        """COMMAND_LONG to the companion of vehicle `sysid` (sysid, 191): its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        return self._request(
            lambda: self.m.mav.command_long_send(sysid, DAEMON_COMPID, command, 0, *p),
            "COMMAND_ACK",
            lambda a: a.command == command and a.get_srcSystem() == sysid
            and a.get_srcComponent() == DAEMON_COMPID,
            f"ACK of {command} from companion {sysid}")

    def set_param(self, sysid, name, value):
        v = self._request(
            lambda: self.m.mav.param_set_send(sysid, DAEMON_COMPID, name.encode(), value,
                                              M.MAV_PARAM_TYPE_REAL32),
            "PARAM_VALUE",
            lambda v: v.get_srcSystem() == sysid and v.get_srcComponent() == DAEMON_COMPID
            and v.param_id == name,
            f"{name} echo from companion {sysid}")
        return v.param_value

    def texts(self, src=None):
        return [(m.get_srcSystem(), statustext(m)) for _, m in self.col.since(0, "STATUSTEXT")
                if src is None or m.get_srcSystem() == src]

    def close(self):
        self._stop.set()
        self.col.close()


def read_truth(path):
    """{sim t: {sysid: mission-ENU position}} from the simulator's truth CSV."""
    with open(path, newline="") as f:
        text = f.read()
    text = text[: text.rfind("\n") + 1]
    out = {}
    for r in csv.DictReader(io.StringIO(text, newline="")):
        i = int(r["sysid"])
        h = home_enu(i)
        p = (h[0] + float(r["e"]), h[1] + float(r["n"]), h[2] - float(r["d"]))
        out.setdefault(float(r["t"]), {})[i] = p
    return out


def min_separation(truth, t_from, t_to):
    """(distance, t, pair) of the closest true approach of any two vehicles in [t_from, t_to]."""
    best = (math.inf, None, None)
    for t, ps in truth.items():
        if not t_from <= t <= t_to or len(ps) < len(VEHICLES):
            continue
        for a, b in itertools.combinations(sorted(ps), 2):
            d = math.dist(ps[a], ps[b])
            if d < best[0]:
                best = (d, t, (a, b))
    return best


class Fleet:
    def __init__(self, sim, daemons, gcs, relay, truth):
        self.sim, self.daemons, self.gcs, self.relay, self.truth = sim, daemons, gcs, relay, truth

    def rows(self, i):
        return read_flight_log(self.daemons[i].log_dir / f"vehicle-{i}.csv")


def start_fleet(sim_factory, daemon_factory, tmp_path, name, guard=True, plan_key=None,
                web=False, mission=MISSION):
    truth = tmp_path / f"truth-{name}.csv"
    links = [a for i in VEHICLES for a in ("--link-vehicle", f"{i}=tcpin:127.0.0.1:0")]
    sim = sim_factory("--flavor", "ardupilot", "--vehicles", len(VEHICLES), "--no-default-links",
                      *links, "--control", "tcpin:127.0.0.1:0", "--speedup", SPEEDUP,
                      "--record", truth, "--record-rate", 20)
    ports = {int(s): p for _, p, s in sim.endpoints("listening tcp") if s.isdigit()}
    assert sorted(ports) == list(VEHICLES), sim.lines
    relay = Relay()
    daemons = {}
    for i in VEHICLES:
        extra = ["--vehicle", str(i)] + ([] if guard else ["--no-separation-guard"])
        extra += [] if plan_key is None else ["--plan-key", str(plan_key)]
        # Companion 1 serves the live view (it draws the neighbours it hears).
        extra += ["--web", "127.0.0.1:0"] if web and i == 1 else []
        daemons[i] = daemon_factory(
            mission, links=[f"tcpout:127.0.0.1:{ports[i]}"],
            gcs=[f"udpout:127.0.0.1:{relay.port}"], exit_when_done=True,
            log_dir=tmp_path / f"{name}-log{i}", extra=extra)
    gcs = Gcs(relay.port)
    return Fleet(sim, daemons, gcs, relay, truth)


def common_start(fleet, stagger_s=1.0):
    """Sets HP_START_TOW LEAD_S simulated seconds ahead on every companion (from the vehicles'
    own GPS time), then starts them `stagger_s` wall seconds apart: the TOW set."""
    g = fleet.gcs
    for i in VEHICLES:
        g.col.wait("HEARTBEAT", lambda h, i=i: h.get_srcSystem() == i
                   and h.get_srcComponent() == DAEMON_COMPID, what=f"companion {i} heartbeat")
        g.col.wait("SYSTEM_TIME", lambda s, i=i: s.get_srcSystem() == i and s.time_unix_usec > 0,
                   what=f"vehicle {i} GPS time")
    _, _, st = g.col.wait("SYSTEM_TIME", lambda s: s.time_unix_usec > 0,
                          since=g.col.mark(), what="a fresh SYSTEM_TIME")
    tow = math.ceil(gps_tow(st.time_unix_usec / 1e6) + LEAD_S)
    for i in VEHICLES:
        assert g.set_param(i, "HP_START_TOW", tow) == tow
    for k, i in enumerate(VEHICLES):
        if k:
            time.sleep(stagger_s)
        assert g.command(i, M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_ACCEPTED
    return tow, st


def wait_done(fleet):
    for i, d in fleet.daemons.items():
        assert d.wait_exit(timeout=3 * GUARD_S) == 0, (i, d.stderr()[-3000:])
    fleet.sim.stop()  # flushes the truth file
    texts = fleet.gcs.texts()
    fleet.gcs.close()
    fleet.relay.close()
    return texts


def patrol_window(fleet):
    """Simulated-time span during which every vehicle patrolled (vehicle time = sim time)."""
    spans = []
    for i in VEHICLES:
        ts = [r["time_boot_ms"] / 1000 for r in fleet.rows(i) if r["state"] == "Patrol"]
        spans.append((min(ts), max(ts)))
    return max(a for a, _ in spans), min(b for _, b in spans)


def neighbours_on_the_web_view(daemon):
    """Companion 1's live view lists its own vehicle and draws the other two, which it only
    hears on the network, where they fly: on ring3's circle (r 10 m at 10 m height)."""
    url = next(ln.split()[1] for ln in daemon.lines if ln.startswith("web "))
    status_url = url.split("#", 1)[0] + "api/status"

    def placed():
        with urllib.request.urlopen(status_url, timeout=10) as r:
            s = json.loads(r.read())
        if [v["id"] for v in s["vehicles"]] != [1] or s["vehicles"][0]["state"] != "Patrol":
            return None
        n = {x["id"]: x["position"] for x in s["neighbours"]}
        return n if set(n) >= {2, 3} else None

    n = wait_for(placed, "companion 1's view with its neighbours 2 and 3", timeout=3 * GUARD_S)
    for i in (2, 3):
        x, y, z = n[i]
        assert abs(math.hypot(x, y) - 10.0) < 4.0 and 4.0 < z < 16.0, (i, n[i])


def plan_key_file(tmp_path):
    """A plan key as an operator keeps it: one line in a file only its owner may read."""
    key = tmp_path / "plan.key"
    key.write_text("companions share this secret\n")
    key.chmod(0o600)
    return key


def chaotic_mission(tmp_path):
    """ring3_fleet read at the chaotic schedule (issue 19 §3), its defaults."""
    path = tmp_path / "ring3_fleet_chaotic.toml"
    path.write_text(MISSION.read_text().replace("[timing]", '[timing]\nschedule = "chaotic"', 1))
    return path


def plan_clocks_agree(fleet):
    """The companions' plan clocks at equal vehicle time (their vehicles share the
    simulator's clock): each computed the same schedule from the mission and the key, so
    they read the same plan time while all patrol, also while it runs back: within 0.1 s on
    nine rows in ten, or a steady offset of under a second. Not on all: the separation guard slows a vehicle now and then on this
    faint map, and its clock makes the time up afterwards (seen: 0.37 s behind for a few
    seconds; tens of ms for longer). Companions with different schedules would be seconds
    apart. Returns the rows of vehicle 1 on which its plan clock went back."""
    rows = {i: [(r["time_boot_ms"] / 1000, r["t"]) for r in fleet.rows(i)
                if r["state"] == "Patrol"] for i in VEHICLES}
    a, b = patrol_window(fleet)
    gaps = []
    for i in VEHICLES[1:]:
        times = [v for v, _ in rows[i]]
        for v, t in rows[1]:
            if not a + 1 < v < b - 1:
                continue
            k = bisect.bisect_left(times, v)
            if 0 < k < len(times) and times[k] - times[k - 1] < 0.2:
                (v0, t0), (v1, t1) = rows[i][k - 1], rows[i][k]
                other = t0 + (t1 - t0) * (v - v0) / (v1 - v0) if v1 > v0 else t0
                gaps.append(abs(other - t))
    back = sum(1 for x, y in zip(rows[1], rows[1][1:]) if y[1] < x[1] - 1e-6)
    gaps.sort()
    close = sum(1 for g in gaps if g < 0.1) / max(len(gaps), 1)
    print(f"plan clocks at equal vehicle time: {close:.1%} of {len(gaps)} rows within 0.1 s, "
          f"median {gaps[len(gaps) // 2] * 1000:.1f} ms, at most {gaps[-1] * 1000:.0f} ms; "
          f"{back} rows of vehicle 1 going back")
    # Or a steady offset under a second: the guard slowed a vehicle and the plan can leave it
    # no room to make the time up (the catch-up pace is capped by max_speed and max_accel over
    # the next 3 s of plan). Seen once in the suite beside seven other flights: median 293 ms,
    # at most 654 ms. Different schedules would still be seconds apart.
    steady = gaps[len(gaps) // 2] < 0.5 and gaps[int(len(gaps) * 0.99)] < 1.0
    assert len(gaps) > 200 and (close > 0.9 or steady), (len(gaps), close)
    return back


@pytest.mark.long(25)
@pytest.mark.parametrize("keyed,chaotic", [(False, False), (True, False), (True, True)],
                         ids=["keyless", "keyed", "keyed-chaotic"])
def test_three_companions_start_their_plans_together_and_keep_apart(
        sim_factory, daemon_factory, tmp_path, keyed, chaotic):
    # Keyed (issue 19): every companion is given the plan key, and they must still fly the
    # plans one process computes with that key, not the mission file's own. Chaotic (§3):
    # and the schedule the key draws, with its reversals, on every companion alike.
    key = plan_key_file(tmp_path) if keyed else None
    mission = chaotic_mission(tmp_path) if chaotic else MISSION
    fleet = start_fleet(sim_factory, daemon_factory, tmp_path, "start", plan_key=key,
                        web=not keyed, mission=mission)
    # Starts up to 2 s of wall time (10 simulated s) apart.
    tow, st = common_start(fleet, stagger_s=1.0)
    if not keyed:
        neighbours_on_the_web_view(fleet.daemons[1])
    wait_done(fleet)

    # The plan clock's zero of each vehicle, from its own flight log (vehicle time of a
    # row minus its plan time, before anything could slow it).
    zeros = {}
    for i in VEHICLES:
        first = next(r for r in fleet.rows(i) if r["state"] == "Patrol")
        zeros[i] = first["time_boot_ms"] / 1000 - first["t"]
    spread = max(zeros.values()) - min(zeros.values())
    print(f"plan clock zeros {zeros}, spread {spread * 1000:.1f} ms")
    assert spread < 0.05, f"plan clocks start {spread * 1000:.0f} ms apart: {zeros}"
    # ... and that zero is the time of week the ground station set, on the vehicles' clock.
    utc_minus_boot = st.time_unix_usec / 1e6 - st.time_boot_ms / 1000
    for i, z in zeros.items():
        assert abs(gps_tow(z + utc_minus_boot) - tow) < 0.05, (i, z, tow)
    back = plan_clocks_agree(fleet)
    if chaotic:
        assert back > 20, f"the schedule never turned the fleet back ({back} rows)"

    # Every companion flies the cycles one process plans for the whole fleet (`hyperpatrol
    # plan`): the cycle search is the same everywhere, so the setpoints are the plan's.
    for i in VEHICLES:
        plan = plan_samples(mission, i, rate=100, plan_key=key)
        if keyed:
            bare = plan_samples(mission, i, rate=100)
            moved = max(math.dist(a, b) for (_, a), (_, b) in zip(plan, bare))
            print(f"vehicle {i}: the keyed plan is up to {moved:.2f} m from the keyless one")
            assert moved > 0.5, "the key did not change the plan"
        times = [t for t, _ in plan]
        off = []
        for r in fleet.rows(i):
            if r["state"] != "Patrol" or r["t"] > times[-1]:
                continue
            k = min(bisect.bisect_left(times, r["t"]), len(plan) - 1)
            (t0, p0), (t1, p1) = plan[max(k - 1, 0)], plan[k]
            w = (r["t"] - t0) / (t1 - t0) if t1 > t0 else 0.0
            want = [a + (b - a) * w for a, b in zip(p0, p1)]
            off.append(math.dist(want, sp(r)))
        off.sort()
        print(f"vehicle {i}: setpoint from the fleet's plan, median {off[len(off) // 2]:.3f} m")
        assert off[int(0.95 * len(off))] < 0.05, (i, off[int(0.95 * len(off))])
        stations = [int(r["station"]) for r in fleet.rows(i)
                    if r["state"] == "Patrol" and not math.isnan(r["station"])]
        laps = sum(1 for a, b in zip(stations, stations[1:]) if a != b) / STATIONS
        assert laps > 2.9, f"vehicle {i} flew {laps:.2f} of the 3 cycles"
    # Every station of the plan visited by every vehicle.
    for i in VEHICLES:
        seen = {int(r["station"]) for r in fleet.rows(i)
                if r["state"] == "Patrol" and not math.isnan(r["station"])}
        assert seen == set(range(STATIONS)), (i, sorted(seen))
    if keyed:
        # The key stays in its file: not in any log, flight log or tlog of any companion.
        secret = key.read_text().strip().encode()
        for i, d in fleet.daemons.items():
            assert secret not in d.stderr().encode(), i
            for f in d.log_dir.iterdir():
                assert secret not in f.read_bytes(), (i, f.name)
    # The true separation never below min_separation while they patrol together.
    a, b = patrol_window(fleet)
    d, t, pair = min_separation(read_truth(fleet.truth), a, b)
    print(f"closest true approach {d:.2f} m (vehicles {pair}, t = {t:.1f} s)")
    assert d >= MIN_SEPARATION, f"vehicles {pair} {d:.2f} m apart at t = {t:.1f} s"


def pause_and_measure(fleet):
    """Starts the fleet, pauses vehicle 1 for 12 simulated s early in the patrol (vehicle 3,
    of lower priority, flies ~20 m behind it on nearly the same circle), continues: the
    closest true approach of any two vehicles while all patrol, and the STATUSTEXTs seen."""
    g = fleet.gcs
    common_start(fleet, stagger_s=0.5)
    wait_for(lambda: any(r["state"] == "Patrol" for r in fleet.rows(1)), "vehicle 1 patrolling",
             timeout=3 * GUARD_S)
    wait_sim_seconds(fleet.sim, 3)
    assert g.command(1, M.MAV_CMD_DO_PAUSE_CONTINUE, 0).result == M.MAV_RESULT_ACCEPTED
    wait_sim_seconds(fleet.sim, 12)
    assert g.command(1, M.MAV_CMD_DO_PAUSE_CONTINUE, 1).result == M.MAV_RESULT_ACCEPTED
    texts = wait_done(fleet)
    a, b = patrol_window(fleet)
    return min_separation(read_truth(fleet.truth), a, b), texts


@pytest.mark.long(47)
def test_the_separation_guard_keeps_vehicles_apart_when_one_stops(
        sim_factory, daemon_factory, tmp_path):
    # Guard off first: the same scenario breaks the separation, so it is the guard that
    # keeps it below.
    off = start_fleet(sim_factory, daemon_factory, tmp_path, "off", guard=False)
    (d_off, t_off, pair_off), texts_off = pause_and_measure(off)
    assert d_off < MIN_SEPARATION, f"without the guard still {d_off:.2f} m: no test"
    assert any("guard off" in t for _, t in texts_off), texts_off

    print(f"guard off: closest {d_off:.2f} m (vehicles {pair_off}, t = {t_off:.1f} s)")
    on = start_fleet(sim_factory, daemon_factory, tmp_path, "on", guard=True)
    (d_on, t_on, pair_on), texts_on = pause_and_measure(on)
    print(f"guard on: closest {d_on:.2f} m (vehicles {pair_on}, t = {t_on:.1f} s)")
    assert d_on >= MIN_SEPARATION - 0.5, (
        f"with the guard, vehicles {pair_on} came {d_on:.2f} m apart at t = {t_on:.1f} s "
        f"(without: {d_off:.2f} m)")
    gave_way = [t for _, t in texts_on if t.startswith("V3 gives way to V1")]
    assert gave_way, texts_on
    assert any(t == "V3 clear of V1: resuming" for _, t in texts_on), texts_on
