"""Hostile and broken ground-station input through real processes.

While the helicopter hovers in GUIDED at 10 m, a seeded fuzzer sends 10^5
malformed frames into both places the autopilot reads ground-station
input: its TCP server (``tcpin``, :attr:`Sitl.tcp_port`) and its UDP link
(the udpout socket that replies come back to). A second, clean client on
another UDP out port watches heartbeats, vehicle time and truth. Then
bad command and mission input is checked for its specific answers.
"""

from __future__ import annotations

import math
import socket
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex  # noqa: E402
from mavpilot.sitl_harness import sim_state_ned  # noqa: E402

pytestmark = pytest.mark.integration
MAV = mavutil.mavlink
N_FRAMES = 100_000
SPEEDUP = 4  # paced, so "the sim keeps its rate during the flood" has a target
GUIDED = 4
NAN, INF = math.nan, math.inf
_HOSTILE_FLOATS = (NAN, INF, -INF, 1e30, -1e30, 3.4e38)


wait_prearm = ex.wait_prearm


# -- the fuzzer -------------------------------------------------------------------
def _frame(msgid: int, payload: bytes, seq: int = 0, sysid: int = 245, compid: int = 190,
           incompat: int = 0, crc_ok: bool = True, crc_extra: int | None = None) -> bytes:
    """A raw MAVLink 2 frame (CRC right unless ``crc_ok`` is False)."""
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, 0, seq & 0xFF, sysid, compid,
                      msgid & 0xFFFF, msgid >> 16)
    if crc_extra is None:
        crc_extra = M.mavlink_map[msgid].crc_extra if msgid in M.mavlink_map else 0
    crc = M.x25crc(hdr[1:] + payload + bytes((crc_extra,))).crc
    if not crc_ok:
        crc ^= 0x5A5A
    return hdr + payload + struct.pack("<H", crc)


def _hostile_message(rng: np.random.Generator):
    """A well-formed message whose fields are NaN, infinite, out of range, or not for us.

    Setpoints carry only NaN and infinities here: absurd *finite* targets
    (1e30 m, 3e38 m/s, latitude 214 deg) are still flown today, see the
    xfail test at the end of this file.
    """
    f = lambda: float(rng.choice(_HOSTILE_FLOATS))  # noqa: E731
    k = int(rng.integers(0, 12))
    if k == 0:
        mask = int(rng.choice([0, ex.POSITION_ONLY, 0b110111000111]))
        return M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, int(rng.choice([1, 8, 7, 9])), mask, *(float(rng.choice([NAN, INF, -INF])) for _ in range(11)))
    if k == 1:  # NaN altitude (so no position) and infinite velocities
        return M.MAVLink_set_position_target_global_int_message(
            0, 1, 1, 6, 0, int(rng.integers(-2**31, 2**31)), int(rng.integers(-2**31, 2**31)), NAN,
            INF, -INF, NAN, NAN, NAN, NAN, NAN, NAN)
    if k == 2:
        q = [NAN, 0, 0, 0] if rng.random() < .5 else [3.0, 1.0, 0, 0]
        return M.MAVLink_set_attitude_target_message(0, 1, 1, 0, q, f(), f(), f(), f())
    if k == 3:  # commands whose bad parameters must be refused
        cmd, p = [(400, {1: rng.choice([NAN, 2.0, -1.0, INF, 0.5])}),
                  (176, {1: rng.choice([NAN, 1.0]), 2: rng.choice([NAN, 300.0, -1.0, 1e9])}),
                  (22, {7: rng.choice([NAN, -10.0, INF])}),
                  (178, {1: rng.choice([1.0, 7.0]), 2: rng.choice([NAN, INF, 1e30])}),
                  (192, {5: rng.choice([1e3, -1e30]), 6: f()}),
                  (511, {1: rng.choice([NAN, 1e9, -5.0]), 2: f()}),
                  (512, {1: rng.choice([NAN, -5.0, 1e9])}),
                  (int(rng.integers(31100, 31999)), {})][int(rng.integers(0, 8))]
        params = [p.get(i, NAN if rng.random() < .5 else f()) for i in range(1, 8)]
        if cmd == 400:
            params[1] = 0.0  # never a forced arm/disarm
        return M.MAVLink_command_long_message(1, int(rng.choice([0, 1])), cmd, int(rng.integers(0, 256)),
                                              *params)
    if k == 4:
        return M.MAVLink_command_int_message(1, 1, 6, 192, 0, 0, 0, 0, 0, NAN,
                                             int(rng.choice([2**31 - 1, 2**31 - 2, -2**31])), 0, f())
    if k == 5:
        name = rng.choice([b"HCAS_KV_XY", b"FS_GCS_ENABLE", b"MIS_MAX_ITEMS", b"FS_GCS_MISSED",
                           bytes(rng.integers(0, 256, 16, dtype=np.uint8))])
        return M.MAVLink_param_set_message(1, 1, bytes(name), f(), 9)
    if k == 6:  # guided go-to with a NaN or absurd position
        return M.MAVLink_mission_item_message(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0,
                                              rng.choice([NAN, 1e30, 91.0]), NAN, f())
    if k == 7:
        return M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 2, 1, 0, 0, 0, 0,
                                                  2**31 - 1, -2**31, f())
    if k == 8:
        return M.MAVLink_mission_count_message(1, 1, int(rng.choice([65535, 60000, 501])), 0)
    if k == 9:
        return M.MAVLink_param_request_read_message(1, 1, bytes(rng.integers(0, 256, 16, dtype=np.uint8)),
                                                    int(rng.integers(-32768, 32768)))
    if k == 10:  # a plausible setpoint, but for another system: the router must drop it
        return M.MAVLink_set_position_target_local_ned_message(
            0, int(rng.integers(2, 256)), 1, 1, ex.POSITION_ONLY, 30.0, -20.0, -25.0, 0, 0, 0, 0, 0, 0, 0, 0)
    return M.MAVLink_heartbeat_message(int(rng.choice([1, 2, 13, 27])), 8, 0, 0, 0, 3)  # not a GCS


def fuzz_frames(seed: int, n: int) -> list[bytes]:
    """``n`` seeded malformed frames (see the module docstring for the kinds)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    packer = M.MAVLink(None, srcSystem=245, srcComponent=190)
    known = np.array(sorted(M.mavlink_map))
    out: list[bytes] = []
    for i in range(n):
        kind = int(rng.integers(0, 10))
        if kind == 0:  # random bytes
            out.append(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes())
        elif kind == 1:  # a known message with a random payload and a bad CRC
            mid = int(rng.choice(known))
            out.append(_frame(mid, rng.bytes(int(rng.integers(0, 256))), i, crc_ok=False))
        elif kind == 2:  # valid frame, wrong length byte
            f = bytearray(_hostile_message(rng).pack(packer))
            f[1] = (f[1] + int(rng.integers(1, 255))) & 0xFF
            out.append(bytes(f))
        elif kind == 3:  # unknown message id, framing and CRC consistent
            mid = int(rng.integers(20000, 2**24))
            while mid in M.mavlink_map:
                mid = int(rng.integers(20000, 2**24))
            out.append(_frame(mid, rng.bytes(int(rng.integers(0, 256))), i))
        elif kind == 4:  # truncated frame
            f = _hostile_message(rng).pack(packer)
            out.append(f[:int(rng.integers(1, len(f)))])
        elif kind == 5:  # MAVLink 1 magic with garbage
            out.append(bytes((0xFE, int(rng.integers(0, 256)))) + rng.bytes(int(rng.integers(0, 40))))
        elif kind == 6:  # "signed" frame with a random signature (unsigned link: must still be harmless)
            msg = _hostile_message(rng)
            body = msg.pack(packer)
            f = _frame(msg.id, body[10:-2], i, incompat=1) + rng.bytes(13)
            out.append(f)
        else:  # well-formed, hostile fields
            out.append(_hostile_message(rng).pack(packer))
    return out


# -- the clean observer ----------------------------------------------------------------
class Observer(threading.Thread):
    """A clean client on its own out port: heartbeat times, vehicle time vs wall time, truth."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.m = mavutil.mavlink_connection(url, source_system=250, source_component=190)
        self.m.wait_heartbeat(timeout=30)
        self.t_ms = 0
        self.hb_ms: list[int] = []
        self.clock: list[tuple[float, int]] = []  # (wall s, vehicle ms)
        self.truth: list[tuple[int, float, float, float]] = []  # (ms, north, east, alt)
        self.home = None
        self.modes: set[tuple[int, bool]] = set()
        self.stop_ev = threading.Event()

    def run(self) -> None:
        while not self.stop_ev.is_set():
            msg = self.m.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            t = msg.get_type()
            self.t_ms = max(self.t_ms, getattr(msg, "time_boot_ms", 0))
            if t == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.hb_ms.append(self.t_ms)
                self.modes.add((msg.custom_mode, bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)))
            elif t == "ATTITUDE":
                self.clock.append((time.monotonic(), msg.time_boot_ms))
            elif t == "HOME_POSITION":
                self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
            elif t == "SIM_STATE" and self.home is not None:
                n, e, d = sim_state_ned(msg, self.home)
                self.truth.append((self.t_ms, n, e, -d))

    def rate(self, w0: float, w1: float) -> float:
        """Vehicle seconds per wall second between wall times ``w0`` and ``w1``."""
        pts = [(w, t) for w, t in self.clock if w0 <= w <= w1]
        return (pts[-1][1] - pts[0][1]) * 1e-3 / (pts[-1][0] - pts[0][0])

    def mean_truth(self, t0_ms: int, t1_ms: int) -> np.ndarray:
        pts = np.array([p[1:] for p in self.truth if t0_ms <= p[0] <= t1_ms])
        if len(pts) < 5:
            raise RuntimeError(f"only {len(pts)} SIM_STATE in {t0_ms}..{t1_ms} ms")
        return pts.mean(axis=0)

    def wait_ms(self, dt_ms: int) -> int:
        """Wait ``dt_ms`` of vehicle time (counted from the first message seen)."""
        wall_end = time.monotonic() + dt_ms * 1e-3 + 60
        while (self.t_ms == 0 or self.home is None) and time.monotonic() < wall_end:
            time.sleep(0.05)
        t_end = self.t_ms + dt_ms
        while self.t_ms < t_end and time.monotonic() < wall_end:
            time.sleep(0.05)
        return self.t_ms


def _command(m, cmd: int, *params: float, timeout_s: float = 10.0):
    """COMMAND_LONG and its COMMAND_ACK (re-sent up to 5 times, as ground stations do)."""
    p = list(params) + [0.0] * (7 - len(params))
    for _ in range(5):
        m.mav.command_long_send(m.target_system, 1, cmd, 0, *p)
        try:
            return ex.wait_until(m, lambda x: x.get_type() == "COMMAND_ACK" and x.command == cmd,
                                 f"ACK of {cmd}", timeout_s / 5)
        except TimeoutError:
            continue
    raise TimeoutError(f"no COMMAND_ACK for command {cmd}")


def _catch_up(m, t_ms: int) -> None:
    """Read the backlog a flood left in ``m``'s socket, up to vehicle time ``t_ms``."""
    wall_end = time.monotonic() + 60
    while time.monotonic() < wall_end:
        msg = m.recv_match(blocking=True, timeout=0.5)
        if msg is not None and getattr(msg, "time_boot_ms", 0) >= t_ms:
            return
    raise TimeoutError("the client never caught up with the vehicle's stream")


def test_fuzz_flood_while_hovering_changes_nothing(sitl_factory):
    frames = fuzz_frames(seed=20240601, n=N_FRAMES)
    s = sitl_factory("heli", speedup=SPEEDUP, n_extra_outs=1)
    m = ex.connect(s.url())
    wait_prearm(m)
    ex.takeoff(m, 10.0)
    obs = Observer(s.url(s.extra_ports[0]))
    obs.start()
    try:
        t_pre = obs.wait_ms(6000)
        w_pre = time.monotonic()
        obs.wait_ms(4000)
        rate_before = obs.rate(w_pre, time.monotonic())

        # The flood: alternate UDP (to the vehicle's end of the udp link) and TCP (its server).
        udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        udp.setblocking(False)
        tcp = socket.create_connection(("127.0.0.1", s.tcp_port), timeout=10)
        tcp.setblocking(False)
        vehicle = next(iter(m.clients))
        sent = {"udp": 0, "tcp": 0, "tcp_bytes": 0, "dropped": 0}
        w_flood0, t_flood0 = time.monotonic(), obs.t_ms
        burst = N_FRAMES - 10_000  # the last 10^4 frames go to TCP as fast as it takes them
        for i, f in enumerate(frames):
            try:
                if i < burst and i % 2 == 0:
                    udp.sendto(f, vehicle)
                    sent["udp"] += 1
                else:
                    sent["tcp_bytes"] += tcp.send(f)
                    sent["tcp"] += 1
            except (BlockingIOError, InterruptedError):
                sent["dropped"] += 1
            if i < burst and i % 200 == 199:
                time.sleep(0.04)  # about 5000 frames/s: a bounded rate
                try:
                    tcp.recv(1 << 20)  # the TCP peer also gets telemetry: keep reading it
                except (BlockingIOError, InterruptedError):
                    pass
            elif i >= burst and i % 500 == 0:
                try:
                    tcp.recv(1 << 20)
                except (BlockingIOError, InterruptedError):
                    pass
        w_flood1, t_flood1 = time.monotonic(), obs.t_ms
        udp.close()
        tcp.close()
        rate_flood = obs.rate(w_flood0, w_flood1)
        print(f"fuzz: {sent}, {w_flood1 - w_flood0:.1f} s wall, {(t_flood1 - t_flood0) * 1e-3:.1f} s sim; "
              f"sim rate {rate_before:.2f}x before, {rate_flood:.2f}x during")

        t_post = obs.wait_ms(6000)
        assert s.proc.poll() is None and len(s.child_pids()) == 2, "a SITL process died"
        # Heartbeats never stopped (vehicle time between consecutive heartbeats).
        hb = [t for t in obs.hb_ms if t_pre <= t <= t_post]
        gaps_s = np.diff(hb) * 1e-3
        assert len(hb) > 10 and gaps_s.max() <= 3.0, f"heartbeat gap {gaps_s.max():.1f} s"
        # Still hovering where it was, in GUIDED and armed.
        before = obs.mean_truth(t_pre - 3000, t_pre)
        after = obs.mean_truth(t_post - 3000, t_post)
        worst = max(np.linalg.norm(np.array(p[1:]) - before) for p in obs.truth if t_pre <= p[0] <= t_post)
        print(f"fuzz: hover moved {np.linalg.norm(after - before):.2f} m, worst {worst:.2f} m; "
              f"max heartbeat gap {gaps_s.max():.2f} s")
        assert np.linalg.norm(after - before) < 2.0 and worst < 2.0, (before, after, worst)
        assert obs.modes == {(GUIDED, True)}, obs.modes
        # The flood did not starve the loop: the paced sim kept (most of) its rate.
        assert rate_flood > 0.5 * rate_before, (rate_before, rate_flood)
        # A normal command is still answered.
        _catch_up(m, obs.t_ms)
        ack = _command(m, MAV.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
    finally:
        obs.stop_ev.set()
        obs.join(5)


def test_bad_command_and_mission_input_get_specific_answers(sitl_factory):
    s = sitl_factory("heli", speedup=0)
    m = ex.connect(s.url())
    D, U = MAV.MAV_RESULT_DENIED, MAV.MAV_RESULT_UNSUPPORTED
    cases = [  # (command, params, expected result)
        (400, (NAN, 0), D), (400, (2.0, 0), D), (400, (INF, 0), D),
        (176, (NAN, 4), D), (176, (1, NAN), D), (176, (1, 1e9), D),
        (22, (0, 0, 0, 0, 0, 0, NAN), D), (22, (0, 0, 0, 0, 0, 0, -5), D),
        (178, (1, INF, -1), D), (178, (9, 2.0, -1), D), (178, (2, 0.5, -1), U),  # NaN speed: no change
        (192, (-1, 1, 0, NAN, 1e3, 8.0, 10), D), (192, (-1, 1, 0, NAN, NAN, NAN, 10), D),
        (511, (NAN, 1e6), D), (512, (-5.0,), D), (31999, (NAN,) * 7, U),
    ]
    got = [(cmd, _command(m, cmd, *p).result) for cmd, p, _ in cases]
    assert got == [(cmd, want) for cmd, _, want in cases]
    hb = ex.recv(m, ("HEARTBEAT",))
    assert not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED

    # Mission spot checks end to end (every error path has a unit test in test_mission_service.py).
    ts = m.target_system
    m.mav.mission_count_send(ts, 1, 60000, 0)
    ack = ex.wait_until(m, lambda x: x.get_type() == "MISSION_ACK", "ACK of a huge count", 10)
    assert ack.type == MAV.MAV_MISSION_NO_SPACE
    m.mav.mission_count_send(ts, 1, 2, 0)
    req = ex.wait_until(m, lambda x: x.get_type() == "MISSION_REQUEST_INT", "request", 10)
    assert req.seq == 0
    m.mav.mission_item_int_send(ts, 1, 0, 77, 16, 0, 1, 0, 0, 0, 0, 475_000_000, 85_000_000, 10, 0)
    ack = ex.wait_until(m, lambda x: x.get_type() == "MISSION_ACK", "ACK of a bad frame", 10)
    assert ack.type == MAV.MAV_MISSION_UNSUPPORTED_FRAME


def test_absurd_but_finite_guided_targets_are_refused(sitl_factory):
    s = sitl_factory("heli", speedup=0, n_extra_outs=1)
    m = ex.connect(s.url())
    wait_prearm(m)
    ex.takeoff(m, 10.0)
    obs = Observer(s.url(s.extra_ports[0]))
    obs.start()
    try:
        t0 = obs.wait_ms(3000)
        ts = m.target_system
        m.mav.set_position_target_local_ned_send(0, ts, 1, 1, ex.POSITION_ONLY, 1e30, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0)
        m.mav.set_position_target_global_int_send(0, ts, 1, 6, ex.POSITION_ONLY, 2**31 - 1, 0, 10,
                                                  0, 0, 0, 0, 0, 0, 0, 0)
        m.mav.set_position_target_local_ned_send(0, ts, 1, 1, 0b110111000111, 0, 0, 0, 3e38, 0, 0,
                                                 0, 0, 0, 0, 0)
        t1 = obs.wait_ms(10000)
        moved = np.linalg.norm(obs.mean_truth(t1 - 2000, t1) - obs.mean_truth(t0 - 2000, t0))
        assert moved < 2.0, f"flew {moved:.1f} m towards an absurd target"
    finally:
        obs.stop_ev.set()
        obs.join(5)
