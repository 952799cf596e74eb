"""Byte-stream link backends: TCP client, TCP server and serial (pyserial).

Writes never block: what the kernel does not take at once waits in the
peer's out-buffer (at most ``max_tx_buffer`` bytes; a message that does
not fit is dropped whole, so the stream never carries half a frame).
Reconnection (TCP client, serial) waits 1, 2, 4, ... up to
``max_backoff_polls`` ``poll`` calls between attempts: no clock, no sleep.
"""

from __future__ import annotations

import errno
import os
import select
import socket

import serial

from mavpilot.mavlink.links import Address, Link, Peer, PeerId, resolve

_RECV_MAX = 65536
_INPROGRESS = (errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EALREADY, errno.EINTR)


class Backoff:
    """Counts polls between reconnect attempts (doubling, capped)."""

    __slots__ = ("max_polls", "_next", "_wait")

    def __init__(self, max_polls: int) -> None:
        if max_polls < 1:
            raise ValueError("max_backoff_polls must be >= 1")
        self.max_polls = int(max_polls)
        self._next = 1
        self._wait = 0

    def due(self) -> bool:
        """Call once per poll while disconnected: True when to try again."""
        if self._wait > 0:
            self._wait -= 1
            return False
        return True

    def failed(self) -> None:
        self._wait = self._next
        self._next = min(self._next * 2, self.max_polls)

    def succeeded(self) -> None:
        self._next = 1
        self._wait = 0


class _StreamLink(Link):
    """Shared out-buffer and read-loop logic for byte streams."""

    def __init__(self, name: str, *, max_tx_buffer: int = 65536, **kw) -> None:
        super().__init__(name, **kw)
        self.max_tx_buffer = int(max_tx_buffer)

    def _raw_send(self, peer: Peer, data) -> int:
        raise NotImplementedError

    def _raw_recv(self, peer: Peer, n: int) -> bytes:
        raise NotImplementedError

    def _lost(self, peer: Peer) -> None:
        raise NotImplementedError

    def _hung_up(self, peer: Peer) -> bool:
        """After an empty read: True if the other end is gone (TCP: always)."""
        return True

    def _flush_out(self, peer: Peer) -> bool:
        """Push pending bytes; False if the peer was lost."""
        if not peer.out:
            return True
        try:
            n = self._raw_send(peer, peer.out)
        except (BlockingIOError, InterruptedError):
            return True
        except OSError:
            self.stats.errors += 1
            self._lost(peer)
            return False
        del peer.out[:n]
        return True

    def _write(self, peer: Peer, buf: bytes) -> bool:
        if peer.out and not self._flush_out(peer):
            return False
        if len(peer.out) + len(buf) > self.max_tx_buffer:
            return False
        if peer.out:
            peer.out += buf
            return True
        try:
            n = self._raw_send(peer, buf)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            self.stats.errors += 1
            self._lost(peer)
            return False
        if n < len(buf):
            peer.out += buf[n:]
        return True

    def _queue(self, peer: Peer, buf: bytes) -> bool:
        if len(peer.out) + len(buf) > self.max_tx_buffer:
            return False
        peer.out += buf
        return True

    def _send_out(self, peer: Peer) -> bool:
        return self._flush_out(peer)

    def _read_peer(self, peer: Peer, budget: int, out: list) -> int:
        """Read up to ``budget`` bytes from ``peer``; return bytes consumed."""
        used = 0
        if not self._flush_out(peer):
            return 0
        while used < budget:
            try:
                data = self._raw_recv(peer, min(budget - used, _RECV_MAX))
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.stats.errors += 1
                self._lost(peer)
                break
            if not data:
                if self._hung_up(peer):
                    self._lost(peer)
                break
            used += len(data)
            self._feed(peer, data, out)
        return used


class TcpClientLink(_StreamLink):
    """``tcp:HOST:PORT``: connects without blocking, reconnects on loss."""

    def __init__(self, addr: Address, *, max_backoff_polls: int = 64,
                 connect_timeout_polls: int = 1000, **kw) -> None:
        super().__init__(str(addr), **kw)
        self._target = resolve(addr.host, addr.port)
        self._backoff = Backoff(max_backoff_polls)
        self._connect_timeout = int(connect_timeout_polls)
        self._sock: socket.socket | None = None
        self._connecting_polls = 0
        self._peer: Peer | None = None
        self._start_connect()

    @property
    def connected(self) -> bool:
        return self._peer is not None

    def _start_connect(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        err = s.connect_ex(self._target)
        self._sock = s
        self._connecting_polls = 0
        if err == 0:
            self._established()
        elif err not in _INPROGRESS:
            self._fail()

    def _established(self) -> None:
        self._peer = Peer(self._target, self.new_parser(), self._sock)
        self._backoff.succeeded()
        self.stats.connects += 1

    def _fail(self) -> None:
        if self._sock is not None:
            self._sock.close()
        self._sock = None
        self._backoff.failed()

    def _lost(self, peer: Peer) -> None:
        if self._peer is peer:
            self._peer = None
            self.stats.disconnects += 1
            self._fail()

    def _poll(self, max_bytes: int, out: list) -> None:
        if self._peer is None:
            if self._sock is None:
                if self._backoff.due():
                    self._start_connect()
            else:  # connect in progress
                _, w, _ = select.select([], [self._sock], [], 0)
                if w:
                    if self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR) == 0:
                        self._established()
                    else:
                        self._fail()
                else:
                    self._connecting_polls += 1
                    if self._connecting_polls > self._connect_timeout:
                        self._fail()
        if self._peer is not None:
            self._read_peer(self._peer, max_bytes, out)

    def _raw_send(self, peer: Peer, data) -> int:
        return peer.sock.send(data)

    def _raw_recv(self, peer: Peer, n: int) -> bytes:
        return peer.sock.recv(n)

    def _targets(self, peer: PeerId | None) -> list[Peer]:
        p = self._peer
        if p is None or (peer is not None and peer != p.key):
            return []
        return [p]

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close()
        self._sock = None
        self._peer = None


class TcpServerLink(_StreamLink):
    """``tcpin:ADDR:PORT``: accepts up to ``max_peers`` clients, each a peer.

    New clients are looked for on every poll, by a zero-timeout ``poll`` of
    the listening socket (0.3 us; a failed ``accept`` raises and costs ~8
    times that).
    """

    def __init__(self, addr: Address, *, max_peers: int = 16, accepts_per_poll: int = 4, **kw) -> None:
        super().__init__(str(addr), **kw)
        self.max_peers = int(max_peers)
        self._accepts_per_poll = int(accepts_per_poll)
        self._lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._lsock.bind(resolve(addr.host, addr.port))
            self._lsock.listen(8)
        except OSError as exc:
            self._lsock.close()
            raise OSError(exc.errno, f"{addr}: {exc.strerror}") from None
        self._lsock.setblocking(False)
        self._pending = select.poll()  # readable listener = a client waits in the backlog
        self._pending.register(self._lsock, select.POLLIN)
        self._peers: dict[PeerId, Peer] = {}
        self._rr = 0  # round-robin start so one chatty client cannot hog the budget

    @property
    def local_address(self) -> tuple[str, int]:
        return self._lsock.getsockname()[:2]

    def _accept(self) -> None:
        for _ in range(self._accepts_per_poll):
            try:
                conn, addr = self._lsock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.stats.errors += 1
                return
            if len(self._peers) >= self.max_peers:
                conn.close()
                self.stats.errors += 1
                continue
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            key = tuple(addr[:2])
            self._peers[key] = Peer(key, self.new_parser(), conn)
            self.stats.connects += 1

    def _poll(self, max_bytes: int, out: list) -> None:
        if self._pending.poll(0):
            self._accept()
        peers = list(self._peers.values())
        if not peers:
            return
        self._rr = (self._rr + 1) % len(peers)
        budget = max_bytes
        for p in peers[self._rr:] + peers[:self._rr]:
            if budget <= 0:
                break
            budget -= self._read_peer(p, budget, out)

    def _lost(self, peer: Peer) -> None:
        if self._peers.pop(peer.key, None) is not None:
            peer.sock.close()
            self.stats.disconnects += 1

    def _raw_send(self, peer: Peer, data) -> int:
        return peer.sock.send(data)

    def _raw_recv(self, peer: Peer, n: int) -> bytes:
        return peer.sock.recv(n)

    def _targets(self, peer: PeerId | None) -> list[Peer]:
        if peer is None:
            return list(self._peers.values())
        p = self._peers.get(peer)
        return [p] if p is not None else []

    def _close(self) -> None:
        for p in self._peers.values():
            p.sock.close()
        self._peers.clear()
        self._lsock.close()


class SerialLink(_StreamLink):
    """``serial:DEVICE:BAUD`` through pyserial, reopened after an unplug.

    pyserial opens and configures the port (raw mode, baud); reads and
    writes then go straight to its non-blocking descriptor in blocks, so
    a hang-up (EIO, or end-of-file on a pty whose master closed) is seen
    at once and the link starts reopening the device path.
    """

    def __init__(self, addr: Address, *, max_backoff_polls: int = 64, **kw) -> None:
        super().__init__(str(addr), **kw)
        self.device = addr.host
        self.baud = int(addr.port)
        self._backoff = Backoff(max_backoff_polls)
        self._ser: serial.Serial | None = None
        self._peer: Peer | None = None
        self._open()

    @property
    def connected(self) -> bool:
        return self._peer is not None

    def _open(self) -> None:
        try:
            ser = serial.Serial(self.device, self.baud, timeout=0, write_timeout=0)
        except (ValueError, OverflowError) as exc:  # bad baud rate: a configuration error, not an unplug
            raise ValueError(f"{self.name}: {exc}") from None
        except (serial.SerialException, OSError):
            self.stats.errors += 1
            self._backoff.failed()
            return
        self._ser = ser
        self._peer = Peer(self.device, self.new_parser(), ser.fileno())
        self._backoff.succeeded()
        self.stats.connects += 1

    def _lost(self, peer: Peer) -> None:
        if self._peer is peer:
            self._peer = None
            self.stats.disconnects += 1
            try:
                self._ser.close()
            except (serial.SerialException, OSError):
                pass
            self._ser = None
            self._backoff.failed()

    def _poll(self, max_bytes: int, out: list) -> None:
        if self._peer is None and self._backoff.due():
            self._open()
        if self._peer is not None:
            self._read_peer(self._peer, max_bytes, out)

    def _hung_up(self, peer: Peer) -> bool:
        # A raw tty (VMIN=0) reads empty when idle; empty *and* readable is a hang-up.
        r, _, _ = select.select([peer.sock], [], [], 0)
        return bool(r)

    def _raw_send(self, peer: Peer, data) -> int:
        return os.write(peer.sock, data)

    def _raw_recv(self, peer: Peer, n: int) -> bytes:
        return os.read(peer.sock, n)

    def _targets(self, peer: PeerId | None) -> list[Peer]:
        p = self._peer
        if p is None or (peer is not None and peer != p.key):
            return []
        return [p]

    def _close(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except (serial.SerialException, OSError):
                pass
        self._ser = None
        self._peer = None
