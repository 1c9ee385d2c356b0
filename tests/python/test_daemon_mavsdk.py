"""MAVSDK 4.x watches a PX4-flavour vehicle on a second simulator link while the daemon flies
it: MAVSDK reports OFFBOARD and positions on the planned path."""

import asyncio
import math
import socket

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from conftest import GUARD_S, free_port
from daemon_fixtures import MISSIONS, Polyline, home_enu, plan_samples, sp, wait_rows

MISSION = MISSIONS / "ring1.toml"


async def watch(port, log, n_samples):
    """Connect MAVSDK, wait for OFFBOARD and the daemon's first Patrol row, then collect
    `n_samples` NED positions (with the flight mode at each)."""
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=GUARD_S)
        assert system is not None, "MAVSDK found no autopilot"
        tel = TelemetryAsync(system)
        mode = {"now": None}

        async def track_mode():
            async for fm in tel.subscribe_flight_mode():
                mode["now"] = fm

        tracker = asyncio.ensure_future(track_mode())
        try:

            async def until_offboard():
                while mode["now"] != FlightMode.OFFBOARD:
                    await asyncio.sleep(0.05)

            await asyncio.wait_for(until_offboard(), GUARD_S)
            # Patrol (not the transit to the first waypoint) has begun once the daemon logs it.
            await asyncio.get_running_loop().run_in_executor(
                None, lambda: wait_rows(log, lambda r: r["state"] == "Patrol", n=20)
            )
            samples = []

            async def collect():
                async for pv in tel.subscribe_position_velocity_ned():
                    p = pv.position
                    samples.append(((p.north_m, p.east_m, p.down_m), mode["now"]))
                    if len(samples) >= n_samples:
                        return

            await asyncio.wait_for(collect(), GUARD_S)
            return samples
        finally:
            tracker.cancel()


def test_mavsdk_sees_offboard_and_the_planned_path_while_the_daemon_flies(patrol):
    port = free_port(socket.SOCK_DGRAM)
    p = patrol(
        MISSION, vehicles=1, flavor="px4",
        sim_args=("--link-vehicle", f"1=udpout:127.0.0.1:{port}"),
        autostart=True,
    )
    log = p.log_dir / "vehicle-1.csv"
    samples = asyncio.run(watch(port, log, n_samples=150))

    modes = {md for _, md in samples}
    assert modes == {FlightMode.OFFBOARD}, modes
    h = home_enu(1)
    enu = [(h[0] + e, h[1] + n, h[2] - d) for (n, e, d), _ in samples]
    travelled = sum(math.dist(a, b) for a, b in zip(enu, enu[1:]))
    assert travelled > 5.0, f"MAVSDK saw the vehicle move {travelled:.1f} m"

    plan = Polyline([q for _, q in plan_samples(MISSION, 1)])
    off = [plan.distance(q) for q in enu]
    assert max(off) < 1.0, f"MAVSDK position {max(off):.2f} m off the planned path"
    # And near what the daemon was commanding (its setpoints, same frame).
    p.daemon.stop()
    rows = [r for r in wait_rows(log, lambda r: True) if r["state"] == "Patrol"]
    commanded = Polyline([sp(r) for r in rows])
    lag = [commanded.distance(q) for q in enu]
    assert max(lag) < 1.0, f"MAVSDK position {max(lag):.2f} m from the daemon's setpoint path"
