"""Failsafes of each flavour: PX4 leaves OFFBOARD when the setpoint stream stops; ArduPilot
GUIDED keeps flying to (and holding) its last position target."""

import math
import socket
import threading

from pymavlink import mavutil

from conftest import (
    arm_until,
    command,
    free_port,
    free_port_block,
    mav_connect,
    recv_until,
    request_streams,
    set_mode_until,
    sim_time_s,
    wait_for,
)

M = mavutil.mavlink


def test_px4_offboard_loss_holds_and_changes_mode(sim_factory):
    port = free_port(socket.SOCK_DGRAM)
    sim = sim_factory(
        "--flavor", "px4", "--no-default-links",
        "--link-vehicle", f"1=udpout:127.0.0.1:{port}",
        "--control", "tcpin:127.0.0.1:0",
        "--speedup", 2,
    )
    m = mav_connect(f"udpin:127.0.0.1:{port}")
    target = [0.0, 0.0, -5.0]
    streaming = threading.Event()
    streaming.set()
    done = threading.Event()

    def stream():
        # 20 Hz wall = 10 Hz simulated at --speedup 2, well above PX4's 2 Hz proof of life.
        while not done.wait(0.05):
            if streaming.is_set():
                m.mav.set_position_target_local_ned_send(
                    0, 1, 0, M.MAV_FRAME_LOCAL_NED, 3576, *target, 0, 0, 0, 0, 0, 0, 0, 0
                )

    t = threading.Thread(target=stream, daemon=True)
    t.start()
    try:
        recv_until(m, "GPS_RAW_INT", lambda g: g.fix_type >= 3)
        # With --instant-ready the fix is there at once: wait for the stream to have started.
        wait_for(
            lambda: any(
                l.startswith("vehicle 1 ") and "setpoints=0 " not in l
                for l in sim.control("status")
            ),
            "a setpoint",
        )
        assert command(m, M.MAV_CMD_DO_SET_MODE, 29, 6, 0) == M.MAV_RESULT_ACCEPTED
        arm_until(m)
        target[:] = [6.0, 0.0, -5.0]
        # Settled there: PX4 flies an offboard position step unsmoothed (linear P, no jerk
        # limit), so it passes the target at speed and swings back before it rests.
        recv_until(
            m,
            "LOCAL_POSITION_NED",
            lambda p: math.dist((p.x, p.y, p.z), target) < 0.5 and math.hypot(p.vx, p.vy) < 0.2,
        )
        recv_until(m, "HEARTBEAT", lambda h: h.get_srcSystem() == 1)
        assert m.flightmode == "OFFBOARD"
        streaming.clear()
        lost_at = sim_time_s(sim)
        hb = recv_until(
            m,
            "HEARTBEAT",
            lambda h: h.get_srcSystem() == 1 and (h.custom_mode >> 16) & 0xFF != 6,
        )
        assert m.flightmode == "LOITER", m.flightmode
        assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        # COM_OF_LOSS_T = 1 s after the last setpoint, which went out at most one stream
        # period (0.1 simulated s) before `lost_at`.
        assert sim_time_s(sim) - lost_at >= 0.9
        # Holding: still near the last target a few simulated seconds later.
        t0 = sim_time_s(sim)
        wait_for(lambda: sim_time_s(sim) > t0 + 3.0, "3 simulated seconds")
        p = recv_until(m, "LOCAL_POSITION_NED")
        assert math.dist((p.x, p.y, p.z), (6.0, 0.0, -5.0)) < 1.0, p
        assert math.hypot(p.vx, p.vy) < 0.3
    finally:
        done.set()
        t.join()


def test_ardupilot_guided_holds_the_last_target_without_streaming(sim_factory):
    base = free_port_block((0,))
    sim = sim_factory("--base-port", base, "--control", "tcpin:127.0.0.1:0", "--speedup", 10)
    m = mav_connect(f"tcp:127.0.0.1:{base}")
    request_streams(m, 10)
    set_mode_until(m, "GUIDED")
    arm_until(m)
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == M.MAV_RESULT_ACCEPTED
    recv_until(m, "LOCAL_POSITION_NED", lambda p: p.z < -4.7)
    # One setpoint, never repeated.
    m.mav.set_position_target_local_ned_send(
        0, 1, 0, M.MAV_FRAME_LOCAL_NED, 3576, 8, -4, -7, 0, 0, 0, 0, 0, 0, 0, 0
    )
    recv_until(m, "LOCAL_POSITION_NED", lambda p: math.dist((p.x, p.y, p.z), (8, -4, -7)) < 0.5)
    t0 = sim_time_s(sim)
    wait_for(lambda: sim_time_s(sim) > t0 + 10.0, "10 simulated seconds")
    p = recv_until(m, "LOCAL_POSITION_NED")
    assert math.dist((p.x, p.y, p.z), (8, -4, -7)) < 0.5, p
    recv_until(m, "HEARTBEAT", lambda h: h.get_srcSystem() == 1)
    assert m.flightmode == "GUIDED"
