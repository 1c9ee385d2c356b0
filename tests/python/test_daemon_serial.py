"""The daemon drives a simulator vehicle over a serial line (the simulator's pseudo-terminal
at 921600 baud), as over a telemetry radio or a companion's UART."""

import math

from daemon_fixtures import MISSIONS, SPEEDUP, Polyline, plan_samples, pos, sp, wait_rows

MISSION = MISSIONS / "ring1.toml"


def test_daemon_flies_a_vehicle_over_the_serial_pty(sim_factory, daemon_factory):
    sim = sim_factory(
        "--no-default-links", "--link-vehicle", "1=serial-pty",
        "--control", "tcpin:127.0.0.1:0", "--speedup", SPEEDUP,
    )
    d = daemon_factory(MISSION, links=[f"serial:{sim.pty()}:921600"], autostart=True)
    rows = wait_rows(d.log_dir / "vehicle-1.csv", lambda r: r["state"] == "Patrol", n=100)
    patrol = [r for r in rows if r["state"] == "Patrol"]
    plan = Polyline([q for _, q in plan_samples(MISSION, 1)])
    assert max(plan.distance(sp(r)) for r in patrol) < 0.05
    # The vehicle follows: its positions (reported over the same serial line) stay on the
    # planned path and close behind the setpoints (compared with the path as a curve: a
    # stall of a loaded host delays a vehicle without moving it off its path).
    flown = [r for r in patrol[20:] if not math.isnan(r["pos_x"])]
    assert len(flown) > 50
    off = max(plan.distance(pos(r)) for r in flown)
    assert off < 1.0, f"flown {off:.2f} m off the planned path"
    err = sorted(math.dist(sp(r), pos(r)) for r in flown)
    assert err[len(err) // 2] < 0.5, f"median tracking error {err[len(err) // 2]:.2f} m"
