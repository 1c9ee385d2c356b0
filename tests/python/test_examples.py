"""The scripts in examples/ run against the simulator and the daemon, so they never rot: each
must exit 0, and what it did is checked independently of its own output (the daemon's
parameter read back, the daemon's flight log, the simulator's vehicle modes)."""

import math
import socket
import subprocess
import sys

from pymavlink import mavutil

from conftest import GUARD_S, REPO, free_port
from daemon_fixtures import (
    DAEMON_COMPID,
    DAEMON_SYSID,
    MISSIONS,
    Polyline,
    home_enu,
    read_flight_log,
    sim_vehicles,
    sp,
)

EXAMPLES = REPO / "examples"
MISSION = MISSIONS / "ring1.toml"  # one vehicle, one lap of ~43 simulated s


def run_example(name, *args):
    """Runs examples/NAME with this interpreter; CompletedProcess (text)."""
    return subprocess.run(
        [sys.executable, str(EXAMPLES / name), *map(str, args)],
        capture_output=True, text=True, timeout=4 * GUARD_S,
    )


def states_in_order(rows):
    """The flight log's states with repeats collapsed: ['Patrol', 'Paused', ...]."""
    out = []
    for r in rows:
        if not out or out[-1] != r["state"]:
            out.append(r["state"])
    return out


def read_param(url, name):
    """The daemon's parameter `name`, read with PARAM_REQUEST_READ on its GCS endpoint."""
    m = mavutil.mavlink_connection(url, source_system=255, source_component=0)
    try:
        m.wait_heartbeat(timeout=GUARD_S)
        m.mav.param_request_read_send(DAEMON_SYSID, DAEMON_COMPID, name.encode(), -1)
        v = m.recv_match(
            type="PARAM_VALUE", blocking=True, timeout=GUARD_S,
            condition=f"PARAM_VALUE.param_id == '{name}'",
        )
        assert v is not None, f"no PARAM_VALUE {name} from the daemon"
        return v.param_value
    finally:
        m.close()


def test_gcs_pymavlink_example_sets_a_parameter_pauses_continues_and_returns_to_launch(patrol):
    p = patrol(MISSION, vehicles=1)
    r = run_example(
        "gcs_pymavlink.py", p.daemon.gcs_url(), "--set", "HP_SCALE=1.5",
        "--patrol", 6, "--pause", 4,
    )
    print(r.stdout)  # shown by pytest on a failure
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    # It found the daemon and listed its parameters before changing one.
    assert f"daemon: system {DAEMON_SYSID} component {DAEMON_COMPID}; vehicles [1]" in out, out
    assert "param HP_SCALE = 2" in out and "param HP_RATE_HZ = 20" in out, out

    # The daemon has the new scale (read back on a connection of our own).
    assert read_param(p.daemon.gcs_url(), "HP_SCALE") == 1.5
    # The autopilot is in RTL: the daemon handed it back as the script asked.
    assert sim_vehicles(p.sim)[1]["mode"] == "RTL", sim_vehicles(p.sim)
    p.daemon.stop()

    # The daemon's own flight log (one row per setpoint it sent): patrol, a pause, then the
    # patrol again up to the RTL (the autopilot's own mode: no setpoints once it shows it;
    # until then the ending may stream hold setpoints, rows in Ending(rtl)).
    rows = read_flight_log(p.log_dir / "vehicle-1.csv")
    states = states_in_order(rows)
    if states[-1] == "Ending(rtl)":
        states.pop()
    k = states.index("Patrol")
    assert states[k : k + 2] == ["Patrol", "Paused"], states
    # Back on the trajectory (through Transit if the hold drifted off it), nothing else.
    assert states[k + 2 :] and set(states[k + 2 :]) <= {"Patrol", "Transit"}, states
    # While paused the setpoint held still: the vehicle was told to stop.
    held = [sp(x) for x in rows if x["state"] == "Paused"]
    spread = max(math.dist(held[0], q) for q in held)
    assert len(held) > 10 and spread < 1.0, f"{len(held)} paused setpoints over {spread:.2f} m"


def test_px4_mavsdk_example_watches_the_daemon_fly_in_offboard(patrol):
    port = free_port(socket.SOCK_DGRAM)
    p = patrol(
        MISSION, vehicles=1, flavor="px4",
        sim_args=("--link-vehicle", f"1=udpout:127.0.0.1:{port}"),
        autostart=True,
    )
    r = run_example("px4_mavsdk.py", f"udpin://127.0.0.1:{port}", "--offboard", 4, "--every", 0.1)
    print(r.stdout)  # shown by pytest on a failure
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout.splitlines()
    assert any(line.startswith("health: global position ok") for line in out), out
    assert "flight mode: OFFBOARD" in out, out

    # The positions it printed: in OFFBOARD, moving, and on the path the daemon commanded.
    pts = []
    for line in out:
        if line.startswith("position "):
            f = dict(kv.split("=") for kv in line.split()[1:])
            assert f["mode"] == "OFFBOARD", line
            pts.append((float(f["n"]), float(f["e"]), float(f["d"])))
    assert len(pts) >= 10, out
    h = home_enu(1)
    enu = [(h[0] + e, h[1] + n, h[2] - d) for n, e, d in pts]
    travelled = sum(math.dist(a, b) for a, b in zip(enu, enu[1:]))
    assert travelled > 5.0, f"the script saw the vehicle move {travelled:.1f} m"
    p.daemon.stop()
    rows = read_flight_log(p.log_dir / "vehicle-1.csv")
    commanded = Polyline([sp(x) for x in rows if x["state"] in ("Transit", "Patrol")])
    off = max(commanded.distance(q) for q in enu)
    assert off < 1.5, f"a printed position {off:.2f} m from the daemon's setpoint path"
