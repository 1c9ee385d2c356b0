#!/usr/bin/env python3
"""Watch hyperpatrol fly a PX4 vehicle, with MAVSDK.

Connects MAVSDK to a PX4 autopilot (or `hyperpatrol-sim --flavor px4`) on a link of its own,
waits until the autopilot reports itself healthy (position estimate, home, armable), then
prints its flight mode and position while the daemon flies it: PX4 shows OFFBOARD while
hyperpatrol streams its setpoints. The script only watches; the daemon (started with
`--autostart`, or by a ground station's MISSION_START) does the flying.

    # PX4 SITL's offboard API port; or a simulator link of its own:
    #   hyperpatrol-sim --flavor px4 --link-vehicle 1=udpout:127.0.0.1:14540 ...
    python3 examples/px4_mavsdk.py udpin://0.0.0.0:14540 --offboard 20

Exit code 0 once the vehicle has flown `--offboard` wall seconds in OFFBOARD (or left OFFBOARD
sooner: the patrol ended), 1 if it never got there within `--timeout`.
"""

import argparse
import asyncio
import sys
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync


async def wait_healthy(tel, timeout):
    """The first health report with a position estimate and home: ready to fly."""
    async def healthy():
        async for h in tel.subscribe_health():
            if h.is_global_position_ok and h.is_home_position_ok and h.is_local_position_ok:
                return h
    return await asyncio.wait_for(healthy(), timeout)


async def watch(url, offboard_s, timeout, every):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=timeout)
        if system is None:
            print(f"error: no autopilot on {url}", file=sys.stderr)
            return 1
        print(f"connected: system {await system.get_system_id()}", flush=True)
        tel = TelemetryAsync(system)

        h = await wait_healthy(tel, timeout)
        print(f"health: global position ok, home ok, armable {h.is_armable}", flush=True)

        # The flight mode, kept current by its own subscription.
        mode = {"now": None}

        async def track_mode():
            async for fm in tel.subscribe_flight_mode():
                if fm != mode["now"]:
                    print(f"flight mode: {fm.name}", flush=True)
                mode["now"] = fm

        tracker = asyncio.ensure_future(track_mode())
        try:
            # Positions (local NED from the autopilot's origin) while in OFFBOARD, one line per
            # `every` wall seconds.
            start = None
            last = 0.0
            deadline = time.monotonic() + timeout
            async for pv in tel.subscribe_position_velocity_ned():
                if time.monotonic() > deadline and start is None:
                    print("error: the vehicle never went to OFFBOARD", file=sys.stderr)
                    return 1
                if mode["now"] != FlightMode.OFFBOARD:
                    if start is not None:
                        print("the daemon's patrol ended: the vehicle left OFFBOARD", flush=True)
                        return 0
                    continue
                now = time.monotonic()
                start = start or now
                if now - last >= every:
                    last = now
                    p, v = pv.position, pv.velocity
                    speed = (v.north_m_s**2 + v.east_m_s**2 + v.down_m_s**2) ** 0.5
                    print(
                        f"position n={p.north_m:.2f} e={p.east_m:.2f} d={p.down_m:.2f} "
                        f"speed={speed:.2f} mode={mode['now'].name}",
                        flush=True,
                    )
                if now - start >= offboard_s:
                    print(f"watched {offboard_s:g} s of OFFBOARD flight", flush=True)
                    return 0
        finally:
            tracker.cancel()
    return 1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("url", help="MAVSDK connection URL, e.g. udpin://0.0.0.0:14540")
    ap.add_argument("--offboard", type=float, default=20.0, metavar="S",
                    help="wall seconds of OFFBOARD flight to watch before exiting (20)")
    ap.add_argument("--every", type=float, default=0.2, metavar="S",
                    help="wall seconds between position lines (0.2)")
    ap.add_argument("--timeout", type=float, default=120.0, metavar="S",
                    help="wall seconds to wait for the autopilot, its health and OFFBOARD (120)")
    a = ap.parse_args(argv)
    try:
        return asyncio.run(watch(a.url, a.offboard, a.timeout, a.every))
    except asyncio.TimeoutError:
        print("error: timed out waiting for the autopilot's health", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
