"""Optional reference check against real PX4 SITL (SIH), not the simulator: skipped unless
HYPERPATROL_PX4_SITL is the path of a PX4 SITL `px4` binary built for SIH (e.g.
PX4-Autopilot/build/px4_sitl_sihlocal/bin/px4, v1.15.4). CI has none.

PX4 boots factory-fresh in the test's own working directory (parameters, dataman and logs stay
there), at speed 1, instance 0: its API link sends to UDP 14540, where the daemon listens, so
no other PX4 instance may run meanwhile. The daemon flies missions/ring1.toml until the patrol
starts (about 50-70 s of wall time: PX4 is ready for take-off 35-41 s after boot)."""

import os
import subprocess
from pathlib import Path

import pytest
from pymavlink import mavutil

from conftest import wait_for
from daemon_fixtures import MISSIONS, drift_sent, read_flight_log, tlog_messages

M = mavutil.mavlink
PX4_SITL = os.environ.get("HYPERPATROL_PX4_SITL")


@pytest.fixture
def px4_sitl(tmp_path):
    if not PX4_SITL:
        pytest.skip("HYPERPATROL_PX4_SITL (a PX4 SITL px4 binary built for SIH) not set")
    px4 = Path(PX4_SITL).resolve()
    work = tmp_path / "px4-rootfs"
    work.mkdir()
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIMULATOR="sihsim")
    env.pop("PX4_SIM_SPEED_FACTOR", None)  # speed 1: rcS leaves COM_*_LOSS_T at the defaults
    with open(tmp_path / "px4.log", "w") as log:
        # -w: a fresh working directory; the ROMFS (etc/) is the build's.
        proc = subprocess.Popen([str(px4), "-d", "-w", str(work), str(px4.parents[1] / "etc")],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                env=env)
        yield proc
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def patrol_started(log_dir):
    path = log_dir / "vehicle-1.csv"
    return path.exists() and any(r["state"] in ("Transit", "Patrol") for r in read_flight_log(path))


def test_px4_sitl_takeoff_is_aimed_takeoff_alt_above_the_home_set_at_arming(px4_sitl,
                                                                            daemon_factory):
    """NAV_TAKEOFF's param 7 (AMSL) less the home PX4 set at arming (the first HOME_POSITION
    after the accepted ARM) is takeoff_alt, 5 m, within 0.2 m; and the daemon takes over
    (OFFBOARD) only once the vehicle is within 0.2 m of that target: PX4 leaves AUTO.TAKEOFF
    ~0.8 m short and its loiter climbs on (the daemon used to take over at 4.6-4.7 m)."""
    d = daemon_factory(MISSIONS / "ring1.toml", links=["udpin:127.0.0.1:14540"], autostart=True)
    wait_for(lambda: patrol_started(d.log_dir), "the patrol start on PX4 SITL", timeout=240,
             poll=1.0)
    d.stop()
    msgs = [(i, m) for i, (_, m) in enumerate(tlog_messages(d.log_dir / "traffic.tlog"))]
    takeoffs = [(i, m) for i, m in msgs
                if m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_NAV_TAKEOFF]
    assert takeoffs, "no NAV_TAKEOFF in the tlog"
    i0, cmd = takeoffs[0]
    armed = [i for i, m in msgs if i < i0 and m.get_type() == "COMMAND_ACK"
             and m.get_srcSystem() == 1 and m.command == M.MAV_CMD_COMPONENT_ARM_DISARM
             and m.result == M.MAV_RESULT_ACCEPTED]
    assert armed, "no accepted ARM before the take-off"
    homes = [(i, m.altitude / 1000.0) for i, m in msgs
             if m.get_type() == "HOME_POSITION" and m.get_srcSystem() == 1]
    before = [h for i, h in homes if i < armed[-1]]
    after = [h for i, h in homes if i > armed[-1]]
    assert after, "no HOME_POSITION after arming"
    home = after[0]
    gpi = [(i, m.alt / 1000.0) for i, m in msgs
           if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1]
    offboard = [i for i, m in msgs if i > i0 and m.get_type() == "COMMAND_LONG"
                and m.command == M.MAV_CMD_DO_SET_MODE and int(m.param2) == 6]
    highest = max(a for i, a in gpi if i0 < i < (offboard or [len(msgs)])[0])
    climb = cmd.param7 - home
    print(f"PX4 SITL take-off: param7 {cmd.param7:.3f} m AMSL; home before arming "
          f"{before[-1] if before else float('nan'):.3f} m, at arming {home:.3f} m; altitude at "
          f"the command {[a for i, a in gpi if i < i0][-1]:.3f} m; climb asked {climb:.3f} m; "
          f"highest before OFFBOARD {highest - home:.3f} m above the home set at arming")
    assert abs(climb - 5.0) <= 0.2, f"climb asked {climb:.3f} m above the home set at arming"
    assert highest >= cmd.param7 - 0.2, f"taken over at {highest - home:.3f} m above home"


def test_px4_sitl_tracks_the_tower_climb_within_half_a_metre(px4_sitl, daemon_factory):
    """Issue 20's goal on the reference: PX4 at its default parameters, the adaptive
    feed-forward on (drag, lag and EKF2's drift), the tower's climb (missions/tower1.toml:
    3 turns, ~110 s of patrol) tracked within 0.5 m RMS of the plan (flight-log `err`), and
    the drift measured as EKF2 on SIH has it (0.27 m/s rms per axis, measured) and sent."""
    d = daemon_factory(MISSIONS / "tower1.toml", links=["udpin:127.0.0.1:14540"],
                       autostart=True, exit_when_done=True)
    assert d.wait_exit(timeout=420) == 0, d.stderr()[-2000:]
    rows = [r for r in read_flight_log(d.log_dir / "vehicle-1.csv") if r["state"] == "Patrol"]
    assert len(rows) > 1800, len(rows)
    errs = [r["err"] for r in rows if r["err"] == r["err"]]
    rms = (sum(e * e for e in errs) / len(errs)) ** 0.5
    drift = drift_sent(rows)
    print(f"PX4 SITL tower climb: RMS {rms:.3f} m, max {max(errs):.2f} m, drag "
          f"{rows[-1]['ff_c']:.3f} /s, drift taken off {drift:.3f} m/s rms")
    assert rms <= 0.5, f"RMS {rms:.3f} m"
    assert 0.1 <= drift <= 0.5, drift
