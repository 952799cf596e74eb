"""Receive on a simulator socket by polling it a while before blocking.

In flat-out lockstep the plant and the autopilot hand every control step
back and forth, so each waits for the other twice per step, about a hundred
microseconds each time. A blocking receive on another CPU costs a
cross-CPU wake-up for each hand-over, and on a virtual machine whose idle
vCPUs halt that wake-up costs more than a step's work (tools/bench_sitl.py
measures it); both processes on one CPU avoid the wake-up but then never run
at once. Polling the socket for a bounded number of tries keeps both CPUs
awake and lets the two processes overlap: the autopilot's post-answer work
runs while the plant steps.

The budget is a count of tries, not a time: this is I/O, and the flight
does not depend on how long anything took. A wait the budget did not cover
(the peer was descheduled, or the run is paced slower than the budget)
halves the budget, so a paced 1x run stops spending CPU on polls within a
few steps; every :data:`PROBE_EVERY`-th wait tries the full budget again so
a run that speeds up gets it back.
"""

from __future__ import annotations

import socket

__all__ = ["PROBE_EVERY", "SpinWait"]

PROBE_EVERY = 64  # waits between full-budget tries once the budget has shrunk
_MIN_SPINS = 8


class SpinWait:
    """``recv`` on a connected socket: up to ``max_spins`` non-blocking tries, then block.

    Parameters
    ----------
    max_spins : int
        Non-blocking tries before a blocking receive (about 1 us each);
        0 = always block at once.
    """

    def __init__(self, max_spins: int) -> None:
        if max_spins < 0:
            raise ValueError(f"max_spins must be >= 0, got {max_spins!r}")
        self.max_spins = int(max_spins)
        self.budget = self.max_spins
        self._waits = 0
        self.spun = 0  # waits the polling covered (for benchmarks and tests)
        self.blocked = 0  # waits that ended in a blocking receive

    def recv(self, sock: socket.socket, bufsize: int = 65536) -> bytes:
        """What ``sock`` has (``b""`` at end of stream); raises what ``sock.recv`` raises."""
        if self.max_spins:
            self._waits += 1
            tries = self.max_spins if self._waits % PROBE_EVERY == 0 else self.budget
            flags = socket.MSG_DONTWAIT
            for _ in range(tries):
                try:
                    data = sock.recv(bufsize, flags)
                except BlockingIOError:
                    continue
                self.budget = self.max_spins
                self.spun += 1
                return data
            self.budget = max(_MIN_SPINS, self.budget // 2)
            self.blocked += 1
        return sock.recv(bufsize)
