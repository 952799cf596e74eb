"""Mission execution: the stored mission flown item by item.

:class:`MissionExecutor` runs the stored :class:`Mission` (it only reads it;
the mission protocol owns it) on a vehicle *flyer* from
:mod:`mavpilot.navigation.guidance`, AP_Mission style: each item has a start
and a verify step, DO items run at once when reached in sequence. It
reports the current seq, MISSION_STATE and the seqs completed this tick
(for MISSION_ITEM_REACHED; DO items count too, because MAVSDK decides a
mission is finished when the last seq has been reported reached).

Item parameters (MAV_CMD, common.xml): NAV_WAYPOINT param1 hold s (heli),
param2 acceptance radius m (0: NAV_WP_RAD_M); NAV_LOITER_TIME param1 s,
param3 radius; NAV_LOITER_TURNS param1 turns, param3 radius (negative:
counter-clockwise); DO_CHANGE_SPEED param2 m/s; DO_JUMP param1 target seq,
param2 repeat count (-1 forever), counted per DO_JUMP item and reset when
the mission is restarted or replaced; DO_SET_MODE param1 MAV_MODE flags
(CUSTOM_MODE_ENABLED required), param2 the custom mode number: when reached
the executor posts :attr:`MissionExecutor.mode_request` (the commander
decides; the item counts as reached and the mission moves past it, so
re-entering AUTO resumes after it, as ArduPilot does).
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.commander import status as st
from mavpilot.navigation import mission as ms
from mavpilot.navigation.flight_tasks import Climber, Lander, Returner
from mavpilot.navigation.geodesy import GeoOrigin, lla_to_ned
from mavpilot.navigation.guidance import speed_range_m_s
from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, VehicleState


class MissionExecutor:
    """Runs the mission items; see the module docstring for the item semantics."""

    def __init__(self, mission: ms.Mission, origin: GeoOrigin, flyer, lander: Lander,
                 climber: Climber, returner: Returner, params: ParamStore, heli: bool) -> None:
        self.mission, self.origin, self.f, self.p, self.heli = mission, origin, flyer, params, heli
        self.lander, self.climber, self.returner = lander, climber, returner
        self.seq = mission.current_seq
        self.state = st.MISSION_NOT_STARTED
        self._version = mission.version
        self._items = mission.items
        self._jumps: dict[int, int] = {}
        self.reached: list[int] = []
        self.speed = math.nan  # DO_CHANGE_SPEED value (NaN: the vehicle default)
        self.mode_request: int | None = None  # DO_SET_MODE reached: custom mode to ask for
        self._phase = 0
        self._target = np.zeros(3)
        self._prev = np.zeros(3)
        self._last_target: np.ndarray | None = None  # target of the last completed nav item
        self._since_us = 0
        self._item_started = False
        self._emitted = False
        self._ended_landed = False

    # -- control from the navigator ------------------------------------------
    @property
    def current_seq(self) -> int:
        """The item AUTO flies next: its own progress, or the stored current item when an
        upload or set-current came since the executor last looked (outside AUTO)."""
        return self.seq if self.mission.version == self._version else self.mission.current_seq

    def mission_state(self) -> int:
        if len(self.mission) == 0:
            return st.MISSION_NO_MISSION
        return self.state

    def _cmd(self) -> int:
        if self.state != st.MISSION_ACTIVE or self.seq >= len(self.mission):
            return -1
        return self.mission[self.seq].command

    @property
    def landing(self) -> bool:
        """A landing descent (NAV_LAND, or RTL's final phase) is running or has ended the mission."""
        cmd = self._cmd()
        return self._ended_landed or (cmd == ms.NAV_LAND and self._phase == 1) or (
            cmd == ms.NAV_RETURN_TO_LAUNCH and self.returner.phase == Returner.LAND)

    @property
    def taking_off(self) -> bool:
        return self._cmd() == ms.NAV_TAKEOFF and self._item_started and not self.climber.complete

    def restart(self, seq: int | None = None) -> None:
        """Next run starts at ``seq`` (default: the first flown item) with fresh jump counters."""
        first = self.mission.first_flown_seq()
        self.seq = first if seq is None else max(int(seq), first)
        self._jumps.clear()
        self._item_started = False
        if self.state != st.MISSION_ACTIVE:
            self.state = st.MISSION_NOT_STARTED

    def enter(self, state: VehicleState) -> None:
        """AUTO entered: resume the current item (or start over after completion)."""
        self._sync()
        if self.state == st.MISSION_COMPLETE:
            self.restart()
        if len(self.mission):
            self.seq = max(self.seq, self.mission.first_flown_seq())
            self.state = st.MISSION_ACTIVE
        self._prev = np.array(state.pos_ned_m, dtype=float)
        self._item_started = False
        self._emitted = False
        self._ended_landed = False

    def pause(self) -> None:
        if self.state == st.MISSION_ACTIVE:
            self.state = st.MISSION_PAUSED

    def _sync(self) -> None:
        """Notice uploads, clears and set-current from the mission protocol."""
        if self.mission.version == self._version:
            return
        self._version = self.mission.version
        items = self.mission.items
        if items != self._items:
            self._items = items
            self._jumps.clear()
            self._last_target = None
            if self.state == st.MISSION_COMPLETE:
                self.state = st.MISSION_NOT_STARTED
        self.seq = self.mission.current_seq
        self._item_started = False

    # -- the tick --------------------------------------------------------------
    def step(self, t_us: int, dt: float, state: VehicleState, pos_ok: bool):
        """Returns (TrajectorySetpoint, AttitudeSetpoint). Fills :attr:`reached`."""
        self.reached = []
        self._sync()
        att = AttitudeSetpoint(t_us)
        n = len(self.mission)
        if self.state != st.MISSION_ACTIVE or n == 0 or self.seq >= n:
            if self.state == st.MISSION_ACTIVE:
                self.state = st.MISSION_COMPLETE
            return self._idle(t_us, dt, state)
        # DO items run at once; bounded so a DO_JUMP loop cannot spin forever in one tick.
        for _ in range(n + 1):
            item = self.mission[self.seq]
            if item.is_nav:
                break
            if not self._do(item):
                return self._idle(t_us, dt, state)
            if self.seq >= n:
                self.state = st.MISSION_COMPLETE
                return self._idle(t_us, dt, state)
        else:
            return self._idle(t_us, dt, state)
        if not self._item_started:
            self._start(item, state, t_us)
            self._item_started = True
        sp, att, done = self._verify(item, t_us, dt, state, pos_ok)
        if done:
            if not self._emitted:
                self.reached.append(self.seq)
            # Stay landed (the commander disarms on it); the wing's RTL ends loitering instead.
            if item.command == ms.NAV_LAND or (item.command == ms.NAV_RETURN_TO_LAUNCH and self.heli):
                self._ended_landed = True
            self._prev = np.array(self._target)
            self._last_target = self._prev
            self._advance()
            if self.seq >= n:
                self.state = st.MISSION_COMPLETE
        return sp, att

    def _advance(self, to: int | None = None) -> None:
        self.seq = self.seq + 1 if to is None else to
        self._item_started = False
        self._emitted = False

    def _idle(self, t_us: int, dt: float, state: VehicleState):
        """No active item: stay landed after a landing, else hold where the mission ended."""
        if self._ended_landed:
            return self.lander.step(t_us, dt, state, True)
        if not self._item_started:
            # Hold (wing: loiter) at the last waypoint's position and altitude, as ArduCopter
            # does, rather than wherever the vehicle was when the last item completed.
            last = self._last_target
            self._target = np.array(last) if last is not None else self.f.stop_point(state)
            self._item_started = True
        return self.f.hold(t_us, dt, state, self._target), AttitudeSetpoint(t_us)

    def _do(self, item: ms.MissionItem) -> bool:
        """Execute a DO item; False when it cannot advance this tick."""
        if item.command == ms.DO_CHANGE_SPEED:
            # As the command: type 0 air / 1 ground speed (2 / 3 climb / descent rates are the
            # NAV_ parameters' job); -1 no change, -2 the default; clamped to the vehicle's range.
            kind, v = item.param1, item.param2
            if kind in (0.0, 1.0) and math.isfinite(v):
                if v == -2.0:
                    self.speed = math.nan
                elif v > 0.0:
                    lo, hi = speed_range_m_s(self.p, self.heli)
                    self.speed = min(max(float(v), lo), hi)
        elif item.command == ms.DO_SET_MODE:
            flags = int(item.param1) if math.isfinite(item.param1) else 0
            if flags & ms.MODE_FLAG_CUSTOM and math.isfinite(item.param2) and item.param2 >= 0:
                self.mode_request = int(item.param2)
        elif item.command == ms.DO_JUMP:
            target = max(int(item.param1), self.mission.first_flown_seq())
            repeat = int(item.param2)
            count = self._jumps.get(item.seq, 0)
            if 0 <= target < len(self.mission) and (repeat < 0 or count < repeat):
                self._jumps[item.seq] = count + 1
                if target == item.seq:
                    return False
                self._advance(target)
                return True
        self.reached.append(item.seq)
        self._advance()
        return True

    def _item_pos(self, item: ms.MissionItem, state: VehicleState) -> np.ndarray:
        alt = item.alt_above_home_m(self.origin.alt_m)
        if item.has_position() and item.frame != ms.FRAME_MISSION:
            ne = lla_to_ned(item.lat_deg, item.lon_deg, self.origin.alt_m, self.origin)
            return np.array([ne[0], ne[1], -alt])
        return np.array([state.pos_ned_m[0], state.pos_ned_m[1], -alt])

    def _radius(self, item: ms.MissionItem) -> tuple[float, float]:
        r = item.param3 if math.isfinite(item.param3) else 0.0
        default = self.p["NAV_CIRC_RAD_M"] if self.heli else self.p["NAV_LOIT_RAD_M"]
        return (abs(r) if r != 0 else default), (-1.0 if r < 0 else 1.0)

    def _start(self, item: ms.MissionItem, state: VehicleState, t_us: int) -> None:
        self._phase = 0
        self._since_us = t_us
        cmd = item.command
        if cmd == ms.NAV_TAKEOFF:
            alt = item.alt_above_home_m(self.origin.alt_m)
            self.climber.start(state, alt if alt > 0 else self.p["NAV_TKOFF_ALT_M"])
            self._target = self.climber.point
        elif cmd == ms.NAV_RETURN_TO_LAUNCH:
            self.returner.start(state)
            self._target = np.array([0.0, 0.0, -self.p["NAV_RTL_ALT_M"]])
        elif cmd == ms.NAV_LAND:
            self._target = self._item_pos(item, state)
            if not self.heli:
                # The lander flies the whole approach: a straight final through the item's
                # point down to the ground at the item's altitude (no point: straight ahead).
                self._phase = 1
                positioned = item.has_position() and item.frame != ms.FRAME_MISSION
                self.lander.start(state, self._target if positioned else None)
                return
            self._target[2] = state.pos_ned_m[2]  # approach at the current altitude
            if not item.has_position():
                self._phase = 1
                self.lander.start(state, self._target)
        else:
            self._target = self._item_pos(item, state)
            if cmd == ms.NAV_LOITER_TURNS and not self.heli:
                radius, direction = self._radius(item)
                self.f.orbit_start(state, self._target, radius, direction)
                self._phase = 1

    def _verify(self, item: ms.MissionItem, t_us: int, dt: float, state: VehicleState, pos_ok: bool):
        """Fly the item; returns (sp, att, done)."""
        cmd, p = item.command, self.p
        att = AttitudeSetpoint(t_us)
        if cmd == ms.NAV_TAKEOFF:
            sp = self.climber.step(t_us, dt, state)
            return sp, att, self.climber.complete
        if cmd == ms.NAV_RETURN_TO_LAUNCH:
            sp, att = self.returner.step(t_us, dt, state, pos_ok)
            return sp, att, self.returner.done
        if cmd == ms.NAV_LAND:
            if self._phase == 0:
                sp = self.f.goto(t_us, dt, state, self._target, self.speed)
                if self.f.reached(state, self._target, p["NAV_WP_RAD_M"], self._prev):
                    self._phase = 1
                    self.lander.start(state, self._target)
                return sp, att, False
            sp, att = self.lander.step(t_us, dt, state, pos_ok)
            return sp, att, self.lander.landed
        if cmd == ms.NAV_LOITER_TURNS:
            radius, direction = self._radius(item)
            if self._phase == 0:  # heli: join the circle at its nearest point first
                entry = self.f.orbit_entry(self._target, radius, state.pos_ned_m)
                sp = self.f.goto(t_us, dt, state, entry, self.speed)
                if self.f.reached(state, entry, p["NAV_WP_RAD_M"]):
                    self.f.orbit_start(state, self._target, radius, direction)
                    self._phase = 1
                return sp, att, False
            speed = p["NAV_CIRC_M_S"] if self.heli else self.speed
            sp = self.f.orbit(t_us, dt, state, speed)
            turns = item.param1 if math.isfinite(item.param1) else 0.0
            return sp, att, self.f.swept_rad >= turns * 2.0 * math.pi
        # NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM: fly there, then hold / loiter.
        if self._phase == 0:
            radius = item.param2 if cmd == ms.NAV_WAYPOINT and item.param2 > 0 else p["NAV_WP_RAD_M"]
            sp = self.f.goto(t_us, dt, state, self._target, self.speed)
            if self.f.reached(state, self._target, radius, self._prev):
                self._phase, self._since_us = 1, t_us
                if cmd == ms.NAV_WAYPOINT:
                    hold = item.param1 if self.heli and math.isfinite(item.param1) else 0.0
                    if hold <= 0:
                        return sp, att, True
                    self.reached.append(item.seq)  # reached on arrival, advance after the hold
                    self._emitted = True
                else:
                    if cmd == ms.NAV_LOITER_UNLIM:  # never completes: report the arrival
                        self.reached.append(item.seq)
                        self._emitted = True
                    if not self.heli:
                        radius, direction = self._radius(item)
                        self.f.orbit_start(state, self._target, radius, direction)
            return sp, att, False
        if self.heli or cmd == ms.NAV_WAYPOINT:
            sp = self.f.hold(t_us, dt, state, self._target)
        else:
            sp = self.f.orbit(t_us, dt, state, self.speed)
        elapsed = (t_us - self._since_us) * 1e-6
        if cmd == ms.NAV_WAYPOINT:
            return sp, att, elapsed >= item.param1
        if cmd == ms.NAV_LOITER_TIME:
            return sp, att, elapsed >= item.param1
        return sp, att, False  # NAV_LOITER_UNLIM never completes
