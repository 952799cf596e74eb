"""A small seeded UDP impairment proxy: packet loss and latency on a MAVLink link.

Put it between a UDP sender and the client that listens for it, e.g. an
autopilot sending its ground-station stream to ``127.0.0.1:14550`` and a
ground station that listens on 14551 instead::

    autopilot --out udpout:127.0.0.1:14550
    python -m mavpilot.netem --listen 127.0.0.1:14550 --forward 127.0.0.1:14551 \\
        --loss 0.3 --latency-ms 200 --seed 1 --duration 600
    mavproxy.py --master udpin:127.0.0.1:14551

or from Python (tests)::

    with UdpImpairment(("127.0.0.1", 14550), ("127.0.0.1", 14551),
                       loss=0.3, latency_s=0.2, seed=1, duration_s=120) as proxy:
        ...
    print(proxy.stats)

Datagrams that reach ``listen`` are forwarded to ``forward``; the first
sender seen on ``listen`` (the autopilot's ephemeral port) is remembered,
and datagrams the client sends back reach it from ``listen``, so both ends
see an ordinary UDP peer. Each direction independently drops a datagram
with probability ``loss`` and delays the rest by ``latency_s`` plus a
uniform ``jitter_s``; with zero jitter the order is kept.

Clocks: this emulates a *network*, so its delays are wall-clock time
(``time.monotonic``), unlike flight code. In a SITL sped up N times, a
200 ms wall latency is ``N * 200`` ms of simulation time.

Bounded: at most ``max_queue`` datagrams wait per direction (more are
dropped and counted), and the proxy stops by itself after ``duration_s``
of wall time (or on :meth:`stop`). Drops come from a numpy Generator
seeded through a SeedSequence, one stream per direction, so the k-th
datagram of a direction meets the same fate in every run.
"""

from __future__ import annotations

import argparse
import heapq
import math
import select
import socket
import sys
import threading
import time
from dataclasses import dataclass, fields

import numpy as np

_UDP_MAX = 65535
TO_CLIENT, TO_SENDER = "to_client", "to_sender"


@dataclass(slots=True)
class DirectionStats:
    """Counters of one direction."""

    received: int = 0
    dropped_loss: int = 0  # dropped by the loss model
    dropped_queue: int = 0  # dropped because max_queue datagrams were waiting
    delivered: int = 0
    send_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _check_addr(name: str, addr) -> tuple[str, int]:
    try:
        host, port = addr
        port = int(port)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (host, port), got {addr!r}") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"{name} port {port} out of range")
    return str(host), port


class UdpImpairment:
    """UDP proxy with seeded loss and latency (see the module docstring).

    Parameters
    ----------
    listen : (host, port)
        Where the sender (autopilot) sends; port 0 picks a free one
        (see :attr:`listen_address`).
    forward : (host, port)
        Where the client listens.
    loss : float
        Drop probability per datagram and direction, 0..1.
    latency_s : float
        One-way delay, s of wall time, >= 0.
    jitter_s : float
        Extra uniform delay in [0, jitter_s) s; nonzero jitter can reorder.
    seed : int
        Seed of the loss and jitter draws.
    duration_s : float
        The proxy stops by itself after this much wall time (> 0).
    max_queue : int
        Most datagrams in flight per direction.
    """

    def __init__(self, listen, forward, *, loss: float = 0.3, latency_s: float = 0.2,
                 jitter_s: float = 0.0, seed: int = 0, duration_s: float = 600.0,
                 max_queue: int = 10_000) -> None:
        listen, self.forward = _check_addr("listen", listen), _check_addr("forward", forward)
        for name, v in (("latency_s", latency_s), ("jitter_s", jitter_s)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(loss) and 0.0 <= loss <= 1.0):
            raise ValueError(f"loss must be in [0, 1], got {loss!r}")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s must be finite and > 0, got {duration_s!r}")
        if int(max_queue) < 1:
            raise ValueError(f"max_queue must be >= 1, got {max_queue!r}")
        self.loss, self.latency_s, self.jitter_s = float(loss), float(latency_s), float(jitter_s)
        self.duration_s, self.max_queue = float(duration_s), int(max_queue)
        gens = np.random.SeedSequence(int(seed)).spawn(2)
        self._rng = {TO_CLIENT: np.random.default_rng(gens[0]), TO_SENDER: np.random.default_rng(gens[1])}
        self.stats = {TO_CLIENT: DirectionStats(), TO_SENDER: DirectionStats()}
        self._outer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the sender
        self._inner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the client
        try:
            self._outer.bind(listen)
            self._inner.bind((listen[0], 0))
        except OSError:
            self._outer.close()
            self._inner.close()
            raise
        for s in (self._outer, self._inner):
            s.setblocking(False)
        self.sender: tuple[str, int] | None = None  # learned from the first datagram on listen
        self._queue: list[tuple[float, int, str, bytes]] = []  # (due, n, direction, data)
        self._in_flight = {TO_CLIENT: 0, TO_SENDER: 0}
        self._n = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def listen_address(self) -> tuple[str, int]:
        return self._outer.getsockname()[:2]

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> "UdpImpairment":
        if self._thread is not None:
            raise RuntimeError("UdpImpairment already started")
        self._thread = threading.Thread(target=self._run, name="udp-impairment", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread and close the sockets (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._outer.close()
        self._inner.close()

    def __enter__(self) -> "UdpImpairment":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the loop -------------------------------------------------------------
    def _admit(self, direction: str, data: bytes, now: float) -> None:
        st, rng = self.stats[direction], self._rng[direction]
        st.received += 1
        # Draw both numbers for every datagram so the fate of datagram k never
        # depends on what happened to the others.
        u_loss, u_jitter = rng.random(2)
        if u_loss < self.loss:
            st.dropped_loss += 1
            return
        if self._in_flight[direction] >= self.max_queue:
            st.dropped_queue += 1
            return
        self._n += 1
        self._in_flight[direction] += 1
        heapq.heappush(self._queue, (now + self.latency_s + u_jitter * self.jitter_s, self._n, direction, data))

    def _deliver(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            self._in_flight[direction] -= 1
            st = self.stats[direction]
            try:
                if direction == TO_CLIENT:
                    self._inner.sendto(data, self.forward)
                elif self.sender is not None:
                    self._outer.sendto(data, self.sender)
                else:
                    st.send_errors += 1
                    continue
                st.delivered += 1
            except OSError:  # client not listening yet, buffer full: a lossy network
                st.send_errors += 1

    def _read(self, sock: socket.socket, now: float) -> None:
        for _ in range(256):  # bounded per wake-up so delivery keeps its schedule
            try:
                data, addr = sock.recvfrom(_UDP_MAX)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP errors reported late on UDP
                continue
            if sock is self._outer:
                if self.sender is None:
                    self.sender = tuple(addr[:2])
                self._admit(TO_CLIENT, data, now)
            else:
                self._admit(TO_SENDER, data, now)

    def _run(self) -> None:
        end = time.monotonic() + self.duration_s
        socks = [self._outer, self._inner]
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= end:
                break
            wait = min(0.05, end - now)
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - now))
            try:
                readable, _, _ = select.select(socks, [], [], wait)
            except (OSError, ValueError):  # sockets closed under us by stop()
                break
            now = time.monotonic()
            for s in readable:
                self._read(s, now)
            self._deliver(now)


def _addr(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mavpilot.netem", description=__doc__.splitlines()[0])
    p.add_argument("--listen", type=_addr, required=True, help="HOST:PORT the sender sends to")
    p.add_argument("--forward", type=_addr, required=True, help="HOST:PORT the client listens on")
    p.add_argument("--loss", type=float, default=0.3, help="drop probability per datagram, each way")
    p.add_argument("--latency-ms", type=float, default=200.0, help="one-way delay, wall-clock ms")
    p.add_argument("--jitter-ms", type=float, default=0.0, help="extra uniform delay, ms")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=3600.0, help="stop after this many wall seconds")
    a = p.parse_args(argv)
    try:
        proxy = UdpImpairment(a.listen, a.forward, loss=a.loss, latency_s=a.latency_ms / 1e3,
                              jitter_s=a.jitter_ms / 1e3, seed=a.seed, duration_s=a.duration)
    except (ValueError, OSError) as exc:
        print(f"netem: {exc}", file=sys.stderr)
        return 2
    proxy.start()
    print(f"netem: {a.listen[0]}:{a.listen[1]} -> {a.forward[0]}:{a.forward[1]}, loss {a.loss:g}, "
          f"latency {a.latency_ms:g} ms, seed {a.seed}", file=sys.stderr, flush=True)
    try:
        while proxy.running:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    proxy.stop()
    print(f"netem: {({k: v.as_dict() for k, v in proxy.stats.items()})}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
