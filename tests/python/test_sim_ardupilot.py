"""ArduPilot-flavour fleet driven the way pymavlink mission scripts drive ArduCopter SITL."""

import math

from pymavlink import mavutil

from conftest import (
    ARDUPILOT_HOME,
    arm_until,
    command,
    free_port_block,
    mav_connect,
    offset_m,
    recv_until,
    request_streams,
    set_mode_until,
)

M = mavutil.mavlink


def test_two_vehicles_on_sitl_ports_take_off_move_and_land(sim_factory):
    base = free_port_block((0, 10))
    sim = sim_factory("--vehicles", 2, "--base-port", base, "--speedup", 10)
    assert [(p, s) for _, p, s in sim.endpoints("listening tcp")] == [
        (base, "1"),
        (base + 10, "2"),
    ]
    m1 = mav_connect(f"tcp:127.0.0.1:{base}")
    m2 = mav_connect(f"tcp:127.0.0.1:{base + 10}")
    assert m1.target_system == 1
    assert m2.target_system == 2
    assert "GUIDED" in m1.mode_mapping()

    request_streams(m1, 10)
    set_mode_until(m1, "GUIDED")
    arm_until(m1)
    assert command(m1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == M.MAV_RESULT_ACCEPTED
    recv_until(
        m1,
        "GLOBAL_POSITION_INT",
        lambda g: abs(g.relative_alt / 1000.0 - 10.0) < 0.5 and abs(g.vz) < 20,
    )

    m1.mav.set_position_target_local_ned_send(
        0, 1, 0, M.MAV_FRAME_LOCAL_NED, 3576, 20, 10, -15, 0, 0, 0, 0, 0, 0, 0, 0
    )
    recv_until(
        m1,
        "LOCAL_POSITION_NED",
        lambda p: math.dist((p.x, p.y, p.z), (20, 10, -15)) < 0.5,
    )
    g = recv_until(m1, "GLOBAL_POSITION_INT")
    n, e = offset_m(ARDUPILOT_HOME[0], ARDUPILOT_HOME[1], g.lat / 1e7, g.lon / 1e7)
    assert math.dist((n, e), (20, 10)) < 0.5, (n, e)
    assert abs(g.relative_alt / 1000.0 - 15.0) < 0.5
    assert abs(g.alt / 1000.0 - (ARDUPILOT_HOME[2] + 15.0)) < 0.5

    assert command(m1, M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan) == M.MAV_RESULT_ACCEPTED
    m1.motors_disarmed_wait()
    p = recv_until(m1, "LOCAL_POSITION_NED")
    assert p.z > -0.3, p
    recv_until(
        m1,
        "EXTENDED_SYS_STATE",
        lambda s: s.landed_state == M.MAV_LANDED_STATE_ON_GROUND,
    )
    # Vehicle 2 stayed on the ground, disarmed, still talking.
    hb = recv_until(m2, "HEARTBEAT", lambda h: h.get_srcSystem() == 2)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
