"""GUIDED: what an external client commands, as a flight task the navigator runs.

A guided target (SET_POSITION_TARGET_*, MISSION_ITEM current=2,
DO_REPOSITION) is one of:

* ``goto``: a full position, flown by the flyer's goto (the wing arrives,
  then loiters there);
* ``direct``: any mix of position and velocity per axis, passed straight to
  the law; an axis with neither holds where the reference is;
* ``takeoff``: NAV_TAKEOFF's climb (:class:`~mavpilot.navigation.flight_tasks.Climber`);
* ``attitude``: SET_ATTITUDE_TARGET in the helicopter's GUIDED
  (ArduCopter's guided angle control): no position loop at all;
* ``hold``: the point GUIDED was entered at, or where a target timed out.

Velocity and attitude targets time out after NAV_GUID_TMO_S of simulation
time (ArduCopter's GUID_TIMEOUT): the vehicle stops and holds where it is.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.params import ParamStore
from mavpilot.topics import NAN3, TrajectorySetpoint, VehicleState


class GuidedTask:
    """The GUIDED target state machine over a vehicle flyer (see the module docstring)."""

    def __init__(self, flyer, climber, params: ParamStore, heli: bool) -> None:
        self.f, self.climber, self.p, self.heli = flyer, climber, params, heli
        self.kind = "hold"  # hold | goto | direct | takeoff | attitude
        self.hold_pt: np.ndarray | None = None
        self._pos = NAN3
        self._vel = NAN3
        self._yaw_rate = math.nan
        self._t_us = 0

    def enter(self, hold_pt: np.ndarray | None) -> None:
        """GUIDED (or any mode) entered: hold ``hold_pt`` until a target comes."""
        self.kind, self.hold_pt = "hold", hold_pt

    def start_takeoff(self) -> None:
        self.kind = "takeoff"

    def start_attitude(self) -> None:
        self.kind = "attitude"

    def set_target(self, pos_ned_m, vel_ned_m_s, yaw_rad: float, yaw_rate_rad_s: float, t_us: int,
                   ref_ned_m: np.ndarray) -> tuple[bool, str]:
        """New target; NaN components (or None) are not commanded. ``ref_ned_m`` is where
        the reference is now (uncommanded axes hold it)."""
        pos = np.full(3, np.nan) if pos_ned_m is None else np.array(pos_ned_m, dtype=float).reshape(3)
        vel = np.full(3, np.nan) if vel_ned_m_s is None else np.array(vel_ned_m_s, dtype=float).reshape(3)
        if np.any(np.isinf(pos)) or np.any(np.isinf(vel)) or math.isinf(yaw_rad) or math.isinf(yaw_rate_rad_s):
            return False, "guided target has infinite components"
        has_pos, has_vel = np.isfinite(pos), np.isfinite(vel)
        p = self.p
        if has_pos[:2].all() and math.hypot(pos[0], pos[1]) > p["NAV_GUID_MAX_M"]:
            return False, f"guided target {math.hypot(pos[0], pos[1]):.0f} m from home > NAV_GUID_MAX_M"
        if has_pos[2] and not -100.0 <= -pos[2] <= p["NAV_GUID_ALT_M"]:
            return False, f"guided target altitude {-pos[2]:.0f} m outside -100..NAV_GUID_ALT_M"
        if self.heli and has_vel.any() and float(np.linalg.norm(np.where(has_vel, vel, 0.0))) > p["NAV_SPEED_MAX"]:
            return False, "guided velocity above NAV_SPEED_MAX"
        if not has_pos.any() and not has_vel.any() and not math.isfinite(yaw_rad) \
                and not math.isfinite(yaw_rate_rad_s):
            return False, "guided target commands nothing"
        if not self.heli:
            if not has_pos[:2].all() or has_vel.any():
                return False, "the wing takes guided position targets only"
            if not has_pos[2]:  # altitude not given: keep the one the wing is at
                if not math.isfinite(float(ref_ned_m[2])):
                    return False, "no altitude estimate to keep: give the target's altitude"
                pos[2] = ref_ned_m[2]
                has_pos = np.isfinite(pos)
        if has_pos.all() and not has_vel.any():
            self.kind, self._pos, self._vel = "goto", pos, NAN3
        elif not has_pos.any() and not has_vel.any():
            self.kind = "goto" if self.kind == "goto" else "direct"
            self._pos = self._pos if self.kind == "goto" else ref_ned_m
            self._vel = NAN3
        else:
            # Axes with neither position nor velocity hold where the reference is now.
            self.kind = "direct"
            self._pos = np.where(has_pos | has_vel, pos, ref_ned_m)
            self._vel = vel
        if self.heli and math.isfinite(yaw_rad):
            self.f.yaw_goal = float(yaw_rad)
        self._yaw_rate = float(yaw_rate_rad_s)
        self._t_us = int(t_us)
        return True, ""

    def step(self, t_us: int, dt: float, state: VehicleState, attitude_fresh: bool,
             speed_m_s: float) -> TrajectorySetpoint:
        """This tick's setpoint. ``attitude_fresh``: an attitude target came within
        NAV_GUID_TMO_S; ``speed_m_s`` DO_CHANGE_SPEED's (NaN: the default)."""
        kind = self.kind
        if kind == "attitude":
            if attitude_fresh:
                return TrajectorySetpoint(t_us)  # the attitude loops fly it (NavOutput.attitude_control)
            # No new target: stop and hold here, as a velocity target's timeout does.
            self.kind, self.hold_pt = "hold", self.f.stop_point(state)
            self.f.reset(state)
            kind = "hold"
        timed_out = (t_us - self._t_us) * 1e-6 > self.p["NAV_GUID_TMO_S"]
        if kind == "takeoff":
            sp = self.climber.step(t_us, dt, state)
            if self.climber.complete:
                self.kind, self.hold_pt = "hold", np.array(self.climber.point)
            return sp
        if kind == "goto":
            if not self.heli and self.f.reached(state, self._pos, self.p["NAV_WP_RAD_M"]):
                self.kind, self.hold_pt = "hold", np.array(self._pos)  # arrive, then loiter
            return self.f.goto(t_us, dt, state, self._pos, speed_m_s)
        if kind == "direct":
            has_vel = np.isfinite(self._vel)
            if has_vel.any() and timed_out:
                # Velocity not refreshed: stop and hold here (ArduCopter GUID_TIMEOUT).
                self.kind, self.hold_pt = "hold", self.f.stop_point(state)
                return self.f.hold(t_us, dt, state, self.hold_pt, speed_m_s)
            pos = np.array(self._pos)
            if has_vel.any():
                # The reference follows the vehicle so a timeout holds where it is (bumpless).
                self.f.ref.reset(state.pos_ned_m)
            if math.isfinite(self._yaw_rate) and not timed_out:
                self.f.yaw_goal = math.nan
                self.f.yaw_sp += self._yaw_rate * dt
            sp = TrajectorySetpoint(t_us, pos, np.array(self._vel), self.f.yaw_sp,
                                    self._yaw_rate if not timed_out else math.nan)
            if not has_vel.any():
                self.f.ref.reset(np.where(np.isfinite(pos), pos, state.pos_ned_m))
            return sp
        return self.f.hold(t_us, dt, state, self.hold_pt, speed_m_s)
