"""PX4-flavour vehicle driven with MAVSDK-Python 4.x (asyncio API), plus pymavlink checks of
PX4's offboard rules."""

import asyncio
import contextlib
import math
import socket

from pymavlink import mavutil

from conftest import GUARD_S, command, free_port, mav_connect, recv_until

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

M = mavutil.mavlink


async def first(gen, cond, what):
    """The first item of an async generator for which cond holds (guarded)."""

    async def scan():
        async for x in gen:
            if cond(x):
                return x

    try:
        return await asyncio.wait_for(scan(), GUARD_S)
    except asyncio.TimeoutError:
        raise AssertionError(f"timed out waiting for {what}")


async def n_in_a_row(gen, cond, n, what):
    count = 0

    async def scan():
        nonlocal count
        async for x in gen:
            count = count + 1 if cond(x) else 0
            if count >= n:
                return x

    try:
        return await asyncio.wait_for(scan(), GUARD_S)
    except asyncio.TimeoutError:
        raise AssertionError(f"timed out waiting for {what}")


def dist_ned(pv, target):
    p = pv.position
    return math.dist((p.north_m, p.east_m, p.down_m), target)


@contextlib.asynccontextmanager
async def healthy_autopilot(api_port):
    """MAVSDK on the API link, once the autopilot is healthy: (system, telemetry, action)."""
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=GUARD_S)
        assert system is not None, "no autopilot"
        tel = TelemetryAsync(system)
        await first(
            tel.subscribe_health(),
            lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
            "health",
        )
        yield system, tel, ActionAsync(system)


async def mavsdk_flight(api_port):
    async with healthy_autopilot(api_port) as (system, tel, action):
        offboard = OffboardAsync(system)
        await action.arm()
        await first(tel.subscribe_armed(), lambda a: a, "armed")
        await action.takeoff()
        await first(
            # MIS_TAKEOFF_ALT 2.5 m: PX4 counts it reached 0.8 m short (NAV_MC_ALT_RAD).
            tel.subscribe_position(), lambda p: p.relative_altitude_m > 1.5, "takeoff"
        )

        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        await offboard.start()
        await offboard.set_position_ned(PositionNedYaw(10.0, 5.0, -6.0, 90.0))
        await first(
            tel.subscribe_position_velocity_ned(),
            lambda pv: dist_ned(pv, (10.0, 5.0, -6.0)) < 0.5,
            "offboard position",
        )
        mode = await first(
            tel.subscribe_flight_mode(), lambda f: True, "flight mode"
        )
        assert mode.name == "OFFBOARD"

        # A velocity setpoint flies at that velocity (steady for 10 samples).
        await offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 90.0))
        pv = await n_in_a_row(
            tel.subscribe_position_velocity_ned(),
            lambda pv: math.dist(
                (pv.velocity.north_m_s, pv.velocity.east_m_s, pv.velocity.down_m_s),
                (2.0, 0.0, 0.0),
            )
            < 0.2,
            10,
            "velocity 2 m/s north",
        )
        assert pv.position.north_m > 10.0

        await offboard.stop()
        await first(tel.subscribe_flight_mode(), lambda f: f.name == "HOLD", "hold")
        await action.land()
        await first(tel.subscribe_armed(), lambda a: not a, "disarmed after landing")
        pos = await first(tel.subscribe_position(), lambda p: True, "position")
        assert pos.relative_altitude_m < 0.3


def px4_on_api_port(sim_factory):
    """One PX4-flavour vehicle at 5x pushing its API link to a free UDP port; the port."""
    api = free_port(socket.SOCK_DGRAM)
    sim_factory("--flavor", "px4", "--no-default-links", "--link-vehicle",
                f"1=udpout:127.0.0.1:{api}", "--speedup", 5)
    return api


def test_mavsdk_takeoff_offboard_position_velocity_land(sim_factory):
    api = px4_on_api_port(sim_factory)
    asyncio.run(mavsdk_flight(api))


async def mavsdk_takeoff_and_hold(api_port, alt, hold_s):
    """The script that passed on real PX4 v1.15.4 SIH (issue 20): set_takeoff_altitude, arm,
    takeoff, wait for the altitude; then the relative altitudes over `hold_s` seconds."""
    async with healthy_autopilot(api_port) as (_, tel, action):
        await action.set_takeoff_altitude(alt)
        await action.arm()
        await first(tel.subscribe_armed(), lambda a: a, "armed")
        await action.takeoff()
        reached = await first(
            tel.subscribe_position(), lambda p: p.relative_altitude_m >= alt - 0.2, f"{alt - 0.2} m"
        )
        held = []
        loop = asyncio.get_running_loop()

        async def sample():
            async for p in tel.subscribe_position():
                held.append(p.relative_altitude_m)

        task = loop.create_task(sample())
        await asyncio.sleep(hold_s)
        task.cancel()
        mode = await first(tel.subscribe_flight_mode(), lambda f: True, "flight mode")
        return reached.relative_altitude_m, held, mode.name


def test_mavsdk_takeoff_to_5_m_reaches_and_holds_it_as_px4_does(sim_factory):
    api = px4_on_api_port(sim_factory)
    # 10 wall s at 5x: 50 simulated s in AUTO.LOITER after the take-off.
    reached, held, mode = asyncio.run(mavsdk_takeoff_and_hold(api, 5.0, 10.0))
    assert reached >= 4.8
    assert len(held) > 20, held
    # PX4 loiters at the take-off target (real SIH: 4.8-5.2 m), not where its mode switched
    # (~4.2 m, 0.8 m short: NAV_MC_ALT_RAD).
    assert min(held) >= 4.8 and max(held) <= 5.2, (min(held), max(held))
    assert mode == "HOLD"  # AUTO.LOITER, in MAVSDK's names


def test_pymavlink_offboard_without_a_setpoint_stream_is_denied(sim_factory):
    port = free_port(socket.SOCK_DGRAM)
    sim_factory(
        "--flavor",
        "px4",
        "--no-default-links",
        "--link-vehicle",
        f"1=udpout:127.0.0.1:{port}",
        "--speedup",
        5,
    )
    m = mav_connect(f"udpin:127.0.0.1:{port}")
    assert m.target_system == 1
    assert "OFFBOARD" in m.mode_mapping()
    m.set_mode("OFFBOARD")
    ack = recv_until(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_DO_SET_MODE)
    # PX4's commander answers a refused mode change TEMPORARILY_REJECTED (MAVSDK: DENIED).
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    recv_until(m, "HEARTBEAT", lambda h: h.get_srcSystem() == 1)
    assert m.flightmode != "OFFBOARD"
    # The same request with a setpoint stream running (one per LOCAL_POSITION_NED, 10 Hz
    # simulated) is accepted.
    for _ in range(15):
        m.mav.set_position_target_local_ned_send(
            0, 1, 0, M.MAV_FRAME_LOCAL_NED, 3576, 0, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0
        )
        recv_until(m, "LOCAL_POSITION_NED")
    assert command(m, M.MAV_CMD_DO_SET_MODE, 29, 6, 0) == M.MAV_RESULT_ACCEPTED
