"""Live keep-outs over MAVLink's fence protocol, as a pymavlink script drives them: during a
3-vehicle patrol an exclusion circle is uploaded across the vehicles' paths; the fleet
re-plans around it (no setpoint and no true position inside its margin afterwards, no jump at
the switch, separation kept); then a circle on the contour itself, which no scale can fly
around, is refused with the reason and the vehicles hold. The same for an endless patrol, whose
cycles are planned in flight: re-planned from its start by the cycle search, and every cycle
planned after keeps the margin."""

import csv
import io
import math
import json
import os
import re
import shutil

os.environ["MAVLINK20"] = "1"  # mission_type is a MAVLink 2 extension field

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from daemon_fixtures import (  # noqa: E402
    DAEMON_COMPID,
    DAEMON_SYSID,
    MISSIONS,
    Collector,
    daemon_command,
    home_enu,
    plan_samples,
    read_flight_log,
    run_hyperpatrol,
    sim_vehicles,
    sp,
    statustext,
    wait_daemon_text,
    wait_sim_seconds,
)
from conftest import sim_time_s, wait_for  # noqa: E402

mavutil.set_dialect("ardupilotmega")
M = mavutil.mavlink
MISSION = MISSIONS / "tower3.toml"
IDS = (1, 2, 3)
FENCE = M.MAV_MISSION_TYPE_FENCE
MARGIN = 2.0  # the daemon's margin for fence items (keepout::DEFAULT_MARGIN)
# Beside the helix (r = 15 m) at 285°: the chaotic offsets cross it (the plans without it come
# 1.07 m inside its margin), the contour does not. Most places beside this fleet's helix
# cannot be flown around with the separation kept (`check` with it as a [[keepout]] says so):
# shrinking the scale there takes the offsets that keep the vehicles apart where they pass.
CRANE = (19.0 * math.cos(math.radians(285)), 19.0 * math.sin(math.radians(285)), 1.0)
# On the contour at 0° (station 0's column): no scale keeps a margin from it.
ON_CONTOUR = (15.0, 0.0, 1.0)


def clearance(p, zone):
    """Horizontal distance of `p` from the circle's edge, less the margin (< 0: too near)."""
    x, y, r = zone
    return math.hypot(p[0] - x, p[1] - y) - r - MARGIN


def upload_circle(m, col, zone):
    """The fence protocol: MISSION_COUNT(1), answer the request with one exclusion circle in
    the mission frame (MAV_FRAME_LOCAL_ENU, metres × 1e4), wait for the MISSION_ACK."""
    x, y, r = zone
    mark = col.mark()
    m.mav.mission_count_send(DAEMON_SYSID, DAEMON_COMPID, 1, FENCE)
    col.wait(
        "MISSION_REQUEST_INT",
        lambda q: q.get_srcSystem() == DAEMON_SYSID and q.seq == 0 and q.mission_type == FENCE,
        since=mark, what="MISSION_REQUEST_INT 0",
    )
    m.mav.mission_item_int_send(
        DAEMON_SYSID, DAEMON_COMPID, 0, M.MAV_FRAME_LOCAL_ENU,
        M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 0, 1, r, 0, 0, 0,
        int(x * 1e4), int(y * 1e4), 0, FENCE,
    )
    idx, _, ack = col.wait(
        "MISSION_ACK",
        lambda a: a.get_srcSystem() == DAEMON_SYSID and a.mission_type == FENCE,
        since=mark, what="MISSION_ACK of the fence",
    )
    assert ack.type == M.MAV_MISSION_ACCEPTED, ack
    return idx


def positions(sim):
    """{sysid: mission-ENU (x, y, z)} from the simulator's status (NED from each home)."""
    out = {}
    for i, v in sim_vehicles(sim).items():
        h = home_enu(i)
        out[i] = (h[0] + v["e"], h[1] + v["n"], h[2] - v["d"])
    return out


def wait_all_far(sim, zone, distance):
    """Until every vehicle is `distance` m (horizontally) or more from the zone's centre: the
    upload then meets no vehicle in the middle of it."""
    wait_for(
        lambda: all(math.hypot(p[0] - zone[0], p[1] - zone[1]) >= distance
                    for p in positions(sim).values()),
        f"every vehicle {distance} m from {zone}", poll=0.05,
    )


def read_truth(path):
    """{sysid: [(sim s, mission-ENU position)]} from the simulator's ground-truth CSV."""
    text = path.read_text()
    text = text[: text.rfind("\n") + 1]
    out = {i: [] for i in IDS}
    for r in csv.DictReader(io.StringIO(text, newline="")):
        i = int(r["sysid"])
        h = home_enu(i)
        out[i].append((float(r["t"]),
                       (h[0] + float(r["e"]), h[1] + float(r["n"]), h[2] - float(r["d"]))))
    return out


def start_across(patrol, mission, zone, tmp_path):
    """Checks that `mission`'s plans enter `zone`'s margin, then starts its 3-vehicle patrol
    with the simulator recording ground truth: (patrol, connection, collector, truth CSV)."""
    before = {i: min(clearance(q, zone) for _, q in plan_samples(mission, i, rate=20))
              for i in IDS}
    assert min(before.values()) < 0.0, before
    truth_csv = tmp_path / "truth.csv"
    p = patrol(mission, vehicles=3, sim_args=("--record", truth_csv, "--record-rate", 50))
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    try:
        for i in IDS:
            wait_daemon_text(col, rf"^V{i} Ready:", 0)
        ack = daemon_command(m, col, M.MAV_CMD_MISSION_START, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        for i in IDS:
            wait_daemon_text(col, rf"^V{i} Patrol:", 0)
    except BaseException:
        col.close()
        raise
    return p, m, col, truth_csv


def upload_across(p, m, col, zone, far, replanned=r"\d+"):
    """Uploads `zone` once every vehicle is `far` m from it, and waits for the fleet's
    re-plan of `replanned` vehicles (a pattern): (the collector's mark of the upload, its sim
    time)."""
    wait_all_far(p.sim, zone, far)
    up = upload_circle(m, col, zone)
    t_up = sim_time_s(p.sim)
    wait_daemon_text(col, rf"^keep-outs: {replanned} vehicles re-planned", up)
    return up, t_up


def land_all(p, m, col):
    """NAV_LAND for the fleet, accepted, and every vehicle on the ground."""
    ack = daemon_command(m, col, M.MAV_CMD_NAV_LAND)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    wait_for(lambda: all(v["landed"] == 1 for v in sim_vehicles(p.sim).values()),
             "every vehicle landed")


def assert_kept_out(p, truth_csv, zone, t_up, t_end, setpoints, positions):
    """From the upload at sim time `t_up`: at least `setpoints` patrol setpoints per vehicle,
    none within the margin, no jump in the 15 s after the upload, and (ground truth, up to
    `t_end`) at least `positions` true positions, none within the margin; then the report's
    separation over the whole flight."""
    truth = read_truth(truth_csv)
    for i in IDS:
        rows = read_flight_log(p.log_dir / f"vehicle-{i}.csv")
        # The daemon's rows carry the autopilot's boot clock: the simulator's clock here.
        after = [r for r in rows if r["time_boot_ms"] / 1000.0 >= t_up and r["state"] == "Patrol"]
        assert len(after) > setpoints, (i, len(after))
        worst = min(clearance(sp(r), zone) for r in after)
        print(f"V{i}: {len(after)} patrol setpoints after the upload, nearest {worst + MARGIN:.2f} m "
              f"from the crane's edge")
        assert worst >= 0.0, f"V{i}: a setpoint {-worst:.2f} m inside the crane's margin"
        # No jump: each setpoint continues the last step, scaled to its own interval of the
        # vehicle's clock, up to 0.2 m. Setpoints are not evenly spaced on a loaded host, and
        # extrapolated as if they were, a short step then a long one was "a jump" of 0.21 m at
        # 5 m/s. (Not plan time: a re-plan moves each vehicle to the nearest point of its new
        # plan, so plan time jumps where the setpoints must not.)
        seq = [r for r in rows if t_up - 1.0 <= r["time_boot_ms"] / 1000.0 <= t_up + 15.0]

        def step_miss(a, b, c):
            k = (c["time_boot_ms"] - b["time_boot_ms"]) / (b["time_boot_ms"] - a["time_boot_ms"])
            return math.dist(sp(c), tuple(bb + (bb - aa) * k for aa, bb in zip(sp(a), sp(b))))

        jumps = [
            step_miss(a, b, c)
            for a, b, c in zip(seq, seq[1:], seq[2:])
            if 0 < c["time_boot_ms"] - b["time_boot_ms"] <= 80
            and 0 < b["time_boot_ms"] - a["time_boot_ms"] <= 80
        ]
        print(f"V{i}: largest step miss {max(jumps, default=0):.3f} m over {len(jumps)} steps")
        assert len(jumps) > 100 and max(jumps) <= 0.2, (i, len(jumps), max(jumps, default=0))
        flown = [q for t, q in truth[i] if t_up + 0.5 <= t <= t_end]
        assert len(flown) > positions, (i, len(flown))
        nearest = min(clearance(q, zone) for q in flown)
        print(f"V{i}: truth nearest {nearest + MARGIN:.2f} m from the crane's edge")
        assert nearest >= 0.0, f"V{i} flew {-nearest:.2f} m into the crane's margin"
    # Separation over the whole flight, by the report (ground truth).
    shutil.copy(truth_csv, p.log_dir / "truth.csv")
    r = run_hyperpatrol("report", p.log_dir, "--json", "--no-plots")
    assert r.returncode == 0, r.stderr
    fleet = json.loads(r.stdout)["fleet"]
    print("closest approach", fleet["separation"])
    assert fleet["separation_ok"], fleet["separation"]


@pytest.mark.long(28)
def test_a_live_exclusion_circle_is_flown_around_and_one_on_the_contour_is_refused(
        patrol, tmp_path):
    # The crane is across the paths: the plans without it come inside its margin.
    p, m, col, truth_csv = start_across(patrol, MISSION, CRANE, tmp_path)
    try:
        wait_sim_seconds(p.sim, 10.0)

        # --- the crane moves in: uploaded while no vehicle is within 12 m of it.
        up, t_up = upload_across(p, m, col, CRANE, 12.0)
        # Two turns of the helix: every vehicle passes the crane's side twice.
        wait_sim_seconds(p.sim, 45.0)

        # --- a circle on the contour: refused with the reason, and the vehicles hold.
        wait_all_far(p.sim, ON_CONTOUR, 8.0)
        bad = upload_circle(m, col, ON_CONTOUR)
        _, _, refused = wait_daemon_text(col, r"^keep-outs: re-plan refused", bad)
        held = {i: wait_daemon_text(col, rf"^V{i} held: its plan enters a keep-out", bad)
                for i in IDS}
        for i in IDS:
            wait_daemon_text(col, rf"^V{i} Paused", bad)
        wait_sim_seconds(p.sim, 5.0)
        t_bad = sim_time_s(p.sim)

        land_all(p, m, col)
        texts = [statustext(s) for _, s in col.since(up, "STATUSTEXT", DAEMON_SYSID)]
    finally:
        col.close()
    p.daemon.stop()
    print("refused:", statustext(refused), "| held:", sorted(held))
    replaced = [t for t in texts if "plan replaced" in t]
    assert {int(t[1]) for t in replaced} == set(IDS), texts

    assert_kept_out(p, truth_csv, CRANE, t_up, t_bad, setpoints=500, positions=1000)


@pytest.mark.long(28)
def test_the_tower_crane_demo_visits_every_station_and_enters_no_margin(tmp_path):
    """`hyperpatrol demo --mission config/tower-crane.toml`: the shipped mission with a crane
    and a roof mast flies round them, every station visited, no setpoint and no true position
    (the simulator's ground truth) within a margin, and the report prices the keep-outs."""
    out = tmp_path / "demo"
    mission = MISSIONS.parent.parent.parent / "config" / "tower-crane.toml"
    r = run_hyperpatrol("demo", "--mission", mission, "--out", out, "--speedup", 10, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "keep-out coverage price:" in r.stdout, r.stdout
    # The daemon says at its start which of the mission's keep-outs are in force.
    for name in ("crane mast", "crane jib", "roof mast"):
        assert re.search(rf"mission keep-out in force: .*name={name}|name={name}.*mission keep-out "
                         rf"in force", r.stderr.replace('"', '')), r.stderr[-3000:]
    rep = run_hyperpatrol("report", out, "--json", "--no-plots")
    assert rep.returncode == 0, rep.stderr
    report = json.loads(rep.stdout)
    for v in report["vehicles"]:
        assert v["source"] == "truth", v["source"]
        assert v["stations_visited"] == v["steps"] == 40, v
        assert v["keepout_setpoints"] == 0 and v["keepout_positions"] == 0, v
        name, d = v["keepout_closest"]
        print(f"V{v['id']}: closest flown approach {d:.2f} m to {name}")
        assert d > 0.0
    price = report["fleet"]["keepout_price"]
    assert price["with"]["fraction"] < price["without"]["fraction"], price
    assert [n for n, _ in price["each"]] == ["crane mast", "crane jib", "roof mast"], price


# ring3 (r = 10 m, z = 10 m) patrolled endlessly: its cycles are ~40 s, so a flight of two
# minutes crosses several cycles planned in flight after the upload.
RING_CRANE = (0.0, 14.0, 1.0)  # north of the ring: its offsets reach 3 m out, the contour 1 m


@pytest.mark.long(39)
def test_an_endless_patrol_is_replanned_around_a_live_crane_cycle_after_cycle(patrol, tmp_path):
    """Issue 22 for missions of cycles: an exclusion circle uploaded into an endless patrol
    re-plans the whole patrol (the cycle search from its start, up to where the fleet has got
    to) and the cycles the daemon plans in flight afterwards keep its margin too; no setpoint
    and no true position enters it, with no jump at the switch."""
    text = (MISSIONS / "ring3.toml").read_text()
    text = re.sub(r"(?m)^waypoints\s*=.*$", 'cycles = "endless"\nmax_duration = 900', text)
    mission = tmp_path / "ring3-endless.toml"
    mission.write_text(text)
    p, m, col, truth_csv = start_across(patrol, mission, RING_CRANE, tmp_path)
    try:
        wait_sim_seconds(p.sim, 5.0)
        up, t_up = upload_across(p, m, col, RING_CRANE, 9.0, replanned="3")
        # Three cycles past the upload: at least two of them planned in flight by the new
        # plans' planner thread.
        wait_sim_seconds(p.sim, 125.0)
        t_end = sim_time_s(p.sim)
        land_all(p, m, col)
    finally:
        col.close()
    p.daemon.stop()
    log = p.daemon.stderr()
    switch = log.find("fleet re-planned")
    assert switch >= 0, log[-3000:]
    later = re.findall(r"planned cycle (\d+) \((\d+)\.\.(\d+) s\)", log[switch:])
    print("cycles planned after the re-plan:", later)
    assert len(later) >= 2, log[-3000:]
    assert all(float(s) > t_up for _, s, _ in later), (t_up, later)

    assert_kept_out(p, truth_csv, RING_CRANE, t_up, t_end, setpoints=1500, positions=3000)
