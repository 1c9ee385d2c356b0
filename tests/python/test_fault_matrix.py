"""The fault matrix (docs/faults.md): one patrol per row through the daemon, with the
simulator's fault injection (loss, delay with jitter, duplication, corruption, link cuts,
autopilot reboots) or a hostile peer (a lossy GCS link, a GCS flood, a second GCS, one
vehicle on two links). Each row checks the outcome (the patrol completes, or the vehicle
ends in the documented safe state), the report's figures (tracking error, stations, fence)
and the logs (every setpoint sent is in traffic.tlog and in the flight CSV, one for one).

The short form (CI) flies tests/python/missions/fault_short.toml (one vehicle, half a lap) on
ArduPilot. The long form (`HYPERPATROL_FAULT_LONG=1`, scripts/fault-matrix.sh) flies the tower
mission (config/tower.toml: three vehicles, the whole helix) and adds PX4 to every row where
the flavour matters; every vehicle's logs are checked and the fleet's closest approach too. Every row prints a `ROW ...` line with its figures (`pytest -s`): those
lines are the table of docs/faults.md.

Delays are wall clock in the simulator; they are given here in vehicle (simulated) time and
divided by the speedup, so that "200 ms" is 200 ms of the vehicle's flight at any speedup.
"""

import json
import math
import os
import re
import shutil
import socket
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import pytest
from pymavlink import mavutil

from conftest import GUARD_S, REPO, sim_time_s, wait_for
from daemon_fixtures import (
    DAEMON_SYSID,
    MISSIONS,
    SPEEDUP,
    Collector,
    UdpRelay,
    daemon_command,
    pos,
    read_flight_log,
    run_hyperpatrol,
    sim_vehicles,
    sp,
    statustext,
    tlog_messages,
    wait_rows,
)

M = mavutil.mavlink
SHORT = MISSIONS / "fault_short.toml"
LONG = bool(os.environ.get("HYPERPATROL_FAULT_LONG"))


def without_links(path):
    """A copy of a mission without its vehicles' `link =` lines (config/tower.toml names the
    SITL ports; the rows give the daemon the simulator's own)."""
    out = Path(tempfile.mkdtemp(prefix="mission-")) / path.name
    out.write_text("".join(line for line in path.read_text().splitlines(True)
                           if not line.startswith("link =")))
    return out


# What every row flies: the tower mission in the long form, half a lap of one vehicle in CI.
MISSION, VEHICLES = (without_links(REPO / "config" / "tower.toml"), 3) if LONG else (SHORT, 1)
# The state of the mission's end action (`safety.end_action`): RTL for the tower, hold here.
ENDING = "Ending(rtl)" if LONG else "Ending(hold)"

# Boot the autopilots in 5 simulated seconds instead of 24 (the boot is tested elsewhere).
FAST_BOOT = ("--boot-time", "5")
# Wall-clock guard for one patrol of MISSION at SPEEDUP (never a timing assertion).
FLIGHT_GUARD_S = 240.0 if not LONG else 600.0
# The safe states a vehicle may end in when the patrol cannot complete.
SAFE_END = {"Done", "Ending(hold)", ENDING, "LinkLost", "PilotOverride", "Interrupted",
            "Paused(tracking)", "Paused(link)"}


def flavors():
    return ["ardupilot", "px4"] if LONG else ["ardupilot"]


def wall_ms(sim_ms):
    """Vehicle-time milliseconds as the simulator's wall-clock delay flag at SPEEDUP."""
    return f"{sim_ms / SPEEDUP:g}"


# ------------------------------------------------------------------------- the checks


def setpoints_in_tlog(tlog, sysid):
    return [(t, m) for t, m in tlog_messages(tlog)
            if m.get_type().startswith("SET_POSITION_TARGET") and m.target_system == sysid]


def start_row(patrol, sim_args=(), **kw):
    """`patrol(MISSION, ...)` for one row, with the fast boot. In the long form the simulator
    also records its ground truth (`p.truth`), so that the report's tracking error and closest
    approach are of the true positions: the flight log's are as old as the last position that
    got through, a second and more at 50 % loss. The short form has one vehicle and keeps the
    flight log's."""
    truth = Path(tempfile.mkdtemp(prefix="truth-")) / "truth.csv" if LONG else None
    rec = ("--record", str(truth)) if truth else ()
    p = patrol(MISSION, vehicles=VEHICLES, sim_args=(*FAST_BOOT, *rec, *sim_args), **kw)
    p.truth = truth
    return p


def add_truth(p):
    """Stop the simulator (`quit` flushes the truth file) and put its truth beside the logs."""
    truth = getattr(p, "truth", None)
    if truth is None:
        return
    try:
        p.sim.control("quit")
        p.sim.proc.wait(timeout=GUARD_S)
    except OSError:
        pass  # already gone: what it wrote is there
    shutil.copy(truth, p.log_dir / "truth.csv")


def report(log_dir):
    r = run_hyperpatrol("report", log_dir, "--json", "--no-plots")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def check_logs(log_dir):
    """check_vehicle_logs for every vehicle of the run; returns vehicle 1's (rows, tlog
    setpoints), the one the rows' faults and figures are about."""
    for sysid in range(2, VEHICLES + 1):
        check_vehicle_logs(log_dir, sysid)
    return check_vehicle_logs(log_dir, 1)


def check_vehicle_logs(log_dir, sysid):
    """Every setpoint sent is in the tlog and has its row in the CSV: the same count and the
    same vehicle times, one for one. Returns (rows, tlog setpoints)."""
    rows = read_flight_log(log_dir / f"vehicle-{sysid}.csv")
    sps = setpoints_in_tlog(log_dir / "traffic.tlog", sysid)
    assert len(sps) == len(rows), f"tlog {len(sps)} setpoints, CSV {len(rows)} rows"
    tlog_ms = Counter(m.time_boot_ms for _, m in sps)
    csv_ms = Counter(int(r["time_boot_ms"]) for r in rows)
    # The CSV rounds vehicle time to ms, the message truncates it: match within 1 ms.
    missing = [t for t in csv_ms if not any(tlog_ms.get(t + d) for d in (-1, 0, 1))]
    assert not missing, f"{len(missing)} CSV rows without their tlog setpoint: {missing[:5]}"
    return rows, sps


def periods_ms(sps):
    """(median vehicle-time period, median and p99 of the wall-clock period) of the tlog's
    setpoints, ms. At SPEEDUP 5 the 20 Hz stream is 50 ms of vehicle time, 10 ms of wall."""
    boot = sorted(m.time_boot_ms for _, m in sps)
    steps = sorted(b - a for a, b in zip(boot, boot[1:]))
    wall = sorted((b - a) * 1000 for (a, _), (b, _) in zip(sps, sps[1:]))
    return steps[len(steps) // 2], wall[len(wall) // 2], wall[int(len(wall) * 0.99)]


def summarize(name, p, rows, sps, extra=""):
    """Print the row's figures and return the report of the run."""
    add_truth(p)
    rep = report(p.log_dir)
    v = rep["vehicles"][0]
    tr = v["tracking"] or {}
    med, wmed, p99 = periods_ms(sps) if len(sps) > 2 else (math.nan, math.nan, math.nan)
    states = [r["state"] for r in rows]
    runs = [s for k, s in enumerate(states) if k == 0 or states[k - 1] != s]
    sep = rep["fleet"]["separation"]
    fleet = (f"vehicles={len(rep['vehicles'])} positions={v['source']} "
             f"separation_m={sep['distance']:.2f} " if sep else "")
    print(f"\nROW {name}: end={runs[-1] if runs else '-'} states={'>'.join(runs)} "
          f"tracking_rms={tr.get('rms', math.nan):.3f} tracking_max={tr.get('max', math.nan):.3f} "
          f"stations={v['stations_visited']}/{v['steps']} "
          f"fence_out={rep['fleet']['setpoints_outside_fence']}+{v['positions_outside_fence']} "
          f"setpoints={len(sps)} rows={len(rows)} period_med_ms={med} wall_med_ms={wmed:.1f} wall_p99_ms={p99:.1f} "
          f"{fleet}{extra}")
    assert rep["fleet"]["setpoints_outside_fence"] == 0
    assert all(v["positions_outside_fence"] == 0 for v in rep["vehicles"])
    assert rep["fleet"]["separation_ok"] is not False, sep
    return rep


class NeverStarted(Exception):
    """The daemon did not get the vehicle flying within the start guard."""

    def __init__(self, p):
        super().__init__("never started")
        self.p = p


def fly(patrol, sim_args=(), flavor="ardupilot", during=None,
        start_guard=FLIGHT_GUARD_S, **kw):
    """Start a patrol that exits when done; run `during(p)` once it patrols; wait for the
    daemon to exit (or stop it if `during` returns "stop"). Returns (p, rows, tlog setpoints).
    Raises NeverStarted (daemon stopped) if no patrol began within `start_guard` s."""
    p = start_row(patrol, sim_args, flavor=flavor, autostart=True, exit_when_done=True, **kw)
    try:
        wait_rows(p.log_dir / "vehicle-1.csv", lambda r: r["state"] == "Patrol", n=5,
                  what="patrolling", timeout=start_guard)
    except AssertionError:
        if start_guard >= FLIGHT_GUARD_S:
            raise
        raise NeverStarted(p) from None
    what = during(p) if during else None
    if what == "stop":
        p.daemon.stop()
    else:
        try:
            p.daemon.wait_exit(timeout=FLIGHT_GUARD_S)
        except Exception:
            p.daemon.stop()
            raise
    rows, sps = check_logs(p.log_dir)
    return p, rows, sps


ANSI = re.compile(r"\x1b\[[0-9;]*m")
TRANSITION = re.compile(r"transition vehicle=(\d+) from=(\S+) to=(\S+)")
# The autopilots' own hold modes (what a vehicle the daemon let go of flies).
HOLD_MODES = {"LOITER", "AUTO.LOITER", "BRAKE", "POSCTL"}


def last_state(p, sysid=1):
    """The daemon's last state for `sysid`, from its log (states that send no setpoint never
    show in the flight CSV)."""
    last = None
    for line in ANSI.sub("", p.daemon.stderr()).splitlines():
        m = TRANSITION.search(line)
        if m and int(m.group(1)) == sysid:
            last = m.group(3)
    return last


# States a vehicle is left in that the daemon does not leave by itself (Ready: a start cut
# short by a lost link waits for a start again; Paused(tracking) and Paused(link), a link
# lost four times in a minute, hold for an operator). LinkLost is not one: the link comes
# back and the patrol rejoins.
SETTLED = {"Done", "Ready", "Interrupted", "PilotOverride", "Failed", "Paused(tracking)",
           "Paused(link)"}


def until_settled(p):
    """A `during` for rows where a vehicle may never start or finish: waits until the daemon
    exits or every vehicle is settled, then has the daemon stopped."""
    wait_for(lambda: p.daemon.proc.poll() is not None
             or all(last_state(p, i) in SETTLED for i in range(1, VEHICLES + 1)),
             "every vehicle done or left in a safe state", timeout=FLIGHT_GUARD_S, poll=1.0)
    return "stop"


def assert_completed(rows, rep):
    """Vehicle 1's patrol ended with the end action, and every vehicle saw at least half of its
    stations."""
    # The last setpoint is the end action's (hold); `Done` sends none.
    assert rows[-1]["state"] in (ENDING, "Done"), [rows[-1]["state"]]
    for v in rep["vehicles"]:
        assert v["stations_visited"] >= v["steps"] // 2, (v["stations_visited"], v["steps"])


# ------------------------------------------------------------------------------ rows


@pytest.mark.parametrize("flavor", flavors())
def test_baseline_no_fault(patrol, flavor):
    p, rows, sps = fly(patrol, flavor=flavor)
    rep = summarize(f"baseline {flavor}", p, rows, sps)
    assert_completed(rows, rep)


# A start cut short by a link loss is not resumed (the daemon waits for a new start); the
# daemon logs this when the link comes back.
START_ABORTED = "link back: start aborted"


def fly_lossy(patrol, loss, flavor):
    """`fly` through a link losing `loss` of the frames each way. Up to 20 % a start that a run
    of three lost heartbeats cut short (by design: 1 in 125 each second at 20 %, and the
    arming and take-off take several) is flown again with the next seed, up to twice, as an
    operator would send the start again: the row is about the patrol under loss, which must
    then complete. Any other failure to start fails the row."""
    seeds = (0, 1, 2) if loss <= 0.2 else (0,)
    for k, seed in enumerate(seeds):
        try:
            return fly(patrol, sim_args=("--loss", loss, "--seed", seed), flavor=flavor,
                       start_guard=30.0, during=until_settled if loss > 0.2 else None)
        except NeverStarted as e:
            aborted = START_ABORTED in ANSI.sub("", e.p.daemon.stderr())
            if loss > 0.2:
                raise
            assert aborted and k + 1 < len(seeds), \
                f"never patrolled within 30 s at {loss:.0%} loss (start aborted: {aborted})"
            print(f"\nloss {loss:.0%}: the start was cut by a link loss (seed {seed}); again")
            e.p.daemon.stop()
            e.p.sim.stop()
    raise AssertionError("unreachable")


@pytest.mark.parametrize("loss", [0.05, 0.20, 0.50])
@pytest.mark.parametrize("flavor", flavors())
def test_loss_on_the_vehicle_link(patrol, flavor, loss):
    """Frames lost in both directions on the vehicle link. Up to 20 % the patrol completes;
    at 50 % it completes or the vehicle ends in a safe state (the link-loss timeout may fire
    on a run of lost heartbeats)."""
    try:
        p, rows, sps = fly_lossy(patrol, loss, flavor)
    except NeverStarted as e:
        # Also safe: the vehicle never left the ground (at 50 % a start can still be cut short
        # by a link loss: three heartbeats in a row lost is 1 in 8).
        v = sim_vehicles(e.p.sim)[1]
        state = last_state(e.p)
        # The others may fly (the long form): until they settle, then their separation.
        sep = None
        if VEHICLES > 1:
            until_settled(e.p)
        e.p.daemon.stop()
        if VEHICLES > 1:
            add_truth(e.p)
            r = run_hyperpatrol("report", e.p.log_dir, "--json", "--no-plots")
            fleet = json.loads(r.stdout)["fleet"] if r.returncode == 0 else {}
            sep = fleet.get("separation")
            assert fleet.get("separation_ok") is not False, sep
        print(f"\nROW loss {loss:.0%} vehicle link {flavor}: never started within 30 s; "
              f"daemon state {state}; sim armed={v['armed']:.0f} "
              f"landed={v['landed']:.0f} mode={v['mode']}"
              + (f"; the others' separation_m={sep['distance']:.2f}" if sep else ""))
        assert loss > 0.2
        # On the ground disarmed, or (PX4, a start cut by a link loss) held by the autopilot.
        assert (v["armed"] == 0 and v["landed"] == 1) or v["mode"] in HOLD_MODES, v
        return
    end = last_state(p)
    rep = summarize(f"loss {loss:.0%} vehicle link {flavor}", p, rows, sps, f"daemon_end={end}")
    if loss <= 0.2 and not (flavor == "px4" and end in ("Interrupted", "PilotOverride")):
        assert_completed(rows, rep)
    elif loss <= 0.2:
        # PX4: three heartbeats lost in a row (1 in 125 each second at 20 %) is a LinkLost, the
        # setpoints stop, PX4 leaves OFFBOARD after COM_OF_LOSS_T and holds, and the daemon
        # leaves it there (Interrupted) as for a cut: the documented safe end.
        assert any(r["state"] == "Patrol" for r in rows)
    else:
        assert rows[-1]["state"] in SAFE_END or end in SAFE_END, (rows[-1]["state"], end)


class LossyUdpProxy(UdpRelay):
    """A GCS link that loses datagrams: GCS <-> proxy <-> the daemon's `--gcs udpin:`."""

    def __init__(self, target, loss, seed=1):
        self.target = target
        self.client = None
        super().__init__(loss=loss, seed=seed)

    def route(self, src):
        if src == self.target:
            return [self.client] if self.client is not None else []
        self.client = src
        return [self.target]


def retry_command(m, col, command, *params, tries=20):
    """COMMAND_LONG to the daemon, resent on a lost ACK as a GCS does (the confirmation
    field counting the resends); (ack, attempts)."""
    for n in range(1, tries + 1):
        try:
            return daemon_command(m, col, command, *params, timeout=1.0,
                                  confirmation=min(n - 1, 255)), n
        except AssertionError:
            continue
    raise AssertionError(f"no ACK for {command} in {tries} tries")


# At 50 % the ACK of the first start is often lost: the repeats must be ACCEPTED, not DENIED
# "already active" (docs/faults.md, findings), or the GCS never hears its start accepted.
@pytest.mark.parametrize("loss", [0.05, 0.20, 0.50])
def test_loss_on_the_gcs_link_only(patrol, loss):
    """The GCS link loses frames both ways; the vehicle link is clean. The GCS starts the
    patrol (resending on a lost ACK) and sees the vehicle; the patrol itself is unaffected."""
    p = start_row(patrol, exit_when_done=True, gcs=("udpin:127.0.0.1:0",))
    _, _, host, port = p.daemon.endpoints("gcs")[0]
    proxy = LossyUdpProxy((host, port), loss)
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{proxy.port}", source_system=255,
                                   source_component=0)
    col = Collector(m)
    try:
        # The GCS says hello once a second (the proxy and the daemon learn its address from
        # it, and it may be lost) until the vehicle's heartbeat comes through the daemon.
        def vehicle_heard():
            m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            try:
                return col.wait("HEARTBEAT", lambda h: h.get_srcSystem() == 1, timeout=1.0)
            except AssertionError:
                return None
        wait_for(vehicle_heard, "the vehicle's heartbeat through the lossy GCS link")
        deadline = time.monotonic() + FLIGHT_GUARD_S
        attempts = 0
        while True:
            ack, n = retry_command(m, col, M.MAV_CMD_MISSION_START, 0)
            attempts += n
            if ack.result == M.MAV_RESULT_ACCEPTED:
                break
            assert time.monotonic() < deadline, "start never accepted"
            time.sleep(0.5)
        p.daemon.wait_exit(timeout=FLIGHT_GUARD_S)
    finally:
        col.close()
        proxy.close()
    rows, sps = check_logs(p.log_dir)
    rep = summarize(f"loss {loss:.0%} GCS link only", p, rows, sps,
                    f"start_attempts={attempts} gcs_dropped={proxy.dropped}/"
                    f"{proxy.dropped + proxy.passed}")
    assert_completed(rows, rep)
    assert proxy.dropped > 0


@pytest.mark.parametrize("flavor", flavors())
def test_delay_200ms_with_jitter(patrol, flavor):
    """200 ms (vehicle time) each way plus up to 50 ms jitter: the patrol completes; the
    daemon flies on the vehicle's clock, so the setpoint period stays 50 ms."""
    p, rows, sps = fly(patrol, flavor=flavor,
                       sim_args=("--delay", wall_ms(200), "--jitter", wall_ms(50)))
    rep = summarize(f"delay 200+50 ms {flavor}", p, rows, sps)
    assert_completed(rows, rep)


@pytest.mark.parametrize("flavor", flavors())
def test_duplication_10_percent(patrol, flavor):
    p, rows, sps = fly(patrol, flavor=flavor, sim_args=("--dup", "0.1"))
    rep = summarize(f"dup 10% {flavor}", p, rows, sps)
    assert_completed(rows, rep)


@pytest.mark.parametrize("flavor", flavors())
def test_corruption_5_percent(patrol, flavor):
    """One flipped bit in 5 % of the frames the vehicle sends: the daemon's CRC drops them,
    nothing corrupt is acted on and the patrol completes."""
    p, rows, sps = fly(patrol, flavor=flavor, sim_args=("--corrupt", "0.05"))
    link = sim_link_counters(p.sim)
    rep = summarize(f"corrupt 5% {flavor}", p, rows, sps, f"sim_link={link}")
    assert_completed(rows, rep)


def sim_link_counters(sim):
    try:
        return " ".join(l.split(" ", 4)[-1].replace(" ", ",") for l in sim.control("status")
                        if l.startswith("link "))
    except OSError:
        return "-"


def cut_during(seconds, result):
    def during(p):
        t0 = sim_time_s(p.sim)
        wait_for(lambda: sim_time_s(p.sim) >= t0 + 2.0, "2 s of patrol", poll=0.05)
        assert p.sim.control("cut 0")[-1] == "ok"
        cut_at = sim_time_s(p.sim)
        result["cut_wall"] = time.time()
        wait_for(lambda: sim_time_s(p.sim) >= cut_at + seconds, f"a {seconds} s cut",
                 timeout=GUARD_S + seconds / SPEEDUP, poll=0.05)
        result["restore_wall"] = time.time()
        assert p.sim.control("restore 0")[-1] == "ok"
    return during


def rejoin_figures(rows):
    """(largest vehicle-time gap between setpoints ms, distance of the first setpoint after
    it from the vehicle m, fastest setpoint motion in the 3 s after it m/s)."""
    gaps = [(b["time_boot_ms"] - a["time_boot_ms"], k + 1)
            for k, (a, b) in enumerate(zip(rows, rows[1:]))]
    gap, k = max(gaps)
    first = rows[k]
    d0 = math.dist(sp(first), pos(first)) if not math.isnan(first["pos_x"]) else math.nan
    after = [r for r in rows[k:] if r["time_boot_ms"] <= first["time_boot_ms"] + 3000]
    speeds = [math.dist(sp(a), sp(b)) / max(1e-3, (b["time_boot_ms"] - a["time_boot_ms"]) / 1000)
              for a, b in zip(after, after[1:])]
    return gap, d0, max(speeds) if speeds else math.nan


@pytest.mark.parametrize("seconds", [0.5, 10, 60])
@pytest.mark.parametrize("flavor", flavors())
def test_link_cut_then_restore(patrol, flavor, seconds):
    """A cut whose heartbeat gap stays under `link_timeout` (3 s) is flown through; a longer
    one stops the setpoints (LinkLost) and the vehicle holds on its own; after the restore the
    patrol rejoins where the vehicle is (first setpoint within 1 m, no faster than max_speed).

    The daemon times the link by heartbeats, which come at 1 Hz: a cut of L s leaves a gap
    between heartbeats of up to ceil(L) + 1 s: 2 s for L <= 1, 4 s for L just over 2. A 2 s
    cut (as this test had; the poll ends it a little late) flew through or lost the link by
    where the cut fell between two heartbeats; 0.5 s leaves at most 2 s, a second of margin."""
    res = {}
    p, rows, sps = fly(patrol, flavor=flavor, during=cut_during(seconds, res))
    gap, d0, vmax = rejoin_figures(rows)
    end = last_state(p)
    rep = summarize(f"cut {seconds} s {flavor}", p, rows, sps,
                    f"daemon_end={end} setpoint_gap_ms={gap:.0f} rejoin_first_m={d0:.3f} "
                    f"rejoin_vmax={vmax:.2f}")
    if flavor == "px4":
        # PX4 leaves OFFBOARD after COM_OF_LOSS_T without setpoints and holds: the daemon
        # must not take it back (Interrupted: wait for a start) and sends nothing after.
        assert end in ("Interrupted", "PilotOverride"), end
        assert all(t <= res["restore_wall"] + 1.0 for t, _ in sps[-1:]), "streamed after"
        return
    assert_completed(rows, rep)
    states = {r["state"] for r in rows}
    if seconds < 1:
        # Flown through, and the rejoin after the gap starts from where the vehicle held.
        assert "LinkLost" not in states
        # At least four setpoints (20 Hz) lost: the cut happened (one run: 287 ms for 0.5 s).
        assert gap >= 200 and d0 < 1.0, (gap, d0)
    else:
        # No setpoints while the link was lost; the rejoin does not jump.
        assert gap >= (seconds - 3.5) * 1000, gap
        assert d0 < 1.0 and vmax < 8.0, (d0, vmax)


def reboot_mid_patrol(patrol, flavor):
    """Patrol, reboot the autopilot through the simulator's control port, fly 8 s more.
    Returns (p, rows, tlog setpoints, the simulator's vehicle status after, daemon texts,
    wall time of the reboot)."""
    p = start_row(patrol, flavor=flavor, autostart=True)
    m = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    try:
        wait_rows(p.log_dir / "vehicle-1.csv", lambda r: r["state"] == "Patrol", n=40,
                  what="patrolling", timeout=FLIGHT_GUARD_S)
        mark = col.mark()
        assert p.sim.control("reboot 1")[-1] == "ok"
        rebooted_wall = time.time()
        t0 = sim_time_s(p.sim)
        wait_for(lambda: sim_time_s(p.sim) >= t0 + 8.0, "8 s after the reboot", poll=0.05)
        after = sim_vehicles(p.sim)[1]
        texts = [statustext(x) for _, x in col.since(mark, "STATUSTEXT", DAEMON_SYSID)]
    finally:
        col.close()
    p.daemon.stop()
    rows, sps = check_logs(p.log_dir)
    late = [t for t, _ in sps if t > rebooted_wall + 2.0]
    summarize(f"reboot {flavor}", p, rows, sps,
              f"sp_received_after_reboot={after['setpoints']:.0f} sent_2s_after={len(late)} "
              f"texts={texts!r}")
    return p, rows, sps, after, texts, late


@pytest.mark.parametrize("flavor", flavors())
def test_autopilot_reboot_mid_patrol_stops_the_setpoints_and_is_reported(patrol, flavor):
    """The autopilot restarts mid-patrol (time_boot_ms back to 0, disarmed on the ground in
    its boot mode). The daemon stops streaming to it within 2 s, does not take the rebooted
    vehicle back by itself, and says it rebooted (from the clock going back)."""
    _, _, _, after, texts, late = reboot_mid_patrol(patrol, flavor)
    assert after["armed"] == 0 and after["landed"] == 1, after
    assert len(late) == 0, f"{len(late)} setpoints sent more than 2 s after the reboot"
    # The flavour's boot mode (the simulator's PX4 boots in AUTO.LOITER, ArduPilot STABILIZE).
    assert after["mode"] in ("STABILIZE", "AUTO.LOITER"), after
    assert any(re.search(r"rebooted", t) for t in texts), texts


class Flood:
    """Valid MAVLink at `rate` frames/s on a GCS TCP connection (HEARTBEATs of a GCS with
    ever-changing sequence numbers), sent in 10 ms bursts."""

    def __init__(self, url, rate, alive):
        host, port = url.split(":")[1:]
        self.sock = socket.create_connection((host, int(port)))
        mav = M.MAVLink(None, srcSystem=250, srcComponent=190)
        per = max(1, rate // 100)
        self.burst = b"".join(
            mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
            for _ in range(per))
        self.per = per
        self.rate = rate
        self.sent = 0
        self.alive = alive
        self.started = self.ended = time.monotonic()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        self.sock.setblocking(True)
        t0 = self.started
        while not self._stop.is_set() and self.alive():
            # Catch up after a late wake-up (a loaded host): send every burst now due.
            due = int(self.rate * (time.monotonic() - t0)) - self.sent
            n = min(max(due // self.per, 0), 20)
            if n:
                try:
                    self.sock.sendall(self.burst * n)
                except OSError:
                    return
                self.sent += self.per * n
            self.ended = time.monotonic()
            time.sleep(0.01)

    def close(self):
        """Stop; the rate reached while the daemon ran, frames/s."""
        self._stop.set()
        self._t.join(timeout=2)
        self.sock.close()
        return self.sent / max(1e-3, self.ended - self.started)


def test_gcs_flood_leaves_the_setpoint_stream_alone(patrol):
    """10,000 valid frames/s arrive on --gcs while the patrol flies: the setpoints keep
    their 50 ms (vehicle time) period; the wall-clock jitter is printed for the table."""
    holder = {}

    def during(p):
        holder["flood"] = Flood(p.daemon.gcs_url(), 10_000,
                                alive=lambda: p.daemon.proc.poll() is None)

    try:
        p, rows, sps = fly(patrol, during=during)
    finally:
        rate = holder["flood"].close() if "flood" in holder else 0
    med, _, _ = periods_ms(sps)
    rep = summarize("GCS flood 10k/s", p, rows, sps, f"flood_rate={rate:.0f}/s")
    assert_completed(rows, rep)
    assert rate > 9_000, f"the flood reached only {rate:.0f} frames/s"
    assert 45 <= med <= 55, f"median setpoint period {med} ms"


def test_a_second_gcs_with_conflicting_commands(patrol):
    """Two GCSs: A pauses, B continues, A pauses, B continues, each acknowledged to its
    sender; the daemon acts on the latest and the patrol completes."""
    p = start_row(patrol, autostart=True, exit_when_done=True)
    a = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=255, source_component=0)
    b = mavutil.mavlink_connection(p.daemon.gcs_url(), source_system=254, source_component=0)
    ca, cb = Collector(a), Collector(b)
    acks = []
    try:
        wait_rows(p.log_dir / "vehicle-1.csv", lambda r: r["state"] == "Patrol", n=20,
                  what="patrolling", timeout=FLIGHT_GUARD_S)
        log = p.log_dir / "vehicle-1.csv"
        for who, m, col, cont in [("A", a, ca, 0), ("B", b, cb, 1), ("A", a, ca, 0),
                                  ("B", b, cb, 1)]:
            held = len([r for r in read_flight_log(log) if r["state"] == "Paused"])
            ack = daemon_command(m, col, M.MAV_CMD_DO_PAUSE_CONTINUE, cont, 0)
            acks.append((who, cont, ack.result))
            if cont == 0:
                # The other GCS answers only once the pause shows (a pause shorter than one
                # setpoint period, the scripts' round trip, leaves no row to see it by).
                wait_rows(log, lambda r: r["state"] == "Paused", n=held + 1,
                          what="the pause", timeout=FLIGHT_GUARD_S)
        p.daemon.wait_exit(timeout=FLIGHT_GUARD_S)
    finally:
        ca.close()
        cb.close()
    rows, sps = check_logs(p.log_dir)
    rep = summarize("second GCS conflicting", p, rows, sps, f"acks={acks}")
    assert all(r == M.MAV_RESULT_ACCEPTED for _, _, r in acks), acks
    assert any(r["state"].startswith("Paused") for r in rows)
    assert_completed(rows, rep)


def test_one_vehicle_on_two_links(patrol):
    """The vehicle is reachable on two links (a redundant radio): the daemon flies it as one
    vehicle, one setpoint stream, one flight log, and the patrol completes."""
    p, rows, sps = fly(patrol, sim_args=("--link", "tcpin:127.0.0.1:0"))
    assert len(p.daemon.endpoints("link")) == 2
    received = sim_vehicles(p.sim)[1]["setpoints"] if p.sim.proc.poll() is None else math.nan
    rep = summarize("one vehicle on two links", p, rows, sps,
                    f"sim_received={received:.0f}")
    assert_completed(rows, rep)


def test_two_vehicles_with_one_system_id_on_two_links(sim_factory, daemon_factory):
    """Two simulators, each with a vehicle of system id 1 (a configuration error), one link
    each. Every command to system 1 reaches both, so the daemon must never start it: their
    boot clocks interleave (the second booted seconds later), the vehicle is Failed ("two
    autopilots answer as system 1"), a GCS start is DENIED, and neither autopilot is armed
    or sent a setpoint."""
    def sim():
        return sim_factory("--flavor", "ardupilot", "--vehicles", 1, "--no-default-links",
                           "--link", "tcpin:127.0.0.1:0", "--control", "tcpin:127.0.0.1:0",
                           "--speedup", SPEEDUP, *FAST_BOOT, realistic_boot=True)
    a = sim()
    wait_for(lambda: sim_time_s(a) >= 10.0, "10 s of the first simulator", poll=0.05)
    b = sim()
    links = [f"tcpout:{h}:{port}" for s in (a, b) for h, port, _ in s.endpoints("listening tcp")]
    d = daemon_factory(MISSION, links=links, gcs=["tcpin:127.0.0.1:0"], autostart=True)
    m = mavutil.mavlink_connection(d.gcs_url(), source_system=255, source_component=0)
    col = Collector(m)
    try:
        _, _, said = col.wait("STATUSTEXT",
                              lambda t: "two autopilots answer as system 1" in statustext(t),
                              what="the daemon telling two autopilots apart")
        ack = daemon_command(m, col, M.MAV_CMD_MISSION_START, 0)
        # Long enough for an autostart or a start to have armed them (arming takes < 1 s).
        wait_for(lambda: sim_time_s(b) >= 30.0, "30 s of the second simulator", poll=0.1)
    finally:
        col.close()
    vs = [sim_vehicles(s)[1] for s in (a, b)]
    end = last_state(SimpleNamespace(daemon=d))
    d.stop()
    print(f"\nROW two vehicles one sysid: said {statustext(said)!r} start_ack={ack.result} "
          f"armed={[v['armed'] for v in vs]} setpoints={[v['setpoints'] for v in vs]} "
          f"daemon_end={end}")
    assert ack.result == M.MAV_RESULT_DENIED
    assert end == "Failed"
    for v in vs:
        assert v["armed"] == 0 and v["landed"] == 1 and v["setpoints"] == 0, v
