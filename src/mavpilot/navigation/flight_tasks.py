"""The flight tasks that modes share with missions: take-off, land and RTL.

Each is a small state machine over a vehicle *flyer* from
:mod:`mavpilot.navigation.guidance`, PX4 flight-task style: ``start`` on
entry, then one ``step`` per navigator tick returning the setpoints, with
its progress (``complete``, ``landed``, ``done``) for the navigator and the
mission executor to read. Their tunables are the ``NAV_`` parameters the
navigator declares.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, NAN3, TrajectorySetpoint, VehicleState


class Lander:
    """Land on a point and detect touchdown.

    Helicopter: descend over the point; touchdown is still after having
    descended, or still below NAV_LDET_ALT_M (terrain-independent).
    Wing: the flyer's landing approach (:class:`~mavpilot.navigation.wing_landing.Approach`:
    a straight final on the glide path, flare, roll on along the line);
    touchdown is :meth:`wing_stopped` (slower than a wing can fly) or the
    estimate's ``on_ground``, for NAV_LDET_S. "Low and level" is no
    touchdown for a wing: it flies level at 20 m/s a metre above the ground.
    """

    def __init__(self, flyer, params: ParamStore, heli: bool) -> None:
        self.f, self.p, self.heli = flyer, params, heli
        self.point = np.zeros(3)
        self.landed = False
        self._still_since_us: int | None = None
        self._descended = False

    def reset(self) -> None:
        """Forget the last landing: nothing touched down (before an approach, a new landing)."""
        self.landed = False
        self._still_since_us = None
        self._descended = False

    def start(self, state: VehicleState, point: np.ndarray | None = None) -> None:
        self.point = np.array(self.f.stop_point(state) if point is None else point, dtype=float)
        self.reset()
        self.f.reset(state)
        if not self.heli:
            self.f.land_start(state, point)

    def wing_stopped(self, state: VehicleState) -> bool:
        """Wing on the ground: under half NAV_ASPD_MIN over the ground and through the air
        (the pitot ignored without a reading) and under NAV_LDET_VZ vertically."""
        p = self.p
        v = np.asarray(state.vel_ned_m_s, dtype=float)
        if not (state.velocity_valid and np.all(np.isfinite(v))):
            return False
        slow_m_s = 0.5 * p["NAV_ASPD_MIN"]
        air = float(state.airspeed_m_s)
        return (math.hypot(v[0], v[1]) < slow_m_s and not air >= slow_m_s
                and abs(v[2]) < p["NAV_LDET_VZ"])

    def step(self, t_us: int, dt: float, state: VehicleState, pos_ok: bool):
        """Returns (TrajectorySetpoint, AttitudeSetpoint)."""
        p = self.p
        alt = -float(state.pos_ned_m[2])
        if self.heli:
            speed = p["NAV_LAND_M_S"] if alt < p["NAV_LAND_ALT_LO"] else p["NAV_LAND_HI_M_S"]
        else:
            speed = math.nan
        att = AttitudeSetpoint(t_us, 0.0, 0.0, climb_rate_m_s=-speed if self.heli else math.nan)
        if pos_ok:
            sp = self.f.descend(t_us, dt, state, self.point, speed)
            lagging = self.heli and (self.f.ref.pos[2] - state.pos_ned_m[2]) > 0.5 * p["NAV_LAND_LEASH"]
        else:
            sp = TrajectorySetpoint(t_us, NAN3, np.array([math.nan, math.nan, speed]))
            lagging = False
        if not self.heli:
            self._detect(t_us, state.on_ground or self.wing_stopped(state), p["NAV_LDET_S"])
            return sp, att
        vz = float(state.vel_ned_m_s[2])
        still = abs(vz) < p["NAV_LDET_VZ"]
        # A hovering vehicle lags the descending reference before it starts to sink:
        # "stopped while lagging" means ground only after it has been seen descending.
        self._descended = self._descended or vz > p["NAV_LDET_VZ"]
        touched = state.on_ground or (still and ((lagging and self._descended) or alt < p["NAV_LDET_ALT_M"]))
        self._detect(t_us, touched, 0.0 if state.on_ground else p["NAV_LDET_S"])  # skids down: at once
        return sp, att

    def _detect(self, t_us: int, touched: bool, for_s: float) -> None:
        """Landed once ``touched`` has held for ``for_s`` seconds."""
        if not touched:
            self._still_since_us = None
            return
        if self._still_since_us is None:
            self._still_since_us = t_us
        if (t_us - self._still_since_us) * 1e-6 >= for_s:
            self.landed = True


class Climber:
    """Takeoff: climb over the start point (heli) or straight ahead (wing) to an altitude."""

    def __init__(self, flyer, params: ParamStore, heli: bool) -> None:
        self.f, self.p, self.heli = flyer, params, heli
        self.point = np.zeros(3)
        self.complete = False
        self.just_completed = False  # set on the tick the climb ends; the navigator clears it

    def start(self, state: VehicleState, alt_above_home_m: float) -> None:
        self.point = np.array([state.pos_ned_m[0], state.pos_ned_m[1], -alt_above_home_m], dtype=float)
        self.complete = -float(state.pos_ned_m[2]) >= alt_above_home_m - self.p["NAV_ALT_ACC_M"]
        self.f.reset(state)

    def step(self, t_us: int, dt: float, state: VehicleState) -> TrajectorySetpoint:
        if self.complete:
            return self.f.hold(t_us, dt, state, self.point)
        speed = self.p["NAV_TKOFF_M_S"] if self.heli else math.nan
        sp = self.f.climb_out(t_us, dt, state, self.point, speed)
        if -float(state.pos_ned_m[2]) >= -self.point[2] - self.p["NAV_ALT_ACC_M"]:
            self.complete = self.just_completed = True
            if not self.heli:
                self.point[:2] = state.pos_ned_m[:2]  # loiter where the climb ended
        return sp


class Returner:
    """RTL: heli climbs to at least NAV_RTL_ALT_M, flies home and lands; wing flies home at NAV_RTL_ALT_M and loiters."""

    CLIMB, RETURN, LOITER, LAND = range(4)

    def __init__(self, flyer, lander: Lander, params: ParamStore, heli: bool) -> None:
        self.f, self.lander, self.p, self.heli = flyer, lander, params, heli
        self.phase = self.CLIMB
        self.done = False
        self._alt_down = 0.0
        self._climb_pt = np.zeros(3)
        self._since_us = 0

    def start(self, state: VehicleState) -> None:
        # Heli (ArduCopter): never lower than now. Wing (ArduPlane): home at RTL altitude.
        alt = max(-float(state.pos_ned_m[2]), self.p["NAV_RTL_ALT_M"]) if self.heli else self.p["NAV_RTL_ALT_M"]
        self._alt_down = -alt
        self._climb_pt = np.array([state.pos_ned_m[0], state.pos_ned_m[1], -alt])
        self.phase = self.CLIMB if self.heli else self.RETURN
        self.done = False
        self.f.reset(state)

    def step(self, t_us: int, dt: float, state: VehicleState, pos_ok: bool):
        home = np.array([0.0, 0.0, self._alt_down])
        att = AttitudeSetpoint(t_us)
        if self.phase == self.CLIMB:
            sp = self.f.goto(t_us, dt, state, self._climb_pt)
            if self.f.reached(state, self._climb_pt, self.p["NAV_WP_RAD_M"]):
                self.phase = self.RETURN
        elif self.phase == self.RETURN:
            sp = self.f.goto(t_us, dt, state, home)
            if self.f.reached(state, home, self.p["NAV_WP_RAD_M"]):
                self.phase, self._since_us = self.LOITER, t_us
                self.done = not self.heli  # the wing's RTL ends loitering over home
        elif self.phase == self.LOITER:
            sp = self.f.hold(t_us, dt, state, home)
            if self.heli and (t_us - self._since_us) * 1e-6 >= self.p["NAV_RTL_LOIT_S"]:
                self.phase = self.LAND
                self.lander.start(state, home)
        else:
            sp, att = self.lander.step(t_us, dt, state, pos_ok)
            self.done = self.lander.landed
        return sp, att
