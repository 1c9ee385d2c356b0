"""An endless patrol (`map.cycles = "endless"`), as a mission script drives it: the daemon plans
cycles while the fleet flies (past the two planned before the start), and a GCS NAV_LAND ends it
long before `max_duration`."""

import re

import pytest
from pymavlink import mavutil

from conftest import wait_for
from daemon_fixtures import (
    MISSIONS,
    Collector,
    daemon_command,
    read_flight_log,
    run_hyperpatrol,
    sim_vehicles,
    wait_daemon_text,
    wait_sim_seconds,
)

M = mavutil.mavlink
IDS = (1, 2, 3)
LAP_S = 43.0  # one cycle (lap) of the ring3 circle, simulated seconds


def endless_ring(tmp_path):
    """ring3 (three vehicles on a closed circle) patrolling endlessly, at most 600 s."""
    text = (MISSIONS / "ring3.toml").read_text()
    text = re.sub(r"(?m)^waypoints\s*=.*$", 'cycles = "endless"\nmax_duration = 600', text)
    path = tmp_path / "ring3-endless.toml"
    path.write_text(text)
    return path


@pytest.mark.long(35)
def test_an_endless_patrol_plans_cycles_in_flight_and_ends_on_a_gcs_land(patrol, tmp_path):
    mission = endless_ring(tmp_path)
    p = patrol(mission, vehicles=3, log_dir=tmp_path / "logs")
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    try:
        for i in IDS:
            wait_daemon_text(col, rf"^V{i} Ready:")
        mark = col.mark()
        ack = daemon_command(m, col, M.MAV_CMD_MISSION_START, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        for i in IDS:
            wait_daemon_text(col, rf"^V{i} Patrol:", mark)
        # Past the end of the two cycles planned before the start: the third is planned in
        # flight (the daemon's log, below), or the patrol would have ended on their tails
        # (the flight logs, below).
        wait_sim_seconds(p.sim, 2.6 * LAP_S)
        ack = daemon_command(m, col, M.MAV_CMD_NAV_LAND)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        wait_for(
            lambda: all(
                v["landed"] == 1 and v["armed"] == 0 for v in sim_vehicles(p.sim).values()
            ),
            "every vehicle landed and disarmed",
        )
        # Landed by the GCS's command, long before max_duration (600 s).
        for i in IDS:
            wait_daemon_text(col, rf"^V{i} Done:", mark)
        assert max(v["t"] for v in sim_vehicles(p.sim).values()) < 400
    finally:
        col.close()
    p.daemon.stop()
    log = p.daemon.stderr()
    planned = re.search(r"planned cycle 2 \((\d+)\.\.(\d+) s\) .*candidates=(\d+) closest_m=([\d.]+)",
                        log)
    assert planned, log[-3000:]
    # What the daemon planned in flight is what `check --cycles 3` plans: one search,
    # a function of the mission alone.
    r = run_hyperpatrol("check", mission, "--cycles", 3)
    assert r.returncode == 0, r.stdout + r.stderr
    row = next(line.split() for line in r.stdout.splitlines() if line.split()[:1] == ["2"])
    assert round(float(row[1])) == int(planned.group(1)), (row, planned.group(0))
    assert round(float(row[2])) == int(planned.group(2)), (row, planned.group(0))
    assert abs(float(row[3]) - float(planned.group(4))) < 0.006, (row, planned.group(0))
    assert int(row[-2]) == int(planned.group(3)), (row, planned.group(0))
    # Every vehicle's flight log shows patrol through the third cycle and the GCS's landing.
    for i in IDS:
        rows = read_flight_log(p.log_dir / f"vehicle-{i}.csv")
        patrol_rows = [r for r in rows if r["state"] == "Patrol"]
        assert patrol_rows, f"vehicle {i} never patrolled"
        span = float(patrol_rows[-1]["t"]) - float(patrol_rows[0]["t"])
        assert span > 2.3 * LAP_S, f"vehicle {i} patrolled {span:.0f} s"
