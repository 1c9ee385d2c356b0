"""Wall time of a standard pymavlink flight against `hyperpatrol-sim` at several speedups, and
the simulator's CPU time per simulated second. Run through bench/sim_speedup.sh.

Wall s, simulated s (control port) and CPU cover connect -> landed; achieved x is the flight's
own, simulated time from the vehicle's time_boot_ms (first position report -> landed) over
wall time: at --speedup 0 the simulator runs unpaced until the client connects, which the
control-port figure includes."""

import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))

from conftest import Sim, mav_connect, sim_time_s  # noqa: E402
from test_sim_boot import standard_pymavlink_flight  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid):
    """utime + stime of a process, seconds (/proc/PID/stat fields 14 and 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def one(speedup, log_dir):
    sim = Sim(
        ["--no-default-links", "--link", "tcpin:127.0.0.1:0", "--control", "tcpin:127.0.0.1:0",
         "--speedup", speedup],
        log_dir / f"sim-{speedup}.log",
    )
    try:
        (host, port, _), = sim.endpoints("listening tcp")
        cpu0 = cpu_s(sim.proc.pid)
        sim0 = sim_time_s(sim)
        wall0 = time.monotonic()
        m = mav_connect(f"tcp:{host}:{port}")
        flight_sim, flight_wall = standard_pymavlink_flight(m)
        wall = time.monotonic() - wall0
        flown = sim_time_s(sim) - sim0
        cpu = cpu_s(sim.proc.pid) - cpu0
        m.close()
        return wall, flown, cpu, flight_sim / flight_wall
    finally:
        sim.stop()


def main():
    speedups = sys.argv[1:] or ["1", "10", "50", "100", "200", "0"]
    log_dir = REPO / "target" / "sim-speedup-bench"
    log_dir.mkdir(parents=True, exist_ok=True)
    print("| --speedup | wall s | simulated s | achieved x (flight) | sim CPU s | CPU ms per simulated s |")
    print("|---|---|---|---|---|---|")
    for s in speedups:
        wall, flown, cpu, achieved = one(s, log_dir)
        print(f"| {s} | {wall:.2f} | {flown:.1f} | {achieved:.0f} | {cpu:.2f} | "
              f"{1000 * cpu / flown:.1f} |", flush=True)


if __name__ == "__main__":
    main()
