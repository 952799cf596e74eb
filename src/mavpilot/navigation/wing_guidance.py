"""Wing lateral guidance: the point to fly toward, the L1 / circle lateral acceleration, the bank for it.

:class:`WingFlyer` hands the elevon law the point to fly *toward* (it turns
bearing into heading commands and takes altitude from the down component)
and, to orbit, a carrot that runs ahead of the vehicle on the circle. With
each it computes a lateral-acceleration demand (L1 law on the leg, or the
circle's centripetal term plus a radial PD) and the coordinated-turn bank
for it, :attr:`WingFlyer.roll_ff_rad` = atan(a_lat / g), which the
navigator hands the law as ``AttitudeSetpoint.roll_rad`` (bank feed-forward).

Take-off and landing fly fixed lines (ArduPlane-like): :meth:`WingFlyer.climb_out`
holds the line along the ground track captured when the climb starts, and a landing
(:meth:`WingFlyer.land_start`, then :meth:`WingFlyer.descend`) flies a straight final
through the land point on the NAV_LAND_SLOPE glide path (first flying out to the start
of the final when too high for it; :mod:`mavpilot.navigation.wing_landing`), flares at
NAV_FLARE_ALT_M by slowing to
NAV_ASPD_MIN (the pitch-up trades speed for height) on a slow sink, and keeps going
straight along the line past the land point until it touches down.

Conventions as in :mod:`mavpilot.navigation.guidance` (NED metres about
home, m/s, rad; orbit ``direction`` +1 clockwise seen from above).
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.navigation.guidance import (TWO_PI, bearing_rad, horiz_dist_m, loiter_carrot, passed_point,
                                          wrap_pi)
from mavpilot.navigation.wing_landing import Approach, clip_lead_m, glide_alt_target_m
from mavpilot.params import ParamStore
from mavpilot.topics import NAN3, TrajectorySetpoint, VehicleState

G_M_S2 = 9.80665
_FF_MAX_RAD = math.radians(80.0)  # atan of a huge demand; the law clips to its roll limit

def line_carrot(pos_ned: np.ndarray, origin_ned: np.ndarray, dir_ne: np.ndarray,
                ahead_m: float) -> np.ndarray:
    """The point ``ahead_m`` beyond the vehicle's foot on the line (2-D, NED m).

    The line runs from ``origin_ned`` along the unit vector ``dir_ne`` (north,
    east) without end; the foot is never behind the origin.
    """
    o = np.asarray(origin_ned[:2], dtype=float)
    along = max(float((np.asarray(pos_ned[:2], dtype=float) - o) @ dir_ne), 0.0)
    return o + dir_ne * (along + ahead_m)


def turn_radius_m(speed_m_s: float, bank_rad: float) -> float:
    """Radius (m) of a coordinated level turn at ``speed_m_s`` and bank ``bank_rad`` (inf at 0)."""
    t = math.tan(abs(bank_rad))
    return speed_m_s * speed_m_s / (G_M_S2 * t) if t > 1e-9 else math.inf


def l1_distance_m(speed_m_s: float, period_s: float) -> float:
    """L1 distance for a track period: the L1 law's cross-track loop has wn = sqrt(2) V / L1."""
    return period_s * max(speed_m_s, 1.0) / (math.pi * math.sqrt(2.0))


def l1_aim_point(pos_ned: np.ndarray, start_ned: np.ndarray, end_ned: np.ndarray,
                 l1_m: float) -> np.ndarray:
    """The point of the leg start->end ``l1_m`` from the vehicle, ahead (2-D, NED m).

    Farther than ``l1_m`` from the line: the foot of the perpendicular (fly
    back to it). Past the end of the leg, or a leg under 1 m: ``end``.
    """
    end = np.asarray(end_ned[:2], dtype=float)
    track = end - np.asarray(start_ned[:2], dtype=float)
    length = float(np.hypot(*track))
    if length < 1.0:
        return end
    t = track / length
    rel = np.asarray(pos_ned[:2], dtype=float) - start_ned[:2]
    along = float(rel @ t)
    xtrack = float(rel[0] * t[1] - rel[1] * t[0])
    ahead = math.sqrt(l1_m * l1_m - xtrack * xtrack) if abs(xtrack) < l1_m else 0.0
    aim = along + ahead
    return end if aim >= length else np.asarray(start_ned[:2], dtype=float) + t * aim


def l1_accel_m_s2(pos_ned: np.ndarray, vel_ned: np.ndarray, aim_ned: np.ndarray, l1_m: float) -> float:
    """L1 lateral acceleration (m/s/s, right positive) toward ``aim``: 2 V^2 sin(eta) / L.

    ``eta`` is the angle from the ground velocity to the line of sight,
    beyond +-90 deg held at +-90 (full turn toward the aim); ``L`` is the
    distance to the aim, at least ``l1_m``. Zero below 1 m/s ground speed.
    """
    vn, ve = float(vel_ned[0]), float(vel_ned[1])
    v2 = vn * vn + ve * ve
    if not v2 >= 1.0:
        return 0.0
    dn, de = float(aim_ned[0] - pos_ned[0]), float(aim_ned[1] - pos_ned[1])
    eta = wrap_pi(math.atan2(de, dn) - math.atan2(ve, vn))
    eta = max(-0.5 * math.pi, min(0.5 * math.pi, eta))
    return 2.0 * v2 * math.sin(eta) / max(math.hypot(dn, de), l1_m, 1.0)


def circle_accel_m_s2(pos_ned: np.ndarray, vel_ned: np.ndarray, center_ned: np.ndarray,
                      radius_m: float, direction: float, omega_rad_s: float) -> float:
    """Lateral acceleration (m/s/s, right positive) that holds a circle.

    ``direction * (v_t^2 / max(d, R/2) + w^2 (d - R) + sqrt(2) w v_r)``: the
    centripetal term at the tangential speed ``v_t`` (only when going the
    right way round) plus a PD (natural frequency ``omega_rad_s``, damping
    0.707) on the radial error ``d - R`` and radial speed ``v_r``.
    """
    rel = np.asarray(pos_ned[:2], dtype=float) - center_ned[:2]
    d = float(np.hypot(*rel))
    if d < 1e-3 or not all(math.isfinite(float(x)) for x in vel_ned[:2]):
        return 0.0
    u = rel / d
    v = np.asarray(vel_ned[:2], dtype=float)
    v_r = float(v @ u)
    v_t = direction * float(-v[0] * u[1] + v[1] * u[0])  # along the clockwise tangent, signed
    centripetal = max(v_t, 0.0) ** 2 / max(d, 0.5 * radius_m)
    pd = omega_rad_s * omega_rad_s * (d - radius_m) + math.sqrt(2.0) * omega_rad_s * v_r
    return direction * (centripetal + pd)


class WingFlyer:
    """Fixed-wing guidance: points to fly toward, carrots on loiter circles, bank feed-forward.

    Every position setpoint also sets :attr:`roll_ff_rad`, the bank (rad,
    right positive) of its lateral-acceleration demand, clipped to +-80 deg
    (the law clips it to its roll limit); :meth:`heading_alt` sets 0.
    Legs run from the previous ``goto`` target (the vehicle after a reset
    or an orbit) to the current one, as the law's line following does.
    """

    def __init__(self, params: ParamStore) -> None:
        self.p = params
        self.airspeed_m_s = params["NAV_ASPD_CRUISE"]
        self._orbit_center = np.zeros(3)
        self._orbit_radius = 1.0
        self._orbit_asked = 1.0  # the radius requested (the flown one may be larger)
        self._orbit_dir = 1.0
        self._last_bearing = math.nan
        self.swept_rad = 0.0
        self._leg: tuple[np.ndarray, np.ndarray] | None = None
        self.roll_ff_rad = 0.0
        self.lat_accel_m_s2 = 0.0
        self._climb_line: tuple[np.ndarray, np.ndarray] | None = None  # (origin NED m, unit N/E)
        self.approach: Approach | None = None

    def reset(self, state: VehicleState, pos_ned_m: np.ndarray | None = None) -> None:
        """Restart guidance from the vehicle; the landing approach in progress is kept."""
        self._last_bearing = math.nan
        self._leg = None
        self._climb_line = None  # the next climb-out captures its line afresh

    def stop_point(self, state: VehicleState) -> np.ndarray:
        return np.array(state.pos_ned_m, dtype=float)

    def _sp(self, t_us: int, pos, airspeed: float = math.nan, yaw: float = math.nan) -> TrajectorySetpoint:
        asp = self.airspeed_m_s if not math.isfinite(airspeed) else airspeed
        return TrajectorySetpoint(t_us, np.array(pos, dtype=float), NAN3, yaw, math.nan, asp)

    # -- lateral acceleration -> bank ------------------------------------------
    def _ground_vel(self, state: VehicleState) -> np.ndarray:
        """Ground velocity (NED m/s); cruise airspeed along the heading without a valid one."""
        v = np.asarray(state.vel_ned_m_s[:2], dtype=float)
        if state.velocity_valid and np.all(np.isfinite(v)):
            return v
        yaw = float(state.euler_rad[2])
        if not math.isfinite(yaw):
            return np.zeros(2)
        return self.airspeed_m_s * np.array([math.cos(yaw), math.sin(yaw)])

    def _set_accel(self, a_m_s2: float) -> None:
        a = a_m_s2 if math.isfinite(a_m_s2) else 0.0
        self.lat_accel_m_s2 = a
        self.roll_ff_rad = max(-_FF_MAX_RAD, min(_FF_MAX_RAD, math.atan(a / G_M_S2)))

    def _l1_m(self, vel: np.ndarray) -> float:
        return l1_distance_m(float(np.hypot(*vel)), self.p["NAV_L1_PERIOD"])

    def _l1_leg(self, state: VehicleState, start_ned: np.ndarray, end_ned: np.ndarray) -> None:
        """Feed-forward: the L1 law on the leg start -> end (the vehicle's position finite)."""
        vel = self._ground_vel(state)
        l1 = self._l1_m(vel)
        aim = l1_aim_point(state.pos_ned_m, start_ned, end_ned, l1)
        self._set_accel(l1_accel_m_s2(state.pos_ned_m, vel, aim, l1))

    # -- primitives -------------------------------------------------------------
    def goto(self, t_us: int, dt: float, state: VehicleState, target: np.ndarray,
             speed: float = math.nan, climb: float = math.nan) -> TrajectorySetpoint:
        """Fly toward ``target``; the feed-forward is the L1 law on the leg to it."""
        tgt = np.asarray(target, dtype=float)
        if np.all(np.isfinite(tgt[:2])) and np.all(np.isfinite(state.pos_ned_m[:2])):
            if self._leg is None or horiz_dist_m(self._leg[1], tgt) > 1e-3:
                start = self._leg[1] if self._leg is not None else np.array(state.pos_ned_m, dtype=float)
                self._leg = (start, tgt.copy())
            self._l1_leg(state, *self._leg)
        else:
            self._set_accel(0.0)
        return self._sp(t_us, tgt, speed)

    def reached(self, state: VehicleState, target: np.ndarray, radius_m: float,
                prev: np.ndarray | None = None) -> bool:
        """Inside the acceptance radius, or past the waypoint along the track (no orbiting)."""
        if horiz_dist_m(state.pos_ned_m, target) <= radius_m:
            return True
        return prev is not None and horiz_dist_m(prev, target) > radius_m \
            and passed_point(prev, target, state.pos_ned_m)

    def loiter_radius_m(self, radius_m: float, speed_m_s: float = math.nan) -> float:
        """The radius flown for a requested one: at least the turn at NAV_LOIT_BANK (if set)."""
        bank = self.p["NAV_LOIT_BANK"]
        v = speed_m_s if math.isfinite(speed_m_s) else self.airspeed_m_s
        r = max(radius_m, 1.0)
        return max(r, turn_radius_m(v, math.radians(bank))) if bank > 0 else r

    def hold(self, t_us: int, dt: float, state: VehicleState, point: np.ndarray,
             speed: float = math.nan) -> TrajectorySetpoint:
        """Loiter over ``point`` at airspeed ``speed`` (NaN: the cruise airspeed)."""
        if horiz_dist_m(point, self._orbit_center) > 1e-3 or self._orbit_asked != self.p["NAV_LOIT_RAD_M"]:
            self.orbit_start(state, point, self.p["NAV_LOIT_RAD_M"], self.p["NAV_LOIT_DIR"])
        self._orbit_center[2] = point[2]
        return self.orbit(t_us, dt, state, speed)

    def orbit_start(self, state: VehicleState, center: np.ndarray, radius_m: float, direction: float) -> None:
        self._orbit_center = np.array(center, dtype=float)
        self._orbit_asked = radius_m
        self._orbit_radius = self.loiter_radius_m(radius_m)
        self._orbit_dir = 1.0 if direction >= 0 else -1.0
        self._last_bearing = math.nan
        self.swept_rad = 0.0

    def orbit(self, t_us: int, dt: float, state: VehicleState, speed: float) -> TrajectorySetpoint:
        """Carrot ahead on the circle; feed-forward: L1 capture of the carrot, then the circle law.

        The circle law (:func:`circle_accel_m_s2`) flies within R/4 of the
        circle, the L1 pursuit of the carrot beyond R/2 (the circle's PD alone
        could turn away from a far circle); between them the two blend.
        """
        c, r = self._orbit_center, self._orbit_radius
        lead = math.radians(self.p["NAV_LOIT_LEAD"])
        d = horiz_dist_m(state.pos_ned_m, c)
        if d < 1e-3:
            carrot = c + np.array([r, 0.0, 0.0])
        else:
            carrot = loiter_carrot(state.pos_ned_m, c, r, self._orbit_dir, lead)
        vel = self._ground_vel(state)
        a_circ = circle_accel_m_s2(state.pos_ned_m, vel, c, r, self._orbit_dir,
                                   TWO_PI / self.p["NAV_L1_PERIOD"])
        a_cap = l1_accel_m_s2(state.pos_ned_m, vel, carrot, self._l1_m(vel))
        # Circle law within R/4 of the circle, capture beyond R/2, blended between.
        w = min(max(4.0 * abs(d - r) / r - 1.0, 0.0), 1.0)
        self._set_accel((1.0 - w) * a_circ + w * a_cap)
        self._leg = None
        # Count turns only once on the circle (within half a radius of it).
        b = bearing_rad(c, state.pos_ned_m)
        if abs(d - r) < 0.5 * r:
            if math.isfinite(self._last_bearing):
                self.swept_rad += max(0.0, self._orbit_dir * wrap_pi(b - self._last_bearing))
            self._last_bearing = b
        else:
            self._last_bearing = math.nan
        return self._sp(t_us, carrot, speed)

    def orbit_entry(self, center: np.ndarray, radius_m: float, pos_ned_m: np.ndarray) -> np.ndarray:
        return np.array(center, dtype=float)

    def climb_out(self, t_us: int, dt: float, state: VehicleState, point: np.ndarray,
                  speed: float) -> TrajectorySetpoint:
        """Climb to ``point``'s altitude along the line the climb started on.

        The first call after :meth:`reset` captures the line: from the vehicle
        along its ground track (its heading below 5 m/s ground speed). The
        target runs NAV_CARROT_M ahead of the vehicle's foot on that line and
        the feed-forward is the L1 law on it, so a heading bias is corrected
        back onto the line instead of turning the climb (the target used to be
        re-aimed along the current heading every tick).
        """
        if self._climb_line is None:
            self._climb_line = (np.array(state.pos_ned_m, dtype=float), self._track_dir(state))
        origin, u = self._climb_line
        tgt = np.empty(3)
        tgt[:2] = line_carrot(state.pos_ned_m, origin, u, self.p["NAV_CARROT_M"])
        tgt[2] = point[2]
        self._follow_line(state, origin, tgt)
        return self._sp(t_us, tgt)

    def _track_dir(self, state: VehicleState) -> np.ndarray:
        """Unit (north, east) of the ground track; of the heading below 5 m/s ground speed."""
        v = np.asarray(state.vel_ned_m_s[:2], dtype=float)
        speed = float(np.hypot(*v)) if state.velocity_valid and np.all(np.isfinite(v)) else 0.0
        if speed >= 5.0:
            return v / speed
        yaw = float(state.euler_rad[2])
        yaw = yaw if math.isfinite(yaw) else 0.0
        return np.array([math.cos(yaw), math.sin(yaw)])

    def _follow_line(self, state: VehicleState, start_ned: np.ndarray, end_ned: np.ndarray) -> None:
        """Feed-forward: the L1 law on the leg start -> end (the law flies toward ``end``)."""
        self._leg = None  # a later goto starts its leg at the vehicle
        if not np.all(np.isfinite(state.pos_ned_m[:2])):
            self._set_accel(0.0)
            return
        self._l1_leg(state, start_ned, end_ned)

    def heading_alt(self, t_us: int, heading_rad: float, down_m: float) -> TrajectorySetpoint:
        self._set_accel(0.0)
        return self._sp(t_us, [math.nan, math.nan, down_m], yaw=heading_rad)

    def land_start(self, state: VehicleState, point: np.ndarray | None) -> None:
        """Plan the landing on ``point`` (NED m; its down is the ground there).

        ``None``: land straight ahead on the ground at home altitude. See
        :class:`Approach` for the geometry.
        """
        self.approach = Approach.plan(state, point, self._track_dir(state), self.p)
        self._leg = None

    def descend(self, t_us: int, dt: float, state: VehicleState, point: np.ndarray,
                speed: float) -> TrajectorySetpoint:
        """Fly the landing planned by :meth:`land_start` (planned here from ``point`` if not).

        Out to the start of the final when too high for the slope (holding the
        altitude), then the final: along the line through the land point and
        beyond it, the altitude target leading the glide path (see
        NAV_GLIDE_GAIN, NAV_GLIDE_KI); below NAV_FLARE_ALT_M the NAV_ASPD_MIN
        flare on a NAV_FLARE_SINK sink, until touchdown.
        """
        a = self.approach
        if a is None:
            self.land_start(state, point)
            a = self.approach
        pos = np.asarray(state.pos_ned_m, dtype=float)
        if a.phase == Approach.OUTBOUND:
            if self.reached(state, a.fix_ned, self.p["NAV_WP_RAD_M"], a.start_ned):
                a.phase = Approach.FINAL
            else:
                return self.goto(t_us, dt, state, a.fix_ned)
        tgt = np.empty(3)
        tgt[:2] = line_carrot(pos, a.fix_ned, a.dir_ne, self.p["NAV_CARROT_M"])
        self._follow_line(state, a.fix_ned, tgt)
        alt_m, ground_alt_m = -float(pos[2]), -float(a.land_ned[2])
        t_s = t_us * 1e-6
        if a.phase == Approach.FINAL and math.isfinite(alt_m) \
                and alt_m - ground_alt_m < self.p["NAV_FLARE_ALT_M"]:
            a.phase, a.flare_t_s, a.flare_alt_m = Approach.FLARE, t_s, alt_m
        if a.phase == Approach.FLARE:
            sink = self.p["NAV_FLARE_SINK"]
            path_alt = a.flare_alt_m - sink * max(t_s - a.flare_t_s, 0.0)
            airspeed = self.p["NAV_ASPD_MIN"]  # slow down: the pitch-up arrests the sink
        else:
            to_go_m = float((a.land_ned[:2] - pos[:2]) @ a.dir_ne)
            # Never above the altitude the final began at: a glide path, not a climb.
            path_alt = min(ground_alt_m + to_go_m * self.p["NAV_LAND_SLOPE"], a.top_alt_m)
            airspeed = speed
        if math.isfinite(alt_m):
            ki = self.p["NAV_GLIDE_KI"]
            a.lead_int_m = clip_lead_m(a.lead_int_m + ki * (path_alt - alt_m) * dt)
        gain = self.p["NAV_GLIDE_GAIN"]
        tgt[2] = -glide_alt_target_m(path_alt, alt_m, gain, a.lead_int_m)
        return self._sp(t_us, tgt, airspeed)
