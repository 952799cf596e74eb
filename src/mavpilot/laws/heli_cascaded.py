"""Helicopter robust cascaded law (reference sheet "Control law 2", seed 4.4).

Inner loop (``HCAS_RATE_HZ``, 50 Hz): coupled roll/pitch discrete LQR with
tracking, ``[d_lat, d_lon] = F [phi, theta, p, q] + G [phi_ref, theta_ref]``,
designed on the residualised second-order servo-to-attitude model
(:mod:`mavpilot.laws.heli_design` documents the derivation). Yaw:
``d_ped = k_psi (psi - psi_ref) + k_r r + k_fb r_fb_hat - d_hat / Nped``,
the gains placing the seed's -4.7765 +/- 1.5482j (plus a third pole), the
gyro state ``r_fb`` and (an addition, ``HCAS_YAW_DOB``; 0 = the seed law)
an unknown yaw acceleration ``d`` from a reduced observer driven by the
measured r and the applied pedal (:class:`heli_common.YawLoop`). ``d`` is
mostly the gust's sideslip torque ``Nv v`` (v air-relative, so no velocity
estimate gives it); cancelling it keeps the placed poles and removes the
steady heading error.

Outer loops (same rate; the seed's PID form across the cascade):
``V_ref = V_ff + Kp (P_c - P) + Ki int(P_c - P)`` in NED (the seed writes
``Kp (P - P_c)`` with Kp < 0; the parameters here are positive), then the
velocity error ``dV_b = R_nb^T (V - V_ref)`` in body axes gives the
references with the seed's gains ``Kv`` (< 0)::

    phi_ref   =  Kv_xy dv_b    (right-going too slow -> roll right, v' = g phi)
    theta_ref = -Kv_xy du_b    (to fly forward the nose goes down, u' = -g theta)
    d_col     = -Kv_z  dw_b    (sinking too fast -> more collective, Zcol < 0)

Modes: disarmed -> zeros; velocity and position closed when the mode asks
and the estimator flags them valid; otherwise attitude-only (GPS lost; both
helicopter laws fly it from :class:`~mavpilot.laws.heli_law.HeliLaw`):
roll/pitch from the AttitudeSetpoint (level by default) plus the hover trim
attitude learnt while GPS held the vehicle (an addition, ``HCAS_TRIM_TAU``;
the estimate's level is off by accel bias / g), altitude held on
the estimator's (baro) altitude with the climb rate from its filtered
difference. Take-off (an addition, ``HCAS_LIFT_*``): once per arming a
collective ramp breaks the skids' contact when the P-only vertical loop
cannot (:class:`~mavpilot.laws.heli_liftoff.LiftOffRamp`). Outputs are increments
about trim clipped to ``HELI_SMIN_*`` / ``HELI_SMAX_*`` (the vehicle file's safety range).
"""

from __future__ import annotations

import math

from mavpilot.laws import heli_common as hc
from mavpilot.laws import heli_design as hd
from mavpilot.laws.heli_law import HeliLaw
from mavpilot.laws.heli_liftoff import lift_rows

_ROWS = [
    ("HCAS_RATE_HZ", "rate_hz", 10.0, 400.0, "Hz", "inner (and outer) loop rate"),
    ("HCAS_Q_ATT", "q_att", 1e-3, 1e5, "", "LQR weight on roll/pitch angle"),
    ("HCAS_Q_RATE", "q_rate", 0.0, 1e4, "", "LQR weight on roll/pitch rate"),
    ("HCAS_R_CYC", "r_cyc", 1e-3, 1e4, "", "LQR weight on cyclic inputs"),
    ("HCAS_YAW_KP", "yaw_kp", -5.0, 0.0, "1/rad", "pedal per heading error"),
    ("HCAS_YAW_KR", "yaw_kr", -5.0, 5.0, "s/rad", "pedal per yaw rate"),
    ("HCAS_YAW_KFB", "yaw_kfb", -10.0, 10.0, "", "pedal per gyro state r_fb"),
    ("HCAS_YAW_OBS", "yaw_obs_pole", -200.0, -1.0, "1/s", "gyro-state observer pole"),
    ("HCAS_YAW_DOB", "yaw_dob_pole", -200.0, 0.0, "1/s",
     "yaw disturbance-observer pole (addition to the seed law; 0 = off)"),
    ("HCAS_KV_XY", "kv_xy", -1.0, 0.0, "rad s/m", "velocity gain, attitude ref (seed -0.06)"),
    ("HCAS_KV_Z", "kv_z", -1.0, 0.0, "s/m", "velocity gain, collective (seed -0.04)"),
    ("HCAS_COL_FF", "col_ff", 0.0, 1.5, "",
     "climb-rate feed-forward to collective, x the model's -Zw/Zcol (addition; 0 = seed's P loop)"),
    ("HCAS_KP_XY", "kp_xy", 0.0, 5.0, "1/s", "position gain north/east"),
    ("HCAS_KP_Z", "kp_z", 0.0, 5.0, "1/s", "position gain down"),
    ("HCAS_KI_XY", "ki_xy", 0.0, 2.0, "1/s2", "position integrator north/east"),
    ("HCAS_KI_Z", "ki_z", 0.0, 2.0, "1/s2", "position integrator down"),
    ("HCAS_I_MAX", "i_max", 0.0, 5.0, "m/s", "position integrator clamp"),
    ("HCAS_VEL_MAX", "vel_max", 0.1, 20.0, "m/s", "horizontal velocity reference limit"),
    ("HCAS_VZ_MAX", "vz_max", 0.1, 10.0, "m/s", "vertical velocity reference limit"),
    ("HCAS_TILT_MAX", "tilt_max", 0.02, 0.8, "rad", "roll/pitch reference limit"),
    ("HCAS_CLIMB_TAU", "climb_tau", 0.01, 5.0, "s", "baro climb-rate filter (attitude-only)"),
    ("HCAS_ACC_FF", "acc_ff", 0.0, 1.5, "",
     "acceleration feed-forward gain from the velocity setpoint's rate (addition; 0 = off)"),
    ("HCAS_ACC_FF_TAU", "acc_ff_tau", 0.01, 5.0, "s", "filter on the acceleration feed-forward"),
    ("HCAS_ACC_FF_MAX", "acc_ff_max", 0.0, 10.0, "m/s2",
     "bound per axis on the acceleration feed-forward (a setpoint jump is not an acceleration)"),
    ("HCAS_TRIM_TAU", "trim_tau", 0.0, 100.0, "s",
     "hover-trim attitude filter for attitude-only flight (addition; 0 = off, level)"),
    ("HCAS_TRIM_VMAX", "trim_vmax", 0.0, 5.0, "m/s", "trim is learnt below this ground speed"),
]


_ROWS += lift_rows("HCAS")  # lift-off ramp (addition; see LiftOffRamp)


class CascadedLaw(HeliLaw):
    """Seed's cascaded helicopter law; gains recomputed live on ``HCAS_*`` changes."""

    name = "cascaded"

    def __init__(self, vehicle, params) -> None:
        super().__init__(vehicle, params)
        self._vff_last = [math.nan] * 3
        self._acc_ff = [0.0, 0.0, 0.0]
        self.redesign()
        params.subscribe(self._on_param, "HCAS_")
        params.subscribe(self._on_param, "HELI_S")

    @classmethod
    def param_defs(cls, vehicle):
        return hc.param_table(vehicle, "cascaded", _ROWS)

    @property
    def base_rate_hz(self) -> float:
        return self.params["HCAS_RATE_HZ"]

    def rates_hz(self) -> dict[str, float]:
        r = self.base_rate_hz
        return {"attitude": r, "yaw": r, "velocity": r, "position": r}

    # -- design ----------------------------------------------------------
    def _on_param(self, name: str, value: float) -> None:
        self.redesign()

    def redesign(self) -> None:
        """Recompute every gain from the parameters (called on any HCAS_/HELI_S change)."""
        p = self.params
        self.dt_s = 1.0 / p["HCAS_RATE_HZ"]
        self.attitude = hd.design_attitude(self._A, self._B, self._si, self._ii, p["HCAS_Q_ATT"],
                                           p["HCAS_Q_RATE"], p["HCAS_R_CYC"], self.dt_s)
        self.att_F, self.att_G = self.attitude.F.tolist(), self.attitude.G.tolist()
        self.yaw_gains = (p["HCAS_YAW_KP"], p["HCAS_YAW_KR"], p["HCAS_YAW_KFB"])
        self.yaw.configure(self._A, self._B, self._si, self._ii, self.yaw_gains, p["HCAS_YAW_OBS"],
                           p["HCAS_YAW_DOB"], self.dt_s)
        o = self.outer
        o.kp_xy, o.kp_z, o.ki_xy, o.ki_z = (p["HCAS_KP_XY"], p["HCAS_KP_Z"], p["HCAS_KI_XY"],
                                            p["HCAS_KI_Z"])
        o.i_max, o.v_xy_max, o.v_z_max = p["HCAS_I_MAX"], p["HCAS_VEL_MAX"], p["HCAS_VZ_MAX"]
        self.kv_xy, self.kv_z, self.tilt_max_rad = p["HCAS_KV_XY"], p["HCAS_KV_Z"], p["HCAS_TILT_MAX"]
        # Steady climb at w needs d_col = -Zw/Zcol * w: with the seed's P-only velocity loop
        # alone a commanded climb rate is reached only to ~30 %.
        iw, icol = self._si["w"], self._ii["d_col"]
        self.col_ff = p["HCAS_COL_FF"] * -self._A[iw, iw] / self._B[iw, icol]
        self.climb.tau_s = p["HCAS_CLIMB_TAU"]
        self.trim.tau_s, self.trim.v_max_m_s = p["HCAS_TRIM_TAU"], p["HCAS_TRIM_VMAX"]
        self.acc_ff_gain, self.acc_ff_tau = p["HCAS_ACC_FF"], p["HCAS_ACC_FF_TAU"]
        self.acc_ff_max = p["HCAS_ACC_FF_MAX"]
        self.lift.configure(p, "HCAS")
        self._lo, self._hi = hc.safety_limits(p)

    # -- run -----------------------------------------------------------------
    def reset(self, state) -> None:
        super().reset(state)
        self._vff_last = [math.nan] * 3
        self._acc_ff = [0.0, 0.0, 0.0]

    def _accel_ff(self, vel_ff, dt: float) -> list[float]:
        """NED acceleration (m/s^2) of the velocity feed-forward: filtered difference, NaN -> 0."""
        a = dt / (self.acc_ff_tau + dt)
        for k in range(3):
            v, last = float(vel_ff[k]), self._vff_last[k]
            raw = (v - last) / dt if math.isfinite(v) and math.isfinite(last) else 0.0
            f = self._acc_ff[k] + a * (raw - self._acc_ff[k])
            self._acc_ff[k] = min(max(f, -self.acc_ff_max), self.acc_ff_max)
            self._vff_last[k] = v
        return self._acc_ff

    def _closed_loop(self, e, w, v, pos, state, setpoint, mode, alt_ok: bool, dt: float) -> list[float]:
        self._heading(setpoint.yaw_rad, setpoint.yaw_rate_rad_s, dt)
        use_xy = mode.position and state.position_valid
        vref = self.outer.update(pos, setpoint.pos_ned_m, setpoint.vel_ned_m_s, dt, use_xy, alt_ok)
        if alt_ok:
            self.climb.update(pos[2], dt)  # keep it warm for a GPS loss
        to_body = hc.ned_to_body_dcm(e)
        du, dv, dw = hc.rotate(to_body, (v[0] - vref[0], v[1] - vref[1], v[2] - vref[2]))
        phi_ref, theta_ref = self.kv_xy * dv, -self.kv_xy * du
        if self.acc_ff_gain > 0.0:  # lean into the commanded acceleration (v' = g phi, u' = -g theta)
            ax, ay, _ = hc.rotate(to_body, self._accel_ff(setpoint.vel_ned_m_s, dt))
            phi_ref += self.acc_ff_gain * ay / 9.81
            theta_ref -= self.acc_ff_gain * ax / 9.81
        d_col = -self.kv_z * dw + self.col_ff * vref[2]
        if alt_ok:
            d_col += self.lift.update(pos[2], v[2], vref[2], dt)
        self.climb.vel_d = v[2]
        self.trim.update(e[0], e[1], math.hypot(v[0], v[1]), dt)
        return self._attitude_controls(e, w, phi_ref, theta_ref, d_col)
