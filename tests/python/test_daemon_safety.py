"""The daemon hands control back safely: a pilot's mode change stops its setpoints (and is
announced), a link cut stops them and the rejoin does not jump, and a mission that leaves the
geofence is refused before anything is sent."""

import math
import socket
import time

import pytest
from pymavlink import mavutil

from conftest import GUARD_S, sim_time_s, wait_for
from daemon_fixtures import (
    wait_daemon_text,
    MISSIONS,
    Collector,
    pos,
    read_flight_log,
    run_hyperpatrol,
    sim_link_index,
    sim_vehicles,
    sp,
    tlog_messages,
    wait_rows,
    wait_sim_seconds,
)

M = mavutil.mavlink
MISSION = MISSIONS / "ring3.toml"
IDS = (1, 2, 3)


wait_text = wait_daemon_text


def setpoints_to(path, sysid):
    """[(timestamp, msg)] of the setpoints in a tlog addressed to `sysid`."""
    return [
        (t, m)
        for t, m in tlog_messages(path)
        if m.get_type().startswith("SET_POSITION_TARGET") and m.target_system == sysid
    ]


def start_fleet(patrol, flavor, **kw):
    p = patrol(MISSION, vehicles=3, flavor=flavor, autostart=True, **kw)
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    for i in IDS:
        wait_rows(p.log_dir / f"vehicle-{i}.csv", lambda r: r["state"] == "Patrol",
                  what=f"vehicle {i} patrolling")
    return p, m, col


@pytest.mark.parametrize("flavor,mode", [("ardupilot", "LOITER"), ("px4", "POSCTL")])
def test_pilot_mode_change_stops_the_setpoints_for_that_vehicle(patrol, flavor, mode):
    p, m, col = start_fleet(patrol, flavor)
    try:
        wait_sim_seconds(p.sim, 3.0)
        # The pilot's script: switch vehicle 2 with pymavlink's own set_mode.
        m.target_system, m.target_component = 2, 0
        mark = col.mark()
        m.set_mode(mode)
        col.wait(
            "COMMAND_ACK",
            lambda a: a.get_srcSystem() == 2 and a.command == M.MAV_CMD_DO_SET_MODE,
            since=mark, what="vehicle 2's DO_SET_MODE ack",
        )
        _, said_at, text = wait_text(col, rf"^V2 PilotOverride: mode changed to {mode}", mark)
        before = sim_vehicles(p.sim)
        wait_sim_seconds(p.sim, 5.0)
        after = sim_vehicles(p.sim)
    finally:
        col.close()
    # The simulator got nothing more for vehicle 2, and vehicle 2 stayed in the pilot's mode
    # (the daemon did not take it back); the others kept patrolling.
    print(f"{flavor}: setpoints received during 5 s after the override: "
          + ", ".join(f"V{i} {after[i]['setpoints'] - before[i]['setpoints']:.0f}" for i in IDS))
    assert after[2]["setpoints"] == before[2]["setpoints"], (before[2], after[2])
    assert after[2]["mode"] == mode, after[2]
    for i in (1, 3):
        assert after[i]["setpoints"] > before[i]["setpoints"] + 50, (before[i], after[i])
        assert after[i]["mode"] == ("GUIDED" if flavor == "ardupilot" else "OFFBOARD")
    p.daemon.stop()
    # The daemon's own record agrees: no setpoint to vehicle 2 after it announced the override.
    late = [t for t, _ in setpoints_to(p.log_dir / "traffic.tlog", 2) if t > said_at]
    assert late == [], f"{len(late)} setpoints to vehicle 2 after the override"
    assert setpoints_to(p.log_dir / "traffic.tlog", 1)[-1][0] > said_at


def test_link_cut_stops_the_setpoints_and_the_rejoin_does_not_jump(patrol):
    p, m, col = start_fleet(patrol, "ardupilot", per_vehicle_links=True)
    link2 = sim_link_index(p.sim, 2)
    try:
        wait_sim_seconds(p.sim, 3.0)
        mark = col.mark()
        assert p.sim.control(f"cut {link2}")[-1] == "ok"
        cut_at = sim_time_s(p.sim)
        _, lost_at, _ = wait_text(col, r"^V2 LinkLost:", mark)
        wait_for(lambda: sim_time_s(p.sim) >= cut_at + 5.0, "a 5 s (simulated) cut", poll=0.05)
        restored_at = time.time()
        assert p.sim.control(f"restore {link2}")[-1] == "ok"
        try:
            wait_text(col, r"^V2 (Patrol|Transit): link back", mark)
        except AssertionError as e:
            # Say what the daemon did with vehicle 2 instead (a CI failure is all we get).
            v2 = [ln for ln in p.daemon.stderr().splitlines() if "vehicle=2" in ln][-15:]
            raise AssertionError(f"{e}\nthe daemon's last lines for vehicle 2:\n" + "\n".join(v2))
        wait_sim_seconds(p.sim, 4.0)
    finally:
        col.close()
    p.daemon.stop()

    # No setpoint to vehicle 2 between the loss and the restore; vehicles 1 and 3 kept theirs.
    tlog = p.log_dir / "traffic.tlog"
    during = [t for t, _ in setpoints_to(tlog, 2) if lost_at <= t <= restored_at]
    assert during == [], f"{len(during)} setpoints to vehicle 2 during the cut"
    for i in (1, 3):
        assert sum(1 for t, _ in setpoints_to(tlog, i) if lost_at <= t <= restored_at) > 20

    # The rejoin starts where the vehicle is: the first setpoints after the gap are within 1 m
    # of the position the vehicle reported.
    rows = read_flight_log(p.log_dir / "vehicle-2.csv")
    assert all(r["state"] != "LinkLost" for r in rows)
    gaps = [(b["time_boot_ms"] - a["time_boot_ms"], k + 1) for k, (a, b) in enumerate(zip(rows, rows[1:]))]
    gap, k = max(gaps)
    assert gap > 1500, f"no gap in the setpoints of vehicle 2 (largest {gap} ms)"
    first = rows[k]
    assert not math.isnan(first["pos_x"]), first
    d0 = math.dist(sp(first), pos(first))
    assert d0 < 1.0, f"first setpoint after the rejoin {d0:.2f} m from the vehicle"
    # From there the setpoints move on without a jump: between consecutive setpoints no faster
    # than the mission's max_speed (8 m/s), for the rejoin's first 3 s.
    rejoin = [r for r in rows[k:] if r["time_boot_ms"] <= first["time_boot_ms"] + 3000]
    speeds = [math.dist(sp(a), sp(b)) / ((b["time_boot_ms"] - a["time_boot_ms"]) / 1000)
              for a, b in zip(rejoin, rejoin[1:])]
    assert len(speeds) > 30 and max(speeds) < 8.0, max(speeds)
    # Nor does the blend back run away from the vehicle: every setpoint of the rejoin stays
    # within 1 m of the position the vehicle reported.
    lag = [math.dist(sp(r), pos(r)) for r in rejoin if not math.isnan(r["pos_x"])]
    assert len(lag) > 30 and max(lag) < 1.0, f"a rejoin setpoint {max(lag):.2f} m from the vehicle"
    print(f"cut: setpoint gap {gap / 1000:.2f} s (vehicle), first rejoin setpoint {d0:.3f} m from "
          f"the vehicle ({first['state']}, t {rows[k - 1]['t']:.2f} -> {first['t']:.2f} s), then "
          f"setpoints at <= {max(speeds):.2f} m/s, <= {max(lag):.2f} m ahead of the vehicle")


def test_mission_leaving_the_geofence_is_refused_by_check_and_run(tmp_path):
    mission = MISSIONS / "fence_breach.toml"
    r = run_hyperpatrol("check", mission)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "safety.max_radius" in r.stdout and "geofence" in r.stdout, r.stdout

    # `run` refuses it too, before sending anything on its links.
    socks = []
    specs = []
    for role in ("--link", "--gcs"):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
        specs += [role, f"udpout:127.0.0.1:{s.getsockname()[1]}"]
    log_dir = tmp_path / "log"
    r = run_hyperpatrol("run", mission, *specs, "--log-dir", log_dir, timeout=GUARD_S)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "ready" not in r.stdout.split()
    assert "max_radius" in r.stderr, r.stderr
    for s in socks:
        with pytest.raises(BlockingIOError):
            s.recv(4096)
        s.close()
    tlog = log_dir / "traffic.tlog"
    assert not tlog.exists() or tlog.stat().st_size == 0
