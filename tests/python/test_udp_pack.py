"""`,pack` on a UDP link (issue 24): the frames queued together go out several to a datagram,
and the peers that read them, pymavlink's own UDP reader and the bundled simulator, take every
frame of such a datagram."""

import socket

from pymavlink import mavutil

from conftest import GUARD_S, wait_for
from daemon_fixtures import (
    DAEMON_COMPID,
    DAEMON_SYSID,
    MISSIONS,
    read_flight_log,
    sim_vehicles,
    wait_sim_seconds,
)

M = mavutil.mavlink
MISSION = MISSIONS / "ring3.toml"


def free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def request_params(send):
    """Asks the daemon for its parameters through `send(bytes)` (as a ground station would)."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    send(M.MAVLink_param_request_list_message(DAEMON_SYSID, DAEMON_COMPID).pack(mav))


def test_pymavlink_reads_every_frame_of_a_packed_link_and_the_simulator_flies_through_one(
        sim_factory, daemon_factory):
    # Three vehicles on one UDP link of the simulator, the daemon's side of it packed.
    sim = sim_factory("--flavor", "ardupilot", "--vehicles", 3, "--no-default-links",
                      "--link", "udpin:127.0.0.1:0", "--control", "tcpin:127.0.0.1:0",
                      "--speedup", 5, realistic_boot=True)
    (host, port, _), = sim.endpoints("listening udp")
    raw_port, py_port = free_udp_port(), free_udp_port()
    d = daemon_factory(MISSION, links=[f"udpout:{host}:{port},pack=600"],
                       gcs=[f"udpout:127.0.0.1:{raw_port},pack",
                            f"udpout:127.0.0.1:{py_port},pack"],
                       autostart=True)

    # A plain socket sees the daemon's answer to PARAM_REQUEST_LIST (every parameter, sent
    # at once) several frames to a datagram, none over the size asked for.
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind(("127.0.0.1", raw_port))
    raw.settimeout(GUARD_S)
    _, daemon_addr = raw.recvfrom(65536)
    request_params(lambda b: raw.sendto(b, daemon_addr))
    parser = M.MAVLink(None)
    per_datagram, raw_params = [], {}
    while not raw_params or len(raw_params) < next(iter(raw_params.values())).param_count:
        data, _ = raw.recvfrom(65536)
        assert len(data) <= 1400, len(data)
        msgs = parser.parse_buffer(data) or []
        per_datagram.append(len(msgs))
        raw_params.update({m.param_index: m for m in msgs if m.get_type() == "PARAM_VALUE"})
    raw.close()
    assert max(per_datagram) > 1, per_datagram
    count = next(iter(raw_params.values())).param_count
    assert sorted(raw_params) == list(range(count))

    # pymavlink's own UDP reader (mavutil) gets every one of them too.
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{py_port}", source_system=255,
                                   source_component=190)
    try:
        assert m.wait_heartbeat(timeout=GUARD_S) is not None
        m.mav.param_request_list_send(DAEMON_SYSID, DAEMON_COMPID)
        got = {}
        wait_for(lambda: _collect_params(m, got) and len(got) == count,
                 f"all {count} PARAM_VALUEs through mavutil")
        assert sorted(got) == list(range(count))
        assert {k: v.param_id for k, v in got.items()} == \
            {k: v.param_id for k, v in raw_params.items()}
    finally:
        m.close()

    # The simulator takes the packed setpoints: every vehicle patrols, as on any link.
    wait_for(lambda: all(v["mode"] == "GUIDED" and v["armed"] == 1
                         for v in sim_vehicles(sim).values()) and len(sim_vehicles(sim)) == 3,
             "three vehicles armed in GUIDED")
    wait_sim_seconds(sim, 40.0)
    for i in (1, 2, 3):
        rows = [r for r in read_flight_log(d.log_dir / f"vehicle-{i}.csv") if r["state"] == "Patrol"]
        assert len(rows) > 500, (i, len(rows))


def _collect_params(m, got):
    """Takes what mavutil has; True (for `wait_for` to go on checking)."""
    while True:
        msg = m.recv_match(type="PARAM_VALUE", blocking=False)
        if msg is None:
            return True
        if msg.get_srcSystem() == DAEMON_SYSID:
            got[msg.param_index] = msg
