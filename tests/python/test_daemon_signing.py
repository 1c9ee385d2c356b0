"""MAVLink 2 signing end to end: the daemon and the simulator both started with
`--signing-key FILE` (a passphrase, key = SHA-256 of it as MAVProxy's `signing setup`), a
pymavlink ground station with `setup_signing(key)`. Unsigned, forged and replayed frames on the
GCS port get no effect and no answer; signed ones work; a mission flies signed."""

import hashlib
import os
import re
import time

import pytest

# Signing needs MAVLink 2 from the first frame (pymavlink otherwise starts in MAVLink 1).
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from conftest import GUARD_S, mav_connect, wait_for  # noqa: E402
from daemon_fixtures import (  # noqa: E402
    DAEMON_COMPID,
    DAEMON_SYSID,
    MISSIONS,
    Collector,
    daemon_command,
    read_flight_log,
    sim_vehicles,
    statustext,
    tlog_messages,
)

mavutil.set_dialect("ardupilotmega")
M = mavutil.mavlink
MISSION = MISSIONS / "ring1.toml"
PASSPHRASE = "hyperpatrol-test-passphrase"
KEY = hashlib.sha256(PASSPHRASE.encode("ascii")).digest()
REPORT = re.compile(r"^link(\d+) refused (\d+) unsigned (\d+) badsig (\d+) replay")


@pytest.fixture
def key_file(tmp_path):
    p = tmp_path / "signing.key"
    p.write_text(PASSPHRASE + "\n")
    p.chmod(0o600)
    return p


def connect(url, key=None, sysid=255):
    """A pymavlink GCS on `url`, signing with `key` (None: unsigned), with a Collector."""
    m = mavutil.mavlink_connection(url, source_system=sysid, source_component=0)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    return m, Collector(m)


def daemon_heartbeat(col, since=0):
    return col.wait(
        "HEARTBEAT", lambda h: h.get_srcSystem() == DAEMON_SYSID, since=since,
        what="daemon heartbeat",
    )


def param_set(m, name, value):
    m.mav.param_set_send(DAEMON_SYSID, DAEMON_COMPID, name.encode(), value,
                         M.MAV_PARAM_TYPE_REAL32)


def read_param(m, col, name):
    mark = col.mark()
    m.mav.param_request_read_send(DAEMON_SYSID, DAEMON_COMPID, name.encode(), -1)
    _, _, v = col.wait(
        "PARAM_VALUE", lambda v: v.get_srcSystem() == DAEMON_SYSID and v.param_id == name,
        since=mark, what=f"{name} value",
    )
    return v.param_value


def reports(col, link):
    """Summed (unsigned, badsig, replay) of the daemon's signing reports about `link`."""
    total = [0, 0, 0]
    for _, s in col.since(0, "STATUSTEXT", src=DAEMON_SYSID):
        r = REPORT.match(statustext(s))
        if r and int(r.group(1)) == link:
            for i in range(3):
                total[i] += int(r.group(i + 2))
    return tuple(total)


def quiet_period(seconds=1.5):
    """Let in-flight frames arrive (wall clock; the checks after it are on absence)."""
    time.sleep(seconds)


def test_unsigned_frames_get_no_effect_and_no_answer(patrol, key_file):
    p = patrol(MISSION, signing_key=key_file,
               gcs=("tcpin:127.0.0.1:0", "tcpin:127.0.0.1:0"))
    gcs_link = p.daemon.endpoints("gcs")[1][0]
    a, acol = connect(p.daemon.gcs_url(0), KEY)
    u, ucol = connect(p.daemon.gcs_url(1), None, sysid=254)
    s2, s2col = connect(p.daemon.gcs_url(1), KEY, sysid=253)
    try:
        # The daemon's heartbeat verifies with the MAVProxy-convention key, and so does the
        # vehicle's (the simulator signs too), forwarded by the daemon.
        _, _, hb = daemon_heartbeat(acol)
        assert hb._header.incompat_flags & 0x01
        acol.wait("HEARTBEAT", lambda h: h.get_srcSystem() == 1, what="vehicle heartbeat")
        speed = read_param(a, acol, "HP_SPEED")
        # Replies go out on every link: let the answer to that read reach the unsigned peer
        # too before marking, or it would count as an answer to the unsigned requests below.
        quiet_period()

        mark = acol.mark()
        umark = ucol.mark()
        for _ in range(5):
            u.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            param_set(u, "HP_SPEED", speed + 1.0)
            u.mav.param_request_read_send(DAEMON_SYSID, DAEMON_COMPID, b"HP_SPEED", -1)
            u.mav.command_long_send(DAEMON_SYSID, DAEMON_COMPID, M.MAV_CMD_MISSION_START,
                                    0, 0, 0, 0, 0, 0, 0, 0)
            # A signed peer on the same port: its heartbeat is routed (the positive control).
            s2.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            time.sleep(0.2)
        # The refusals are reported once, on STATUSTEXT, to every link.
        wait_for(lambda: reports(acol, gcs_link)[0] >= 5, "signing report on STATUSTEXT")
        quiet_period()

        # No answer: no COMMAND_ACK or PARAM_VALUE anywhere, no unsigned heartbeat routed on.
        for col, m0 in ((acol, mark), (ucol, umark)):
            assert not col.since(m0, "COMMAND_ACK", src=DAEMON_SYSID)
            assert not col.since(m0, "PARAM_VALUE", src=DAEMON_SYSID)
        assert not acol.since(mark, "HEARTBEAT", src=254)
        assert acol.since(mark, "HEARTBEAT", src=253), "signed heartbeat not routed"
        # No effect: the parameter is unchanged and nothing started.
        assert read_param(a, acol, "HP_SPEED") == speed
        rows = read_flight_log(p.log_dir / "vehicle-1.csv")
        assert not [r for r in rows if r["state"] == "Patrol"]
        assert all(v["armed"] == 0 for v in sim_vehicles(p.sim).values())
        assert "frames refused by signing" in p.daemon.stderr()
        # Exactly one report for this burst (rate-limited), however many frames it had.
        texts = [statustext(s) for _, s in acol.since(0, "STATUSTEXT", src=DAEMON_SYSID)]
        assert len([t for t in texts if t.startswith(f"link{gcs_link} refused")]) == 1, texts

        # Signed, the same requests work.
        mark = acol.mark()
        param_set(a, "HP_SPEED", speed + 1.0)
        acol.wait("PARAM_VALUE", lambda v: v.get_srcSystem() == DAEMON_SYSID
                  and v.param_id == "HP_SPEED" and v.param_value == speed + 1.0, since=mark)
        wait_ready(acol)
        ack = daemon_command(a, acol, M.MAV_CMD_MISSION_START)
        assert ack.result == M.MAV_RESULT_ACCEPTED
    finally:
        for c in (acol, ucol, s2col):
            c.close()


def wait_ready(col):
    """The daemon announced vehicle 1 Ready (discovered: a start is taken from now on)."""
    col.wait("STATUSTEXT", lambda m: m.get_srcSystem() == DAEMON_SYSID
             and statustext(m).startswith("V1 Ready:"), what="V1 Ready")


def test_replayed_and_wrong_key_frames_are_dropped(patrol, key_file):
    p = patrol(MISSION, signing_key=key_file)
    gcs_link = p.daemon.endpoints("gcs")[0][0]
    a, acol = connect(p.daemon.gcs_url(), KEY)
    w, wcol = connect(p.daemon.gcs_url(), hashlib.sha256(b"not-the-passphrase").digest(), 252)
    try:
        daemon_heartbeat(acol)
        # A signed PARAM_SET, captured as the exact bytes sent.
        msg = a.mav.param_set_encode(DAEMON_SYSID, DAEMON_COMPID, b"HP_SPEED", 3.0,
                                     M.MAV_PARAM_TYPE_REAL32)
        frame = msg.pack(a.mav)
        assert frame[2] & 0x01, "pymavlink did not sign"
        mark = acol.mark()
        a.write(frame)
        acol.wait("PARAM_VALUE", lambda v: v.param_id == "HP_SPEED" and v.param_value == 3.0,
                  since=mark, what="HP_SPEED = 3")
        param_set(a, "HP_SPEED", 4.0)
        assert wait_for(lambda: read_param(a, acol, "HP_SPEED") == 4.0, "HP_SPEED = 4")
        # The captured frame again: a replay, dropped (the value stays 4).
        a.write(frame)
        # Another key: dropped.
        param_set(w, "HP_SPEED", 6.0)
        wait_for(lambda: all(n >= 1 for n in reports(acol, gcs_link)[1:]),
                 "badsig and replay reported", timeout=GUARD_S)
        assert read_param(a, acol, "HP_SPEED") == 4.0
        assert not wcol.since(0, "PARAM_VALUE", src=DAEMON_SYSID) or all(
            v.param_value != 6.0 for _, v in wcol.since(0, "PARAM_VALUE", src=DAEMON_SYSID))
    finally:
        acol.close()
        wcol.close()


def test_a_mission_flies_signed_end_to_end(patrol, key_file):
    p = patrol(MISSION, signing_key=key_file, exit_when_done=True)
    a, acol = connect(p.daemon.gcs_url(), KEY)
    try:
        daemon_heartbeat(acol)
        acol.wait("HEARTBEAT", lambda h: h.get_srcSystem() == 1, what="vehicle heartbeat")
        # Discovered over signed links both ways, and not armed before the start.
        wait_ready(acol)
        assert sim_vehicles(p.sim)[1]["armed"] == 0
        ack = daemon_command(a, acol, M.MAV_CMD_MISSION_START)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert p.daemon.wait_exit(timeout=3 * GUARD_S) == 0, p.daemon.stderr()
    finally:
        acol.close()
    rows = read_flight_log(p.log_dir / "vehicle-1.csv")
    assert [r for r in rows if r["state"] == "Patrol"], "never patrolled"
    # Exit 0 with --exit-when-done: the vehicle confirmed its end action (hold).
    assert rows[-1]["state"].startswith("Ending"), rows[-1]["state"]
    # Everything the vehicle sent, as recorded, was signed; so was everything the ground
    # station sent (both verified on the way in: nothing unsigned was let through).
    msgs = [m for _, m in tlog_messages(p.log_dir / "traffic.tlog")]
    vehicle = [m for m in msgs if m.get_srcSystem() == 1]
    gcs = [m for m in msgs if m.get_srcSystem() == 255]
    assert len(vehicle) > 100 and gcs
    assert all(m._header.incompat_flags & 0x01 for m in vehicle + gcs)
    # The simulator refused nothing the daemon sent: its links counted no signature rejects.
    for line in p.sim.control("status"):
        if "signature_rejects=" in line:
            assert "signature_rejects=0" in line, line


def test_simulator_signs_and_handles_setup_signing_like_ardupilot(sim_factory, tmp_path):
    sim = sim_factory("--vehicles", "1", "--no-default-links", "--link", "tcpin:127.0.0.1:0",
                      "--control", "tcpin:127.0.0.1:0", "--speedup", "5")
    host, port, _ = sim.endpoints("listening tcp")[0]
    url = f"tcp:{host}:{port}"
    m = mav_connect(url)
    col = Collector(m)
    try:
        def ack_of(cmd, mark):
            return [a for _, a in col.since(mark, "COMMAND_ACK") if a.command == cmd]

        def request_version():
            mark = col.mark()
            m.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0,
                                    1, 0, 0, 0, 0, 0, 0)
            return mark

        # No key yet: unsigned works, and SETUP_SIGNING is accepted unsigned.
        mark = request_version()
        col.wait("COMMAND_ACK", lambda a: a.command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                 since=mark)
        ts = int((time.time() - 1420070400) * 1e5)
        m.mav.setup_signing_send(1, 1, list(KEY), ts)
        # From now on the simulator signs everything it sends...
        mark = col.mark()
        col.wait("HEARTBEAT", lambda h: h._header.incompat_flags & 0x01, since=mark,
                 what="a signed heartbeat")
        # ...and ignores unsigned commands.
        mark = request_version()
        quiet_period()
        assert not ack_of(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mark)
        rejects = [l for l in sim.control("status") if "signature_rejects=" in l]
        assert rejects and "signature_rejects=0" not in rejects[0], rejects
        # Signed with the key: answered. (Unsigned frames let in here only so that the end of
        # this test can see the simulator stop signing.)
        m.setup_signing(KEY, sign_outgoing=True, allow_unsigned_callback=lambda *_: True)
        mark = request_version()
        col.wait("COMMAND_ACK", lambda a: a.command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                 since=mark, what="ACK of a signed command")
        # An all-zero key with timestamp 0 turns signing off again (sent signed, as it must).
        m.mav.setup_signing_send(1, 1, [0] * 32, 0)
        mark = col.mark()
        col.wait("HEARTBEAT", lambda h: not h._header.incompat_flags & 0x01, since=mark,
                 what="an unsigned heartbeat")
    finally:
        col.close()
