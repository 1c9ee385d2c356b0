"""Fixtures that run `hyperpatrol-sim` for the Python (pymavlink / MAVSDK) tests.

Every simulator gets OS-chosen free ports, is waited for on its readiness lines
(`listening tcp 127.0.0.1:P sysid 1 link 0`, ..., `ready ...`) and is stopped at teardown,
so tests can run in parallel without port clashes.
"""

import os
import queue
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN_DIR = Path(os.environ.get("HYPERPATROL_BIN_DIR", REPO / "target" / "debug"))
SIM_BIN = BIN_DIR / "hyperpatrol-sim"

# Guards against a hung simulator or client; never a timing assertion.
GUARD_S = 60.0

ARDUPILOT_HOME = (-35.363261, 149.165230, 584.0)
PX4_HOME = (47.397742, 8.545594, 488.0)
EARTH_RADIUS_M = 6378137.0


def free_port(kind=socket.SOCK_STREAM):
    """A port the OS says is free now (TCP or UDP) on 127.0.0.1."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _is_free(port, kind):
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def free_port_block(offsets, kind=socket.SOCK_STREAM, tries=200):
    """A base port P such that P+o is free for every offset o (e.g. (0, 10) for two
    ArduPilot instances on 5760+10i)."""
    for _ in range(tries):
        base = free_port(kind)
        if base + max(offsets) < 65536 and all(_is_free(base + o, kind) for o in offsets):
            return base
    raise RuntimeError(f"no free port block for offsets {offsets}")


def offset_m(lat0, lon0, lat, lon):
    """(north, east) metres of (lat, lon) from (lat0, lon0), flat earth."""
    n = (lat - lat0) * 3.141592653589793 / 180.0 * EARTH_RADIUS_M
    e = (lon - lon0) * 3.141592653589793 / 180.0 * EARTH_RADIUS_M * _cos_deg(lat0)
    return n, e


def _cos_deg(d):
    import math

    return math.cos(math.radians(d))


class Sim:
    """One running simulator process."""

    LINE = re.compile(r"^(listening tcp|listening udp|sending udp) ([\d.]+):(\d+)")

    def __init__(self, args, log_path):
        if not SIM_BIN.exists():
            raise RuntimeError(f"{SIM_BIN} not built (cargo build -p hyperpatrol-sim)")
        self.args = [str(SIM_BIN)] + [str(a) for a in args]
        self.log = open(log_path, "w")
        env = dict(os.environ)
        env.setdefault("RUST_LOG", "info")
        self.proc = subprocess.Popen(
            self.args,
            stdout=subprocess.PIPE,
            stderr=self.log,
            text=True,
            env=env,
        )
        self.lines = []
        q = queue.Queue()

        def pump():
            for line in self.proc.stdout:
                q.put(line.rstrip("\n"))
            q.put(None)

        threading.Thread(target=pump, daemon=True).start()
        deadline = time.monotonic() + GUARD_S
        while True:
            try:
                line = q.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                raise RuntimeError(f"simulator not ready: {self.lines}")
            if line is None:
                raise RuntimeError(
                    f"simulator exited ({self.proc.wait()}): {self.lines}; see {log_path}"
                )
            self.lines.append(line)
            if line.startswith("ready"):
                break

    def endpoints(self, prefix):
        """[(host, port, sysid-field)] of the readiness lines starting with prefix."""
        out = []
        for line in self.lines:
            if line.startswith(prefix):
                m = self.LINE.match(line)
                sysid = line.split(" sysid ")[1].split()[0]
                out.append((m.group(2), int(m.group(3)), sysid))
        return out

    def pty(self):
        for line in self.lines:
            if line.startswith("serial-pty: "):
                return line.split()[1]
        raise LookupError("no serial-pty line")

    def control(self, command):
        """Send one control-port line; return the reply lines (the last one ok/error)."""
        port = next(int(l.rsplit(":", 1)[1]) for l in self.lines if l.startswith("control tcp"))
        with socket.create_connection(("127.0.0.1", port), timeout=GUARD_S) as s:
            s.sendall((command + "\n").encode())
            f = s.makefile()
            lines = []
            for line in f:
                lines.append(line.rstrip("\n"))
                if line.startswith("ok") or line.startswith("error"):
                    break
            return lines

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


@pytest.fixture
def sim_factory(tmp_path):
    """Start simulators with `start(*args)`; all are stopped at teardown."""
    sims = []

    def start(*args, realistic_boot=False):
        # Scripts that arm at once get an autopilot that is ready at once; the daemon's tests
        # and the boot tests take the realistic boot.
        sim = Sim(args if realistic_boot else ("--instant-ready", *args), tmp_path / f"sim{len(sims)}.log")
        sims.append(sim)
        return sim

    yield start
    for s in sims:
        s.stop()


def wait_for(predicate, what, timeout=GUARD_S, poll=0.02):
    """Poll `predicate` until it returns a true value (returned); fail after `timeout`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = predicate()
        if v:
            return v
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for {what}")


# ---------------------------------------------------------------- pymavlink helpers

def mav_connect(url, **kw):
    """pymavlink connection that has heard a vehicle heartbeat (source 255/0, like scripts)."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(url, source_system=255, source_component=0, **kw)
    hb = m.wait_heartbeat(timeout=GUARD_S)
    assert hb is not None, f"no heartbeat on {url}"
    return m


def recv_until(m, mtype, cond=lambda msg: True, timeout=GUARD_S):
    """The first message of type `mtype` for which `cond` holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = m.recv_match(type=mtype, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    raise AssertionError(f"timed out waiting for {mtype}")


def command(m, cmd, *params, timeout=GUARD_S):
    """COMMAND_LONG to (target, 0); returns the ACK result."""
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(m.target_system, 0, cmd, 0, *p)
    ack = recv_until(m, "COMMAND_ACK", lambda a: a.command == cmd, timeout)
    return ack.result


def request_streams(m, hz):
    """What ArduPilot scripts do: ask for every stream group (no ACK expected)."""
    from pymavlink import mavutil

    m.mav.request_data_stream_send(
        m.target_system, 0, mavutil.mavlink.MAV_DATA_STREAM_ALL, hz, 1
    )


def set_mode_until(m, name, timeout=GUARD_S):
    """set_mode(name) again on each heartbeat until the heartbeat shows it (the vehicle
    refuses GUIDED until it has a position fix)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m.set_mode(name)
        hb = recv_until(m, "HEARTBEAT", lambda h: h.get_srcSystem() == m.target_system)
        if m.flightmode == name:
            return
        del hb
    raise AssertionError(f"mode {name} never shown")


def arm_until(m, timeout=GUARD_S):
    """Arm (retrying while pre-arm checks fail), then motors_armed_wait()."""
    from pymavlink import mavutil

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        r = command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if r == mavutil.mavlink.MAV_RESULT_ACCEPTED:
            m.motors_armed_wait()
            return
        recv_until(m, "HEARTBEAT")
    raise AssertionError("never armed")


def sim_time_s(sim):
    """Simulated seconds, from the control port."""
    line = sim.control("time")[-1]
    return int(line.split("t_us=")[1]) / 1e6


def pytest_configure(config):
    """The daemon-vs-simulator fixtures (`daemon_factory`, `patrol`) live in
    daemon_fixtures.py, which imports the helpers above: registered as a plugin once this
    file is loaded."""
    import daemon_fixtures

    config.pluginmanager.register(daemon_fixtures, "daemon_fixtures")
    config.addinivalue_line(
        "markers",
        "solo: needs the CPU to itself (a script that must keep up with a simulator at 200x "
        "or as fast as it reads); scripts/test.sh runs these alone, before the others run "
        "several at a time",
    )
    config.addinivalue_line(
        "markers",
        "long(seconds): a flight of about this many wall seconds on the 2-core machine; "
        "started first, so that when several run at a time the longest do not start last",
    )


def pytest_collection_modifyitems(config, items):
    """The `long` flights first, longest first, each followed by one short test.

    xdist's `--dist load` starts each worker with two consecutive tests (and later hands out
    small runs from the front of the queue): in file order the two tower-schedule flights
    (100 s each) went to one worker one after the other, and the pool took 210 s for 1155 s
    of tests on 8 workers. Long, short, long, short... gives every worker one long flight
    to begin with and no second one behind it, so the pool ends near
    max(longest, sum / workers)."""
    def seconds(item):
        mark = item.get_closest_marker("long")
        return mark.args[0] if mark else 0

    long = sorted((i for i in items if seconds(i) > 0), key=seconds, reverse=True)
    short = [i for i in items if seconds(i) == 0]
    order = []
    for k in range(max(len(long), len(short))):
        order.extend(group[k] for group in (long, short) if k < len(group))
    items[:] = order
