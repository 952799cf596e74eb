"""Nothing lost: SIGKILL the autopilot mid-flight and read its flight log and .tlog back.

Both logs flush every second of simulation time, so the last record must
be within about a second of simulation time of the kill. Read with
pymavlink's mavutil, as mavlogdump reads them.
"""

from __future__ import annotations

import os
import re
import signal
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex  # noqa: E402
from test_sitl_serial import connect_tcp  # noqa: E402

from mavpilot.mavlink.tlog import TLOG_EPOCH_US

pytestmark = pytest.mark.integration


def _last_record(path: Path):
    """(number of messages, last message time in sim s from its record stamp, types seen)."""
    r = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    n, last, types = 0, None, set()
    while True:
        msg = r.recv_match()
        if msg is None:
            break
        if msg.get_type() == "BAD_DATA":
            continue
        n, last = n + 1, msg
        types.add(msg.get_type())
    return n, (last._timestamp * 1e6 - TLOG_EPOCH_US) * 1e-6, types


def test_sigkill_loses_at_most_the_last_second_of_both_logs(sitl_factory, tmp_path):
    flog, tlogs = tmp_path / "flight", tmp_path / "tlogs"
    s = sitl_factory("heli", "--flight-log", str(flog), "--tlog-dir", str(tlogs), speedup=5)
    m = connect_tcp(s)
    ex.takeoff(m, 10.0)
    pid = next(p for p, c in s.child_commands().items() if " autopilot " in c)
    ex.recv(m, ("ATTITUDE",), 10)
    os.kill(pid, signal.SIGKILL)
    assert s.proc.wait(30) != 0
    log = s.log()
    assert f"autopilot (pid {pid}) was killed by SIGKILL" in log
    # The kill time in simulation time: the plant's report of the closed link (lockstep, so
    # the autopilot's last tick was the plant's last step).
    found = re.search(r"closed the simulator connection at t = ([0-9.]+) s", log)
    assert found, log[-2000:]
    t_kill_s = float(found.group(1))
    assert t_kill_s > 10.0

    (fl,) = flog.glob("*.tlog")
    n, t_last, types = _last_record(fl)
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS"} <= types
    assert n > 3 * 50 * 10  # every 50 Hz tick of the flight, three messages each
    assert t_kill_s - 1.1 < t_last <= t_kill_s + 0.05, (t_kill_s, t_last)
    gap_flight_s = t_kill_s - t_last

    tl = sorted(tlogs.glob("*.tlog"))
    assert tl, "one .tlog per ground-station link"
    n, t_last, types = _last_record(tl[0])
    assert "HEARTBEAT" in types and "ATTITUDE" in types
    assert t_kill_s - 1.1 < t_last <= t_kill_s + 0.05, (t_kill_s, t_last)
    print(f"kill at t = {t_kill_s:.2f} s; flight log ends {gap_flight_s:.2f} s, tlog {t_kill_s - t_last:.2f} s before")
