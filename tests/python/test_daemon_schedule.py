"""A chaotic schedule (issue 19 §3): the tower patrol, three vehicles, read at a chaotic pace
(`timing.schedule = "chaotic"`), flown through the daemon against the simulator's ArduPilot
and PX4 flavours: every vehicle visits every station, tracks as it does on the bounce
schedule, keeps the separation, and its plan clock runs at the schedule's pace: slower than
real time overall, not steadily, and for a while back along the plan (the pace below 0)."""

import json
import math
import re

import pytest

from daemon_fixtures import MISSIONS, read_flight_log, run_hyperpatrol

TOWER = MISSIONS / "tower3.toml"
IDS = (1, 2, 3)
STATIONS = 40
MIN_SEPARATION = 2.0
# Tracking on the flight log (`err`): ArduPilot flies the tower at 0.24-0.28 m on the bounce
# schedule (docs/autopilots.md), the PX4 flavour with the feed-forward within 0.5 m
# (test_daemon_feedforward.py): the same bounds here.
RMS_BOUND = {"ardupilot": 0.3, "px4": 0.5}


def chaotic_tower(tmp_path):
    text = TOWER.read_text().replace("[timing]", '[timing]\nschedule = "chaotic"', 1)
    path = tmp_path / "tower3-chaotic.toml"
    path.write_text(text)
    return path


@pytest.mark.long(100)
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
def test_a_chaotic_schedule_flies_the_tower(patrol, tmp_path, flavor):
    mission = chaotic_tower(tmp_path)
    check = run_hyperpatrol("check", mission)
    assert check.returncode == 0, check.stdout + check.stderr
    sim_args = ("--model", "sih") if flavor == "px4" else ()
    p = patrol(mission, vehicles=3, flavor=flavor, autostart=True, exit_when_done=True,
               sim_args=sim_args)
    assert p.daemon.wait_exit(timeout=300) == 0, p.daemon.stderr()[-2000:]
    every = []
    for i in IDS:
        rows = [r for r in read_flight_log(p.log_dir / f"vehicle-{i}.csv") if r["state"] == "Patrol"]
        errs = [r["err"] for r in rows if math.isfinite(r["err"])]
        every += errs
        stations = {int(r["station"]) for r in rows if not math.isnan(r["station"])}
        assert stations == set(range(STATIONS)), (i, sorted(set(range(STATIONS)) - stations))
        # The plan clock against the vehicle's: slower overall, and at a changing pace.
        t = [(r["time_boot_ms"] / 1000, r["t"]) for r in rows]
        span_v, span_p = t[-1][0] - t[0][0], t[-1][1] - t[0][1]
        paces = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(t[::100], t[100::100])
                 if b[0] > a[0]]
        print(f"{flavor} vehicle {i}: {span_p:.0f} plan s in {span_v:.0f} s, pace "
              f"{min(paces):.2f}..{max(paces):.2f}, RMS "
              f"{math.sqrt(sum(e * e for e in errs) / len(errs)):.3f} m")
        back = sum(1 for a, b in zip(t, t[1:]) if b[1] < a[1] - 1e-6)
        print(f"{flavor} vehicle {i}: {back} of {len(t)} rows with the plan clock going back")
        assert span_p < 0.9 * span_v, (span_p, span_v)
        assert max(paces) - min(paces) > 0.2, paces
        assert back > 40, back
    rms = math.sqrt(sum(e * e for e in every) / len(every))
    print(f"{flavor} tower, chaotic schedule: fleet RMS {rms:.3f} m")
    assert rms <= RMS_BOUND[flavor], rms
    report = run_hyperpatrol("report", p.log_dir, timeout=120)
    assert report.returncode == 0, report.stderr
    sep = re.search(r"fleet min separation: ([\d.]+) m", report.stdout)
    assert sep, report.stdout
    print(f"{flavor}: fleet min separation {sep.group(1)} m")
    assert float(sep.group(1)) >= MIN_SEPARATION
    # The flight scores like the plans it flew at the schedule (`analyze adversary --flight`,
    # sampled on the vehicle clock, where the plan clock runs back and forth).
    r = run_hyperpatrol("analyze", "adversary", mission, "--flight", p.log_dir, "--json",
                        "--points", 100, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = {row["variant"]: row for row in json.loads(r.stdout)}
    flown, planned = rows[f"flown ({p.log_dir.name})"], rows["mission"]
    print(f"{flavor}: oblivious flown {flown['analogue']['oblivious']:.3f} against planned "
          f"{planned['analogue']['oblivious']:.3f}")
    assert abs(flown["analogue"]["oblivious"] - planned["analogue"]["oblivious"]) < 0.05
