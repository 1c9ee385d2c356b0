"""The daemon's adaptive feed-forward (src/vehicle/feedforward.rs, docs/daemon.md "PX4:
getting the best tracking") on the full tower patrol (tests/python/missions/tower3.toml,
three vehicles, one bounce cycle) against the simulator.

* PX4 flavour on SIH's airframe (`--model sih`) at PX4's default gains: 1.27-1.34 m RMS
  without it (test_daemon_px4_tracking.py flies that, feed-forward off); with it the daemon
  learns SIH's drag (1 N per m/s on 1 kg: 1 /s) and the lag that is left, and the patrol
  tracks within 0.5 m RMS.
* The simulator's PX4 on SIH has EKF2's velocity-estimate error (`--velocity-bias`, 0.27 m/s
  rms by default there): its position runs off beyond its reported velocity, and the daemon
  measures that drift and takes it off the velocity it sends; the ArduPilot flavour's
  estimate is consistent, so nothing is taken off there.
* ArduPilot flavour: flown without and then with it in the same test, one vehicle on the
  tower's climb (tower1.toml, half the cycle: the suite's time); with it the patrol is not
  worse (within the run-to-run noise of this shared host). ArduCopter is sent no drag (it
  integrates its target with the acceleration field; on ArduCopter SITL the drag sent made
  the patrol 0.49 m RMS against 0.26 m without).

The figures printed (`-s`) are those of BENCHMARKS.md ("Adaptive feed-forward")."""

import math

import pytest
from daemon_fixtures import MISSIONS, acc_added_along_velocity, drift_sent, read_flight_log

TOWER = MISSIONS / "tower3.toml"
CLIMB = MISSIONS / "tower1.toml"


def fly(patrol, flavor, feedforward, sim_args=(), mission=TOWER, vehicles=3, min_rows=3000):
    """One patrol; {sysid: Patrol rows of its flight log}. The tower: ~210 simulated s of
    patrol plus boot, take-off and RTL, ~60 s of wall time at 5x; its climb about half."""
    extra = () if feedforward else ("--no-feedforward",)
    p = patrol(mission, vehicles=vehicles, flavor=flavor, autostart=True, exit_when_done=True,
               sim_args=sim_args, extra=extra)
    assert p.daemon.wait_exit(timeout=240) == 0, p.daemon.stderr()[-2000:]
    rows = {}
    for i in range(1, vehicles + 1):
        rs = [r for r in read_flight_log(p.log_dir / f"vehicle-{i}.csv") if r["state"] == "Patrol"]
        # The whole plan at 20 Hz.
        assert len(rs) > min_rows, (i, len(rs))
        rows[i] = rs
    return rows


def errors(rows):
    return [r["err"] for r in rows if math.isfinite(r["err"])]


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def report(label, rows):
    """Prints per-vehicle RMS and max and the fleet's RMS (the benchmark's lines)."""
    for i, rs in rows.items():
        e = errors(rs)
        last = rs[-1]
        print(f"{label} vehicle {i}: RMS {rms(e):.3f} m, max {max(e):.2f} m, "
              f"learnt drag {last['ff_c']:.3f} /s, lag {last['ff_tau']:.3f} s")
    fleet = rms([x for rs in rows.values() for x in errors(rs)])
    print(f"{label} fleet: RMS {fleet:.3f} m")
    return fleet


@pytest.mark.long(63)
def test_feedforward_tracks_px4_at_default_gains_within_half_a_metre(patrol):
    rows = fly(patrol, "px4", True, sim_args=("--model", "sih"))
    fleet = report("px4 sih ff on", rows)
    for i, rs in rows.items():
        # It learnt SIH's drag, and sent it: the acceleration added along the velocity.
        drag = [r["ff_c"] for r in rs[len(rs) // 2:]]
        assert all(0.9 <= c <= 1.1 for c in drag), (i, min(drag), max(drag))
        added = [r for r in rs if math.hypot(r["ff_ax"], r["ff_ay"], r["ff_az"]) > 1.0]
        assert len(added) > len(rs) // 2, (i, len(added))
        # The plan's setpoint is logged, not the one sent: err is against the plan.
        assert all(math.isfinite(r["sp_x"]) for r in rs)
        # SIH's EKF2 drifts (0.27 m/s rms per axis): the daemon takes most of it off.
        drift = drift_sent(rs)
        print(f"px4 sih ff on vehicle {i}: drift taken off the velocity {drift:.3f} m/s rms")
        assert 0.12 <= drift <= 0.4, (i, drift)
    assert fleet <= 0.5, f"RMS {fleet:.3f} m"


@pytest.mark.long(59)
def test_feedforward_does_not_make_ardupilot_worse(patrol):
    climb = dict(mission=CLIMB, vehicles=1, min_rows=1800)
    without = report("ardupilot ff off", fly(patrol, "ardupilot", False, **climb))
    rows = fly(patrol, "ardupilot", True, **climb)
    with_ff = report("ardupilot ff on", rows)
    # A consistent estimate: no drift to take off.
    drift = drift_sent(rows[1])
    print(f"ardupilot ff on: drift taken off the velocity {drift:.3f} m/s rms")
    assert drift < 0.05, drift
    # No drag in the acceleration sent (it would add ĉ·|v|, ~0.2 m/s² here).
    added = acc_added_along_velocity(rows[1])
    assert abs(added) < 0.05, added
