"""Geographic origin: the same patrol flown from a global-origin mission (whose axis sits where
the local mission puts it) matches the local flight, judged by the simulator's ground truth
(which shares no conversion with the daemon). On ArduPilot the global mission streams
LOCAL_NED relative to the EKF origin (GPS_GLOBAL_ORIGIN): ArduCopter, and the simulator with
it, drops the acceleration of SET_POSITION_TARGET_GLOBAL_INT."""

import csv
import io
import math

import pytest
from daemon_fixtures import MISSIONS, Polyline, home_enu, read_flight_log, sp, tlog_messages

LOCAL = MISSIONS / "ring1.toml"
GLOBAL = MISSIONS / "ring1_global.toml"


def interp(rows, key, t, max_gap=0.1):
    """Linear interpolation of rows (sorted by `t`) at trajectory time t; None outside, or
    across a gap of more than `max_gap` s (a host stall skipped setpoints there)."""
    lo, hi = 0, len(rows) - 1
    if not rows or t < rows[0]["t"] or t > rows[-1]["t"]:
        return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if rows[mid]["t"] <= t:
            lo = mid
        else:
            hi = mid
    a, b = rows[lo], rows[hi]
    if b["t"] - a["t"] > max_gap:
        return None
    u = 0.0 if b["t"] == a["t"] else (t - a["t"]) / (b["t"] - a["t"])
    return tuple(a[k] + u * (b[k] - a[k]) for k in key)


def read_truth(path, sysid=1):
    """[(sim s, mission-ENU position)] of one vehicle from the simulator's truth CSV (NED
    metres from the vehicle's home)."""
    h = home_enu(sysid)
    with open(path, newline="") as f:
        text = f.read()
    # The simulator may still be appending: leave out a last line without its newline.
    text = text[: text.rfind("\n") + 1]
    return [
        (float(r["t"]), (h[0] + float(r["e"]), h[1] + float(r["n"]), h[2] - float(r["d"])))
        for r in csv.DictReader(io.StringIO(text, newline=""))
        if int(r["sysid"]) == sysid
    ]


def truth_at(truth, t):
    """Truth position at sim time t (linear between the 50 Hz samples); None outside."""
    lo, hi = 0, len(truth) - 1
    if not truth or t < truth[0][0] or t > truth[-1][0]:
        return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if truth[mid][0] <= t:
            lo = mid
        else:
            hi = mid
    (ta, a), (tb, b) = truth[lo], truth[hi]
    u = 0.0 if tb == ta else (t - ta) / (tb - ta)
    return tuple(a[k] + u * (b[k] - a[k]) for k in range(3))


def test_global_origin_flight_matches_the_local_one(patrol, tmp_path):
    # Both flights at once, each ending by itself: side by side, a stall of the (loaded,
    # 2-core) host falls on both at the same plan time.
    runs = {}
    for name, mission in (("local", LOCAL), ("global", GLOBAL)):
        truth = tmp_path / f"truth-{name}.csv"
        runs[name] = patrol(mission, vehicles=1, autostart=True, exit_when_done=True,
                            sim_args=("--record", truth, "--record-rate", 50))
        runs[name].truth = truth
    for name, p in runs.items():
        assert p.daemon.wait_exit() == 0, (name, p.daemon.stderr()[-2000:])
        p.sim.stop()  # flushes the truth file

    kinds = {}
    for name, p in runs.items():
        msgs = [m for _, m in tlog_messages(p.log_dir / "traffic.tlog")]
        kinds[name] = {
            k: sum(1 for m in msgs if m.get_type() == k)
            for k in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")
        }
        frames = {m.coordinate_frame for m in msgs if m.get_type().startswith("SET_POSITION")}
        assert frames == {1}, (name, frames)
        # With the acceleration feed-forward ArduCopter honours only in LOCAL_NED.
        assert any(abs(m.afx) + abs(m.afy) > 0.1 for m in msgs
                   if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"), name
    for name in ("local", "global"):
        assert kinds[name]["SET_POSITION_TARGET_GLOBAL_INT"] == 0 and kinds[name][
            "SET_POSITION_TARGET_LOCAL_NED"] > 200, kinds

    logs = {
        name: [r for r in read_flight_log(p.log_dir / "vehicle-1.csv") if r["state"] == "Patrol"]
        for name, p in runs.items()
    }
    a, b = logs["local"], logs["global"]
    assert len(a) > 300 and len(b) > 300, (len(a), len(b))
    # Same plan, same trajectory time: the commanded points (mission ENU) coincide.
    d_sp = [math.dist(sp(r), q) for r in b
            if (q := interp(a, ("sp_x", "sp_y", "sp_z"), r["t"])) is not None]
    assert len(d_sp) > 300, len(d_sp)
    assert max(d_sp) < 0.05, f"setpoints differ by {max(d_sp):.3f} m"

    # Where each vehicle really was (simulator truth, mission ENU) at each Patrol setpoint.
    flown = {}
    for name, p in runs.items():
        truth = read_truth(p.truth)
        flown[name] = [(r, q) for r in logs[name]
                       if (q := truth_at(truth, r["time_boot_ms"] / 1000.0)) is not None]
        assert len(flown[name]) > 300, (name, len(flown[name]))
        # Each flight goes where its daemon commanded, in the true world frame: the origin
        # (global) or the home (local) put the mission where the simulator flies it.
        lag = sorted(math.dist(sp(r), q) for r, q in flown[name])
        assert lag[len(lag) // 2] < 0.3, f"{name}: median {lag[len(lag) // 2]:.2f} m from its setpoints"
    # The two true flown paths, as curves, within 0.5 m of each other, away from a stall of
    # the shared host: where either daemon's setpoints stopped for a while (a gap in vehicle
    # time between its logged setpoints), its vehicle flew on towards the last one, which
    # says nothing about frames. A frame error offsets the whole path, stalls or not.
    stalls = [w for name in runs for w in stall_windows(logs[name])]
    offs = []
    for x, y in (("local", "global"), ("global", "local")):
        line = Polyline([q for _, q in flown[x]])
        calm = [q for r, q in flown[y] if not any(t0 <= r["t"] <= t1 for t0, t1 in stalls)]
        assert len(calm) > 0.5 * len(flown[y]), (y, len(calm), len(flown[y]), stalls)
        offs.append(max(line.distance(q) for q in calm))
        assert offs[-1] < 0.5, f"{y} flight {offs[-1]:.3f} m from the {x} one (stalls {stalls})"
    print(f"geo: setpoints at equal plan time differ by <= {max(d_sp) * 1000:.1f} mm; true "
          f"flown paths <= {max(offs):.3f} m apart; {len(stalls)} host stalls left out")


def stall_windows(rows, after_s=3.0):
    """Plan-time windows from before to `after_s` after each gap in a flight log's setpoints of
    more than five times their usual spacing (vehicle time): a host stall, and the time the
    vehicle needs to settle on its plan again after it."""
    ts = [r["time_boot_ms"] / 1000.0 for r in rows]
    gaps = sorted(b - a for a, b in zip(ts, ts[1:]))
    if not gaps:
        return []
    usual = gaps[len(gaps) // 2]
    return [(rows[i]["t"], rows[i + 1]["t"] + after_s)
            for i in range(len(ts) - 1) if ts[i + 1] - ts[i] > 5 * usual]


TOWER_LOCAL = MISSIONS / "tower1.toml"
TOWER_GLOBAL = MISSIONS / "tower1_global.toml"
# Truth RMS bound of issue 9 for both frames (real ArduCopter: 0.26-0.29 m local, 1.9-2.0 m
# global while it was sent GLOBAL_INT).
TOWER_RMS_M = 0.5


@pytest.mark.long(30)
def test_tower_global_mission_tracks_as_well_as_the_local_one(patrol, tmp_path):
    """The climb of the tower helix (3 turns, r = 15 m, 25 m up) from a local and from a
    global origin against the ArduPilot flavour, which drops the acceleration of
    SET_POSITION_TARGET_GLOBAL_INT as ArduCopter does: both track within 0.5 m RMS of truth.

    It fails if the daemon sends GLOBAL_INT to ArduPilot: the tlog must hold LOCAL_NED in
    frame 1 and nothing else (the simulator would fly GLOBAL_INT without the acceleration
    feed-forward, as ArduCopter does). Only the truth RMS, not the tlog, says the flight was
    good."""
    runs = {}
    for name, mission in (("local", TOWER_LOCAL), ("global", TOWER_GLOBAL)):
        truth = tmp_path / f"truth-{name}.csv"
        runs[name] = patrol(mission, vehicles=1, autostart=True, exit_when_done=True,
                            sim_args=("--record", truth, "--record-rate", 50))
        runs[name].truth = truth
    for name, p in runs.items():
        assert p.daemon.wait_exit() == 0, (name, p.daemon.stderr()[-2000:])
        p.sim.stop()  # flushes the truth file

    rms = {}
    for name, p in runs.items():
        msgs = [m for _, m in tlog_messages(p.log_dir / "traffic.tlog")
                if m.get_type().startswith("SET_POSITION_TARGET")]
        assert {m.get_type() for m in msgs} == {"SET_POSITION_TARGET_LOCAL_NED"}, name
        assert {m.coordinate_frame for m in msgs} == {1}, name
        rows = [r for r in read_flight_log(p.log_dir / "vehicle-1.csv") if r["state"] == "Patrol"]
        truth = read_truth(p.truth)
        errs = [math.dist(sp(r), q) for r in rows
                if (q := truth_at(truth, r["time_boot_ms"] / 1000.0)) is not None]
        # ~100 simulated s of patrol at 20 Hz.
        assert len(errs) > 1500, (name, len(errs))
        rms[name] = math.sqrt(sum(e * e for e in errs) / len(errs))
        print(f"tower {name}: truth RMS {rms[name]:.3f} m, max {max(errs):.3f} m "
              f"over {len(errs)} setpoints")
    for name, v in rms.items():
        assert v < TOWER_RMS_M, f"{name} frame tracks at {v:.2f} m RMS: {rms}"
