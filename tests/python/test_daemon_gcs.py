"""A pymavlink mission script on the daemon's GCS endpoint drives a 3-vehicle ArduPilot fleet:
discovery, the daemon's parameters, start, pause/continue, an in-flight HP_SCALE change and a
fleet-wide land, each acknowledged; the flight is checked against `hyperpatrol plan`."""

import math
import re

import pytest
from pymavlink import mavutil

from conftest import wait_for
from daemon_fixtures import (
    wait_daemon_text,
    DAEMON_COMPID,
    DAEMON_SYSID,
    MAV_AUTOPILOT_INVALID,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MISSIONS,
    Collector,
    Polyline,
    daemon_command,
    global_to_enu,
    plan_samples,
    plan_waypoints,
    pos,
    read_flight_log,
    sim_vehicles,
    sp,
    statustext,
    wait_sim_seconds,
)

M = mavutil.mavlink
MISSION = MISSIONS / "ring3.toml"
IDS = (1, 2, 3)
RADIUS, HEIGHT = 10.0, 10.0  # the ring3 circle
SCALE = 2.0  # ring3 map.scale


def band_offset(p):
    """Distance of a mission-ENU point from the ring3 contour (the circle): the chaotic offset
    lies in the plane normal to the circle, so this is |W - P[s]| at a waypoint."""
    return math.hypot(math.hypot(p[0], p[1]) - RADIUS, p[2] - HEIGHT)


def rms(xs):
    xs = list(xs)
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def wait_text(col, sysid, pattern, since):
    """The daemon's STATUSTEXT `V<sysid> ...` matching `pattern` (regex) at/after `since`."""
    return wait_daemon_text(col, rf"^V{sysid} {pattern}", since)


def boot_ms_after(col, sysid, mark):
    """time_boot_ms of vehicle `sysid`'s first LOCAL_POSITION_NED at/after `mark`."""
    _, _, p = col.wait("LOCAL_POSITION_NED", lambda m: m.get_srcSystem() == sysid, since=mark)
    return p.time_boot_ms


def visited_waypoints(path, waypoints, tol=0.05):
    """Waypoint indices j whose point the setpoint path passes within `tol` of."""
    line = Polyline(path)
    return [j for j, _, w in waypoints if line.distance(w) < tol]


def longest_run(js):
    """Longest run of consecutive integers in a sorted list."""
    best, cur = [], []
    for j in js:
        cur = cur + [j] if cur and j == cur[-1] + 1 else [j]
        if len(cur) > len(best):
            best = cur
    return best


@pytest.mark.long(32)
def test_mission_script_on_the_gcs_endpoint_drives_the_fleet(patrol, tmp_path):
    # The plans at scale S and S/2, computed before the flight: on a 2-core host the test's
    # own CPU use must not starve the simulator and the daemon while they fly.
    half = tmp_path / "ring3-half.toml"
    half.write_text(MISSION.read_text().replace("scale = 2.0", f"scale = {SCALE / 2}"))
    plans = {}
    for i in IDS:
        a, b = plan_samples(MISSION, i), plan_samples(half, i)
        plans[i] = {
            "a": a, "b": b, "line_a": Polyline([q for _, q in a]),
            "line_b": Polyline([q for _, q in b]),
            "wp_a": plan_waypoints(MISSION, i), "wp_b": plan_waypoints(half, i),
        }

    p = patrol(MISSION, vehicles=3)
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    try:
        # --- discovery: three ArduPilot quadrotors and the daemon, an onboard controller.
        for i in IDS:
            col.wait(
                "HEARTBEAT",
                lambda h, i=i: h.get_srcSystem() == i and h.get_srcComponent() == 1
                and h.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and h.type == M.MAV_TYPE_QUADROTOR,
                what=f"vehicle {i} heartbeat",
            )
        _, _, hb = col.wait(
            "HEARTBEAT", lambda h: h.get_srcSystem() == DAEMON_SYSID, what="daemon heartbeat"
        )
        assert hb.get_srcComponent() == DAEMON_COMPID
        assert hb.type == MAV_TYPE_ONBOARD_CONTROLLER and hb.autopilot == MAV_AUTOPILOT_INVALID

        # --- the daemon's parameters: every HP_* once, with count and index.
        mark = col.mark()
        m.mav.param_request_list_send(DAEMON_SYSID, DAEMON_COMPID)
        col.wait(
            "PARAM_VALUE",
            lambda v: v.get_srcSystem() == DAEMON_SYSID and v.param_index == v.param_count - 1,
            since=mark, what="last PARAM_VALUE",
        )
        # Anything the daemon still had to say about the request precedes its next heartbeat.
        hb_mark = col.mark()
        col.wait("HEARTBEAT", lambda h: h.get_srcSystem() == DAEMON_SYSID, since=hb_mark)
        values = [v for _, v in col.since(mark, "PARAM_VALUE", DAEMON_SYSID)]
        names = sorted(v.param_id for v in values)
        assert names == ["HP_FF", "HP_RATE_HZ", "HP_SCALE", "HP_SPEED", "HP_START_TOW",
                         "HP_YAW_MODE"], names
        assert {v.param_count for v in values} == {6}
        assert sorted(v.param_index for v in values) == [0, 1, 2, 3, 4, 5]
        by_name = {v.param_id: v.param_value for v in values}
        assert by_name["HP_SCALE"] == SCALE and by_name["HP_SPEED"] == 5.0
        assert by_name["HP_RATE_HZ"] == 20.0 and by_name["HP_YAW_MODE"] == 0.0  # face_axis
        assert by_name["HP_START_TOW"] == -1.0  # no common start: each on arrival
        assert by_name["HP_FF"] == 1.0  # the adaptive feed-forward, on by default

        # --- nothing arms before an explicit start (takeoff = true, no --autostart).
        for i in IDS:
            wait_text(col, i, r"Ready:", 0)
        wait_sim_seconds(p.sim, 8.0)
        assert all(v["armed"] == 0 for v in sim_vehicles(p.sim).values()), sim_vehicles(p.sim)
        mark = col.mark()
        ack = daemon_command(m, col, M.MAV_CMD_MISSION_START, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        # A start repeated while the vehicles take off is accepted, not DENIED.
        wait_text(col, IDS[0], r"TakingOff:", mark)
        ack = daemon_command(m, col, M.MAV_CMD_MISSION_START, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        patrol_at = {}
        for i in IDS:
            patrol_at[i], _, _ = wait_text(col, i, r"Patrol:", mark)
        wait_sim_seconds(p.sim, 15.0)

        # --- pause: every vehicle below 0.2 m/s within 3 simulated seconds, and stays there.
        pause_mark = mark = col.mark()
        ack = daemon_command(m, col, M.MAV_CMD_DO_PAUSE_CONTINUE, 0, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        paused_ms = {i: boot_ms_after(col, i, mark) for i in IDS}
        wait_sim_seconds(p.sim, 5.0)
        # Checked after the flight (below).
        pause_samples = {
            i: [(q.time_boot_ms, math.sqrt(q.vx**2 + q.vy**2 + q.vz**2))
                for _, q in col.since(mark, "LOCAL_POSITION_NED", i)]
            for i in IDS
        }

        # --- continue: back on the planned trajectory.
        mark = col.mark()
        ack = daemon_command(m, col, M.MAV_CMD_DO_PAUSE_CONTINUE, 1, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        resumed_ms = {}
        for i in IDS:
            wait_text(col, i, r"(Patrol|Transit):", mark)
            resumed_ms[i] = boot_ms_after(col, i, mark)
        wait_sim_seconds(p.sim, 18.0)

        # --- HP_SCALE halved in flight: echoed, then the band of the setpoints halves.
        mark = col.mark()
        m.mav.param_set_send(
            DAEMON_SYSID, DAEMON_COMPID, b"HP_SCALE", SCALE / 2, M.MAV_PARAM_TYPE_REAL32
        )
        _, _, echo = col.wait(
            "PARAM_VALUE",
            lambda v: v.get_srcSystem() == DAEMON_SYSID and v.param_id == "HP_SCALE",
            since=mark, what="HP_SCALE echo",
        )
        assert echo.param_value == SCALE / 2 and echo.param_count == 6
        scaled_ms = {i: boot_ms_after(col, i, mark) for i in IDS}
        wait_sim_seconds(p.sim, 30.0)

        # --- stop: NAV_LAND to the daemon lands every vehicle.
        ack = daemon_command(m, col, M.MAV_CMD_NAV_LAND)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        wait_for(
            lambda: all(
                v["landed"] == 1 and v["armed"] == 0 for v in sim_vehicles(p.sim).values()
            ),
            "every vehicle landed and disarmed",
        )
        for i in IDS:
            wait_text(col, i, r"Done:", 0)
        # Every transition was announced (STATUSTEXT per vehicle).
        texts = [statustext(s) for _, s in col.since(0, "STATUSTEXT", DAEMON_SYSID)]
        for i in IDS:
            for state in ("TakingOff", "Transit", "Patrol", "Paused", "Ending(land)", "Done"):
                assert any(t.startswith(f"V{i} {state}:") for t in texts), (i, state, texts)
    finally:
        col.close()
    p.daemon.stop()

    # --- what the script saw: positions moving along the planned path until the pause.
    for i in IDS:
        msgs = [
            g for k, (_, g) in enumerate(col.msgs[:pause_mark])
            if k >= patrol_at[i] and g.get_type() == "GLOBAL_POSITION_INT"
            and g.get_srcSystem() == i
        ]
        assert len(msgs) > 50, f"vehicle {i}: {len(msgs)} positions"
        # Skip the first second: the transit's last metres end on the path, not along it.
        fixes = [global_to_enu(g, i) for g in msgs if g.time_boot_ms >= msgs[0].time_boot_ms + 1000]
        travelled = sum(math.dist(a, b) for a, b in zip(fixes, fixes[1:]))
        assert travelled > 15.0, f"vehicle {i} moved {travelled:.1f} m"
        off = [plans[i]["line_a"].distance(f) for f in fixes]
        k = max(range(len(off)), key=off.__getitem__)
        assert off[k] < 1.0, f"vehicle {i}: {off[k]:.2f} m off the planned path at {fixes[k]}"

    # --- the pause, from the script's LOCAL_POSITION_NED velocities.
    for i in IDS:
        samples = pause_samples[i]
        late = [v for t, v in samples if t >= paused_ms[i] + 3000]
        assert late, f"vehicle {i}: no samples 3 s after the pause"
        assert max(late) < 0.2, f"vehicle {i} still at {max(late):.2f} m/s 3 s after pause"
        assert max(v for t, v in samples if t <= paused_ms[i] + 200) > 0.5, (
            f"vehicle {i} was not moving before the pause"
        )
        slow = next(t for t, v in samples if t > paused_ms[i] and v < 0.2)
        print(f"V{i} pause: below 0.2 m/s after {(slow - paused_ms[i]) / 1000:.2f} s, "
              f"max {max(late):.3f} m/s from 3 s on")

    # --- the flight logs against the plans at scale S and S/2.
    for i in IDS:
        rows = read_flight_log(p.log_dir / f"vehicle-{i}.csv")
        plan_a, plan_b = plans[i]["line_a"], plans[i]["line_b"]
        wp_a, wp_b = plans[i]["wp_a"], plans[i]["wp_b"]
        assert [(j, s) for j, s, _ in wp_a] == [(j, s) for j, s, _ in wp_b]

        def window(lo_ms, hi_ms, state="Patrol"):
            return [r for r in rows if lo_ms <= r["time_boot_ms"] < hi_ms and r["state"] == state]

        before = window(0, paused_ms[i])
        paused = window(paused_ms[i], resumed_ms[i], "Paused")
        # The blend back from the hold picks up the plan's speed (5 m/s) within 80 % of
        # max_accel (3 m/s²): 3.75·5/2.4 + sqrt(11.54·d/2.4) s, under 10 s for the d < 0.5 m
        # a pause leaves; then on the plan.
        again = window(resumed_ms[i] + 10000, scaled_ms[i])
        # The re-plan blends over >= 3 s, and may wait for a blend in progress: skip 8 s.
        after = window(scaled_ms[i] + 8000, math.inf)
        assert len(before) > 100 and len(again) > 60 and len(after) > 300, (
            len(before), len(again), len(after))

        # Patrol setpoints lie on the planned path; pause holds one point.
        for name, part in (("before the pause", before), ("after continue", again)):
            worst = max(plan_a.distance(sp(r)) for r in part)
            assert worst < 0.05, f"vehicle {i} {name}: setpoint {worst:.3f} m off the plan"
        assert paused, f"vehicle {i}: no Paused rows"
        assert max(math.dist(sp(r), sp(paused[0])) for r in paused) < 1e-6
        worst = max(plan_b.distance(sp(r)) for r in after)
        assert worst < 0.05, f"vehicle {i} after HP_SCALE: {worst:.3f} m off the S/2 plan"

        # Which waypoints the setpoints passed through, and their offsets from the contour.
        js_before = longest_run(visited_waypoints([sp(r) for r in before], wp_a))
        js_after = longest_run(visited_waypoints([sp(r) for r in after], wp_b))
        assert len(js_before) >= 4 and len(js_after) >= 6, (js_before, js_after)
        # The recorded setpoints' offsets from the contour at those waypoints, against the S
        # plan's offsets at the same waypoints: half.
        nearest = [min((r for r in after), key=lambda r: math.dist(sp(r), wp_b[j][2]))
                   for j in js_after]
        flown = rms(band_offset(sp(r)) for r in nearest)
        full = rms(band_offset(wp_a[j][2]) for j in js_after)
        assert abs(flown / full - 0.5) < 0.05, f"vehicle {i}: band ratio {flown / full:.3f}"
        # And the S-scale waypoints are no longer flown where their offset is large.
        line_after = Polyline([sp(r) for r in after])
        missed = [j for j in js_after if band_offset(wp_a[j][2]) > 1.0]
        assert missed and all(line_after.distance(wp_a[j][2]) > 0.4 for j in missed)

        # Flown positions: their spread about the contour, after vs before, is the plans'
        # spread over the same stretches (plan time t of the S/2 plan after, of the S plan
        # before), which is about half.
        def spread(part):
            return rms(band_offset(pos(r)) for r in part if not math.isnan(r["pos_x"]))

        def plan_spread(samples, parts):
            spans = [(part[0]["t"], part[-1]["t"]) for part in parts]
            return rms(band_offset(q) for t, q in samples if any(a <= t <= b for a, b in spans))

        ratio = spread(after) / spread(before + again)
        expected = (plan_spread(plans[i]["b"], [after])
                    / plan_spread(plans[i]["a"], [before, again]))
        print(f"V{i}: waypoints flown before {len(js_before)}, after {len(js_after)}; setpoint "
              f"band ratio at the waypoints {flown / full:.3f}; flown-position band ratio "
              f"{ratio:.3f}, planned {expected:.3f}")
        assert expected < 0.75 and abs(ratio - expected) < 0.05, (ratio, expected)
