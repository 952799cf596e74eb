"""Vehicle tracks and the fleet clock: what the formation knows, in vehicle time.

Every vehicle reports its own ``time_boot_ms``; the vehicles of one SITL
team run at the same speed-up but booted at different moments. The fleet
clock aligns each vehicle's clock to the others when it is first heard
(``offset = fleet_now - t_vehicle``) and then reads

    fleet_now = max over vehicles of (latest t_vehicle + offset)

so it advances at simulation speed, whatever the speed-up, as long as any
vehicle talks. A vehicle's age is ``fleet_now - (its latest t + offset)``:
a silent vehicle ages in the time of the others. A clock that jumps back
(a reboot) is re-aligned. :class:`FormationHeading` follows the leader's
track's heading at a pace the followers can fly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mavpilot.navigation.guidance import wrap_pi

_MAX_EXTRAP_S = 1.0  # dead-reckon at most this far past a sample


class FleetClock:
    """Common time base (s) built from the vehicles' own clocks (see module docstring)."""

    def __init__(self) -> None:
        self._offset_s: dict[int, float] = {}
        self._last_s: dict[int, float] = {}
        self.now_s = math.nan

    def observe(self, sysid: int, t_vehicle_s: float) -> float:
        """Record a vehicle time stamp; returns it on the fleet clock (s)."""
        if not math.isfinite(t_vehicle_s):
            raise ValueError(f"vehicle {sysid}: time stamp is not finite ({t_vehicle_s!r})")
        last = self._last_s.get(sysid)
        if last is None or t_vehicle_s < last - 1.0:  # first sample, or the vehicle rebooted
            self._offset_s[sysid] = (0.0 if math.isnan(self.now_s) else self.now_s) - t_vehicle_s
            self._last_s[sysid] = t_vehicle_s
        else:
            self._last_s[sysid] = max(last, t_vehicle_s)  # a late, reordered sample ages nothing
        t_fleet = t_vehicle_s + self._offset_s[sysid]
        if math.isnan(self.now_s) or t_fleet > self.now_s:
            self.now_s = t_fleet
        return t_fleet

    def latest_s(self, sysid: int) -> float:
        """The vehicle's latest time stamp on the fleet clock (NaN if never heard)."""
        if sysid not in self._last_s:
            return math.nan
        return self._last_s[sysid] + self._offset_s[sysid]

    def age_s(self, sysid: int) -> float:
        """Fleet time since the vehicle's latest time stamp (inf if never heard)."""
        if sysid not in self._last_s:
            return math.inf
        return self.now_s - (self._last_s[sysid] + self._offset_s[sysid])


@dataclass
class Track:
    """Latest reported (and, in SITL, true) kinematics of one vehicle, NED about the common origin.

    ``t_s`` and ``truth_t_s`` are fleet times of the samples.
    """

    sysid: int
    t_s: float = math.nan
    pos_ned_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    vel_ned_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = math.nan
    yaw_rate_rad_s: float = 0.0
    truth_t_s: float = math.nan
    truth_pos_ned_m: np.ndarray | None = None
    truth_vel_ned_m_s: np.ndarray | None = None

    @property
    def known(self) -> bool:
        return math.isfinite(self.t_s)

    def position_at(self, t_s: float, truth: bool = False) -> np.ndarray:
        """Position (NED, m) dead-reckoned to fleet time ``t_s`` (at most 1 s ahead)."""
        if truth and self.truth_pos_ned_m is not None:
            dt = min(max(t_s - self.truth_t_s, 0.0), _MAX_EXTRAP_S)
            return self.truth_pos_ned_m + self.truth_vel_ned_m_s * dt
        dt = min(max(t_s - self.t_s, 0.0), _MAX_EXTRAP_S)
        return self.pos_ned_m + self.vel_ned_m_s * dt

    def yaw_at(self, t_s: float) -> float:
        """Heading (rad) extrapolated with the reported yaw rate (at most 1 s ahead)."""
        dt = min(max(t_s - self.t_s, 0.0), _MAX_EXTRAP_S)
        return self.yaw_rad + self.yaw_rate_rad_s * dt


class FormationHeading:
    """Formation heading (rad from north), the frame of heading offsets, following the leader's.

    It follows the leader's heading with its yaw rate fed forward, closing
    the rest with time constant ``tc_s`` (FORM_YAW_TC_S), at no more than the
    caller's limit (FORM_YAW_RATE_DS, and no faster than keeps the outermost
    slot within FORM_SPD_MAX: leader speed + rate x reach), so a leader that
    snaps round (a CIRCLE entry, a waypoint corner) turns the formation at a
    pace the followers can fly. A leader turning faster than that (a tight
    circle in the heading frame) is followed in heading with a lag. Before the
    first :meth:`advance` it is the leader's heading.
    """

    __slots__ = ("yaw_rad", "t_s", "rate_rad_s")

    def __init__(self) -> None:
        self.yaw_rad = math.nan  # at fleet time t_s
        self.t_s = math.nan
        self.rate_rad_s = 0.0  # held until the next advance

    def restart(self, yaw_rad: float, t_s: float) -> None:
        """Set the heading (rad) at fleet time ``t_s`` (s), not turning."""
        self.yaw_rad, self.t_s, self.rate_rad_s = float(yaw_rad), float(t_s), 0.0

    @staticmethod
    def leader_yaw(leader: Track, t_s: float) -> float:
        """The leader's heading (rad) at fleet time ``t_s``; north while it reported none."""
        if not math.isfinite(leader.yaw_rad):
            return 0.0
        return leader.yaw_at(t_s) if math.isfinite(t_s) else leader.yaw_rad

    def at(self, t_s: float, leader: Track) -> float:
        """Formation heading (rad from north) at fleet time ``t_s``."""
        if math.isnan(self.yaw_rad):
            return self.leader_yaw(leader, t_s)
        dt = min(max(t_s - self.t_s, 0.0), 1.0) if math.isfinite(t_s - self.t_s) else 0.0
        return wrap_pi(self.yaw_rad + self.rate_rad_s * dt)

    def rate(self, leader: Track) -> float:
        """Formation yaw rate (rad/s): the held one, or the leader's before the first advance."""
        return self.rate_rad_s if math.isfinite(self.yaw_rad) else leader.yaw_rate_rad_s

    def advance(self, t_s: float, leader: Track, tc_s: float, rate_max_rad_s: float) -> None:
        """Step to fleet time ``t_s`` (s) and choose the rate (rad/s) held until the next step."""
        if math.isnan(self.yaw_rad):
            self.yaw_rad, self.t_s = self.leader_yaw(leader, t_s), t_s
            self.rate_rad_s = leader.yaw_rate_rad_s if math.isfinite(leader.yaw_rad) else 0.0
            return
        self.yaw_rad, self.t_s = self.at(t_s, leader), t_s
        err = wrap_pi(self.leader_yaw(leader, t_s) - self.yaw_rad)
        ff = leader.yaw_rate_rad_s if math.isfinite(leader.yaw_rad) else 0.0
        self.rate_rad_s = min(max(ff + err / tc_s, -rate_max_rad_s), rate_max_rad_s)


def check_vec3(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return arr
