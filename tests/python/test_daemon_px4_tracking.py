"""PX4 offboard tracking parity (issue 9 item 5): the full tower patrol (config/tower.toml's
mission, three vehicles) flown through the daemon against the simulator's PX4 flavour on PX4
SITL's SIH airframe (`--model sih`) tracks as PX4 SITL v1.15.4 did on the same setpoints:
1.34 m RMS over the patrol (the daemon's flight log, `err` column), accepted within 30 %.
The daemon's adaptive feed-forward is off here (`--no-feedforward`, as PX4 SITL was flown),
so that this checks the simulator against PX4 and nothing of ours; with it, see
test_daemon_feedforward.py.

What makes it so is PX4's, not the daemon's: the offboard setpoint reaches PX4's position
controller unsmoothed, whose soft default gains (MPC_XY_P 0.95, MPC_XY_VEL_P_ACC 1.8,
_I_ACC 0.4, _D_ACC 0.2 on the measured acceleration) leave SIH's 1 N per m/s of drag, which no
feed-forward carries, to a slow integrator (docs/autopilots.md section 6)."""

import math

import pytest
from daemon_fixtures import MISSIONS, read_flight_log

TOWER = MISSIONS / "tower3.toml"
# PX4 SITL v1.15.4 (SIH, speedup 4): 1.34 m RMS, max 2.7 m over the tower patrol (issue 9).
PX4_SITL_RMS_M = 1.34


def patrol_errors(log_dir, sysid):
    rows = read_flight_log(log_dir / f"vehicle-{sysid}.csv")
    return [r["err"] for r in rows if r["state"] == "Patrol" and math.isfinite(r["err"])]


@pytest.mark.long(63)
def test_px4_flavour_tracks_the_tower_patrol_like_px4_sitl(patrol):
    p = patrol(TOWER, vehicles=3, flavor="px4", autostart=True, exit_when_done=True,
               sim_args=("--model", "sih"), extra=("--no-feedforward",))
    # ~210 simulated s of patrol plus boot, take-off and RTL: ~60 s of wall time at 5x.
    assert p.daemon.wait_exit(timeout=240) == 0, p.daemon.stderr()[-2000:]
    errs = {i: patrol_errors(p.log_dir, i) for i in (1, 2, 3)}
    for i, e in errs.items():
        # One bounce cycle, ~200 simulated s at 20 Hz.
        assert len(e) > 3000, (i, len(e))
    every = [x for e in errs.values() for x in e]
    rms = math.sqrt(sum(x * x for x in every) / len(every))
    for i, e in errs.items():
        print(f"px4 tower vehicle {i}: RMS {math.sqrt(sum(x * x for x in e) / len(e)):.3f} m, "
              f"max {max(e):.2f} m")
    print(f"px4 tower fleet: RMS {rms:.3f} m (PX4 SITL {PX4_SITL_RMS_M} m)")
    assert abs(rms - PX4_SITL_RMS_M) <= 0.3 * PX4_SITL_RMS_M, f"RMS {rms:.3f} m"
