"""The simulator link over a serial line: a pty pair at 921600 baud, unplugged and plugged in mid-flight.

``mavpilot sitl --sim-pty`` makes the plant create a pseudo-terminal and
link its board end; the autopilot opens it as ``serial:LINK:921600``, the
path a flight board's HIL link takes. SIGUSR1 to the plant closes its side
(and removes the device link, as a USB unplug does); SIGUSR2 makes a new
pty at the same path. The autopilot must reopen it by itself and the
flight must go on: checked against the plant's truth (SIM_STATE).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex  # noqa: E402
from mavpilot.sitl_harness import sim_state_ned  # noqa: E402

pytestmark = pytest.mark.integration


def _truth(m, home):
    s = ex.recv(m, ("SIM_STATE",), 10)
    north, east, down = sim_state_ned(s, home)
    return north, east, -down, s


def connect_tcp(s, timeout_s: float = 30.0):
    """The vehicle's own MAVLink TCP server: no cross-talk with other runs' UDP ports."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            m = mavutil.mavlink_connection(s.tcp_url(), source_system=245, source_component=190,
                                           retries=0)
            break
        except OSError:
            if time.monotonic() > deadline or s.proc.poll() is not None:
                raise
            time.sleep(0.2)
    m.wait_heartbeat(timeout=30)
    return m


def _pid_of(s, needle: str) -> int:
    return next(pid for pid, cmd in s.child_commands().items() if needle in cmd)


def test_flight_over_a_pty_survives_an_unplug(sitl_factory):
    s = sitl_factory("heli", "--sim-pty", speedup=4)
    m = connect_tcp(s)
    h = ex.recv(m, ("HOME_POSITION",), 20)
    home = (h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3)
    ex.takeoff(m, 10.0)
    n, e, alt, _ = _truth(m, home)
    assert abs(alt - 10.0) < 1.0 and math.hypot(n, e) < 1.5, (n, e, alt)
    assert "serial:" in s.log() and "pty" in s.log()

    plant = _pid_of(s, "-m sitl")
    os.kill(plant, signal.SIGUSR1)  # unplug
    deadline = time.monotonic() + 10
    while "hung up" not in s.log():
        assert time.monotonic() < deadline, s.log()[-2000:]
        time.sleep(0.05)
    time.sleep(0.5)  # unplugged for a while: the autopilot keeps trying the missing device
    os.kill(plant, signal.SIGUSR2)  # plug in again
    deadline = time.monotonic() + 10
    while "back" not in s.log().split("hung up", 1)[-1]:
        assert time.monotonic() < deadline, s.log()[-2000:]
        time.sleep(0.05)

    # Sim time goes on (lockstep resumed) and the hover holds for 20 s more, in truth.
    t0_ms = ex.recv(m, ("ATTITUDE",), 10).time_boot_ms
    errs, t_ms = [], t0_ms
    while t_ms < t0_ms + 20_000:
        msg = ex.recv(m, ("ATTITUDE", "SIM_STATE"), 10)
        if msg.get_type() == "ATTITUDE":
            t_ms = msg.time_boot_ms
            continue
        north, east, down = sim_state_ned(msg, home)
        errs.append(math.dist((north, east, -down), (n, e, 10.0)))
    hb = ex.recv(m, ("HEARTBEAT",), 10)
    assert len(errs) > 20
    print("max hold error after replug (m):", round(max(errs), 3), "samples", len(errs))
    assert max(errs) < 1.5, max(errs)
    assert hb is not None and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert s.proc.poll() is None, "neither process may exit over an unplug"
    log = s.log()
    assert log.count("unplugged") == 1 and "plugged in again" in log
