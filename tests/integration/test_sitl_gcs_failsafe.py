"""Ground-station link-loss failsafe through real processes, at 1x and sped up.

A ground station sends HEARTBEAT (type GCS) at 1 Hz of *wall-clock* time.
The rule (mavpilot.commander.failsafe): lost after
max(FS_GCS_TIMEOUT_S = 5, FS_GCS_MISSED = 5 x measured heartbeat period)
of simulation time with nothing heard; armed only after GCS heartbeats
were seen. At 1x that is 5 s; sped up 20x the period is ~20 s of sim time,
so the failsafe must stay quiet for 200 s of sim time and still fire once
the heartbeats stop. (20x, not flat out: every machine keeps that pace, so
the window always holds ten heartbeats; flat out, a fast machine passes
200 s of sim time between two of them.)
"""

from __future__ import annotations

import socket
import statistics
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex  # noqa: E402

pytestmark = pytest.mark.integration
MAV = mavutil.mavlink
RTL, GUIDED = 6, 4  # ArduCopter mode numbers
FS_GCS_TIMEOUT_S = 5.0
SPED_UP = 20.0  # times real time: a 1 Hz wall-clock heartbeat every ~20 s of sim time


wait_prearm = ex.wait_prearm


class GcsHeartbeat:
    """Sends a MAV_TYPE_GCS HEARTBEAT to the vehicle at 1 Hz of wall time, from its own socket.

    ``sim_ms`` is read at each send (the vehicle time last seen by the test
    client) so the sim-time spacing of the heartbeats can be checked.
    """

    def __init__(self, vehicle_addr, sim_ms) -> None:
        self._addr, self._sim_ms = vehicle_addr, sim_ms
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self._stop = threading.Event()
        self.sent_sim_ms: list[int] = []
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = mavlink2.MAVLink_heartbeat_message(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
            self._sock.sendto(msg.pack(self._mav), self._addr)
            self.sent_sim_ms.append(self._sim_ms())
            self._stop.wait(1.0)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self._sock.close()


class Watch:
    """Reads the vehicle's stream; remembers its latest vehicle time (ms)."""

    def __init__(self, m) -> None:
        self.m, self.t_ms = m, 0

    def now_ms(self) -> int:
        return self.t_ms

    def sync(self) -> int:
        """Read what is already queued; return the latest vehicle time (ms)."""
        got, end = False, time.monotonic() + 30
        while time.monotonic() < end:
            msg = self.m.recv_match(blocking=not got, timeout=0.5)
            if msg is None:
                if got:
                    break
                continue
            if getattr(msg, "time_boot_ms", None) is not None:
                self.t_ms, got = max(self.t_ms, msg.time_boot_ms), True
        assert got, "no timed message from the vehicle"
        return self.t_ms

    def run(self, seconds: float, stop=lambda msg: False) -> list:
        """Collect HEARTBEAT/STATUSTEXT for ``seconds`` of vehicle time, or until ``stop(msg)``."""
        out, start = [], None
        wall_end = time.monotonic() + seconds + 120
        while time.monotonic() < wall_end:
            msg = self.m.recv_match(blocking=True, timeout=0.5)
            if msg is None:
                continue
            t = getattr(msg, "time_boot_ms", None)
            if t is not None:
                self.t_ms = max(self.t_ms, t)
                start = self.t_ms if start is None else start
                if self.t_ms - start > seconds * 1e3:
                    return out
            if msg.get_type() in ("HEARTBEAT", "STATUSTEXT"):
                out.append((self.t_ms, msg))
                if stop(msg):
                    return out
        raise TimeoutError(f"{seconds} s of vehicle time did not pass")


def _gcs_failsafe_texts(events) -> list[str]:
    return [m.text for _, m in events if m.get_type() == "STATUSTEXT" and "GCS failsafe" in m.text]


def _is_rtl(msg) -> bool:
    return msg.get_type() == "HEARTBEAT" and msg.custom_mode == RTL


def _vehicle_addr(m):
    return next(iter(m.clients))  # the vehicle's end of this UDP link


def test_gcs_loss_at_1x_triggers_rtl_within_the_timeout(sitl_factory):
    s = sitl_factory("heli", speedup=1)
    m = ex.connect(s.url())
    w = Watch(m)
    hb = GcsHeartbeat(_vehicle_addr(m), w.now_ms)
    wait_prearm(m)
    ex.takeoff(m, 4.0)  # low: at 1x every metre of climb is wall time
    hb.stop()
    t_stop_ms = w.sync()  # vehicle time when the heartbeats stopped
    events = w.run(15.0, stop=_is_rtl)
    rtl = [(t, msg) for t, msg in events if _is_rtl(msg)]
    assert rtl, "no RTL after the ground station went silent"
    t_act_s = (rtl[0][0] - t_stop_ms) * 1e-3
    # Lost after 5 s of silence; the last heartbeat left up to 1 s before t_stop.
    print(f"GCS loss at 1x: RTL {t_act_s:.2f} s of sim time after the heartbeats stopped")
    assert FS_GCS_TIMEOUT_S - 1.2 <= t_act_s <= FS_GCS_TIMEOUT_S + 1.0, t_act_s
    assert rtl[0][1].system_status == MAV.MAV_STATE_CRITICAL
    texts = _gcs_failsafe_texts(events) + _gcs_failsafe_texts(w.run(1.0))
    assert texts and "RTL" in texts[0], texts


def test_sped_up_gcs_at_1hz_wall_never_trips_and_a_silent_script_never_arms_it(sitl_factory):
    s = sitl_factory("heli", speedup=SPED_UP)
    m = ex.connect(s.url())
    w = Watch(m)

    # A plain pymavlink script (no heartbeats, and silent after take-off): never a GCS failsafe.
    wait_prearm(m)
    ex.takeoff(m, 10.0)
    events = w.run(60.0, stop=lambda msg: msg.get_type() == "HEARTBEAT" and msg.custom_mode != GUIDED)
    assert all(msg.custom_mode == GUIDED for _, msg in events if msg.get_type() == "HEARTBEAT")
    assert not _gcs_failsafe_texts(events)

    # A ground station at 1 Hz wall clock: ~20 s of sim time between heartbeats, no failsafe in 200 s.
    hb = GcsHeartbeat(_vehicle_addr(m), w.now_ms)
    try:
        events = w.run(200.0, stop=lambda msg: msg.get_type() == "HEARTBEAT" and msg.custom_mode != GUIDED)
    finally:
        hb.stop()
    gaps_s = [(b - a) * 1e-3 for a, b in zip(hb.sent_sim_ms[1:], hb.sent_sim_ms[2:])]
    assert statistics.median(gaps_s) > 2 * FS_GCS_TIMEOUT_S, \
        f"the SITL ran too slowly for this test to mean anything: heartbeat gaps {gaps_s} s"
    print(f"sped up: heartbeat gaps {[round(g, 1) for g in gaps_s]} s of sim time")
    modes = {msg.custom_mode for _, msg in events if msg.get_type() == "HEARTBEAT"}
    assert modes == {GUIDED}, f"mode changed with a live ground station: {modes}"
    assert not _gcs_failsafe_texts(events)
    assert all(msg.system_status != MAV.MAV_STATE_CRITICAL for _, msg in events if msg.get_type() == "HEARTBEAT")

    # The rule stretches the timeout; it does not switch the failsafe off.
    t_stop_ms = w.sync()
    events = w.run(12 * statistics.median(gaps_s), stop=_is_rtl)
    rtl = [t for t, msg in events if _is_rtl(msg)]
    assert rtl, "the sped-up failsafe never fired after the heartbeats stopped"
    assert (rtl[0] - t_stop_ms) * 1e-3 > 2 * FS_GCS_TIMEOUT_S
