"""Test doubles the MAVLink service tests share: a recording sender, a router pump, wire()."""

from __future__ import annotations

import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.router import Source

GCS = Source(0, ("127.0.0.1", 14550), 255, 190)  # a ground station on link 0


class Rec:
    """Recording sender (a service's ``send(msg, to)``): keeps the (msg, to) pairs in ``out``."""

    def __init__(self):
        self.out = []

    def __call__(self, msg, to):
        self.out.append((msg, to))

    def of(self, mtype):
        return [(m, to) for m, to in self.out if m.get_type() == mtype]


def wire(msg, sysid=255, compid=190):
    """Pack as a ground station would and parse back (what the router delivers)."""
    buf = msg.pack(mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid))
    return mavlink2.MAVLink(None).parse_buffer(buf)[0]


class Pump:
    """Polls a Router in a thread (with ``ticks(t_us)`` after each poll), a fake simulation
    clock advancing 20 ms a poll; a ``with`` block runs it, and closes the router at its end."""

    def __init__(self, router, *ticks):
        self.router, self.ticks, self.t_us = router, ticks, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.router.poll(self.t_us)
            for fn in self.ticks:
                fn(self.t_us)
            self.t_us += 20_000
            time.sleep(0.001)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5)
        self.router.close()
