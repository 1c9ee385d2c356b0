"""Fixtures and helpers that run `hyperpatrol run` (the daemon) against `hyperpatrol-sim`.

Loaded by `conftest.py` (`pytest_plugins`), so the `daemon_factory` and `patrol` fixtures are
available to every test; the helpers are imported from here.

The daemon is started on OS-chosen ports (`--link tcpout:` to a simulator TCP server the OS
placed, `--gcs tcpin:127.0.0.1:0`), waited for on its readiness lines
(`link 0 tcpout 127.0.0.1:P`, `gcs 1 tcpin 127.0.0.1:Q`, `ready`) and stopped with SIGINT at
teardown. Everything it records lands in a per-test log directory (`mission.toml`,
`vehicle-<sysid>.csv`, `traffic.tlog`).
"""

import csv
import io
import math
import os
import queue
import random
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

from conftest import ARDUPILOT_HOME, BIN_DIR, GUARD_S, offset_m, wait_for

HP_BIN = BIN_DIR / "hyperpatrol"
MISSIONS = Path(__file__).resolve().parent / "missions"
# Simulated seconds per wall second in the daemon tests (see `patrol`).
SPEEDUP = 5

DAEMON_SYSID = 199
DAEMON_COMPID = 191
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8

# The simulator spawns vehicle i (0-based) this far east of vehicle 0; the test missions put
# vehicle i's home at (HOME0_ENU.x + SPACING * i, HOME0_ENU.y, 0) in mission ENU.
SPACING_M = 5.0
HOME0_ENU = (-5.0, -14.0, 0.0)


def home_enu(sysid):
    """Mission-ENU home of vehicle `sysid` in the test missions (= its simulator spawn point)."""
    return (HOME0_ENU[0] + SPACING_M * (sysid - 1), HOME0_ENU[1], HOME0_ENU[2])


# ---------------------------------------------------------------------------------- daemon


class Daemon:
    """One running `hyperpatrol run` process."""

    LINE = re.compile(r"^(link|gcs) (\d+) (\w+) (\S+)")

    def __init__(self, args, log_path):
        if not HP_BIN.exists():
            raise RuntimeError(f"{HP_BIN} not built (cargo build -p hyperpatrol --bins)")
        self.args = [str(HP_BIN)] + [str(a) for a in args]
        self.log_path = log_path
        self.log = open(log_path, "w")
        self.started_unix = time.time()
        self.proc = subprocess.Popen(
            self.args, stdout=subprocess.PIPE, stderr=self.log, text=True, env=dict(os.environ)
        )
        self.lines = []
        self._q = queue.Queue()

        def pump():
            for line in self.proc.stdout:
                self._q.put(line.rstrip("\n"))
            self._q.put(None)

        threading.Thread(target=pump, daemon=True).start()
        deadline = time.monotonic() + GUARD_S
        while True:
            try:
                line = self._q.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                raise RuntimeError(f"daemon not ready: {self.lines}; see {log_path}")
            if line is None:
                raise RuntimeError(
                    f"daemon exited ({self.proc.wait()}) before `ready`: {self.lines}; "
                    f"stderr: {self.stderr()}"
                )
            self.lines.append(line)
            if line.startswith("ready"):
                break

    def endpoints(self, role):
        """[(index, kind, host, port)] of the `link`/`gcs` readiness lines."""
        out = []
        for line in self.lines:
            m = self.LINE.match(line)
            if m and m.group(1) == role:
                host, _, port = m.group(4).rpartition(":")
                out.append((int(m.group(2)), m.group(3), host, int(port) if port.isdigit() else port))
        return out

    def gcs_url(self, i=0):
        """pymavlink URL for the i-th `--gcs` endpoint (the daemon listens there)."""
        _, kind, host, port = self.endpoints("gcs")[i]
        if kind == "tcpin":
            return f"tcp:{host}:{port}"
        if kind == "udpin":
            return f"udpout:{host}:{port}"
        raise ValueError(f"no client URL for a daemon {kind} endpoint")

    def stderr(self):
        if not self.log.closed:  # closed once the daemon is stopped
            self.log.flush()
        return Path(self.log_path).read_text()

    def wait_exit(self, timeout=GUARD_S):
        """Wait for the daemon to exit by itself (--exit-when-done); returns the exit code."""
        return self.proc.wait(timeout=timeout)

    def stop(self):
        """SIGINT (the daemon releases the vehicles and flushes its logs); returns the code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if not self.log.closed:
            self.log.close()
        return self.proc.returncode


def daemon_args(mission, links=(), gcs=(), log_dir=None, sysid=None, autostart=False,
                exit_when_done=False, duration=None, signing_key=None, extra=()):
    args = ["run", str(mission)]
    for spec in links:
        args += ["--link", spec]
    for spec in gcs:
        args += ["--gcs", spec]
    if log_dir is not None:
        args += ["--log-dir", str(log_dir)]
    if sysid is not None:
        args += ["--sysid", sysid]
    if autostart:
        args.append("--autostart")
    if exit_when_done:
        args.append("--exit-when-done")
    if duration is not None:
        args += ["--duration", duration]
    if signing_key is not None:
        args += ["--signing-key", signing_key]
    return args + list(extra)


def run_hyperpatrol(*args, timeout=GUARD_S):
    """Runs `hyperpatrol ARGS` to completion: CompletedProcess (text)."""
    return subprocess.run(
        [str(HP_BIN)] + [str(a) for a in args], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture
def daemon_factory(tmp_path):
    """Start daemons with `start(mission, links=[...], gcs=[...], ...)` (keywords of
    `daemon_args`; `log_dir` defaults to a fresh tmp dir); all are stopped at teardown."""
    daemons = []

    def start(mission, **kw):
        kw.setdefault("log_dir", tmp_path / f"log{len(daemons)}")
        d = Daemon(daemon_args(mission, **kw), tmp_path / f"daemon{len(daemons)}.log")
        d.log_dir = Path(kw["log_dir"])
        daemons.append(d)
        return d

    yield start
    for d in daemons:
        d.stop()


class Patrol:
    """A simulator and a daemon wired together."""

    def __init__(self, sim, daemon):
        self.sim = sim
        self.daemon = daemon

    @property
    def log_dir(self):
        return self.daemon.log_dir


@pytest.fixture
def patrol(sim_factory, daemon_factory):
    """`start(mission, vehicles=N, flavor=..., speedup=..., per_vehicle_links=False,
    sim_args=(), signing_key=None, **daemon_kw)`: a simulator with TCP servers on free ports
    and a control port, and a daemon connected to them with a GCS endpoint on a free port.
    With `signing_key` (a passphrase file) both sign with it (`--signing-key`).

    SPEEDUP (5) is as fast as a shared 2-core host allows: there a 100 ms stall of the
    daemon is common, which at 10x is a simulated second without setpoints (PX4 leaves
    OFFBOARD; any vehicle falls a metre or two behind and cuts a corner)."""

    def start(mission, vehicles=1, flavor="ardupilot", speedup=None, per_vehicle_links=False,
              sim_args=(), gcs=("tcpin:127.0.0.1:0",), signing_key=None, **daemon_kw):
        links = (
            [a for i in range(vehicles) for a in ("--link-vehicle", f"{i + 1}=tcpin:127.0.0.1:0")]
            if per_vehicle_links
            else ["--link", "tcpin:127.0.0.1:0"]
        )
        signed = ("--signing-key", signing_key) if signing_key is not None else ()
        sim = sim_factory(
            "--flavor", flavor, "--vehicles", vehicles, "--no-default-links", *links,
            "--control", "tcpin:127.0.0.1:0", "--speedup", speedup or SPEEDUP, *signed,
            *sim_args,
            # The autopilots boot as the real ones do (GPS, EKF, pre-arm): the daemon waits.
            realistic_boot=True,
        )
        specs = [f"tcpout:{h}:{p}" for h, p, _ in sim.endpoints("listening tcp")]
        d = daemon_factory(mission, links=specs, gcs=list(gcs), signing_key=signing_key,
                           **daemon_kw)
        return Patrol(sim, d)

    return start


# ----------------------------------------------------------------------- simulator status

STATUS_VEHICLE = re.compile(r"^vehicle (\d+) (.*)$")


def sim_vehicles(sim):
    """{sysid: {field: value}} from the simulator's `status` (numbers as float, mode str),
    plus `t` = simulated seconds."""
    lines = sim.control("status")
    out = {}
    t = int(lines[-1].split("t_us=")[1]) / 1e6
    for line in lines:
        m = STATUS_VEHICLE.match(line)
        if not m:
            continue
        fields = dict(kv.split("=", 1) for kv in m.group(2).split())
        v = {}
        for k, val in fields.items():
            try:
                v[k] = float(val)
            except ValueError:
                v[k] = val
        v["t"] = t
        out[int(m.group(1))] = v
    return out


def sim_link_index(sim, sysid):
    """Control-port link number of the per-vehicle link of `sysid` (readiness lines)."""
    for line in sim.lines:
        m = re.search(r" sysid (\d+) link (\d+)$", line)
        if m and int(m.group(1)) == sysid:
            return int(m.group(2))
    raise LookupError(f"no link for sysid {sysid} in {sim.lines}")


def wait_sim_seconds(sim, seconds):
    """Wait until `seconds` of simulated time have passed (an event, not a fixed sleep)."""
    from conftest import sim_time_s

    t0 = sim_time_s(sim)
    wait_for(lambda: sim_time_s(sim) >= t0 + seconds, f"{seconds} simulated seconds", poll=0.05)
    return sim_time_s(sim)


# ------------------------------------------------------------------------- MAVLink (GCS)


class Collector:
    """Reads every message of a pymavlink connection on a thread and keeps them, so a test
    can wait for one event while still seeing everything else (velocities during a pause,
    STATUSTEXTs, ACKs)."""

    def __init__(self, m):
        self.m = m
        self.msgs = []  # (unix time received, msg)
        self.error = None  # what stopped the reader thread, if anything did
        self._cv = threading.Condition()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        while not self._stop.is_set():
            try:
                msg = self.m.recv_match(blocking=True, timeout=0.2)
            except Exception as e:  # the socket went away at teardown
                if self._stop.is_set():
                    return
                with self._cv:
                    self.error = e
                    self._cv.notify_all()
                raise
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            with self._cv:
                self.msgs.append((time.time(), msg))
                self._cv.notify_all()

    def mark(self):
        with self._cv:
            return len(self.msgs)

    def since(self, mark, mtype=None, src=None):
        with self._cv:
            items = self.msgs[mark:]
        return [
            (t, m)
            for t, m in items
            if (mtype is None or m.get_type() == mtype)
            and (src is None or m.get_srcSystem() == src)
        ]

    def wait(self, mtype, cond=lambda m: True, since=0, timeout=GUARD_S, what=None):
        """The first message of `mtype` at or after index `since` with cond(msg) true:
        returns (index, unix time, msg)."""
        deadline = time.monotonic() + timeout
        i = since
        with self._cv:
            while True:
                while i < len(self.msgs):
                    t, m = self.msgs[i]
                    i += 1
                    if m.get_type() == mtype and cond(m):
                        return i - 1, t, m
                left = deadline - time.monotonic()
                if left <= 0 or self.error is not None:
                    raise AssertionError(self._why_not(what or mtype, since))
                self._cv.wait(timeout=min(left, 0.5))

    def _why_not(self, what, since):
        """A timeout's message: what did arrive, so a failure in CI says why (called locked)."""
        got = self.msgs[since:]
        texts = [statustext(m) for _, m in got if m.get_type() == "STATUSTEXT"][-12:]
        last = f"{time.time() - got[-1][0]:.1f} s ago" if got else "never"
        why = f"collector stopped: {self.error!r}" if self.error is not None else "timed out"
        return (f"{why} waiting for {what}: {len(got)} messages since, the last {last}; "
                f"the last STATUSTEXTs: {texts}")

    def close(self):
        self._stop.set()
        self._t.join(timeout=5)
        self.m.close()


class UdpRelay:
    """Forwards UDP datagrams on 127.0.0.1 (a port the OS picks) on its own thread.

    Each datagram received from `src` goes to every address `route(src)` returns (subclasses
    say where). With `loss` > 0 each forward is lost with that probability (seeded, so a run
    repeats), counted in `dropped`; the forwarded ones in `passed`."""

    def __init__(self, loss=0.0, seed=1):
        self.loss = loss
        self.rng = random.Random(seed)
        self.passed = self.dropped = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def route(self, src):
        """Where a datagram from `src` goes (a list of addresses)."""
        raise NotImplementedError

    def _run(self):
        while not self._stop.is_set():
            try:
                data, src = self.sock.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            for dest in self.route(src):
                if self.loss > 0 and self.rng.random() < self.loss:
                    self.dropped += 1
                    continue
                try:
                    self.sock.sendto(data, dest)
                    self.passed += 1
                except OSError:
                    pass

    def close(self):
        self._stop.set()
        self._t.join(timeout=2)
        self.sock.close()


def statustext(m):
    return m.text.rstrip("\x00") if isinstance(m.text, str) else m.text.decode(errors="replace")


def wait_daemon_text(col, pattern, since=0):
    """The daemon's first STATUSTEXT matching `pattern` (a regex) at/after `since`:
    (time, index, msg) as `Collector.wait`."""
    rx = re.compile(pattern)
    return col.wait(
        "STATUSTEXT",
        lambda s: s.get_srcSystem() == DAEMON_SYSID and rx.search(statustext(s)),
        since=since,
        what=f"daemon STATUSTEXT {pattern!r}",
    )


def daemon_command(m, col, command, *params, timeout=GUARD_S, confirmation=0):
    """COMMAND_LONG to the daemon (199/191); returns the COMMAND_ACK from the daemon.
    `confirmation` counts the resends of one command, as the command protocol asks."""
    mark = col.mark()
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(DAEMON_SYSID, DAEMON_COMPID, command, confirmation, *p)
    _, _, ack = col.wait(
        "COMMAND_ACK",
        lambda a: a.command == command and a.get_srcSystem() == DAEMON_SYSID
        and a.get_srcComponent() == DAEMON_COMPID,
        since=mark, timeout=timeout, what=f"COMMAND_ACK {command} from the daemon",
    )
    return ack


# ------------------------------------------------------------------------------- logs


def read_flight_log(path):
    """Rows of a daemon `vehicle-<sysid>.csv` as dicts: numbers as float (empty = NaN),
    `state` as str. The file may be read while the daemon appends to it: a last line not yet
    complete (no newline) is left out."""
    rows = []
    with open(path, newline="") as f:
        text = f.read()
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    for r in csv.DictReader(io.StringIO(text, newline="")):
        row = {}
        for k, v in r.items():
            if k == "state":
                row[k] = v
            else:
                row[k] = float(v) if v != "" else math.nan
        rows.append(row)
    return rows


def drift_sent(rows):
    """RMS (m/s, horizontal) of the drift the feed-forward took off the velocity sent, over
    the second half of these Patrol rows: `ff_v*` less the time advance's share (the plan's
    acceleration times it)."""
    half = rows[len(rows) // 2:]
    parts = [(r["ff_vx"] - r["sp_ax"] * r["ff_adv"], r["ff_vy"] - r["sp_ay"] * r["ff_adv"])
             for r in half]
    parts = [p for p in parts if all(map(math.isfinite, p))]
    assert len(parts) > len(half) // 2, len(parts)
    return math.sqrt(sum(x * x + y * y for x, y in parts) / (2 * len(parts)))


def acc_added_along_velocity(rows):
    """Mean (m/s²) of the acceleration the feed-forward added along the plan's velocity, over
    the rows moving faster than 1 m/s: its drag term would add ĉ·|v|; the time advance only
    moves the plan's own acceleration, which averages to nothing along the path."""
    along = []
    for r in rows:
        speed = math.hypot(r["sp_vx"], r["sp_vy"], r["sp_vz"])
        if speed > 1.0 and math.isfinite(r["ff_ax"]):
            along.append((r["ff_ax"] * r["sp_vx"] + r["ff_ay"] * r["sp_vy"]
                          + r["ff_az"] * r["sp_vz"]) / speed)
    assert along, "no moving row with the feed-forward's columns"
    return sum(along) / len(along)


def sp(row):
    return (row["sp_x"], row["sp_y"], row["sp_z"])


def pos(row):
    return (row["pos_x"], row["pos_y"], row["pos_z"])


def plan_samples(mission, vehicle, rate=50, plan_key=None):
    """`hyperpatrol plan MISSION --vehicle N --rate R [--plan-key FILE]`: [(t, (x, y, z))] in
    mission ENU."""
    key = [] if plan_key is None else ["--plan-key", plan_key]
    r = run_hyperpatrol("plan", mission, "--vehicle", vehicle, "--rate", rate, *key)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(r.stdout.splitlines()))
    return [(float(x["t"]), (float(x["x"]), float(x["y"]), float(x["z"]))) for x in rows]


def plan_waypoints(mission, vehicle):
    """`hyperpatrol plan --waypoints`: [(j, station, (x, y, z))] of one vehicle."""
    r = run_hyperpatrol("plan", mission, "--waypoints", "--vehicle", vehicle)
    assert r.returncode == 0, r.stderr
    return [
        (int(x["j"]), int(x["station"]), (float(x["x"]), float(x["y"]), float(x["z"])))
        for x in csv.DictReader(r.stdout.splitlines())
    ]


class Polyline:
    """Nearest distance from points to a densely sampled path (a grid of 1 m buckets over the
    segments, so thousands of queries stay cheap in pure Python)."""

    CELL = 1.0

    def __init__(self, points):
        self.pts = points
        self.grid = {}
        for i in range(len(points) - 1):
            a, b = points[i], points[i + 1]
            lo = [math.floor(min(a[k], b[k]) / self.CELL) for k in range(3)]
            hi = [math.floor(max(a[k], b[k]) / self.CELL) for k in range(3)]
            for x in range(lo[0], hi[0] + 1):
                for y in range(lo[1], hi[1] + 1):
                    for z in range(lo[2], hi[2] + 1):
                        self.grid.setdefault((x, y, z), []).append(i)

    @staticmethod
    def _seg(p, a, b):
        ab = [b[k] - a[k] for k in range(3)]
        ap = [p[k] - a[k] for k in range(3)]
        den = sum(c * c for c in ab)
        u = 0.0 if den == 0 else max(0.0, min(1.0, sum(ab[k] * ap[k] for k in range(3)) / den))
        return math.dist(p, [a[k] + u * ab[k] for k in range(3)])

    def distance(self, p, reach=2):
        """Distance to the path; math.inf when it is more than `reach` cells away."""
        c = [math.floor(p[k] / self.CELL) for k in range(3)]
        best = math.inf
        seen = set()
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                for dz in range(-reach, reach + 1):
                    for i in self.grid.get((c[0] + dx, c[1] + dy, c[2] + dz), ()):
                        if i not in seen:
                            seen.add(i)
                            best = min(best, self._seg(p, self.pts[i], self.pts[i + 1]))
        return best


def global_to_enu(msg, sysid, home=ARDUPILOT_HOME):
    """Mission-ENU (x, y, z) of a GLOBAL_POSITION_INT of vehicle `sysid` in a test mission
    (vehicle 0's simulator home = HOME0_ENU; relative altitude = z)."""
    n, e = offset_m(home[0], home[1], msg.lat / 1e7, msg.lon / 1e7)
    return (HOME0_ENU[0] + e, HOME0_ENU[1] + n, msg.relative_alt / 1000.0)


def local_to_enu(msg, sysid):
    """Mission-ENU (x, y, z) of a LOCAL_POSITION_NED of vehicle `sysid` in a test mission."""
    h = home_enu(sysid)
    return (h[0] + msg.y, h[1] + msg.x, h[2] - msg.z)



def wait_rows(path, cond, n=1, what=None, timeout=GUARD_S):
    """Poll a flight log until `n` rows satisfy `cond`; returns all rows read then."""

    seen = {"states": []}

    def ready():
        if not Path(path).exists():
            return None
        try:
            rows = read_flight_log(path)
        except (ValueError, KeyError):  # a row being written
            return None
        seen["states"] = [r["state"] for r in rows]
        return rows if sum(1 for r in rows if cond(r)) >= n else None

    try:
        return wait_for(ready, what or f"{n} rows in {path}", timeout=timeout, poll=0.05)
    except AssertionError as e:
        states = seen["states"]
        runs = [s for k, s in enumerate(states) if k == 0 or states[k - 1] != s]
        raise AssertionError(f"{e}; states logged: {runs}") from None


def tlog_messages(path, mtype=None):
    """[(timestamp s, msg)] of a .tlog read with pymavlink (the way users read one)."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    out = []
    while True:
        msg = m.recv_match(type=mtype, blocking=False)
        if msg is None:
            break
        if msg.get_type() != "BAD_DATA":
            out.append((msg._timestamp, msg))
    m.close()
    return out
