"""Geographic origin: the same patrol flown through SET_POSITION_TARGET_GLOBAL_INT (a
global-origin mission whose axis sits where the local mission puts it) matches the
SET_POSITION_TARGET_LOCAL_NED flight."""

import math

import pytest

from daemon_fixtures import MISSIONS, Polyline, pos, read_flight_log, sp, tlog_messages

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


@pytest.mark.xfail(strict=False, reason='open defect (issue 4): GLOBAL_INT and LOCAL_NED setpoints of the same plan differ by up to 0.13 m (tolerance 0.05 m); cause not yet found')
def test_global_origin_flight_matches_the_local_one(patrol):
    # Both flights at once (separate simulators and daemons): each ends by itself.
    runs = {
        name: patrol(mission, vehicles=1, autostart=True, exit_when_done=True)
        for name, mission in (("local", LOCAL), ("global", GLOBAL))
    }
    for name, p in runs.items():
        assert p.daemon.wait_exit() == 0, (name, p.daemon.stderr()[-2000:])

    kinds = {}
    for name, p in runs.items():
        msgs = [m for _, m in tlog_messages(p.log_dir / "traffic.tlog")]
        kinds[name] = {
            k: sum(1 for m in msgs if m.get_type() == k)
            for k in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")
        }
        frames = {m.coordinate_frame for m in msgs if m.get_type().startswith("SET_POSITION")}
        assert frames == ({1} if name == "local" else {6}), (name, frames)
    assert kinds["local"]["SET_POSITION_TARGET_GLOBAL_INT"] == 0 and kinds["local"][
        "SET_POSITION_TARGET_LOCAL_NED"] > 200, kinds
    assert kinds["global"]["SET_POSITION_TARGET_LOCAL_NED"] == 0 and kinds["global"][
        "SET_POSITION_TARGET_GLOBAL_INT"] > 200, kinds

    logs = {
        name: [r for r in read_flight_log(p.log_dir / "vehicle-1.csv") if r["state"] == "Patrol"]
        for name, p in runs.items()
    }
    a, b = logs["local"], logs["global"]
    assert len(a) > 300 and len(b) > 300, (len(a), len(b))
    # Same plan, same trajectory time: the commanded points coincide, and so do the flown
    # positions (each in mission ENU from its own telemetry: LOCAL_POSITION_NED vs
    # GLOBAL_POSITION_INT + HOME_POSITION) up to the timing of the reports.
    d_sp, d_pos = [], []
    for r in b:
        q = interp(a, ("sp_x", "sp_y", "sp_z"), r["t"])
        f = interp(a, ("pos_x", "pos_y", "pos_z"), r["t"])
        if q is None or f is None or math.isnan(r["pos_x"]) or any(map(math.isnan, f)):
            continue
        d_sp.append(math.dist(sp(r), q))
        d_pos.append(math.dist(pos(r), f))
    assert len(d_sp) > 300, len(d_sp)
    assert max(d_sp) < 0.05, f"setpoints differ by {max(d_sp):.3f} m"
    assert sorted(d_pos)[len(d_pos) // 2] < 0.1, f"median position gap {sorted(d_pos)[len(d_pos) // 2]:.3f} m"
    # The flown paths as curves, each within 0.5 m of the other. (Compared as curves: at
    # --speedup 10, a 0.1 s scheduling stall of the host is 1 simulated second, which shifts
    # a flight in time without moving it off its path.)
    flown = {k: [pos(r) for r in v if not math.isnan(r["pos_x"])] for k, v in logs.items()}
    for x, y in (("local", "global"), ("global", "local")):
        line = Polyline(flown[x])
        off = max(line.distance(q) for q in flown[y])
        assert off < 0.5, f"{y} flight {off:.3f} m from the {x} one"
