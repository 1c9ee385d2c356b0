"""Logs that survive: after hostile input the daemon's traffic.tlog still reads record by record
with pymavlink (no BAD_DATA, every timestamp within the run)."""

import random
import socket
import struct
import time
from pathlib import Path

from daemon_fixtures import MISSIONS, read_flight_log, tlog_messages, wait_rows

MISSION = MISSIONS / "ring1.toml"


def _x25(data, extra):
    crc = 0xFFFF
    for b in bytes(data) + bytes([extra]):
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _v1(msgid, payload, seq=0, sys=255, comp=190, extra=0):
    body = bytes([len(payload), seq, sys, comp, msgid]) + payload
    return b"\xfe" + body + struct.pack("<H", _x25(body, extra))


def _v2(msgid, payload, flags=0, seq=0, sys=255, comp=190, extra=0):
    body = bytes([len(payload), flags, 0, seq, sys, comp]) + struct.pack("<I", msgid)[:3] + payload
    return b"\xfd" + body + struct.pack("<H", _x25(body, extra))


def hostile_datagrams(seed=10, n=3000):
    """What the robustness probe of issue 10 sends: random bytes, cut and corrupted frames,
    unknown ids (whole datagrams, so the router forwards them), bad incompat flags, valid
    short MAVLink 1 frames (PARAM_REQUEST_LIST, 10 bytes) between MAVLink 2 traffic."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    rng = random.Random(seed)
    crc_extra = {mid: cls.crc_extra for mid, cls in mav.mavlink_map.items()}
    unknown_v1 = [i for i in range(256) if i not in crc_extra]
    prl = _v1(21, bytes([1, 1]), extra=crc_extra[21])  # PARAM_REQUEST_LIST to sys 1
    hb = _v2(0, bytes(9), extra=crc_extra[0])
    out = []
    for i in range(n):
        k = i % 8
        if k == 0:
            out.append(rng.randbytes(rng.randint(1, 300)))
        elif k == 1:
            out.append(_v1(rng.choice(unknown_v1), rng.randbytes(rng.randint(0, 5))))
        elif k == 2:
            out.append(_v2(0x2710 + rng.randint(0, 1000), rng.randbytes(rng.randint(0, 255))))
        elif k == 3:
            out.append(hb[: rng.randint(1, len(hb) - 1)])  # cut
        elif k == 4:
            b = bytearray(hb)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)  # bit flip
            out.append(bytes(b))
        elif k == 5:
            out.append(_v2(0, bytes(9), flags=rng.choice([2, 4, 0x80]), extra=crc_extra[0]))
        elif k == 6:
            out.append(prl)
        else:
            out.append(b"\xfd" + rng.randbytes(rng.randint(0, 20)) + b"\xfe" + rng.randbytes(3))
    return out


def test_tlog_reads_in_step_after_hostile_gcs_input(patrol):
    p = patrol(MISSION, vehicles=1, autostart=True, gcs=("udpin:127.0.0.1:0",))
    log = p.log_dir / "vehicle-1.csv"
    wait_rows(log, lambda r: r["state"] == "Patrol", n=20)
    _, _, host, port = p.daemon.endpoints("gcs")[0]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for i, d in enumerate(hostile_datagrams()):
            s.sendto(d, (host, port))
            if i % 200 == 199:
                time.sleep(0.01)  # let the daemon read: this probes the logs, not the socket
    rows_before_stop = len(read_flight_log(log))
    wait_rows(log, lambda r: True, n=rows_before_stop + 20)
    p.daemon.stop()
    stopped = time.time()

    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(p.log_dir / "traffic.tlog"))
    kinds, stamps = {}, []
    while True:
        msg = m.recv_match(blocking=False)
        if msg is None:
            break
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        stamps.append(msg._timestamp)
    m.close()
    assert "BAD_DATA" not in kinds, kinds
    assert stamps, "empty tlog"
    assert all(p.daemon.started_unix - 1.0 <= t <= stopped + 1.0 for t in stamps), (
        min(stamps), max(stamps), p.daemon.started_unix, stopped)
    # The valid short MAVLink 1 requests were recorded (as MAVLink 2), not lost.
    assert kinds.get("PARAM_REQUEST_LIST", 0) >= 300, kinds
    # Nothing of the flight is lost either: one tlog setpoint per flight-log row.
    sps = [t for t, msg in tlog_messages(p.log_dir / "traffic.tlog", "SET_POSITION_TARGET_LOCAL_NED")]
    assert len(sps) == len(read_flight_log(log))


def _tlog_read_to_end(path):
    """[(timestamp, msg)] of every record pymavlink reads from `path`, BAD_DATA included."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    out = []
    while True:
        msg = m.recv_match(blocking=False)
        if msg is None:
            break
        out.append((msg._timestamp, msg))
    m.close()
    return out


def test_kill_9_mid_flight_leaves_readable_complete_logs(patrol):
    from daemon_fixtures import run_hyperpatrol

    p = patrol(MISSION, vehicles=1, autostart=True)
    log = p.log_dir / "vehicle-1.csv"
    wait_rows(log, lambda r: r["state"] == "Patrol", n=60)
    p.daemon.proc.kill()  # SIGKILL: nothing is flushed on the way out
    killed = time.time()
    p.daemon.proc.wait()

    recs = _tlog_read_to_end(p.log_dir / "traffic.tlog")
    assert [m.get_type() for _, m in recs if m.get_type() == "BAD_DATA"] == []
    assert all(p.daemon.started_unix - 1.0 <= t <= killed + 0.1 for t, _ in recs)
    # The tlog holds traffic up to within 0.5 s of the kill.
    assert recs[-1][0] >= killed - 0.5, killed - recs[-1][0]
    # The flight log parses and has a row for every setpoint sent until 0.5 s before the kill
    # (each setpoint is in the tlog with its time_boot_ms, each row carries it too).
    rows = read_flight_log(log)
    sps = [(t, m) for t, m in recs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    due = [m.time_boot_ms for t, m in sps if t <= killed - 0.5]
    assert due and rows[-1]["time_boot_ms"] >= max(due) - 1, (rows[-1]["time_boot_ms"], max(due))

    r = run_hyperpatrol("report", p.log_dir)
    assert r.returncode == 0, r.stderr
    assert "cut short" in r.stdout, r.stdout


def test_clean_stop_is_not_reported_as_cut_short(patrol):
    from daemon_fixtures import run_hyperpatrol

    p = patrol(MISSION, vehicles=1, autostart=True)
    wait_rows(p.log_dir / "vehicle-1.csv", lambda r: r["state"] == "Patrol", n=60)
    assert p.daemon.stop() == 0
    r = run_hyperpatrol("report", p.log_dir)
    assert r.returncode == 0, r.stderr
    assert "cut short" not in r.stdout, r.stdout


def test_full_disk_mid_flight_is_reported_once_and_the_flight_goes_on(patrol, tmp_path):
    """The log directory on a tiny tmpfs fills up during the patrol (CI runs as root; skipped
    where mounting is not allowed)."""
    import os
    import subprocess

    import pytest
    from daemon_fixtures import Collector, sim_vehicles, statustext, wait_sim_seconds

    from conftest import mav_connect

    if os.geteuid() != 0:
        pytest.skip("needs root to mount a small tmpfs")
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        p = patrol(MISSION, vehicles=1, autostart=True, log_dir=mnt / "logs")
        col = Collector(mav_connect(p.daemon.gcs_url()))
        try:
            _, _, st = col.wait(
                "STATUSTEXT", lambda m: "logging failed" in statustext(m), timeout=60,
                what="the disk-full STATUSTEXT")
            assert st.get_srcSystem() == 199
            # The flight goes on: the vehicle keeps receiving setpoints for 10 simulated s.
            before = sim_vehicles(p.sim)[1]["setpoints"]
            wait_sim_seconds(p.sim, 10)
            after = sim_vehicles(p.sim)[1]
            assert after["setpoints"] > before + 100, (before, after)
            assert after["mode"] == "GUIDED", after
            texts = [statustext(m) for _, m in col.since(0, "STATUSTEXT")]
            assert sum("logging failed" in t for t in texts) == 1, texts
        finally:
            col.close()
        rc = p.daemon.stop()
        err = Path(p.daemon.log_path).read_text()
        assert "panicked" not in err, err
        # The run ends with the logging error as its result (the logs are incomplete).
        assert rc == 1 and "No space left on device" in err, (rc, err[-2000:])
        assert err.count("logging failed") == 1, err
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)
