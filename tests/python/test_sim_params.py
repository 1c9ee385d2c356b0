"""The parameter protocol as pymavlink scripts and GCSs use it."""

import math
import time

import pytest
from pymavlink import mavutil

from conftest import (
    GUARD_S,
    arm_until,
    command,
    free_port_block,
    mav_connect,
    recv_until,
    request_streams,
    set_mode_until,
)

M = mavutil.mavlink


@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
def test_param_request_list_sends_every_parameter_once(sim_factory, flavor):
    sim = sim_factory(
        "--flavor", flavor, "--no-default-links", "--link", "tcpin:127.0.0.1:0", "--speedup", 5
    )
    (_, port, _), = sim.endpoints("listening tcp")
    m = mav_connect(f"tcp:127.0.0.1:{port}")
    m.mav.param_request_list_send(m.target_system, 0)
    seen = {}
    count = None
    deadline = time.monotonic() + GUARD_S
    while count is None or len(seen) < count:
        assert time.monotonic() < deadline, f"got {len(seen)} of {count}"
        p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if p is None:
            continue
        if count is None:
            count = p.param_count
        assert p.param_count == count
        assert p.param_index not in seen, f"index {p.param_index} twice"
        seen[p.param_index] = p.param_id
    assert sorted(seen) == list(range(count))
    assert len(set(seen.values())) == count, "duplicate names"
    assert count >= 10


def peak_ground_speed(m, until):
    """Largest horizontal speed seen in LOCAL_POSITION_NED until `until(msg)` holds."""
    peak = 0.0
    deadline = time.monotonic() + GUARD_S
    while time.monotonic() < deadline:
        p = recv_until(m, "LOCAL_POSITION_NED")
        peak = max(peak, math.hypot(p.vx, p.vy))
        if until(p):
            return peak
    raise AssertionError("never arrived")


def test_param_set_echoes_and_a_speed_limit_changes_the_flown_speed(sim_factory):
    base = free_port_block((0,))
    sim = sim_factory("--base-port", base, "--speedup", 10)
    m = mav_connect(f"tcp:127.0.0.1:{base}")
    request_streams(m, 20)

    m.mav.param_set_send(m.target_system, 0, b"WPNAV_SPEED", 200.0, M.MAV_PARAM_TYPE_REAL32)
    echo = recv_until(m, "PARAM_VALUE", lambda p: p.param_id == "WPNAV_SPEED")
    assert echo.param_value == pytest.approx(200.0)
    assert 0 <= echo.param_index < echo.param_count
    m.mav.param_request_read_send(m.target_system, 0, b"WPNAV_SPEED", -1)
    read = recv_until(m, "PARAM_VALUE", lambda p: p.param_id == "WPNAV_SPEED")
    assert read.param_value == pytest.approx(200.0)

    set_mode_until(m, "GUIDED")
    arm_until(m)
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == M.MAV_RESULT_ACCEPTED
    recv_until(m, "LOCAL_POSITION_NED", lambda p: p.z < -4.8 and abs(p.vz) < 0.1)

    def go(n):
        m.mav.set_position_target_local_ned_send(
            0, m.target_system, 0, M.MAV_FRAME_LOCAL_NED, 3576, n, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0
        )
        return peak_ground_speed(m, lambda p: abs(p.x - n) < 0.3 and math.hypot(p.vx, p.vy) < 0.1)

    slow = go(25.0)
    assert 1.5 < slow <= 2.2, slow
    m.mav.param_set_send(m.target_system, 0, b"WPNAV_SPEED", 600.0, M.MAV_PARAM_TYPE_REAL32)
    recv_until(m, "PARAM_VALUE", lambda p: p.param_id == "WPNAV_SPEED" and p.param_value > 599)
    fast = go(0.0)
    assert 4.5 < fast <= 6.6, fast
