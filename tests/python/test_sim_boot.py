"""The simulator boots like real SITL: an arm right after the first heartbeat is refused the
way ArduPilot ("PreArm: ...", MAV_RESULT_FAILED) and PX4 (TEMPORARILY_REJECTED, MAVSDK's
COMMAND_DENIED) refuse it, until the boot sequence completes; MAVSDK's health() turns all-OK
and armable only then. Plus the standard pymavlink flight at high speedups."""

import asyncio
import math
import socket
import time

import pytest
from pymavlink import mavutil

from conftest import (
    GUARD_S,
    free_port,
    mav_connect,
    recv_until,
    request_streams,
    set_mode_until,
    sim_time_s,
)

M = mavutil.mavlink


def arm_once(m):
    """ARM; returns (result, STATUSTEXTs seen up to and including the ACK's arrival)."""
    m.mav.command_long_send(m.target_system, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    texts = []
    deadline = time.monotonic() + GUARD_S
    while time.monotonic() < deadline:
        msg = m.recv_match(type=["STATUSTEXT", "COMMAND_ACK"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        elif msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return msg.result, texts
    raise AssertionError("no ARM ack")


def arm_until_accepted(m, sim):
    """Arm at once and then on every heartbeat; [(sim time before, sim time after, result,
    texts)] of each try (the clock runs on while the ARM is in flight)."""
    tries = []
    deadline = time.monotonic() + GUARD_S
    while time.monotonic() < deadline:
        before = sim_time_s(sim)
        result, texts = arm_once(m)
        tries.append((before, sim_time_s(sim), result, texts))
        if result == M.MAV_RESULT_ACCEPTED:
            return tries
        recv_until(m, "HEARTBEAT", lambda h: h.get_srcSystem() == m.target_system)
    raise AssertionError(f"never armed: {tries[-3:]}")


def test_ardupilot_refuses_an_early_arm_with_prearm_text_until_boot_completes(sim_factory):
    sim = sim_factory(
        "--no-default-links", "--link", "tcpin:127.0.0.1:0",
        "--control", "tcpin:127.0.0.1:0", "--speedup", 10,
        realistic_boot=True,
    )
    (host, port, _), = sim.endpoints("listening tcp")
    m = mav_connect(f"tcp:{host}:{port}")
    request_streams(m, 4)
    tries = arm_until_accepted(m, sim)
    refused = tries[:-1]
    assert refused, "the first arm, right after the first heartbeat, must be refused"
    for t, _, result, texts in refused:
        assert result == M.MAV_RESULT_FAILED, (t, result)
        assert any(x.startswith("PreArm: ") for x in texts), (t, texts)
    # Accepted only once pre-arm passes (24 s of simulated time by default) ...
    assert tries[-1][1] >= 24.0, tries[-1]
    assert refused[-1][0] < 24.0, refused[-1]
    # ... by which time the GPS has its fix and the EKF its origin.
    gps = recv_until(m, "GPS_RAW_INT")
    assert gps.fix_type >= 3
    recv_until(m, "LOCAL_POSITION_NED")
    set_mode_until(m, "GUIDED")


def test_px4_denies_an_early_arm_until_boot_completes(sim_factory):
    api = free_port(socket.SOCK_DGRAM)
    sim = sim_factory(
        "--flavor", "px4", "--no-default-links", "--link-vehicle", f"1=udpout:127.0.0.1:{api}",
        "--control", "tcpin:127.0.0.1:0", "--speedup", 10,
        realistic_boot=True,
    )
    m = mav_connect(f"udpin:127.0.0.1:{api}")
    tries = arm_until_accepted(m, sim)
    refused = tries[:-1]
    assert refused
    for t, _, result, texts in refused:
        assert result == M.MAV_RESULT_TEMPORARILY_REJECTED, (t, result)
        assert any(x.startswith("Arming denied") for x in texts), (t, texts)
    assert tries[-1][1] >= 35.0 > refused[-1][0], (refused[-1], tries[-1])


async def mavsdk_health_turns_ok_only_after_boot(api_port):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=GUARD_S)
        assert system is not None, "no autopilot"
        tel = TelemetryAsync(system)
        action = ActionAsync(system)
        denied = 0
        seen_not_ok = False
        deadline = time.monotonic() + GUARD_S
        while True:
            assert time.monotonic() < deadline, "never armed"
            health = await tel.health()
            try:
                await action.arm()
                break
            except ActionError as e:
                assert "DENIED" in str(e).upper(), e
                denied += 1
                assert not (health.is_armable and health.is_global_position_ok), health
                seen_not_ok = seen_not_ok or not health.is_armable
                await asyncio.sleep(0.05)
        assert denied > 0 and seen_not_ok
        # Armed: pre-arm has passed, so health is all-OK and armable now.
        async def all_ok():
            async for h in tel.subscribe_health():
                if (h.is_armable and h.is_global_position_ok and h.is_local_position_ok
                        and h.is_home_position_ok and h.is_gyrometer_calibration_ok
                        and h.is_accelerometer_calibration_ok and h.is_magnetometer_calibration_ok):
                    return h

        await asyncio.wait_for(all_ok(), GUARD_S)


def test_mavsdk_health_turns_all_ok_only_after_the_px4_boot(sim_factory):
    api = free_port(socket.SOCK_DGRAM)
    sim_factory(
        "--flavor", "px4", "--no-default-links", "--link-vehicle", f"1=udpout:127.0.0.1:{api}",
        "--speedup", 10, realistic_boot=True,
    )
    asyncio.run(mavsdk_health_turns_ok_only_after_boot(api))


def standard_pymavlink_flight(m):
    """What a pymavlink script does with ArduCopter SITL: wait until ready (GPS fix, EKF
    position, pre-arm), GUIDED, arm, take off to 5 m, go 20 m north, land. Streams at 4 Hz
    of simulated time: at 200x that is already ~10 000 messages per wall second to parse.
    Returns (simulated s, wall s) from the first position report to the last, the simulated
    time read from the vehicle's own time_boot_ms."""
    request_streams(m, 4)
    first = recv_until(m, "GLOBAL_POSITION_INT")
    wall0 = time.monotonic()
    recv_until(m, "GPS_RAW_INT", lambda g: g.fix_type >= 3)
    recv_until(m, "SYS_STATUS", lambda s: s.onboard_control_sensors_health & 0x10000000)
    set_mode_until(m, "GUIDED")
    # Arm, then take off at once. ArduCopter disarms by itself DISARM_DELAY (10 simulated s)
    # after arming without a takeoff: at 200x that is 50 ms of wall time, which a script on a
    # busy host can miss, and then the takeoff is FAILED. A script for sped-up SITL arms again.
    for _ in range(5):
        for _ in range(50):
            m.mav.command_long_send(m.target_system, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = recv_until(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
            if ack.result == M.MAV_RESULT_ACCEPTED:
                break
        else:
            raise AssertionError("never armed")
        m.mav.command_long_send(m.target_system, 0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 5)
        ack = recv_until(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_NAV_TAKEOFF)
        if ack.result == M.MAV_RESULT_ACCEPTED:
            break
    else:
        raise AssertionError("take-off refused 5 times")
    recv_until(m, "GLOBAL_POSITION_INT", lambda g: g.relative_alt > 4500)
    m.mav.set_position_target_local_ned_send(
        0, m.target_system, 0, M.MAV_FRAME_LOCAL_NED, 3576, 20, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0
    )
    recv_until(m, "LOCAL_POSITION_NED", lambda p: math.dist((p.x, p.y, p.z), (20, 0, -5)) < 0.5)
    m.mav.command_long_send(m.target_system, 0, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    recv_until(m, "HEARTBEAT", lambda h: h.get_srcSystem() == m.target_system
               and not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    p = recv_until(m, "LOCAL_POSITION_NED")
    wall = time.monotonic() - wall0
    assert math.dist((p.x, p.y), (20, 0)) < 1.0 and p.z > -0.3, p
    return (p.time_boot_ms - first.time_boot_ms) / 1000.0, wall


@pytest.mark.solo
def test_standard_pymavlink_flight_passes_at_200x_with_the_realistic_boot(sim_factory):
    sim = sim_factory(
        "--no-default-links", "--link", "tcpin:127.0.0.1:0",
        "--control", "tcpin:127.0.0.1:0", "--speedup", 200,
        realistic_boot=True,
    )
    (host, port, _), = sim.endpoints("listening tcp")
    m = mav_connect(f"tcp:{host}:{port}")
    sim_s, wall_s = standard_pymavlink_flight(m)
    print(f"--speedup 200: {sim_s:.1f} simulated s in {wall_s:.2f} wall s = {sim_s / wall_s:.0f}x")
    # The whole boot was flown (on main, 200x never advanced simulated time at all).
    assert sim_time_s(sim) > 24.0


@pytest.mark.solo
def test_standard_pymavlink_flight_passes_as_fast_as_possible(sim_factory):
    """`--speedup 0` runs as fast as the client reads (never more than 2 simulated s ahead of
    what it has read): the same script flies. The flight's effects are asserted inside
    (accepted ARM and take-off, 4.5 m reached, at 20 m north, landed, disarmed); the speed it
    reaches is the script's own parsing rate, a benchmark (BENCHMARKS.md "Simulator speedups"),
    not something a test can assert on a shared machine."""
    sim = sim_factory(
        "--no-default-links", "--link", "tcpin:127.0.0.1:0",
        "--control", "tcpin:127.0.0.1:0", "--speedup", 0,
        realistic_boot=True,
    )
    (host, port, _), = sim.endpoints("listening tcp")
    m = mav_connect(f"tcp:{host}:{port}")
    sim_s, wall_s = standard_pymavlink_flight(m)
    achieved = sim_s / wall_s
    print(f"--speedup 0: {sim_s:.1f} simulated s in {wall_s:.2f} wall s = {achieved:.0f}x")
    assert sim_s > 10.0, sim_s  # take-off, 20 m and the landing were flown, not skipped


@pytest.mark.solo
def test_standard_pymavlink_flight_passes_as_fast_as_possible_over_udp(sim_factory):
    """The same over UDP (the simulator pushing to a pymavlink `udpin:` script): at
    `--speedup 0` it sends one frame per datagram and waits on the script's socket queue. With
    the simulator of before, this failed 4 runs of 5 ("never armed": the script fell tens of
    simulated seconds behind, so each ARM was ACKed after the vehicle had disarmed again)."""
    port = free_port(socket.SOCK_DGRAM)
    sim_factory(
        "--no-default-links", "--link", f"udpout:127.0.0.1:{port}",
        "--speedup", 0, realistic_boot=True,
    )
    m = mav_connect(f"udpin:127.0.0.1:{port}")
    sim_s, wall_s = standard_pymavlink_flight(m)
    print(f"--speedup 0 over UDP: {sim_s:.1f} simulated s in {wall_s:.2f} wall s = {sim_s / wall_s:.0f}x")
    assert sim_s > 10.0, sim_s
