"""`hyperpatrol analyze adversary MISSION --flight DIR`, as a user runs it after a flight: the
demo flies the tower, and the flown positions are scored beside the plans. The flight follows
its plans to its tracking error (decimetres, against a 10 m sensor), so the flown row must
score like the mission's, and the mission file must still be the best predictor of it."""

import json
from pathlib import Path

import pytest

from daemon_fixtures import run_hyperpatrol

TOWER = Path(__file__).resolve().parents[2] / "config" / "tower.toml"


@pytest.mark.long(30)
def test_a_flown_patrol_scores_like_its_plans(tmp_path):
    out = tmp_path / "flight"
    r = run_hyperpatrol("demo", "--out", out, "--speedup", 10, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    r = run_hyperpatrol("analyze", "adversary", TOWER, "--flight", out, "--json", "--points", 100)
    assert r.returncode == 0, r.stderr
    rows = {row["variant"]: row for row in json.loads(r.stdout)}
    flown, planned = rows["flown (flight)"], rows["mission"]
    print(json.dumps({k: (flown[k], planned[k]) for k in ("analogue", "mission_file")}))
    # The intruder's chances at random are a property of where the vehicles were.
    assert abs(flown["analogue"]["oblivious"] - planned["analogue"]["oblivious"]) < 0.02
    # Watching the flight is worth what watching the plans is.
    assert abs(flown["analogue"]["informed"] - planned["analogue"]["informed"]) < 0.05
    # The plans foretell the flight: the file observer beats the watcher of the flight.
    assert flown["mission_file"]["informed"] > flown["analogue"]["informed"]
    # Where the vehicles will be 1 s on: the flown track as smooth as the plan's.
    assert flown["predictability"][0]["velocity_m"] < 2.0, flown["predictability"]

    # A directory that holds no flight: a clear error, exit 2 or 1, no traceback of a panic.
    empty = tmp_path / "empty"
    empty.mkdir()
    r = run_hyperpatrol("analyze", "adversary", TOWER, "--flight", empty)
    assert r.returncode != 0 and "vehicle 1's flight log" in r.stderr, r.stderr
    assert "panicked" not in r.stderr
