"""UDP link backend: ``udpout`` (send to one target) and ``udpin`` (listen, many peers).

Never blocks: a full socket buffer drops the datagram. Inside
:meth:`Link.batch` a peer's frames are coalesced into datagrams of at most
:attr:`UdpLink.DATAGRAM_MAX` bytes.
"""

from __future__ import annotations

import errno
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.links import Address, Link, Peer, PeerId, resolve

_UDP_MAX = 65535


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
