"""Takeover, stop and shutdown on the wire (issue 8): a vehicle a GCS took is never commanded
again by a fleet stop; a GCS "fly here" is a takeover; SIGTERM while the autopilot lands a
vehicle sends it nothing."""

import signal
import socket

from pymavlink import mavutil

from conftest import wait_for
from daemon_fixtures import (
    DAEMON_SYSID,
    MISSIONS,
    Collector,
    daemon_command,
    sim_vehicles,
    statustext,
    tlog_messages,
    wait_rows,
    wait_sim_seconds,
)
from daemon_fixtures import wait_daemon_text as wait_text

M = mavutil.mavlink
MISSION = MISSIONS / "ring3.toml"
IDS = (1, 2, 3)


def start_fleet(patrol, **kw):
    p = patrol(MISSION, vehicles=3, flavor="ardupilot", autostart=True, **kw)
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    for i in IDS:
        wait_rows(p.log_dir / f"vehicle-{i}.csv", lambda r: r["state"] == "Patrol",
                  what=f"vehicle {i} patrolling")
    return p, m, col


def daemon_commands_to(tlog, sysid, after=0.0):
    """[(t, COMMAND_LONG)] the daemon sent to `sysid` after unix time `after`."""
    return [
        (t, msg) for t, msg in tlog_messages(tlog, "COMMAND_LONG")
        if msg.get_srcSystem() == DAEMON_SYSID and msg.target_system == sysid and t > after
    ]


def test_a_fleet_stop_leaves_a_vehicle_the_gcs_took_alone(patrol):
    p, m, col = start_fleet(patrol)
    try:
        wait_sim_seconds(p.sim, 2.0)
        m.target_system, m.target_component = 1, 0
        mark = col.mark()
        m.set_mode("LOITER")
        _, taken_at, _ = wait_text(col, r"^V1 PilotOverride: mode changed to LOITER", mark)
        # The GCS asks the daemon to land the fleet: vehicles 2 and 3 land, vehicle 1 is left.
        mark = col.mark()
        ack = daemon_command(m, col, M.MAV_CMD_NAV_LAND)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        wait_text(col, r"^V2 Ending\(land\)", mark)
        wait_text(col, r"not ours to stop", mark)
        wait_sim_seconds(p.sim, 4.0)
        v = sim_vehicles(p.sim)
    finally:
        col.close()
    assert v[1]["mode"] == "LOITER" and v[1]["armed"] == 1, v[1]
    for i in (2, 3):
        assert v[i]["mode"] == "LAND", v[i]
    p.daemon.stop()
    sent = daemon_commands_to(p.log_dir / "traffic.tlog", 1, taken_at)
    assert sent == [], f"commands to the taken vehicle: {[c.command for _, c in sent]}"


def test_a_gcs_fly_here_is_a_takeover(patrol):
    p, m, col = start_fleet(patrol)
    try:
        wait_sim_seconds(p.sim, 2.0)
        mark = col.mark()
        # MAVProxy's "guided" / a GCS "fly here" to vehicle 3, straight through the daemon.
        m.mav.set_position_target_local_ned_send(
            0, 3, 1, M.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1000, 0.0, 0.0, -12.0,
            0, 0, 0, 0, 0, 0, 0, 0,
        )
        _, taken_at, text = wait_text(col, r"^V3 PilotOverride: SET_POSITION_TARGET_LOCAL_NED", mark)
        wait_sim_seconds(p.sim, 3.0)
    finally:
        col.close()
    p.daemon.stop()
    late = [
        t for t, msg in tlog_messages(p.log_dir / "traffic.tlog")
        if msg.get_type().startswith("SET_POSITION_TARGET") and msg.target_system == 3
        and msg.get_srcSystem() == DAEMON_SYSID and t > taken_at
    ]
    assert late == [], f"{len(late)} daemon setpoints to vehicle 3 after the GCS took it"


def test_sigterm_while_the_autopilot_lands_sends_nothing(patrol):
    p, m, col = start_fleet(patrol)
    try:
        mark = col.mark()
        ack = daemon_command(m, col, M.MAV_CMD_NAV_LAND)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        for i in IDS:
            wait_text(col, rf"^V{i} in LAND: waiting for touchdown", mark)
        wait_for(lambda: all(v["mode"] == "LAND" for v in sim_vehicles(p.sim).values()),
                 "every vehicle in LAND")
        import time
        term_at = time.time()
        p.daemon.proc.send_signal(signal.SIGTERM)
        p.daemon.proc.wait(timeout=15)
        wait_sim_seconds(p.sim, 2.0)
        v = sim_vehicles(p.sim)
    finally:
        col.close()
    for i in IDS:
        assert v[i]["mode"] == "LAND", v[i]
        sent = daemon_commands_to(p.log_dir / "traffic.tlog", i, term_at - 0.5)
        modes = [c for _, c in sent if c.command == M.MAV_CMD_DO_SET_MODE]
        assert modes == [], f"shutdown sent DO_SET_MODE to landing vehicle {i}"
    texts = [statustext(s) for _, s in col.since(0, "STATUSTEXT", DAEMON_SYSID)]
    assert not any("asked the autopilot to hold" in t for t in texts), texts


def test_a_pilot_on_a_direct_link_takes_the_vehicle_and_a_stop_leaves_it(patrol):
    """The pilot's ground station talks to the autopilot directly (its own radio: a second
    simulator link the daemon never sees), not through the daemon."""
    from conftest import free_port

    port = free_port(socket.SOCK_DGRAM)
    p = patrol(MISSION, vehicles=3, flavor="ardupilot", autostart=True,
               sim_args=("--link", f"udpout:127.0.0.1:{port}"))
    pilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254,
                                       source_component=190)
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    try:
        for i in IDS:
            wait_rows(p.log_dir / f"vehicle-{i}.csv", lambda r: r["state"] == "Patrol",
                      what=f"vehicle {i} patrolling")
        hb = pilot.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert hb is not None, "no heartbeat on the pilot's direct link"
        pilot.target_system, pilot.target_component = 2, 1
        mark = col.mark()
        pilot.mav.command_long_send(2, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5, 0, 0, 0, 0, 0)
        _, taken_at, _ = wait_text(col, r"^V2 PilotOverride: mode changed to LOITER", mark)
        mark = col.mark()
        ack = daemon_command(m, col, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        wait_text(col, r"^V1 Ending\(rtl\)", mark)
        wait_sim_seconds(p.sim, 3.0)
        v = sim_vehicles(p.sim)
    finally:
        col.close()
        pilot.close()
    assert v[2]["mode"] == "LOITER", v[2]
    assert v[1]["mode"] == "RTL" and v[3]["mode"] == "RTL", (v[1], v[3])
    p.daemon.stop()
    sent = daemon_commands_to(p.log_dir / "traffic.tlog", 2, taken_at)
    assert sent == [], f"commands to the pilot's vehicle: {[c.command for _, c in sent]}"
