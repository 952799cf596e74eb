"""One ground-station endpoint carrying many vehicles, with per-vehicle addressing.

``udpin:HOST:PORT`` is served by :class:`UdpServerLink`: one socket, one
MAVLink parser per remote address (so interleaved datagrams from several
autopilots never corrupt each other), and each system id remembered at the
address it was heard from, so a message for vehicle 3 goes to vehicle 3's
address only (pymavlink's ``mavudp`` in server mode sends every message to
every client). Any other address (``tcp:``, ``udpout:``, serial) goes
through ``pymavlink.mavutil.mavlink_connection`` as one peer. Several
addresses may be given (e.g. ``tcp:127.0.0.1:5760,tcp:127.0.0.1:5770``).

:meth:`MavRouter.cut` simulates a lost radio link for one vehicle: its
messages are dropped on arrival and nothing is sent to its address (on a
shared mavutil peer, broadcasts still reach it: say so in tests). A cut
vehicle's SIM_STATE (simulator truth, not radio traffic) is kept aside in
:attr:`MavRouter.cut_truth` for the whole-flight separation record only.
All encoding and decoding is pymavlink's (ardupilotmega dialect, MAVLink 2).
:class:`VehicleLink` is what the formation controller knows of one vehicle
from its messages, with its autopilot's guided and LAND mode requests.
"""

from __future__ import annotations

import math
import select
import socket
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.formation.shapes import FormationError

GCS_SYSID = 255
GCS_COMPID = mavlink2.MAV_COMP_ID_MISSIONPLANNER


class UdpServerLink:
    """Listening UDP socket (``udpin:HOST:PORT``) with a parser per remote address."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, int(port)))
        self.sock.setblocking(False)
        self._parsers: dict[tuple, mavlink2.MAVLink] = {}

    def fileno(self) -> int:
        return self.sock.fileno()

    def recv(self) -> list[tuple[object, tuple]]:
        """Drain the socket; (message, peer address) pairs."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionError:
                continue
            parser = self._parsers.get(addr)
            if parser is None:
                parser = self._parsers[addr] = mavlink2.MAVLink(None)
                parser.robust_parsing = True
            for msg in parser.parse_buffer(data) or ():
                out.append((msg, addr))

    def send(self, buf: bytes, peer) -> None:
        try:
            self.sock.sendto(buf, peer)
        except OSError:
            pass  # a vanished peer: link loss is detected from silence, not from send errors

    def close(self) -> None:
        self.sock.close()


class MavutilLink:
    """Any other pymavlink address as a single peer."""

    def __init__(self, address: str) -> None:
        self.conn = mavutil.mavlink_connection(address, source_system=GCS_SYSID, source_component=GCS_COMPID,
                                               dialect="ardupilotmega", autoreconnect=True)
        self.conn.robust_parsing = True

    def fileno(self) -> int:
        return self.conn.fd if self.conn.fd is not None else -1

    def recv(self) -> list[tuple[object, object]]:
        out = []
        while True:
            msg = self.conn.recv_msg()
            if msg is None:
                return out
            out.append((msg, None))

    def send(self, buf: bytes, peer=None) -> None:
        self.conn.write(buf)

    def close(self) -> None:
        self.conn.close()


def open_link(address: str):
    """A link for one address string (see the module docstring)."""
    parts = address.split(":")
    if parts[0] == "udpin":
        if len(parts) != 3:
            raise ValueError(f"bad address {address!r}: use udpin:HOST:PORT")
        return UdpServerLink(parts[1], int(parts[2]))
    return MavutilLink(address)


class MavRouter:
    """Links, the peer each system id lives at, encoding and the link-cut switch."""

    def __init__(self, addresses) -> None:
        if isinstance(addresses, str):
            addresses = [a for a in addresses.split(",") if a]
        if not addresses:
            raise ValueError("no MAVLink address given")
        self.links = [open_link(a) for a in addresses]
        self.where: dict[int, tuple[int, object]] = {}  # sysid -> (link index, peer)
        self.cut_ids: set[int] = set()
        self.mav = mavlink2.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.dropped = 0
        self.cut_truth: list = []  # SIM_STATE of cut vehicles, for scoring only (take with take_cut_truth)

    def poll(self, timeout_s: float) -> list:
        """Messages from every link (waits up to ``timeout_s`` for the first)."""
        fds = [ln for ln in self.links if ln.fileno() >= 0]
        if fds and timeout_s > 0:
            select.select(fds, [], [], timeout_s)
        out = []
        for k, ln in enumerate(self.links):
            for msg, peer in ln.recv():
                if msg.get_type() == "BAD_DATA":
                    continue
                sid = msg.get_srcSystem()
                if sid in self.cut_ids:
                    self.dropped += 1
                    if msg.get_type() == "SIM_STATE" and len(self.cut_truth) < 1000:
                        self.cut_truth.append(msg)
                    continue
                if sid != GCS_SYSID:
                    self.where[sid] = (k, peer)
                out.append(msg)
        return out

    def take_cut_truth(self) -> list:
        """SIM_STATE messages of cut vehicles received since the last call."""
        out, self.cut_truth = self.cut_truth, []
        return out

    def _encode(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, msg, sysid: int) -> bool:
        """Send to one vehicle's address; False if it was never heard or is cut."""
        if sysid in self.cut_ids or sysid not in self.where:
            return False
        k, peer = self.where[sysid]
        self.links[k].send(self._encode(msg), peer)
        return True

    def broadcast(self, msg) -> None:
        """Send to every known peer that carries at least one vehicle not cut."""
        buf = self._encode(msg)
        peers: dict[tuple, bool] = {}
        for sid, (k, peer) in self.where.items():
            key = (k, peer)
            peers[key] = peers.get(key, False) or sid not in self.cut_ids
        for (k, peer), live in peers.items():
            if live:
                self.links[k].send(buf, peer)
        for k, ln in enumerate(self.links):  # mavutil links before any vehicle was heard
            if isinstance(ln, MavutilLink) and not any(key[0] == k for key in peers):
                ln.send(buf)

    def cut(self, sysid: int) -> None:
        self.cut_ids.add(int(sysid))

    def restore(self, sysid: int) -> None:
        self.cut_ids.discard(int(sysid))

    def close(self) -> None:
        for ln in self.links:
            ln.close()


@dataclass
class VehicleLink:
    """What the controller knows of one vehicle's identity and state."""

    sysid: int
    mav_type: int = -1
    autopilot: int = -1
    custom_mode: int = -1
    armed: bool = False
    landed_state: int = mavlink2.MAV_LANDED_STATE_UNDEFINED
    time_boot_ms: int = 0
    rel_alt_m: float = math.nan
    home_alt_m: float = math.nan  # MSL altitude of its home (GLOBAL_POSITION_INT alt - relative_alt)
    phase: str = "wait"
    tries: int = 0
    next_try_wall_s: float = 0.0
    rates_requested: bool = False
    has_attitude: bool = False
    phase_since_s: float = math.nan  # fleet time the current start-up phase began
    fallbacks: int = 0  # start-up steps undone (disarmed, left guided, never left the ground)
    acks: dict = field(default_factory=dict)  # command -> MAV_RESULT, for the current phase
    was_armed: bool = False

    @property
    def px4(self) -> bool:
        return self.autopilot == mavlink2.MAV_AUTOPILOT_PX4

    def guided_request(self) -> tuple[float, float, float]:
        """DO_SET_MODE params 1-3 for this autopilot's guided mode."""
        if self.px4:
            base, main, sub = mavutil.px4_map["OFFBOARD"]
            return float(base), float(main), float(sub)
        mapping = mavutil.mode_mapping_byname(self.mav_type) or {}
        if "GUIDED" not in mapping:
            raise FormationError(f"vehicle {self.sysid}: no GUIDED mode for MAV_TYPE {self.mav_type}")
        return float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mapping["GUIDED"]), 0.0

    @property
    def guided(self) -> bool:
        if self.custom_mode < 0:
            return False
        if self.px4:
            return ((self.custom_mode >> 16) & 0xFF) == mavutil.px4_map["OFFBOARD"][1]
        return self.custom_mode == int(self.guided_request()[1])

    @property
    def on_ground(self) -> bool:
        if self.landed_state != mavlink2.MAV_LANDED_STATE_UNDEFINED:
            return self.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
        return not (self.rel_alt_m > 1.0)

    def land_request(self) -> tuple[float, float, float]:
        """DO_SET_MODE params 1-3 for this autopilot's LAND mode."""
        if self.px4:
            return tuple(float(x) for x in mavutil.px4_map["LAND"])
        mapping = mavutil.mode_mapping_byname(self.mav_type) or {}
        if "LAND" not in mapping:
            raise FormationError(f"vehicle {self.sysid}: no LAND mode for MAV_TYPE {self.mav_type}")
        return float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mapping["LAND"]), 0.0
