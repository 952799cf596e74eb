"""The MAVLink router: polls every link, dispatches messages, sends replies.

Microservices (parameters, commands, missions, telemetry) subscribe by
message type and answer the :class:`Source` a message came from, so a
reply goes only to the peer that asked. Broadcasts (``send(msg)``) go to
every peer of every ground-station link.

Filtering before dispatch:

* our own echoes (source sysid and compid equal to ours) are dropped;
* messages with a nonzero ``target_system`` other than ours are dropped
  (no forwarding between links); ``target_component`` is left to the
  services, since 0 and 1 both mean "the autopilot" to the clients.

Signing: links added with the same MAVLink 2 signing key share one table
of incoming stream timestamps, so a signed packet captured on one link is
rejected as a replay on every other link of this router too.

Ground-station presence: a HEARTBEAT whose ``type`` is MAV_TYPE_GCS (6),
as QGroundControl, MAVProxy and MAVSDK send, marks its link as having a
ground station; its simulation time (the ``t_us`` of the ``poll`` that
read it) is kept per link for the link-loss failsafe. Plain pymavlink
scripts send no heartbeat and so never arm that failsafe.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.links import Link, PeerId

log = logging.getLogger(__name__)

MAV_TYPE_GCS = mavlink2.MAV_TYPE_GCS
_MAX_LOGGED_ERRORS = 10


@dataclass(frozen=True, slots=True)
class Source:
    """Where a message came from: which link, which peer on it, which system."""

    link_id: int
    peer: PeerId
    sysid: int
    compid: int


Handler = Callable[[mavlink2.MAVLink_message, Source], None]


@dataclass(slots=True)
class SystemSeen:
    """Latest heartbeat of one (sysid, compid) on one link."""

    sysid: int
    compid: int
    mav_type: int
    autopilot: int
    last_heartbeat_us: int
    heartbeats: int = 0


class Router:
    """Polls links and dispatches each message to its subscribers.

    Parameters
    ----------
    source_system, source_component : int
        Our identity: used to drop echoes and filter ``target_system``.
        Links should be opened with the same ids.
    raise_callback_errors : bool
        Re-raise exceptions from handlers (tests); by default they are
        counted in ``callback_errors`` and logged (the first few), so one
        bad message cannot stop the flight loop.
    """

    def __init__(self, source_system: int = 1, source_component: int = 1, *,
                 raise_callback_errors: bool = False) -> None:
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        self.raise_callback_errors = raise_callback_errors
        self._links: dict[int, Link] = {}
        self._gcs: dict[int, bool] = {}
        self._next_id = 0
        self._subs: dict[str, list[Handler]] = defaultdict(list)
        self._all: list[Handler] = []
        self._t_us = 0
        self._sources: dict[tuple, Source] = {}
        self._systems: dict[int, dict[tuple[int, int], SystemSeen]] = {}
        self._last_gcs_hb_us: dict[int, int] = {}
        self.rx_dispatched = 0
        self.rx_echo = 0
        self.rx_not_for_us = 0
        self.callback_errors = 0

    # ---- links ------------------------------------------------------------
    def add_link(self, link: Link, *, gcs: bool = True) -> int:
        """Register ``link``; ``gcs=False`` keeps it out of broadcasts."""
        if link.signing is not None:
            for other in self._links.values():
                if other.signing is not None and other.signing.config.key == link.signing.config.key:
                    link.signing.share_streams(other.signing)  # one replay table per key
                    break
        link_id = self._next_id
        self._next_id += 1
        self._links[link_id] = link
        self._gcs[link_id] = bool(gcs)
        self._systems[link_id] = {}
        link.tlog_channel = link_id & 3
        return link_id

    def remove_link(self, link_id: int, *, close: bool = True) -> None:
        link = self._links.pop(link_id)
        del self._gcs[link_id]
        self._systems.pop(link_id, None)
        self._last_gcs_hb_us.pop(link_id, None)
        if close:
            link.close()

    def link(self, link_id: int) -> Link:
        return self._links[link_id]

    def links(self) -> dict[int, Link]:
        return dict(self._links)

    def close(self) -> None:
        for link in self._links.values():
            link.close()

    def now_us(self) -> int:
        """Simulation time (us) of the latest ``poll``; a clock for TlogWriter."""
        return self._t_us

    # ---- subscriptions ----------------------------------------------------
    def subscribe(self, msg_type: str, fn: Handler) -> None:
        """Call ``fn(msg, source)`` for every message of ``msg_type`` (e.g. 'HEARTBEAT')."""
        if not isinstance(msg_type, str) or not msg_type.isupper():
            raise ValueError(f"msg_type must be an upper-case MAVLink name, got {msg_type!r}")
        if not hasattr(mavlink2, f"MAVLINK_MSG_ID_{msg_type}"):
            raise ValueError(f"unknown MAVLink message type {msg_type!r}")
        self._subs[msg_type].append(fn)

    def subscribe_all(self, fn: Handler) -> None:
        """Call ``fn(msg, source)`` for every dispatched message."""
        self._all.append(fn)

    # ---- receive ----------------------------------------------------------
    def poll(self, t_us: int, max_bytes_per_link: int = 8192) -> int:
        """Read every link (bounded), dispatch; return messages dispatched."""
        self._t_us = int(t_us)
        n = 0
        for link_id, link in self._links.items():
            link.advance_time(self._t_us)
            for peer, msg in link.poll(max_bytes_per_link):
                if self._dispatch(link_id, peer, msg):
                    n += 1
        return n

    def _source(self, link_id: int, peer: PeerId, sysid: int, compid: int) -> Source:
        key = (link_id, peer, sysid, compid)
        src = self._sources.get(key)
        if src is None:
            if len(self._sources) > 4096:  # spoofed ids must not grow this forever
                self._sources.clear()
            src = self._sources[key] = Source(link_id, peer, sysid, compid)
        return src

    def _dispatch(self, link_id: int, peer: PeerId, msg) -> bool:
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if sysid == self.source_system and compid == self.source_component:
            self.rx_echo += 1
            return False
        target = getattr(msg, "target_system", 0)
        if target and target != self.source_system:
            self.rx_not_for_us += 1
            return False
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            self._heartbeat(link_id, msg, sysid, compid)
        src = self._source(link_id, peer, sysid, compid)
        for fn in self._subs.get(mtype, ()):
            self._call(fn, msg, src)
        for fn in self._all:
            self._call(fn, msg, src)
        self.rx_dispatched += 1
        return True

    def _call(self, fn: Handler, msg, src: Source) -> None:
        try:
            fn(msg, src)
        except Exception:
            if self.raise_callback_errors:
                raise
            self.callback_errors += 1
            if self.callback_errors <= _MAX_LOGGED_ERRORS:
                log.exception("handler %r failed on %s from %s", fn, msg.get_type(), src)

    def _heartbeat(self, link_id: int, msg, sysid: int, compid: int) -> None:
        systems = self._systems[link_id]
        seen = systems.get((sysid, compid))
        if seen is None:
            if len(systems) >= 64:
                systems.pop(next(iter(systems)))
            seen = systems[(sysid, compid)] = SystemSeen(sysid, compid, msg.type,
                                                         msg.autopilot, self._t_us)
        seen.mav_type, seen.autopilot = msg.type, msg.autopilot
        seen.last_heartbeat_us = self._t_us
        seen.heartbeats += 1
        if msg.type == MAV_TYPE_GCS:
            self._last_gcs_hb_us[link_id] = self._t_us

    # ---- ground-station presence ------------------------------------------
    def gcs_heartbeat_seen(self, link_id: int | None = None) -> bool:
        """True once a GCS heartbeat arrived on ``link_id`` (None = any link)."""
        if link_id is None:
            return bool(self._last_gcs_hb_us)
        return link_id in self._last_gcs_hb_us

    def last_gcs_heartbeat_us(self, link_id: int | None = None) -> int | None:
        """Sim time (us) of the latest GCS heartbeat on ``link_id`` (None = any)."""
        if link_id is None:
            return max(self._last_gcs_hb_us.values(), default=None)
        return self._last_gcs_hb_us.get(link_id)

    def systems(self, link_id: int) -> list[SystemSeen]:
        """Systems whose heartbeats were seen on ``link_id``."""
        return list(self._systems.get(link_id, {}).values())

    # ---- send -------------------------------------------------------------
    def send(self, msg: mavlink2.MAVLink_message, to: Source | None = None) -> int:
        """Send to the peer ``to`` came from, or (None) to every GCS link's peers.

        Returns the number of peers the message was handed to.
        """
        if to is not None:
            link = self._links.get(to.link_id)
            return link.send(msg, peer=to.peer) if link is not None else 0
        n = 0
        for link_id, link in self._links.items():
            if self._gcs[link_id]:
                n += link.send(msg)
        return n

    def hold(self) -> list[Link]:
        """:meth:`Link.hold` on every link (see :meth:`Link.batch`); returns them for :meth:`release`."""
        held = list(self._links.values())
        for link in held:
            link.hold()
        return held

    def release(self, held: list[Link]) -> None:
        for link in held:
            link.release()

    def send_link(self, link_id: int, msg: mavlink2.MAVLink_message) -> int:
        """Send to every peer of one link."""
        return self._links[link_id].send(msg)
