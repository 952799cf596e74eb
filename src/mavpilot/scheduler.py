"""Multi-rate scheduling on simulation time.

Nothing here reads a wall clock: a task is due when simulation time has
reached its next release, so the same sensor stream gives the same
sequence of task runs at any speed-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


class RateDivider:
    """Says when a loop of ``rate_hz`` is due, given simulation time in us.

    The first call is always due; later releases are on the grid
    ``t0 + k * period`` so jitter in the caller does not accumulate.
    ``dt_s`` is the loop's nominal period, the ``dt`` its controller was
    designed for.
    """

    __slots__ = ("rate_hz", "period_us", "_next_us")

    def __init__(self, rate_hz: float) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate must be positive, got {rate_hz}")
        self.rate_hz = float(rate_hz)
        self.period_us = int(round(1e6 / rate_hz))
        self._next_us: int | None = None

    @property
    def dt_s(self) -> float:
        return self.period_us * 1e-6

    def due(self, t_us: int) -> bool:
        # Half a microsecond-rounding tolerance: 30 Hz periods are not integer us.
        if self._next_us is None:
            self._next_us = t_us + self.period_us
            return True
        if t_us + 1 >= self._next_us:
            self._next_us += self.period_us
            if self._next_us <= t_us:  # fell behind (time jump): resynchronise
                self._next_us = t_us + self.period_us
            return True
        return False

    def reset(self) -> None:
        self._next_us = None


@dataclass
class _Task:
    name: str
    divider: RateDivider
    fn: Callable[[int], None]


class Scheduler:
    """Runs registered tasks, each at its own rate, in registration order."""

    def __init__(self) -> None:
        self._tasks: list[_Task] = []

    def add(self, name: str, rate_hz: float, fn: Callable[[int], None]) -> None:
        self._tasks.append(_Task(name, RateDivider(rate_hz), fn))

    def tick(self, t_us: int) -> None:
        for task in self._tasks:
            if task.divider.due(t_us):
                task.fn(t_us)

    def rates(self) -> dict[str, float]:
        return {t.name: t.divider.rate_hz for t in self._tasks}
