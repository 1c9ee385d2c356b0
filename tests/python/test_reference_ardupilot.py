"""Optional reference check against real ArduCopter SITL, not the simulator: skipped unless
HYPERPATROL_ARDUCOPTER_SITL is the path of an `arducopter` SITL binary (e.g.
ardupilot/build/sitl/bin/arducopter, Copter 4.7; ../shared/docs/reference-autopilots.md says
how to build it). Its defaults file is HYPERPATROL_ARDUCOPTER_DEFAULTS, or
Tools/autotest/default_params/copter.parm of the same tree. CI has none.

Each flight boots a fresh instance in the test's own directory at speed 1 (TCP 5760 + 10·I,
the first I whose port is free) under a parent that stays alive (arducopter exits with its
parent), and the daemon flies missions/tower1.toml (the tower's climb, ~110 s of patrol;
ArduCopter is armable in GUIDED ~42 s after boot)."""

import os
import signal
import socket
import subprocess
from pathlib import Path

import pytest

from daemon_fixtures import MISSIONS, acc_added_along_velocity, read_flight_log

ARDUCOPTER = os.environ.get("HYPERPATROL_ARDUCOPTER_SITL")


def free_instance():
    for i in range(10):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", 5760 + 10 * i))
                return i
            except OSError:
                continue
    pytest.fail("no free ArduCopter SITL instance port (5760 + 10·I, I < 10)")


@pytest.fixture
def arducopter(tmp_path):
    """`start()`: a fresh ArduCopter SITL; returns its TCP port. All are stopped at teardown."""
    if not ARDUCOPTER:
        pytest.skip("HYPERPATROL_ARDUCOPTER_SITL (an ArduCopter SITL binary) not set")
    binary = Path(ARDUCOPTER).resolve()
    defaults = os.environ.get("HYPERPATROL_ARDUCOPTER_DEFAULTS") or str(
        binary.parents[3] / "Tools/autotest/default_params/copter.parm")
    procs = []

    def start():
        i = free_instance()
        work = tmp_path / f"arducopter{len(procs)}"
        work.mkdir()
        cmd = (f"'{binary}' --model + --speedup 1 --defaults '{defaults}' -I {i} --sysid 1 "
               f"--home -35.363261,149.165230,584,0 > sitl.log 2>&1; wait")
        procs.append(subprocess.Popen(["bash", "-c", cmd], cwd=work, stdin=subprocess.DEVNULL,
                                      start_new_session=True))
        return 5760 + 10 * i

    yield start
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        p.wait(timeout=15)


def fly(arducopter, daemon_factory, *extra):
    port = arducopter()
    d = daemon_factory(MISSIONS / "tower1.toml", links=[f"tcpout:127.0.0.1:{port}"],
                       autostart=True, exit_when_done=True, extra=extra)
    assert d.wait_exit(timeout=420) == 0, d.stderr()[-2000:]
    rows = [r for r in read_flight_log(d.log_dir / "vehicle-1.csv") if r["state"] == "Patrol"]
    assert len(rows) > 1800, len(rows)
    errs = [r["err"] for r in rows if r["err"] == r["err"]]
    return rows, (sum(e * e for e in errs) / len(errs)) ** 0.5


def test_arducopter_sitl_is_no_worse_with_the_feedforward(arducopter, daemon_factory):
    """Issue 20: the feed-forward must not make ArduCopter worse. It learns ArduCopter's drag
    but does not send it (ArduCopter integrates its target with the acceleration field: on
    the full tower cycle the drag sent made 0.49 m RMS of 0.26 m), and sends the lag and the
    drift (EKF3's is small)."""
    _, without = fly(arducopter, daemon_factory, "--no-feedforward")
    rows, with_ff = fly(arducopter, daemon_factory)
    drag_sent = acc_added_along_velocity(rows)
    print(f"ArduCopter SITL tower climb: RMS {without:.3f} m without, {with_ff:.3f} m with the "
          f"feed-forward (drag learnt {rows[-1]['ff_c']:.3f} /s, sent along the velocity "
          f"{drag_sent:+.3f} m/s²)")
    assert abs(drag_sent) < 0.05, drag_sent
    assert with_ff <= without + 0.02, f"RMS {with_ff:.3f} m with, {without:.3f} m without"
