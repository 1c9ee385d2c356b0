"""The daemon's traffic.tlog is what users expect: pymavlink opens it and finds the
SET_POSITION_TARGET_LOCAL_NED setpoints, with timestamps of the run."""

import math
import time

from daemon_fixtures import MISSIONS, home_enu, read_flight_log, sp, tlog_messages, wait_rows

MISSION = MISSIONS / "ring1.toml"


def test_tlog_opens_with_pymavlink_and_holds_the_setpoints(patrol):
    p = patrol(MISSION, vehicles=1, autostart=True)
    log = p.log_dir / "vehicle-1.csv"
    wait_rows(log, lambda r: r["state"] == "Patrol", n=100)
    p.daemon.stop()
    stopped = time.time()

    msgs = tlog_messages(p.log_dir / "traffic.tlog")
    sps = [(t, m) for t, m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    rows = read_flight_log(log)
    # One tlog frame per setpoint sent, one flight-log row per setpoint sent.
    assert len(sps) == len(rows), (len(sps), len(rows))
    assert len(sps) > 100

    stamps = [t for t, _ in msgs]
    assert stamps == sorted(stamps), "tlog timestamps go back"
    assert p.daemon.started_unix - 1.0 <= stamps[0] and stamps[-1] <= stopped + 1.0, (
        p.daemon.started_unix, stamps[0], stamps[-1], stopped)
    # The vehicle's own traffic is in it too, interleaved in time.
    hbs = [t for t, m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert hbs and hbs[0] < sps[-1][0] and hbs[-1] > sps[0][0]

    boot = [m.time_boot_ms for _, m in sps]
    assert boot == sorted(boot), "setpoint time_boot_ms goes back"
    steps = sorted(b - a for a, b in zip(boot, boot[1:]))
    assert 45 <= steps[len(steps) // 2] <= 55, f"median setpoint period {steps[len(steps) // 2]} ms"
    h = home_enu(1)
    for (_, m), r in zip(sps, rows):
        assert (m.target_system, m.target_component, m.coordinate_frame) == (1, 1, 1)
        assert m.type_mask == 2048  # position + velocity + acceleration + yaw; yaw rate ignored
        # The CSV rounds the vehicle time to ms, the message truncates it.
        assert abs(m.time_boot_ms - r["time_boot_ms"]) <= 1
        # NED relative to the vehicle's home = the CSV's mission-ENU setpoint (the plan's),
        # sampled ahead by the feed-forward's advance `ff_adv` (to first order: ½·τ²·a is a
        # few mm).
        enu = (h[0] + m.y, h[1] + m.x, h[2] - m.z)
        adv = r["ff_adv"] if math.isfinite(r["ff_adv"]) else 0.0
        want = tuple(x + adv * v for x, v in zip(sp(r), (r["sp_vx"], r["sp_vy"], r["sp_vz"])))
        assert math.dist(enu, want) < 1e-2, (enu, want, adv)
