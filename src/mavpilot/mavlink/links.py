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
"""

from __future__ import annotations

import errno
import socket
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Hashable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.signing import LinkSigning, SigningConfig, as_config, make_mav
from mavpilot.mavlink.tlog import TlogWriter

PeerId = Hashable
_UDP_MAX = 65535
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
        self._batching += 1
        try:
            yield self
        finally:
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


class UdpLink(Link):
    """UDP, either sending to one target (udpout) or listening (udpin).

    udpin keeps at most ``max_peers`` senders; when full, the one heard
    from least recently is forgotten. Only senders of at least one valid
    packet receive our traffic, so spoofed garbage cannot make us spray.
    """

    def __init__(self, addr: Address, *, max_peers: int = 16, **kw) -> None:
        super().__init__(str(addr), **kw)
        self.listen = addr.kind == "udpin"
        self.max_peers = int(max_peers)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._peers: dict[PeerId, Peer] = {}
        try:
            if self.listen:
                # No SO_REUSEADDR: a second autopilot on the same port must fail loudly.
                self._sock.bind(resolve(addr.host, addr.port))
                self._target = None
            else:
                self._target = resolve(addr.host, addr.port)
                self._sock.bind(("0.0.0.0", 0))
                p = Peer(self._target, self.new_parser())
                p.valid = True  # we send to the target before it speaks
                self._peers[self._target] = p
        except OSError as exc:
            self._sock.close()
            raise OSError(exc.errno, f"{addr}: {exc.strerror}") from None

    @property
    def local_address(self) -> tuple[str, int]:
        """(host, port) our socket is bound to (useful with port 0)."""
        return self._sock.getsockname()[:2]

    def _poll(self, max_bytes: int, out: list) -> None:
        budget = max_bytes
        while budget > 0:
            try:
                data, addr = self._sock.recvfrom(_UDP_MAX)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable reported late
                self.stats.errors += 1
                return
            if len(data) > max_bytes:
                # No MAVLink sender packs more than a few frames in a datagram:
                # parse at most max_bytes of one, so a 64 KB datagram costs no
                # more than the budget (a poll parses < 2 * max_bytes in all).
                self.stats.rx_bytes += len(data) - max_bytes
                self.stats.rx_bad += 1
                data = data[:max_bytes]
            budget -= len(data)
            peer = self._peer_for(addr)
            self._drop_partial(peer.parser)
            self._feed(peer, data, out)

    def _drop_partial(self, parser) -> None:
        """Forget a frame left incomplete by the previous datagram.

        Every MAVLink sender puts whole frames in a datagram, so such a
        fragment can never complete; kept, a garbage header claiming 255
        bytes would swallow the next valid datagrams (a stuck link after
        one bad packet).
        """
        if len(parser.buf) - parser.buf_index > 0:
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
            self.stats.rx_bad += 1

    def _peer_for(self, addr: tuple) -> Peer:
        if not self.listen:
            return self._peers[self._target]  # udpout: one peer, whoever answers
        p = self._peers.get(addr)
        if p is None:
            if len(self._peers) >= self.max_peers:
                victim = min(self._peers.values(), key=lambda q: (q.valid, q.last_rx_poll))
                del self._peers[victim.key]
            p = Peer(addr, self.new_parser())
            p.last_rx_poll = self._poll_count
            self._peers[addr] = p
        return p

    def _targets(self, peer: PeerId | None) -> list[Peer]:
        if peer is None:
            return [p for p in self._peers.values() if p.valid]
        p = self._peers.get(peer)
        return [p] if p is not None else []

    DATAGRAM_MAX = 1400  # coalesced frames per datagram: inside an Ethernet MTU, so no IP fragments

    def _queue(self, peer: Peer, buf: bytes) -> bool:
        if peer.out and len(peer.out) + len(buf) > self.DATAGRAM_MAX:
            if not self._send_out(peer):
                self.stats.tx_dropped += 1
        peer.out += buf
        return True

    def _send_out(self, peer: Peer) -> bool:
        data = bytes(peer.out)
        peer.out.clear()
        return self._write(peer, data)

    def _write(self, peer: Peer, buf: bytes) -> bool:
        try:
            self._sock.sendto(buf, peer.key)
            return True
        except (BlockingIOError, InterruptedError):
            return False  # socket buffer full: drop, never block
        except OSError as exc:
            if exc.errno not in (errno.ECONNREFUSED, errno.ENETUNREACH, errno.EHOSTUNREACH):
                self.stats.errors += 1
            return False

    def _close(self) -> None:
        self._sock.close()
        self._peers.clear()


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
        return UdpLink(addr, **kw)
    from mavpilot.mavlink import links_stream  # stream backends live apart

    if addr.kind == "tcp":
        return links_stream.TcpClientLink(addr, **kw)
    if addr.kind == "tcpin":
        return links_stream.TcpServerLink(addr, **kw)
    return links_stream.SerialLink(addr, **kw)
