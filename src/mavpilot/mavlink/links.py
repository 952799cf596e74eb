"""MAVLink links: one interface over UDP, TCP and serial, chosen by address.

Addresses (MAVProxy syntax)
---------------------------
``udpout:HOST:PORT`` or bare ``HOST:PORT``
    send to HOST:PORT from an ephemeral port; replies come back to it.
``udpin:ADDR:PORT`` (also ``udp:``)
    listen; every address that sends a valid packet becomes a peer.
``tcp:HOST:PORT``
    client; reconnects with a back-off counted in polls.
``tcpin:ADDR:PORT``
    server; each accepted connection is its own peer.
``serial:DEVICE:BAUD``
    pyserial; reopens the device after it disappears (USB unplug).

A ``scheme://`` spelling (MAVSDK style) is accepted too.

Every link packs and parses with pymavlink's MAVLink 2 ``ardupilotmega``
dialect; each peer has its own parser, so interleaved TCP clients or UDP
senders cannot corrupt each other's frames. Nothing here blocks or reads
a clock: ``poll`` parses less than ``2 * max_bytes`` per call (the
budget, plus at most one UDP datagram, itself cut to ``max_bytes``), so a
flood cannot starve the control loop, and
reconnect back-off is counted in ``poll`` calls.

Peer ids: UDP -> ``(host, port)`` of the remote socket; tcpin -> ``(host,
port)`` of the accepted connection; tcp client -> ``(host, port)`` of the
server; serial -> the device path.

This module holds the interface (:class:`Link`), addresses and
:func:`open_link`; the backends are :mod:`.links_udp` and
:mod:`.links_stream` (TCP, serial).
"""

from __future__ import annotations

import socket
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Hashable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.signing import LinkSigning, SigningConfig, as_config, make_mav
from mavpilot.mavlink.tlog import TlogWriter

PeerId = Hashable
_MAX_BAUD = 20_000_000


@dataclass(slots=True)
class LinkStats:
    """Counters of one link since it was opened."""

    rx_bytes: int = 0
    rx_msgs: int = 0
    rx_bad: int = 0  # bad CRC, bad prefix, wrong length, bad flags
    rx_unknown: int = 0  # valid frame of a message id not in the dialect
    rx_signing_rejected: int = 0  # unsigned, badly signed or replayed
    tx_msgs: int = 0  # messages packed (one per send call that reached a peer)
    tx_bytes: int = 0
    tx_dropped: int = 0  # per peer: not connected, buffer full, socket error
    connects: int = 0  # successful (re)connects / accepted clients
    disconnects: int = 0
    errors: int = 0  # socket/device errors seen

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Peer:
    """One remote end: its own parser, and for streams a bounded out-buffer."""

    __slots__ = ("key", "parser", "valid", "last_rx_poll", "out", "sock")

    def __init__(self, key: PeerId, parser: mavlink2.MAVLink, sock=None) -> None:
        self.key = key
        self.parser = parser
        self.valid = False  # has sent at least one valid packet
        self.last_rx_poll = 0
        self.out = bytearray()
        self.sock = sock


@dataclass(frozen=True, slots=True)
class Address:
    """A parsed link address: ``kind`` in udpout/udpin/tcp/tcpin/serial."""

    kind: str
    host: str  # host, bind address or serial device
    port: int  # port or baud rate

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


_KINDS = {"udpout": "udpout", "udpin": "udpin", "udp": "udpin", "tcp": "tcp",
          "tcpin": "tcpin", "serial": "serial"}


def parse_address(address: str) -> Address:
    """Parse a link address; raise ValueError naming what is wrong."""
    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"link address must be a non-empty string, got {address!r}")
    text = address.strip().replace("://", ":", 1)
    parts = text.split(":")
    if len(parts) == 2 and parts[0].lower() in _KINDS:
        raise ValueError(f"link address {address!r}: expected {parts[0]}:"
                         f"{'DEVICE:BAUD' if parts[0].lower() == 'serial' else 'HOST:PORT'}")
    if len(parts) == 2:
        kind, rest = ("serial" if text.startswith("/") else "udpout"), text
    else:
        kind, rest = parts[0].lower(), text.split(":", 1)[1]
        if kind not in _KINDS:
            raise ValueError(f"link address {address!r}: unknown scheme {parts[0]!r} "
                             f"(use udpout, udpin, tcp, tcpin, serial or HOST:PORT)")
        kind = _KINDS[kind]
    host, sep, num = rest.rpartition(":")
    what = "baud rate" if kind == "serial" else "port"
    if not sep or not host:
        raise ValueError(f"link address {address!r}: expected {kind}:"
                         f"{'DEVICE:BAUD' if kind == 'serial' else 'HOST:PORT'}")
    try:
        value = int(num)
    except ValueError:
        raise ValueError(f"link address {address!r}: {what} {num!r} is not an integer") from None
    if kind == "serial":
        if not 0 < value <= _MAX_BAUD:
            raise ValueError(f"link address {address!r}: baud rate must be 1..{_MAX_BAUD}")
    else:
        listen = kind in ("udpin", "tcpin")
        if not (0 if listen else 1) <= value <= 65535:
            raise ValueError(f"link address {address!r}: port {value} out of range")
    return Address(kind, host, value)


def resolve(host: str, port: int) -> tuple[str, int]:
    """IPv4 (host, port); ValueError if the host does not resolve."""
    try:
        return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][:2]
    except socket.gaierror as exc:
        raise ValueError(f"cannot resolve host {host!r}: {exc}") from None


class Link:
    """Base of every link backend. Subclasses implement the transport hooks.

    Parameters
    ----------
    name : str
        The address it was opened with.
    source_system, source_component : int
        Our MAVLink identity in packets sent on this link.
    signing : SigningConfig, key path, key bytes or None
        MAVLink 2 signing for this link (see :mod:`.signing`).
    tlog : TlogWriter or None
        Log every packet sent and every valid packet received.
    """

    def __init__(self, name: str, *, source_system: int = 1, source_component: int = 1,
                 signing: SigningConfig | str | Path | bytes | None = None,
                 tlog: TlogWriter | None = None) -> None:
        if not (1 <= source_system <= 255 and 0 <= source_component <= 255):
            raise ValueError(f"bad source ids {source_system}/{source_component}")
        self.name = name
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        cfg = as_config(signing)
        self.signing: LinkSigning | None = LinkSigning(cfg) if cfg is not None else None
        self.tlog = tlog
        self.tlog_channel = 0  # low timestamp bits in the tlog (Router sets link_id & 3)
        self.stats = LinkStats()
        self._packer = make_mav(self.source_system, self.source_component, self.signing)
        self._poll_count = 0
        self._closed = False
        self._batching = 0

    # ---- public API -------------------------------------------------------
    @property
    def closed(self) -> bool:
        return self._closed

    def new_parser(self) -> mavlink2.MAVLink:
        return make_mav(self.source_system, self.source_component, self.signing)

    def poll(self, max_bytes: int = 8192) -> list[tuple[PeerId, mavlink2.MAVLink_message]]:
        """Read at most ``max_bytes`` (non-blocking); return (peer, message) pairs."""
        if self._closed:
            return []
        self._poll_count += 1
        out: list[tuple[PeerId, mavlink2.MAVLink_message]] = []
        self._poll(max(int(max_bytes), 1), out)
        return out

    def send(self, msg: mavlink2.MAVLink_message, peer: PeerId | None = None) -> int:
        """Pack ``msg`` once and send it to ``peer`` (None = every peer).

        Returns the number of peers it was handed to; never blocks.
        """
        if self._closed:
            return 0
        targets = self._targets(peer)
        if not targets:
            self.stats.tx_dropped += 1
            return 0
        buf = msg.pack(self._packer)
        self._packer.seq = (self._packer.seq + 1) & 0xFF
        self.stats.tx_msgs += 1
        if self.tlog is not None:
            self.tlog.write(buf, self.tlog_channel)
        sent = 0
        for p in targets:
            if self._queue(p, buf) if self._batching else self._write(p, buf):
                sent += 1
                self.stats.tx_bytes += len(buf)
            else:
                self.stats.tx_dropped += 1
        return sent

    @contextmanager
    def batch(self):
        """Hold what is sent inside the block and hand it over at its end.

        A UDP peer then gets one datagram of frames (up to
        :attr:`DATAGRAM_MAX` bytes each) instead of one per message, a
        stream one write: the receiver wakes once per control tick, not
        once per message. Order per peer is kept. Nested blocks flush at
        the outermost end.
        """
        self.hold()
        try:
            yield self
        finally:
            self.release()

    def hold(self) -> None:
        """Start holding sent frames (what :meth:`batch` does; pairs with :meth:`release`)."""
        self._batching += 1

    def release(self) -> None:
        """End one :meth:`hold`; the outermost release flushes."""
        self._batching -= 1
        if not self._batching:
            self.flush()

    def flush(self) -> None:
        """Hand every peer's held frames to the transport now."""
        if self._closed:
            return
        for p in self._targets(None):
            if p.out and not self._send_out(p):
                self.stats.tx_dropped += 1

    def peers(self) -> list[PeerId]:
        """Peers that outgoing messages currently reach."""
        return [p.key for p in self._targets(None)]

    def advance_time(self, t_us: int) -> None:
        """Tell the link the simulation time (used by signing's sim-time option)."""
        if self.signing is not None:
            self.signing.advance(t_us)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name} peers={len(self.peers())}>"

    # ---- shared helpers ---------------------------------------------------
    def _feed(self, peer: Peer, data: bytes, out: list) -> None:
        """Parse a block of bytes from ``peer``; append good messages to ``out``."""
        self.stats.rx_bytes += len(data)
        msgs = peer.parser.parse_buffer(data)
        if not msgs:
            return
        stats = self.stats
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA":
                if m.reason == "Invalid signature":
                    stats.rx_signing_rejected += 1
                else:
                    stats.rx_bad += 1
                continue
            if t.startswith("UNKNOWN_"):
                stats.rx_unknown += 1
                continue
            stats.rx_msgs += 1
            peer.valid = True
            peer.last_rx_poll = self._poll_count
            if self.tlog is not None:
                self.tlog.write(m.get_msgbuf(), self.tlog_channel)
            out.append((peer.key, m))

    # ---- backend hooks ----------------------------------------------------
    def _poll(self, max_bytes: int, out: list) -> None:
        raise NotImplementedError

    def _targets(self, peer: PeerId | None) -> list[Peer]:
        raise NotImplementedError

    def _write(self, peer: Peer, buf: bytes) -> bool:
        raise NotImplementedError

    def _queue(self, peer: Peer, buf: bytes) -> bool:
        """Hold ``buf`` for ``peer`` until :meth:`flush` (inside :meth:`batch`)."""
        raise NotImplementedError

    def _send_out(self, peer: Peer) -> bool:
        """Send what :meth:`_queue` held for ``peer``; False if it was lost."""
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError


def open_link(address: str, *, source_system: int = 1, source_component: int = 1,
              signing: SigningConfig | str | Path | bytes | None = None,
              tlog: TlogWriter | None = None, **options) -> Link:
    """Open a link from an address string (see the module docstring).

    Extra keyword ``options`` go to the backend (e.g. ``max_peers`` for
    udpin/tcpin, ``max_backoff_polls`` for tcp/serial). Raises ValueError
    for a malformed address and OSError if a socket cannot be bound.
    """
    addr = parse_address(address)
    kw = dict(source_system=source_system, source_component=source_component,
              signing=signing, tlog=tlog, **options)
    if addr.kind in ("udpin", "udpout"):
        from mavpilot.mavlink.links_udp import UdpLink  # backends live apart, importing this base

        return UdpLink(addr, **kw)
    from mavpilot.mavlink import links_stream

    if addr.kind == "tcp":
        return links_stream.TcpClientLink(addr, **kw)
    if addr.kind == "tcpin":
        return links_stream.TcpServerLink(addr, **kw)
    return links_stream.SerialLink(addr, **kw)
