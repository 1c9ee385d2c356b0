"""MAVLink FTP addressed to the daemon gets a NAK at once (it has no FTP server), so that
MAVProxy's parameter download over FTP fails fast and falls back to PARAM_REQUEST_LIST."""

import struct
import time

from pymavlink import mavutil

from daemon_fixtures import DAEMON_COMPID, DAEMON_SYSID, MISSIONS

M = mavutil.mavlink
OPEN_FILE_RO, NAK, ERR_UNKNOWN_COMMAND = 4, 129, 7
GUARD_S = 10.0  # a guard against a hang, far below a GCS's FTP timeout chain


def ftp_payload(seq, session, opcode, data=b""):
    """The 251-byte FTP payload: seq, session, opcode, size, req_opcode, burst, pad, offset."""
    head = struct.pack("<HBBBBBBI", seq, session, opcode, len(data), 0, 0, 0, 0)
    return list((head + data).ljust(251, b"\0"))


def test_ftp_open_file_ro_gets_a_nak(daemon_factory):
    d = daemon_factory(MISSIONS / "ring3.toml", links=["udpin:127.0.0.1:0"],
                       gcs=["udpin:127.0.0.1:0"])
    gcs = mavutil.mavlink_connection(d.gcs_url(), source_system=255, source_component=190)
    try:
        deadline = time.monotonic() + GUARD_S
        while time.monotonic() < deadline:
            # Heartbeats make the daemon's udpin learn our address; resend the request until
            # the first reply (a udpin endpoint drops what it cannot yet route back).
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            gcs.mav.file_transfer_protocol_send(
                0, DAEMON_SYSID, DAEMON_COMPID,
                ftp_payload(7, 0, OPEN_FILE_RO, b"@PARAM/param.pck\0"))
            m = gcs.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=0.5)
            if m is not None:
                break
        assert m is not None, "no FTP reply from the daemon"
        assert (m.get_srcSystem(), m.get_srcComponent()) == (DAEMON_SYSID, DAEMON_COMPID)
        assert (m.target_system, m.target_component) == (255, 190)
        seq, session, opcode, size, req_opcode = struct.unpack("<HBBBB", bytes(m.payload[:6]))
        assert (seq, session, opcode, size, req_opcode) == (8, 0, NAK, 1, OPEN_FILE_RO)
        assert m.payload[12] == ERR_UNKNOWN_COMMAND
    finally:
        gcs.close()
