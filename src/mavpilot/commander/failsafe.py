"""Failsafe monitors: ground-station link, battery, geofence. Simulation time only.

Each monitor is a small state machine the commander calls once per tick;
the commander owns the actions (mode changes) and the announcements.

Ground-station link rule
------------------------
Ground stations send heartbeats at 1 Hz of *wall-clock* time. In a sped-up
SITL (lockstep, 100x) they arrive once per ~100 s of simulation time, so a
fixed sim-time timeout would fire spuriously, and a wall-clock timeout
would break the rule that every timer runs on simulation time. The monitor
therefore measures the GCS heartbeat period in simulation time (median of
the last :data:`GCS_PERIOD_WINDOW` intervals) and declares the link lost when
nothing has been heard from a GCS for

    max(FS_GCS_TIMEOUT_S, FS_GCS_MISSED * median heartbeat period)

seconds of simulation time. At 1x with a 1 Hz GCS that is 5 s (the
ArduPilot default); at 100x it is ~500 s of sim time, i.e. 5 missed
heartbeats either way. The failsafe is armed only once two heartbeats have
been seen (one interval measured), so plain pymavlink scripts that send no
heartbeat never trigger it. The median ignores a single long gap (a
dropped packet) and a single short one. The MAVLink layer supplies the
counts and times in :class:`GcsLinkStatus`; with several ground stations it
reports the freshest one.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mavpilot.commander.status import BatteryStatus, GcsLinkStatus

GCS_PERIOD_WINDOW = 5


class GcsLinkMonitor:
    """Decides "link lost" from :class:`GcsLinkStatus` samples (rule in the module docstring)."""

    def __init__(self) -> None:
        self._count = 0
        self._last_hb_us = -1
        self._intervals_s: deque[float] = deque(maxlen=GCS_PERIOD_WINDOW)
        self.lost = False

    @property
    def active(self) -> bool:
        """True once a heartbeat period has been measured (two heartbeats seen)."""
        return len(self._intervals_s) > 0

    @property
    def period_s(self) -> float:
        """Median measured GCS heartbeat period in simulation seconds (NaN before two)."""
        if not self._intervals_s:
            return math.nan
        return float(np.median(self._intervals_s))

    def timeout_s(self, timeout_s: float, missed: float) -> float:
        """The effective timeout in simulation seconds."""
        if not self.active:
            return timeout_s
        return max(timeout_s, missed * self.period_s)

    def update(self, t_us: int, link: GcsLinkStatus | None, timeout_s: float, missed: float) -> bool:
        """Feed one sample; returns True while the link counts as lost."""
        if link is None or not link.seen:
            self.lost = False
            return False
        if link.heartbeat_count > self._count:
            n_new = link.heartbeat_count - self._count
            if self._last_hb_us >= 0 and link.last_heartbeat_us > self._last_hb_us:
                # Several heartbeats in one tick share the interval evenly.
                self._intervals_s.append((link.last_heartbeat_us - self._last_hb_us) * 1e-6 / n_new)
            self._count = link.heartbeat_count
            self._last_hb_us = link.last_heartbeat_us
        if not self.active:
            self.lost = False
            return False
        heard_us = max(link.last_heartbeat_us, link.last_message_us)
        self.lost = (t_us - heard_us) * 1e-6 > self.timeout_s(timeout_s, missed)
        return self.lost


class BatteryMonitor:
    """Low battery: below a voltage or remaining fraction for a while, then latched."""

    def __init__(self) -> None:
        self._low_since_us: int | None = None
        self.low = False
        self.reason = ""

    def update(self, t_us: int, batt: BatteryStatus | None, low_volt_v: float,
               low_frac: float, low_time_s: float) -> bool:
        """Returns True once the battery has been low for ``low_time_s`` (latched)."""
        if self.low or batt is None:
            return self.low
        why = ""
        if low_volt_v > 0 and math.isfinite(batt.voltage_v) and batt.voltage_v < low_volt_v:
            why = f"battery {batt.voltage_v:.2f} V below {low_volt_v:.2f} V"
        elif low_frac > 0 and math.isfinite(batt.remaining_frac) and batt.remaining_frac < low_frac:
            why = f"battery {100 * batt.remaining_frac:.0f}% below {100 * low_frac:.0f}%"
        if not why:
            self._low_since_us = None
            return False
        if self._low_since_us is None:
            self._low_since_us = t_us
        if (t_us - self._low_since_us) * 1e-6 >= low_time_s:
            self.low = True
            self.reason = why
        return self.low


def fence_breach(pos_ned_m: np.ndarray, radius_m: float, alt_max_m: float) -> str:
    """Why ``pos_ned_m`` (about home) is outside the cylinder fence, or "" if inside.

    ``radius_m`` or ``alt_max_m`` of 0 disables that limit.
    """
    horiz_m = math.hypot(float(pos_ned_m[0]), float(pos_ned_m[1]))
    alt_m = -float(pos_ned_m[2])
    if radius_m > 0 and horiz_m > radius_m:
        return f"{horiz_m:.0f} m from home > {radius_m:.0f} m"
    if alt_max_m > 0 and alt_m > alt_max_m:
        return f"altitude {alt_m:.0f} m > {alt_max_m:.0f} m"
    return ""
