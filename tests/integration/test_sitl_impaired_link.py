"""A mission uploaded and flown over an impaired ground-station link.

:class:`mavpilot.netem.UdpImpairment` sits between the vehicle's UDP out
port and the client: 30 % loss and 200 ms latency each way (wall time).
SITL runs at 2x, so 200 ms of wall time is 400 ms of sim time each way.
pymavlink's own upload helper never retries; the client here does what
MAVProxy and QGroundControl do: re-send on a (wall-clock) timeout, answer
whatever item the vehicle asks for, and accept a repeated ACK. Truth comes
from a second, clean out port.
"""

from __future__ import annotations

import math
import threading
import time

import pytest
from pymavlink import mavutil

from mavpilot.netem import TO_CLIENT, TO_SENDER, UdpImpairment
from mavpilot.navigation.geodesy import GeoOrigin, ned_to_lla
from mavpilot.sitl_harness import free_udp_port, sim_state_ned


pytestmark = pytest.mark.integration
MAV = mavutil.mavlink
SPEEDUP = 2
RETRY_S = 1.0  # wall: > the 0.4 s round trip
LEGS = [(20.0, 0.0), (20.0, 20.0), (0.0, 20.0)]  # north, east (m) from home
ALT_M = 10.0


class Truth(threading.Thread):
    """Latest SIM_STATE position (north, east, alt above home) from a clean link."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.m = mavutil.mavlink_connection(url, source_system=250, source_component=190)
        self.m.wait_heartbeat(timeout=30)
        self.home = None
        self.pos = None
        self.stop_ev = threading.Event()

    def run(self) -> None:
        while not self.stop_ev.is_set():
            msg = self.m.recv_match(type=["HOME_POSITION", "SIM_STATE"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "HOME_POSITION":
                self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
            elif self.home is not None:
                n, e, d = sim_state_ned(msg, self.home)
                self.pos = (n, e, -d)

    def wait(self, pred, what: str, wall_s: float):
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            if self.pos is not None and pred(self.pos):
                return self.pos
            time.sleep(0.05)
        raise TimeoutError(f"{what}: truth {self.pos}")


def _recv(m, types, timeout_s: float):
    end = time.monotonic() + timeout_s
    while (left := end - time.monotonic()) > 0:
        msg = m.recv_match(type=list(types), blocking=True, timeout=left)
        if msg is not None:
            return msg
    return None


def command(m, cmd: int, *params: float, tries: int = 15) -> int:
    """COMMAND_LONG re-sent until its COMMAND_ACK gets through; returns the result."""
    p = list(params) + [0.0] * (7 - len(params))
    for confirmation in range(tries):
        m.mav.command_long_send(m.target_system, 1, cmd, confirmation, *p)
        ack = _recv(m, ("COMMAND_ACK",), RETRY_S)
        if ack is not None and ack.command == cmd:
            return ack.result
    raise TimeoutError(f"no COMMAND_ACK for {cmd} in {tries} tries")


def set_mode(m, name: str, tries: int = 40) -> None:
    number = m.mode_mapping()[name]
    for _ in range(tries):
        m.mav.set_mode_send(m.target_system, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        hb = _recv(m, ("HEARTBEAT",), RETRY_S)
        if hb is not None and hb.get_srcComponent() == 1 and hb.custom_mode == number:
            return
    raise TimeoutError(f"mode {name} not confirmed")


def upload_with_retries(m, items, max_timeouts: int = 30) -> dict:
    """Mission upload as MAVProxy/QGC do it over a lossy link; returns counts of what happened."""
    count = len(items)
    stats = {"requests": 0, "timeouts": 0, "resent": 0}
    m.mav.mission_count_send(m.target_system, 1, count, MAV.MAV_MISSION_TYPE_MISSION)
    last = None  # the last item we sent (None: the count)
    while True:
        msg = _recv(m, ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), RETRY_S)
        if msg is None:
            stats["timeouts"] += 1
            if stats["timeouts"] > max_timeouts:
                raise TimeoutError(f"mission upload stalled: {stats}")
            stats["resent"] += 1
            if last is None:
                m.mav.mission_count_send(m.target_system, 1, count, MAV.MAV_MISSION_TYPE_MISSION)
            else:
                m.mav.send(items[last])
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == MAV.MAV_MISSION_ACCEPTED and last == count - 1:
                return stats
            if msg.type != MAV.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"mission refused: {msg.type}")
            continue  # an ACK of an earlier upload
        stats["requests"] += 1
        if 0 <= msg.seq < count:
            last = msg.seq
            m.mav.send(items[last])


def test_mission_uploads_and_flies_through_30pct_loss_and_200ms_latency(sitl_factory):
    s = sitl_factory("heli", speedup=SPEEDUP, n_extra_outs=1)
    client_port = free_udp_port()
    with UdpImpairment(("127.0.0.1", s.gcs_port), ("127.0.0.1", client_port), loss=0.3, latency_s=0.2,
                       seed=4, duration_s=240) as proxy:
        truth = Truth(s.url(s.extra_ports[0]))
        truth.start()
        try:
            m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{client_port}", source_system=245,
                                           source_component=190)
            m.wait_heartbeat(timeout=30)
            home = _recv(m, ("HOME_POSITION",), 30)
            origin = GeoOrigin(home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3)
            frame = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            rows = [(MAV.MAV_FRAME_GLOBAL, origin.lat_deg, origin.lon_deg, origin.alt_m)]  # home at seq 0
            rows += [(frame, *ned_to_lla((n, e, 0.0), origin)[:2], ALT_M) for n, e in LEGS]
            items = [MAV.MAVLink_mission_item_int_message(m.target_system, 1, seq, fr, MAV.MAV_CMD_NAV_WAYPOINT,
                                                          0, 1, 0, 1.0, 0, math.nan, int(la * 1e7), int(lo * 1e7),
                                                          alt) for seq, (fr, la, lo, alt) in enumerate(rows)]
            up = upload_with_retries(m, items)

            set_mode(m, "GUIDED")
            for _ in range(10):
                if command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED:
                    break
                time.sleep(1.0)
            assert command(m, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, ALT_M) == MAV.MAV_RESULT_ACCEPTED
            truth.wait(lambda p: abs(p[2] - ALT_M) < 1.0, "take-off", 60)
            set_mode(m, "AUTO")
            n_last, e_last = LEGS[-1]
            far = truth.wait(lambda p: math.hypot(p[0] - LEGS[0][0], p[1] - LEGS[0][1]) < 2.0,
                             "first waypoint", 60)
            end = truth.wait(lambda p: math.dist(p, (n_last, e_last, ALT_M)) < 2.0, "last waypoint", 90)
        finally:
            truth.stop_ev.set()
            truth.join(5)
    print(f"impaired link: upload {up}; proxy {({k: v.as_dict() for k, v in proxy.stats.items()})}; "
          f"first wp {far}, last wp {end}")
    down, upl = proxy.stats[TO_CLIENT], proxy.stats[TO_SENDER]
    assert down.received > 500 and 0.25 < down.dropped_loss / down.received < 0.35, down
    assert upl.received > 10 and upl.dropped_loss > 0, upl  # the client's own packets were lost too
