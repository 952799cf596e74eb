"""Guidance primitives: what setpoint flies to a point, holds, orbits, climbs or descends.

The navigator and the mission executor speak to one *flyer* per vehicle
(composition, not ``if vehicle ==``):

* :class:`HeliFlyer` drives a moving reference (:class:`RefTrack`) toward a
  target at a bounded speed and acceleration, with a leash so the reference
  never runs away from a lagging vehicle. The helicopter laws hover wherever
  ``pos_ned_m`` points and feed ``vel_ned_m_s`` forward.
* :class:`~mavpilot.navigation.wing_guidance.WingFlyer` (its own module:
  L1 and circle lateral guidance with a bank feed-forward) hands the
  elevon law the point to fly toward.

Heading-hold convention for the wing (FBWB/CRUISE and GPS loss): horizontal
``pos_ned_m`` NaN, down finite (altitude to hold), ``yaw_rad`` = heading.

All positions NED metres about home, speeds m/s, angles rad, ``dt`` s.
Orbit ``direction`` +1 is clockwise seen from above (ArduPilot's sign).
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.params import ParamDef, ParamStore
from mavpilot.topics import TrajectorySetpoint, VehicleState

TWO_PI = 2.0 * math.pi


def param_defs(kind: str) -> list[ParamDef]:
    """The navigator's parameters for ``kind`` (helicopter / fixed_wing)."""
    P = ParamDef
    if kind == "helicopter":
        return [
            P("NAV_SPEED_M_S", 3.0, 0.1, 15, "m/s", "horizontal speed for waypoints and guided goto"),
            P("NAV_SPEED_MAX", 10.0, 0.5, 20, "m/s", "largest speed DO_CHANGE_SPEED accepts"),
            P("NAV_ACCEL_M_S2", 1.0, 0.1, 5, "m/s/s", "reference acceleration and braking"),
            P("NAV_CLIMB_M_S", 1.0, 0.1, 5, "m/s", "climb rate"),
            P("NAV_DESC_M_S", 0.7, 0.1, 5, "m/s", "descent rate (not landing)"),
            P("NAV_LEASH_M", 3.0, 0.5, 20, "m", "the reference waits when this far ahead of the vehicle"),
            P("NAV_YAW_RATE_DS", 45.0, 1, 360, "deg/s", "yaw setpoint slew rate"),
            P("NAV_WP_RAD_M", 1.0, 0.1, 100, "m", "default waypoint acceptance radius"),
            P("NAV_ALT_ACC_M", 0.5, 0.05, 20, "m", "altitude acceptance for waypoints and takeoff"),
            P("NAV_TKOFF_ALT_M", 5.0, 0.5, 500, "m", "takeoff altitude when an item gives none"),
            P("NAV_TKOFF_M_S", 0.8, 0.1, 5, "m/s", "takeoff climb rate"),
            P("NAV_LAND_M_S", 0.5, 0.1, 3, "m/s", "final landing descent rate"),
            P("NAV_LAND_HI_M_S", 1.0, 0.1, 5, "m/s", "landing descent rate above NAV_LAND_ALT_LO"),
            P("NAV_LAND_ALT_LO", 5.0, 0.5, 100, "m", "height above home where the slow descent starts"),
            P("NAV_LAND_LEASH", 1.0, 0.2, 5, "m", "how far the landing reference may sink below the vehicle"),
            P("NAV_LDET_VZ", 0.2, 0.01, 2, "m/s", "touchdown: vertical speed below this"),
            P("NAV_LDET_S", 1.0, 0.1, 10, "s", "touchdown: for this long"),
            P("NAV_LDET_ALT_M", 1.0, 0.1, 10, "m", "touchdown without a position estimate: below this"),
            P("NAV_CIRC_RAD_M", 10.0, 1, 500, "m", "CIRCLE radius (and LOITER_TURNS default)"),
            P("NAV_CIRC_M_S", 2.0, 0.1, 10, "m/s", "CIRCLE speed along the circle"),
            P("NAV_CIRC_DIR", 1.0, -1, 1, "", "1 clockwise, -1 counter-clockwise"),
            P("NAV_CIRC_YAW", 0.0, 0, 2, "", "CIRCLE yaw: 0 face the centre, 1 along track, 2 hold"),
            P("NAV_RTL_ALT_M", 15.0, 2, 500, "m", "RTL altitude above home"),
            P("NAV_RTL_LOIT_S", 2.0, 0, 60, "s", "hover over home before landing"),
            P("NAV_GUID_TMO_S", 3.0, 0.1, 30, "s", "guided velocity / attitude target timeout (sim time)"),
            P("NAV_GUID_MAX_M", 2000.0, 10, 100000, "m", "guided targets farther than this from home are refused"),
            P("NAV_GUID_ALT_M", 1000.0, 10, 10000, "m", "guided targets higher than this above home are refused"),
        ]
    if kind == "fixed_wing":
        return [
            P("NAV_ASPD_CRUISE", 20.7, 8, 40, "m/s", "cruise airspeed (the paper's trim)"),
            P("NAV_ASPD_MIN", 12.0, 5, 40, "m/s", "smallest airspeed DO_CHANGE_SPEED accepts"),
            P("NAV_ASPD_MAX", 30.0, 8, 50, "m/s", "largest airspeed DO_CHANGE_SPEED accepts"),
            P("NAV_WP_RAD_M", 30.0, 1, 1000, "m", "default waypoint acceptance radius"),
            P("NAV_ALT_ACC_M", 5.0, 0.5, 50, "m", "altitude acceptance for takeoff"),
            P("NAV_LOIT_RAD_M", 80.0, 20, 2000, "m", "loiter radius"),
            P("NAV_LOIT_DIR", 1.0, -1, 1, "", "loiter direction: 1 clockwise, -1 counter-clockwise"),
            P("NAV_LOIT_LEAD", 30.0, 5, 90, "deg", "loiter carrot lead angle on the circle"),
            P("NAV_LOIT_BANK", 0.0, 0, 60, "deg", "loiters tighter than V^2/(g tan(this)) are "
              "flown at that radius; 0 = as asked"),
            P("NAV_L1_PERIOD", 17.0, 5, 60, "s", "L1 guidance period: L1 = period V / (pi sqrt 2); "
              "loiter radial PD at 2 pi / period"),
            P("NAV_CIRC_RAD_M", 80.0, 20, 2000, "m", "CIRCLE radius"),
            P("NAV_CIRC_DIR", 1.0, -1, 1, "", "1 clockwise, -1 counter-clockwise"),
            P("NAV_CARROT_M", 1000.0, 100, 10000, "m", "distance of straight-ahead targets (climb-out)"),
            P("NAV_TKOFF_ALT_M", 50.0, 5, 1000, "m", "TAKEOFF mode climb-out altitude above home"),
            P("NAV_LAND_SLOPE", 0.1, 0.02, 0.5, "", "landing glide slope (height per distance)"),
            # From the 2 m/s glide the flare's pitch-up takes ~2 s to bite; 4 m touches down
            # at 0.1-0.9 m/s.
            P("NAV_FLARE_ALT_M", 4.0, 0.5, 20, "m", "landing: flare below this height above the land point"),
            P("NAV_FLARE_SINK", 0.3, 0.05, 2, "m/s", "landing: altitude-target sink rate after the flare"),
            # The field C_a (altitude -> throttle, time constant ~170 s) sinks only ~0.2 m/s
            # for a 60 m error, too slow for a 2 m/s glide: the altitude target leads the glide
            # path by this times the height error (20 tracks it with both gain sets) plus the
            # error's integral (C_a's integrator needs a standing error to keep the throttle
            # falling; without it the touchdown was ~450 m long, with it ~200 m).
            P("NAV_GLIDE_GAIN", 20.0, 0, 100, "", "landing: altitude-target lead per metre above the glide path"),
            P("NAV_GLIDE_KI", 0.5, 0, 5, "1/s", "landing: altitude-target lead per metre-second above it"),
            P("NAV_LDET_VZ", 0.5, 0.01, 5, "m/s", "touchdown: vertical speed below this"),
            P("NAV_LDET_S", 1.0, 0.1, 10, "s", "touchdown: for this long"),
            P("NAV_LDET_ALT_M", 1.0, 0.1, 10, "m", "touchdown: below this height above home"),
            P("NAV_RTL_ALT_M", 100.0, 20, 1000, "m", "RTL altitude above home"),
            P("NAV_GUID_TMO_S", 3.0, 0.1, 30, "s", "guided attitude target timeout (sim time)"),
            P("NAV_GUID_MAX_M", 20000.0, 100, 200000, "m", "guided targets farther than this from home are refused"),
            P("NAV_GUID_ALT_M", 3000.0, 10, 10000, "m", "guided targets higher than this above home are refused"),
        ]
    raise ValueError(f"vehicle kind {kind!r} is not helicopter or fixed_wing")


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def bearing_rad(from_ned: np.ndarray, to_ned: np.ndarray) -> float:
    """Bearing (rad from north, clockwise) of ``to`` seen from ``from``."""
    return math.atan2(float(to_ned[1] - from_ned[1]), float(to_ned[0] - from_ned[0]))


def horiz_dist_m(a: np.ndarray, b: np.ndarray) -> float:
    return math.hypot(float(a[0] - b[0]), float(a[1] - b[1]))


def speed_range_m_s(params, heli: bool) -> tuple[float, float]:
    """(lo, hi) a speed change may ask: horizontal m/s (helicopter), airspeed m/s (wing)."""
    return (0.1, params["NAV_SPEED_MAX"]) if heli else (params["NAV_ASPD_MIN"], params["NAV_ASPD_MAX"])


def stop_point_ned(pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray, decel_m_s2: float) -> np.ndarray:
    """Where the vehicle comes to rest braking at ``decel_m_s2`` (per axis, v|v|/2a)."""
    v = np.nan_to_num(np.asarray(vel_ned_m_s, dtype=float))
    return np.asarray(pos_ned_m, dtype=float) + v * np.abs(v) / (2.0 * max(decel_m_s2, 1e-3))


def passed_point(prev_ned: np.ndarray, target_ned: np.ndarray, pos_ned: np.ndarray) -> bool:
    """True once ``pos`` is beyond the line through ``target`` normal to the track prev->target."""
    track = np.asarray(target_ned[:2], dtype=float) - prev_ned[:2]
    n = float(np.hypot(*track))
    if n < 1e-6:
        return False
    return float(np.dot(pos_ned[:2] - target_ned[:2], track)) / n > 0.0


def circle_point(center_ned: np.ndarray, radius_m: float, angle_rad: float,
                 direction: float, speed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position on a circle at bearing ``angle_rad`` from the centre and the along-circle velocity."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    pos = np.array([center_ned[0] + radius_m * c, center_ned[1] + radius_m * s, center_ned[2]])
    vel = np.array([-s, c, 0.0]) * (direction * speed_m_s)
    return pos, vel


def loiter_carrot(pos_ned: np.ndarray, center_ned: np.ndarray, radius_m: float,
                  direction: float, lead_rad: float) -> np.ndarray:
    """Carrot ``lead_rad`` ahead of the vehicle's bearing from the centre.

    It sits at radius ``radius_m / cos(lead_rad)``: a vehicle flying straight
    at it is then tangent to the circle exactly at ``radius_m`` (a carrot on
    the circle itself would settle at ``radius_m * cos(lead_rad)``), is pushed
    out when inside and pulled in when outside.
    """
    theta = bearing_rad(center_ned, pos_ned)
    p, _ = circle_point(center_ned, radius_m / math.cos(lead_rad), theta + direction * lead_rad,
                        direction, 0.0)
    return p


class RefTrack:
    """A position reference that moves toward a target at bounded speed and acceleration.

    Horizontal and vertical move separately (horizontal speed, climb and
    descent rates), each slowing to arrive at rest (v <= sqrt(2 a d)).
    """

    def __init__(self) -> None:
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self._speed_h = 0.0
        self._speed_v = 0.0

    def reset(self, pos_ned_m: np.ndarray) -> None:
        self.pos = np.array(pos_ned_m, dtype=float)
        self.vel = np.zeros(3)
        self._speed_h = self._speed_v = 0.0

    def step(self, dt: float, target: np.ndarray, speed_h: float, climb: float, desc: float,
             accel: float, vehicle_pos: np.ndarray, leash_h: float, leash_v: float) -> None:
        """Advance by ``dt`` toward ``target`` (components NaN: hold that axis)."""
        d = [0.0 if math.isnan(x) else x for x in (target[0] - self.pos[0], target[1] - self.pos[1],
                                                    target[2] - self.pos[2])]
        dh = math.hypot(d[0], d[1])
        lag_h = horiz_dist_m(self.pos, vehicle_pos)
        want = min(speed_h, math.sqrt(2.0 * accel * dh)) if lag_h < leash_h else 0.0
        self._speed_h = min(want, self._speed_h + accel * dt) if want >= self._speed_h else want
        step_h = min(self._speed_h * dt, dh)
        if dh > 1e-9:
            ux, uy = d[0] / dh, d[1] / dh
            self.pos[0] += ux * step_h
            self.pos[1] += uy * step_h
            moving = step_h < dh
            self.vel[0] = ux * self._speed_h if moving else 0.0
            self.vel[1] = uy * self._speed_h if moving else 0.0
        else:
            self.vel[:2] = 0.0
        dz = d[2]
        vmax = desc if dz > 0 else climb
        lag_v = abs(float(self.pos[2] - vehicle_pos[2]))
        want_v = min(vmax, math.sqrt(2.0 * accel * abs(dz))) if lag_v < leash_v else 0.0
        self._speed_v = min(want_v, self._speed_v + accel * dt) if want_v >= self._speed_v else want_v
        step_v = min(self._speed_v * dt, abs(dz))
        self.pos[2] += math.copysign(step_v, dz)
        self.vel[2] = math.copysign(self._speed_v, dz) if step_v < abs(dz) else 0.0

    def at(self, target: np.ndarray, tol_m: float = 0.05) -> bool:
        """Reference within ``tol_m`` of ``target`` on every commanded (non-NaN) axis."""
        return all(not abs(float(t) - float(p)) >= tol_m for t, p in zip(target, self.pos))


class HeliFlyer:
    """Helicopter guidance on a moving reference (the laws hover where it points)."""

    def __init__(self, params: ParamStore) -> None:
        self.p = params
        self.ref = RefTrack()
        self.yaw_sp = 0.0
        self.yaw_goal: float = math.nan  # NaN: hold yaw_sp
        self._orbit_center = np.zeros(3)
        self._orbit_radius = 0.0
        self._orbit_dir = 1.0
        self._orbit_angle = 0.0
        self._orbit_rate = 0.0
        self.swept_rad = 0.0

    def reset(self, state: VehicleState, pos_ned_m: np.ndarray | None = None) -> None:
        """Bumpless start: reference at ``pos_ned_m`` (default the vehicle), yaw held."""
        self.ref.reset(state.pos_ned_m if pos_ned_m is None else pos_ned_m)
        if math.isfinite(float(state.euler_rad[2])):
            self.yaw_sp = float(state.euler_rad[2])
        self.yaw_goal = math.nan

    def stop_point(self, state: VehicleState) -> np.ndarray:
        return stop_point_ned(state.pos_ned_m, state.vel_ned_m_s, self.p["NAV_ACCEL_M_S2"])

    def _yaw(self, dt: float) -> float:
        if math.isfinite(self.yaw_goal):
            err = wrap_pi(self.yaw_goal - self.yaw_sp)
            lim = math.radians(self.p["NAV_YAW_RATE_DS"]) * dt
            self.yaw_sp = wrap_pi(self.yaw_sp + max(-lim, min(lim, err)))
        return self.yaw_sp

    def _sp(self, t_us: int, dt: float, pos, vel, airspeed: float = math.nan) -> TrajectorySetpoint:
        return TrajectorySetpoint(t_us, np.array(pos, dtype=float), np.array(vel, dtype=float),
                                  self._yaw(dt), math.nan, airspeed)

    def goto(self, t_us: int, dt: float, state: VehicleState, target: np.ndarray,
             speed: float = math.nan, climb: float = math.nan) -> TrajectorySetpoint:
        """Fly the reference to ``target`` at ``speed`` horizontally (default NAV_SPEED_M_S)."""
        p = self.p
        speed = p["NAV_SPEED_M_S"] if not math.isfinite(speed) else speed
        climb = p["NAV_CLIMB_M_S"] if not math.isfinite(climb) else climb
        self.ref.step(dt, target, speed, climb, p["NAV_DESC_M_S"], p["NAV_ACCEL_M_S2"],
                      state.pos_ned_m, p["NAV_LEASH_M"], p["NAV_LEASH_M"])
        return self._sp(t_us, dt, self.ref.pos, self.ref.vel)

    def reached(self, state: VehicleState, target: np.ndarray, radius_m: float,
                prev: np.ndarray | None = None) -> bool:
        """Within ``radius_m`` horizontally and NAV_ALT_ACC_M vertically, with the reference there."""
        dz = abs(float(state.pos_ned_m[2] - target[2]))
        return (self.ref.at(target) and horiz_dist_m(state.pos_ned_m, target) <= radius_m
                and dz <= max(self.p["NAV_ALT_ACC_M"], 0.0))

    def hold(self, t_us: int, dt: float, state: VehicleState, point: np.ndarray,
             speed: float = math.nan) -> TrajectorySetpoint:
        """Hold ``point`` (``speed``: the wing's loiter airspeed; a hover has none)."""
        return self.goto(t_us, dt, state, point)

    def orbit_start(self, state: VehicleState, center: np.ndarray, radius_m: float, direction: float) -> None:
        self._orbit_center = np.array(center, dtype=float)
        self._orbit_radius = max(radius_m, 0.1)
        self._orbit_dir = 1.0 if direction >= 0 else -1.0
        if horiz_dist_m(self.ref.pos, center) > 0.1:
            self._orbit_angle = bearing_rad(center, self.ref.pos)
        else:
            self._orbit_angle = self.yaw_sp + math.pi
        self._orbit_rate = 0.0
        self.swept_rad = 0.0

    def orbit(self, t_us: int, dt: float, state: VehicleState, speed: float) -> TrajectorySetpoint:
        """Moving target on the circle, velocity feed-forward, yaw per NAV_CIRC_YAW."""
        r = self._orbit_radius
        w_goal = speed / r
        w_step = self.p["NAV_ACCEL_M_S2"] / r * dt
        self._orbit_rate = min(w_goal, self._orbit_rate + w_step)
        # The target waits for a vehicle that falls behind by more than the leash.
        if horiz_dist_m(self.ref.pos, state.pos_ned_m) < self.p["NAV_LEASH_M"]:
            dth = self._orbit_rate * dt
            self._orbit_angle = wrap_pi(self._orbit_angle + self._orbit_dir * dth)
            self.swept_rad += dth
        pos, vel = circle_point(self._orbit_center, r, self._orbit_angle, self._orbit_dir,
                                self._orbit_rate * r)
        self.ref.pos[:] = pos
        self.ref.vel[:] = vel
        mode = int(self.p["NAV_CIRC_YAW"])
        if mode == 0:
            self.yaw_goal = wrap_pi(self._orbit_angle + math.pi)
        elif mode == 1:
            self.yaw_goal = wrap_pi(self._orbit_angle + self._orbit_dir * math.pi / 2)
        return self._sp(t_us, dt, pos, vel)

    def orbit_entry(self, center: np.ndarray, radius_m: float, pos_ned_m: np.ndarray) -> np.ndarray:
        """The point of the circle nearest to ``pos_ned_m`` (where to join it)."""
        if horiz_dist_m(pos_ned_m, center) < 0.1:
            ang = 0.0
        else:
            ang = bearing_rad(center, pos_ned_m)
        p, _ = circle_point(center, radius_m, ang, 1.0, 0.0)
        return p

    def climb_out(self, t_us: int, dt: float, state: VehicleState, point: np.ndarray,
                  speed: float) -> TrajectorySetpoint:
        """Vertical climb over ``point`` (its down is the target) at ``speed``."""
        return self.goto(t_us, dt, state, point, climb=speed)

    def descend(self, t_us: int, dt: float, state: VehicleState, point: np.ndarray,
                speed: float) -> TrajectorySetpoint:
        """Hold ``point`` horizontally (NaN: hold the reference) and descend at ``speed``."""
        p = self.p
        tgt = np.array([point[0], point[1], self.ref.pos[2]], dtype=float)
        self.ref.step(dt, tgt, p["NAV_SPEED_M_S"], p["NAV_CLIMB_M_S"], speed, p["NAV_ACCEL_M_S2"],
                      state.pos_ned_m, p["NAV_LEASH_M"], p["NAV_LEASH_M"])
        # The reference sinks at the landing rate but never more than 1 m below the vehicle,
        # so a vehicle resting on the ground is pressed down gently, not wound up.
        z = min(self.ref.pos[2] + speed * dt, float(state.pos_ned_m[2]) + p["NAV_LAND_LEASH"])
        self.ref.pos[2] = z
        self.ref.vel[2] = speed
        return self._sp(t_us, dt, self.ref.pos, self.ref.vel)
