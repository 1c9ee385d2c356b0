"""Issue 20 at the fleet start, as a ground-station script sees it on the daemon's GCS
endpoint: a start for all waits for the whole fleet (a vehicle powered on later is named, and
nobody flies until it is ready), and PX4's take-off is aimed from where PX4 sets home at
arming, not from a home heard before, which wanders on SIH."""

import re
import time

from pymavlink import mavutil

from daemon_fixtures import (
    wait_daemon_text,
    DAEMON_SYSID,
    MISSIONS,
    Collector,
    daemon_command,
    statustext,
    tlog_messages,
    wait_sim_seconds,
)

M = mavutil.mavlink


def gcs(p):
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    return Collector(m)


def daemon_texts(col, mark):
    return [statustext(s) for _, s in col.since(mark, "STATUSTEXT", DAEMON_SYSID)]


wait_text = wait_daemon_text


def wait_drift(col, threshold, timeout=120.0):
    """Vehicle 1's altitude estimate less the last home it reported, once that exceeds
    `threshold` m (the traffic read in order: HOME_POSITION, GLOBAL_POSITION_INT)."""
    deadline = time.monotonic() + timeout
    home, i = None, 0
    while time.monotonic() < deadline:
        items = col.since(i)
        i += len(items)
        for _, m in (x for x in items if x[1].get_srcSystem() == 1):
            if m.get_type() == "HOME_POSITION":
                home = m.altitude / 1000.0
            elif m.get_type() == "GLOBAL_POSITION_INT" and home is not None:
                if abs(m.alt / 1000.0 - home) > threshold:
                    return m.alt / 1000.0 - home
        time.sleep(0.05)
    raise AssertionError(f"the estimate never drifted {threshold} m from home")


def test_a_start_for_all_waits_for_a_vehicle_powered_on_later(patrol):
    # Vehicle 3 is switched on 25 simulated s after the others: it boots (35 s) after them.
    p = patrol(MISSIONS / "ring3.toml", vehicles=3, flavor="px4", sim_args=("--power-on", "3@25"))
    col = gcs(p)
    try:
        for i in (1, 2):
            wait_text(col, rf"^V{i} Ready:")
        assert not any(t.startswith("V3 Ready") for t in daemon_texts(col, 0))
        mark = col.mark()
        ack = daemon_command(col.m, col, M.MAV_CMD_MISSION_START, 0)
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        wait_text(col, r"^start for all refused: waiting for V3$", mark)
        wait_text(col, r"^V3 not discovered", mark)
        # Nobody was started: the ready ones stay on the ground, disarmed.
        wait_sim_seconds(p.sim, 3.0)
        texts = daemon_texts(col, mark)
        assert not [t for t in texts if re.match(r"^V[12] (Preflight|Arming|TakingOff)", t)], texts
        # Once vehicle 3 is ready too the same start is carried out for all.
        wait_text(col, r"^V3 Ready:", mark)
        mark = col.mark()
        ack = daemon_command(col.m, col, M.MAV_CMD_MISSION_START, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        for i in (1, 2, 3):
            wait_text(col, rf"^V{i} Patrol:", mark)
    finally:
        col.close()


def test_px4_takeoff_is_aimed_from_the_home_px4_sets_at_arming(patrol):
    """The simulator's PX4 estimate wanders before arming, and home steps after it (as on
    SIH); the start is sent once the estimate is 0.35 m off the last home heard, so a target
    from that home would be as far off. The climb asked for is the target less the home PX4
    set at arming: takeoff_alt (5 m) within 0.2 m, and the vehicle is there when the daemon
    takes over."""
    p = patrol(MISSIONS / "ring1.toml", vehicles=1, flavor="px4", sim_args=("--boot-time", "5"))
    col = gcs(p)
    try:
        wait_text(col, r"^V1 Ready:")
        drifted = wait_drift(col, 0.35)
        start = col.mark()
        ack = daemon_command(col.m, col, M.MAV_CMD_MISSION_START, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        wait_text(col, r"^V1 takeoff (altitude reached|complete by the autopilot)", start)
        wait_text(col, r"^V1 (Transit|Patrol):", start)
    finally:
        col.close()
    p.daemon.stop()
    msgs = tlog_messages(p.log_dir / "traffic.tlog")
    takeoffs = [
        (t, m) for t, m in msgs
        if m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_NAV_TAKEOFF
    ]
    assert takeoffs, "no NAV_TAKEOFF in the tlog"
    t0, cmd = takeoffs[0]
    arms = [t for t, m in msgs if m.get_type() == "COMMAND_LONG"
            and m.command == M.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1]
    assert arms and arms[-1] <= t0
    homes_after = [m.altitude / 1000.0 for t, m in msgs
                   if m.get_type() == "HOME_POSITION" and m.get_srcSystem() == 1 and t > t0]
    assert homes_after, "no HOME_POSITION after the take-off"
    climb = cmd.param7 - homes_after[0]
    # And the daemon takes over (OFFBOARD) only once the vehicle is within 0.2 m of the target.
    offboard = [t for t, m in msgs if t > t0 and m.get_type() == "COMMAND_LONG"
                and m.command == M.MAV_CMD_DO_SET_MODE and int(m.param2) == 6]
    assert offboard, "no OFFBOARD after the take-off"
    highest = max(m.alt / 1000.0 for t, m in msgs if t0 < t <= offboard[0]
                  and m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1)
    print(f"estimate {drifted:+.2f} m off home at start; climb asked {climb:.2f} m; taken over "
          f"at {highest - homes_after[0]:.2f} m")
    assert abs(climb - 5.0) <= 0.2, f"climb {climb:.2f} m (drift {drifted:+.2f} m)"
    assert highest >= cmd.param7 - 0.2, f"taken over at {highest - homes_after[0]:.2f} m"
