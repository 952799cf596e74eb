"""Loopback: a real pymavlink client uploads and downloads a mission over UDP
through a lossy, slow link (30 % loss each way, 200 ms each way, seeded).

The client loads a QGC WPL 110 file with mavwp.MAVWPLoader, as MAVProxy's
``wp load`` does, and answers the service's requests. A small pump moves
datagrams between the service and its UDP socket, dropping and delaying
them on simulation time; client timeouts run on the same sim clock, so the
test is deterministic and never waits on the wall clock.
"""

from __future__ import annotations

import os
import socket
from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest
from pymavlink import mavutil, mavwp
from pymavlink.dialects.v20 import ardupilotmega as mv

from mavpilot.mavlink.mission_service import MissionService
from mavpilot.navigation import mission as m

STEP_US = 10_000
LOSS = 0.3
LATENCY_US = 200_000
CLIENT_TIMEOUT_US = 2_000_000

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t20\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.398200\t8.545600\t20\t1
3\t0\t3\t178\t1\t6.5\t-1\t0\t0\t0\t0\t1
4\t0\t3\t16\t2\t1.5\t0\t0\t47.398300\t8.546600\t25\t1
5\t0\t3\t19\t10\t0\t0\t0\t47.397800\t8.546900\t25\t1
6\t0\t3\t16\t0\t0\t0\t0\t47.397300\t8.546300\t30\t1
7\t0\t3\t16\t0\t0\t0\t0\t47.397123\t8.545001\t30\t1
8\t0\t0\t177\t2\t1\t0\t0\t0\t0\t0\t1
9\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""


@dataclass(frozen=True)
class Src:
    """Same fields as the router's Source."""

    link_id: int
    peer: object
    sysid: int
    compid: int


class _Capture:
    def __init__(self) -> None:
        self.buf = b""

    def write(self, data) -> None:
        self.buf = bytes(data)


class LossyPump:
    """The service's side of the link: UDP socket, MAVLink codec, loss and delay."""

    def __init__(self, seed: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self._out = _Capture()
        self.mav = mv.MAVLink(self._out, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        up, down = np.random.SeedSequence(seed).spawn(2)
        self.rng_in, self.rng_out = np.random.default_rng(up), np.random.default_rng(down)
        self.inbox: list[tuple[int, bytes, object]] = []
        self.outbox: list[tuple[int, bytes, object]] = []
        self.now_us = 0
        self.dropped = self.passed = 0
        self.sent_types: Counter = Counter()
        self.svc = MissionService(m.Mission(), self.send)

    def _lossy(self, rng) -> bool:
        lost = rng.random() < LOSS
        self.dropped += lost
        self.passed += not lost
        return lost

    def send(self, msg, to) -> None:
        self.mav.send(msg)  # packs with our ids and sequence number
        self.sent_types[msg.get_type()] += 1
        if not self._lossy(self.rng_out):
            self.outbox.append((self.now_us + LATENCY_US, self._out.buf, to.peer))

    def step(self, t_us: int) -> None:
        self.now_us = t_us
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except BlockingIOError:
                break
            if not self._lossy(self.rng_in):
                self.inbox.append((t_us + LATENCY_US, data, addr))
        due = [p for p in self.inbox if p[0] <= t_us]
        self.inbox = [p for p in self.inbox if p[0] > t_us]
        for _, data, addr in due:
            for msg in self.mav.parse_buffer(data) or []:
                fn = getattr(self.svc, f"handle_{msg.get_type()}", None)
                if fn is not None:
                    fn(msg, Src(0, addr, msg.get_srcSystem(), msg.get_srcComponent()))
        self.svc.tick(t_us)
        due = [p for p in self.outbox if p[0] <= t_us]
        self.outbox = [p for p in self.outbox if p[0] > t_us]
        for _, data, peer in due:
            self.sock.sendto(data, peer)


def _to_int(wp):
    """MISSION_ITEM (float degrees) -> MISSION_ITEM_INT, as MAVProxy converts."""
    return mv.MAVLink_mission_item_int_message(
        1, 1, wp.seq, wp.frame, wp.command, wp.current, wp.autocontinue, wp.param1,
        wp.param2, wp.param3, wp.param4, round(wp.x * 1e7), round(wp.y * 1e7), wp.z, 0)


class Client:
    """A MAVProxy-like mission client on pymavlink, with sim-time retries."""

    def __init__(self, master, loader, legacy: bool) -> None:
        self.master, self.loader, self.legacy = master, loader, legacy
        self.result = None
        self.items: list = []
        self._resend = None
        self._sent_us = 0
        self.resends = 0

    def _send(self, msg, t_us) -> None:
        self.master.mav.send(msg)
        self._resend, self._sent_us = msg, t_us

    def start_upload(self, t_us) -> None:
        self.mode, self.result = "up", None
        self._send(mv.MAVLink_mission_count_message(1, 1, self.loader.count(), 0), t_us)

    def start_download(self, t_us) -> None:
        self.mode, self.result, self.items, self.expect = "down", None, [], None
        self._send(mv.MAVLink_mission_request_list_message(1, 1, 0), t_us)

    def poll(self, t_us) -> None:
        while (msg := self.master.recv_match(blocking=False)) is not None:
            getattr(self, f"_on_{self.mode}")(msg, t_us)
        if self.result is None and t_us - self._sent_us >= CLIENT_TIMEOUT_US:
            self.resends += 1
            self._send(self._resend, t_us)  # count, last item or last request again

    def _on_up(self, msg, t_us) -> None:
        mtype = msg.get_type()
        if mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and self.result is None:
            wp = self.loader.wp(msg.seq)
            self._send(wp if self.legacy else _to_int(wp), t_us)
        elif mtype == "MISSION_ACK" and self.result is None:
            self.result = msg.type

    def _on_down(self, msg, t_us) -> None:
        mtype = msg.get_type()
        if mtype == "MISSION_COUNT" and self.expect is None:
            self.count, self.expect = msg.count, 0
        elif mtype == "MISSION_ITEM_INT" and msg.seq == self.expect:
            self.items.append(msg)
            self.expect += 1
        else:
            return  # duplicates and out-of-order items are dropped
        if self.expect < self.count:
            self._send(mv.MAVLink_mission_request_int_message(1, 1, self.expect, 0), t_us)
        else:
            self.master.mav.send(mv.MAVLink_mission_ack_message(1, 1, 0, 0))
            self.result = mv.MAV_MISSION_ACCEPTED


def _run(client, pump, t_us, limit_us=600_000_000) -> int:
    while client.result is None and t_us < limit_us:
        t_us += STEP_US
        client.poll(t_us)
        pump.step(t_us)
    return t_us


@pytest.fixture
def mavlink2_client():
    """mavutil speaking MAVLink 2 from the first packet; the old dialect restored after."""
    old = os.environ.get("MAVLINK20")
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect(mavutil.current_dialect)
    yield
    if old is None:
        del os.environ["MAVLINK20"]
        mavutil.set_dialect(mavutil.current_dialect)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("legacy", [False, True], ids=["item_int", "legacy_item"])
def test_lossy_udp_upload_then_download_matches(tmp_path, mavlink2_client, seed, legacy):
    path = tmp_path / "square.waypoints"
    path.write_text(WPL)
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    assert loader.load(str(path)) == 10

    pump = LossyPump(seed)
    master = mavutil.mavlink_connection(f"udpout:127.0.0.1:{pump.port}",
                                        source_system=255, source_component=190)
    try:
        client = Client(master, loader, legacy)
        client.start_upload(0)
        t_up_us = _run(client, pump, 0)
        assert client.result == mv.MAV_MISSION_ACCEPTED, f"upload ended with {client.result}"
        stored = pump.svc.mission
        assert len(stored) == 10 and stored.current_seq == 1
        requests_up = pump.sent_types["MISSION_REQUEST_INT"]

        client.start_download(t_up_us)
        t_down_us = _run(client, pump, t_up_us)
        assert client.result == mv.MAV_MISSION_ACCEPTED
    finally:
        master.close()
        pump.sock.close()

    assert len(client.items) == 10
    for seq, got in enumerate(client.items):
        want = loader.wp(seq)
        # x/y: degE7 of the file's degrees, exactly; a legacy item's degrees went
        # through float32 on the wire first (about 0.2 m at this latitude).
        wx, wy = (float(np.float32(want.x)), float(np.float32(want.y))) if legacy \
            else (want.x, want.y)
        assert (got.x, got.y) == (round(wx * 1e7), round(wy * 1e7)), seq
        assert (got.seq, got.frame, got.command, got.autocontinue) == \
            (want.seq, want.frame, want.command, want.autocontinue)
        assert [got.param1, got.param2, got.param3, got.param4, got.z] == pytest.approx(
            [want.param1, want.param2, want.param3, want.param4, want.z], abs=1e-4), seq
        assert stored[seq].command == want.command
    # The link really was lossy, and retries (service or client) carried it through.
    assert pump.dropped > 0.2 * (pump.passed + pump.dropped)
    assert requests_up > 10, "no request was ever re-sent"
    print(f"seed {seed} legacy {legacy}: upload {t_up_us / 1e6:.1f} s sim with {requests_up} "
          f"requests for 10 items, download "
          f"{(t_down_us - t_up_us) / 1e6:.1f} s sim, dropped {pump.dropped}/"
          f"{pump.dropped + pump.passed}, client resends {client.resends}")
