"""A pymavlink script on the simulator's pseudo-terminal, as on a telemetry radio."""

from pymavlink import mavutil

from conftest import command, mav_connect


def test_pymavlink_on_the_pty_at_921600_sees_heartbeats_and_is_answered(sim_factory, tmp_path):
    link = tmp_path / "ttySIM"
    sim = sim_factory("--no-default-links", "--link", f"serial-pty:{link}", "--speedup", 5)
    assert link.resolve() == __import__("pathlib").Path(sim.pty()).resolve()
    m = mav_connect(str(link), baud=921600)
    assert m.target_system == 1
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    assert hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    r = command(m, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 148)
    assert r == mavutil.mavlink.MAV_RESULT_ACCEPTED
    m.close()
