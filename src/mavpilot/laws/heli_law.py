"""What the two helicopter laws share: the tick's prologue and attitude-only flight.

Both laws (:mod:`.heli_cascaded`, :mod:`.heli_lqg`) fly the seed's fall-back
when velocity is not valid (GPS lost) or the mode does not close it: the
cascaded law's attitude loop. :class:`HeliLaw` holds it once:

- roll/pitch references from the AttitudeSetpoint (level by default) plus
  the hover trim attitude learnt while GPS held the vehicle
  (:class:`~.heli_common.TrimLearner`), limited to ``tilt_max_rad``;
- the coupled roll/pitch LQR with tracking (``att_F``, ``att_G``) and the
  placed yaw law on the heading reference (:class:`~.heli_common.YawLoop`);
- collective from the estimator's (baro) altitude: the altitude where
  attitude-only flight began is held through the outer loop's ``kp_z``
  (within its ``v_z_max``), or the setpoint's climb rate is followed, with
  the climb rate from the filtered altitude difference
  (:class:`~.heli_common.ClimbRateFromAlt`), ``kv_z`` per climb-rate
  error, ``col_ff`` feed-forward and the take-off ramp
  (:class:`~.heli_liftoff.LiftOffRamp`); without a valid altitude the
  setpoint's thrust (0.5 = hover trim) is the collective.

A subclass sets these gains (``att_F``, ``att_G``, ``kv_z``, ``col_ff``,
``tilt_max_rad``; the cascaded law's closed loop uses the last three too) in
its ``redesign`` and implements
:meth:`HeliLaw._closed_loop` (velocity and position closed).
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.laws import heli_common as hc
from mavpilot.laws import heli_design as hd
from mavpilot.laws.base import Law
from mavpilot.laws.heli_liftoff import LiftOffRamp
from mavpilot.topics import ActuatorControls


class HeliLaw(Law):
    """Base of the helicopter laws: see the module docstring."""

    def __init__(self, vehicle, params) -> None:
        super().__init__(vehicle, params)
        self._A, self._B, self._si, self._ii = hd.model(vehicle)
        self.outer = hc.OuterLoop()
        self.climb = hc.ClimbRateFromAlt(0.3)
        self.yaw = hc.YawLoop()  # the placed yaw law (the LQG law's in attitude-only flight)
        self.trim = hc.TrimLearner()
        self.lift = LiftOffRamp()
        self._psi_ref = 0.0
        self._z_hold = 0.0
        self._att_only = False
        self._last_us: int | None = None
        self._need_reset = True
        # Attitude-only gains (module docstring), set by the subclass's redesign().
        self.att_F: list = [[0.0] * 4, [0.0] * 4]
        self.att_G: list = [[0.0] * 2, [0.0] * 2]
        self.kv_z = 0.0
        self.col_ff = 0.0
        self.tilt_max_rad = math.inf
        self._lo, self._hi = [-1.0] * 4, [1.0] * 4

    def reset(self, state) -> None:
        self.outer.reset()
        e = state.euler_rad
        self._psi_ref = float(e[2]) if math.isfinite(e[2]) else 0.0
        self._z_hold = float(state.pos_ned_m[2]) if math.isfinite(state.pos_ned_m[2]) else 0.0
        vd = float(state.vel_ned_m_s[2]) if state.velocity_valid else 0.0
        self.climb.reset(self._z_hold, vd if math.isfinite(vd) else 0.0)
        self._att_only = False
        self._need_reset = False

    def update(self, t_us, state, setpoint, attitude_sp, mode) -> ActuatorControls:
        dt = hc.check_dt(t_us, self._last_us, self.dt_s)
        self._last_us = t_us
        if not mode.armed:
            self._need_reset = True
            return ActuatorControls(t_us, np.zeros(4), armed=False)
        e, w, v, pos = hc.read_state(state)
        if self._need_reset:  # armed again: also forget the learnt trim and yaw estimates
            self.trim.reset()
            self.lift.reset()  # armed on the ground: the next climb may need the ramp
            self.yaw.set_estimate(0.0, 0.0)
            self.reset(state)
        alt_ok = state.altitude_valid and mode.altitude
        att_only = not (mode.velocity and state.velocity_valid)
        if att_only:
            u = self._attitude_only(e, w, pos, attitude_sp, alt_ok, dt)
        else:
            u = self._closed_loop(e, w, v, pos, state, setpoint, mode, alt_ok, dt)
        self._att_only = att_only
        self.yaw.observe(w[2], float(u[3]))  # warm in every mode: a bumpless hand-over
        return ActuatorControls(t_us, np.array(u, dtype=float), armed=True)

    def _closed_loop(self, e, w, v, pos, state, setpoint, mode, alt_ok: bool, dt: float):
        """The four controls with velocity (and position when ``mode`` asks) closed."""
        raise NotImplementedError

    # -- shared pieces -----------------------------------------------------------
    def _heading(self, yaw_rad: float, yaw_rate_rad_s: float, dt: float) -> float:
        """Move the heading reference to ``yaw_rad``, or along ``yaw_rate_rad_s``; the rate used (feed-forward)."""
        if math.isfinite(yaw_rad):
            self._psi_ref = yaw_rad
        elif math.isfinite(yaw_rate_rad_s):
            self._psi_ref = hc.wrap_pi(self._psi_ref + yaw_rate_rad_s * dt)
            return yaw_rate_rad_s
        return 0.0

    def _attitude_only(self, e, w, pos, attitude_sp, alt_ok: bool, dt: float) -> list[float]:
        if not self._att_only:  # entering attitude-only: hold this altitude
            self._z_hold = pos[2] if alt_ok else 0.0
            self.climb.reset(pos[2] if alt_ok else 0.0, self.climb.vel_d)
        self._heading(attitude_sp.yaw_rad, attitude_sp.yaw_rate_rad_s, dt)
        d_col = 0.0
        if alt_ok:
            vd = self.climb.update(pos[2], dt)
            cr = attitude_sp.climb_rate_m_s
            if math.isfinite(cr):
                self._z_hold, vd_ref = pos[2], -cr
            else:
                vz = self.outer.v_z_max
                vd_ref = min(max(self.outer.kp_z * (self._z_hold - pos[2]), -vz), vz)
            d_col = (-self.kv_z * (vd - vd_ref) + self.col_ff * vd_ref
                     + self.lift.update(pos[2], vd, vd_ref, dt))
        elif math.isfinite(attitude_sp.thrust):
            d_col = 2.0 * attitude_sp.thrust - 1.0  # 0.5 = hover trim
        phi_ref = attitude_sp.roll_rad + self.trim.trim[0]
        theta_ref = attitude_sp.pitch_rad + self.trim.trim[1]
        return self._attitude_controls(e, w, phi_ref, theta_ref, d_col)

    def _attitude_controls(self, e, w, phi_ref: float, theta_ref: float, d_col: float) -> list[float]:
        """Cyclic from the attitude LQR, pedal from the yaw law, each clipped to the safety range."""
        tm = self.tilt_max_rad
        phi_ref = min(max(phi_ref, -tm), tm)
        theta_ref = min(max(theta_ref, -tm), tm)
        d_lat, d_lon = hc.cyclic(self.att_F, self.att_G, e, w, phi_ref, theta_ref)
        d_ped = self.yaw.command(hc.wrap_pi(e[2] - self._psi_ref), w[2])
        lo, hi = self._lo, self._hi
        return [min(max(d_lat, lo[0]), hi[0]), min(max(d_lon, lo[1]), hi[1]),
                min(max(d_col, lo[2]), hi[2]), min(max(d_ped, lo[3]), hi[3])]
