"""Telemetry logs (.tlog) in the format pymavlink's mavlogdump reads.

Each record is an 8-byte big-endian timestamp in microseconds since the
Unix epoch followed by one raw MAVLink packet (``msg.get_msgbuf()``), the
format MAVProxy and QGroundControl write. As in MAVProxy, the two lowest
bits of the timestamp carry the link number (mavutil exposes it as
``msg._link``), so traffic of several links can share one file.

Timestamps are *simulation* time plus a fixed epoch, :data:`TLOG_EPOCH_US`
(2024-01-01T00:00:00Z), so logs of the same seeded run are identical and
tools still show plausible dates.

Durability: records go to the OS (``flush``) whenever ``flush_every_msgs``
records or ``flush_bytes`` bytes have accumulated, or simulation time has
advanced ``flush_interval_us`` (1 s) since the last flush. A SIGKILL loses
only what was not yet flushed, so at most about one second of simulation
time; at 100x speed-up that is about 10 ms of wall time. No wall clock is
read, and there is no fsync: a killed process does not lose what the
kernel already has, only a machine crash would.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Callable

TLOG_EPOCH_US = 1_704_067_200_000_000  # 2024-01-01T00:00:00Z in us
_TS = struct.Struct(">Q")


class TlogWriter:
    """Append-only .tlog writer clocked by simulation time.

    Parameters
    ----------
    path : str or Path
        File to create (truncated if it exists).
    clock : callable returning int
        Simulation time in microseconds, e.g. ``router.now_us``.
    epoch_us : int
        Added to simulation time to form the record timestamp (us, Unix).
    flush_every_msgs, flush_bytes, flush_interval_us : int
        Flush budgets (records, bytes, simulation us).
    """

    def __init__(self, path: str | Path, clock: Callable[[], int], *,
                 epoch_us: int = TLOG_EPOCH_US, flush_every_msgs: int = 500,
                 flush_bytes: int = 65536, flush_interval_us: int = 1_000_000) -> None:
        if not callable(clock):
            raise TypeError("clock must be a callable returning simulation time in us")
        if flush_every_msgs < 1 or flush_bytes < 1 or flush_interval_us < 1:
            raise ValueError("tlog flush budgets must be >= 1")
        self.path = Path(path)
        self._clock = clock
        self._epoch_us = int(epoch_us)
        self._f = open(self.path, "wb")
        self._flush_msgs = int(flush_every_msgs)
        self._flush_bytes = int(flush_bytes)
        self._flush_interval_us = int(flush_interval_us)
        self._pending_msgs = 0
        self._pending_bytes = 0
        self._last_flush_us = int(clock())
        self.n_records = 0
        self.n_bytes = 0

    @property
    def closed(self) -> bool:
        return self._f.closed

    def write(self, packet: bytes | bytearray, channel: int = 0) -> None:
        """Append one raw packet, stamped now, from link ``channel`` (0-3)."""
        if self._f.closed:
            return
        t_us = int(self._clock())
        stamp = ((self._epoch_us + t_us) & ~3) | (channel & 3)
        self._f.write(_TS.pack(stamp))
        self._f.write(packet)
        n = 8 + len(packet)
        self.n_records += 1
        self.n_bytes += n
        self._pending_msgs += 1
        self._pending_bytes += n
        if (self._pending_msgs >= self._flush_msgs or self._pending_bytes >= self._flush_bytes
                or t_us - self._last_flush_us >= self._flush_interval_us):
            self._flush(t_us)

    def write_message(self, msg, channel: int = 0) -> None:
        """Append a packed or received pymavlink message."""
        self.write(msg.get_msgbuf(), channel)

    def _flush(self, t_us: int) -> None:
        self._f.flush()
        self._pending_msgs = 0
        self._pending_bytes = 0
        self._last_flush_us = t_us

    def flush(self) -> None:
        """Hand everything written so far to the OS."""
        if not self._f.closed:
            self._flush(int(self._clock()))

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
