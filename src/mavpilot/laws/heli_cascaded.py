"""Helicopter robust cascaded law (reference sheet "Control law 2", seed 4.4).

Inner loop (``HCAS_RATE_HZ``, 50 Hz): coupled roll/pitch discrete LQR with
tracking, ``[d_lat, d_lon] = F [phi, theta, p, q] + G [phi_ref, theta_ref]``,
designed on the residualised second-order servo-to-attitude model
(:mod:`mavpilot.laws.heli_common` documents the derivation). Yaw:
``d_ped = k_psi (psi - psi_ref) + k_r r + k_fb r_fb_hat`` with the gyro
state ``r_fb`` from a one-state reduced observer driven by the measured r.

Outer loops (same rate; the seed's PID form across the cascade):
``V_ref = V_ff + Kp (P_c - P) + Ki int(P_c - P)`` in NED (the seed writes
``Kp (P - P_c)`` with Kp < 0; the parameters here are positive), then the
velocity error ``dV_b = R_nb^T (V - V_ref)`` in body axes gives the
references with the seed's gains ``Kv`` (< 0)::

    phi_ref   =  Kv_xy dv_b    (right-going too slow -> roll right, v' = g phi)
    theta_ref = -Kv_xy du_b    (to fly forward the nose goes down, u' = -g theta)
    d_col     = -Kv_z  dw_b    (sinking too fast -> more collective, Zcol < 0)

Modes: disarmed -> zeros; velocity and position closed when the mode asks
and the estimator flags them valid; otherwise attitude-only (GPS lost):
roll/pitch from the AttitudeSetpoint (level by default), altitude held on
the estimator's (baro) altitude with the climb rate from its filtered
difference. Outputs are increments about trim clipped to ``HELI_SMIN_*`` /
``HELI_SMAX_*`` (the vehicle file's safety range).
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.laws import heli_common as hc
from mavpilot.laws.base import Law
from mavpilot.topics import ActuatorControls

_ROWS = [
    ("HCAS_RATE_HZ", "rate_hz", 10.0, 400.0, "Hz", "inner (and outer) loop rate"),
    ("HCAS_Q_ATT", "q_att", 1e-3, 1e5, "", "LQR weight on roll/pitch angle"),
    ("HCAS_Q_RATE", "q_rate", 0.0, 1e4, "", "LQR weight on roll/pitch rate"),
    ("HCAS_R_CYC", "r_cyc", 1e-3, 1e4, "", "LQR weight on cyclic inputs"),
    ("HCAS_YAW_KP", "yaw_kp", -5.0, 0.0, "1/rad", "pedal per heading error"),
    ("HCAS_YAW_KR", "yaw_kr", -5.0, 5.0, "s/rad", "pedal per yaw rate"),
    ("HCAS_YAW_KFB", "yaw_kfb", -10.0, 10.0, "", "pedal per gyro state r_fb"),
    ("HCAS_YAW_OBS", "yaw_obs_pole", -200.0, -1.0, "1/s", "gyro-state observer pole"),
    ("HCAS_KV_XY", "kv_xy", -1.0, 0.0, "rad s/m", "velocity gain, attitude ref (seed -0.06)"),
    ("HCAS_KV_Z", "kv_z", -1.0, 0.0, "s/m", "velocity gain, collective (seed -0.04)"),
    ("HCAS_KP_XY", "kp_xy", 0.0, 5.0, "1/s", "position gain north/east"),
    ("HCAS_KP_Z", "kp_z", 0.0, 5.0, "1/s", "position gain down"),
    ("HCAS_KI_XY", "ki_xy", 0.0, 2.0, "1/s2", "position integrator north/east"),
    ("HCAS_KI_Z", "ki_z", 0.0, 2.0, "1/s2", "position integrator down"),
    ("HCAS_I_MAX", "i_max", 0.0, 5.0, "m/s", "position integrator clamp"),
    ("HCAS_VEL_MAX", "vel_max", 0.1, 20.0, "m/s", "horizontal velocity reference limit"),
    ("HCAS_VZ_MAX", "vz_max", 0.1, 10.0, "m/s", "vertical velocity reference limit"),
    ("HCAS_TILT_MAX", "tilt_max", 0.02, 0.8, "rad", "roll/pitch reference limit"),
    ("HCAS_CLIMB_TAU", "climb_tau", 0.01, 5.0, "s", "baro climb-rate filter (attitude-only)"),
]


class CascadedLaw(Law):
    """Seed's cascaded helicopter law; gains recomputed live on ``HCAS_*`` changes."""

    name = "cascaded"

    def __init__(self, vehicle, params) -> None:
        super().__init__(vehicle, params)
        self._A, self._B, self._si, self._ii = hc.model(vehicle)
        self.outer = hc.OuterLoop()
        self.climb = hc.ClimbRateFromAlt(0.3)
        self._psi_ref = 0.0
        self._z_hold = 0.0
        self._att_only = False
        self._last_us: int | None = None
        self._need_reset = True
        self._zfb = 0.0
        self._u = [0.0, 0.0, 0.0, 0.0]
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
        self.attitude = hc.design_attitude(self._A, self._B, self._si, self._ii, p["HCAS_Q_ATT"],
                                           p["HCAS_Q_RATE"], p["HCAS_R_CYC"], self.dt_s)
        self._F = self.attitude.F.tolist()
        self._G = self.attitude.G.tolist()
        obs = hc.yaw_gyro_observer(self._A, self._B, self._si, self._ii, p["HCAS_YAW_OBS"], self.dt_s)
        # scalar observer on [r | r_fb]: z' = az z + bzm r + bzu d_ped; r_fb_hat = z + l r
        self._yaw_obs = (float(obs.Az[0, 0]), float(obs.Bzm[0, 0]), float(obs.Bzu[0, 0]),
                         float(obs.L[0, 0]))
        self.yaw_gains = (p["HCAS_YAW_KP"], p["HCAS_YAW_KR"], p["HCAS_YAW_KFB"])
        o = self.outer
        o.kp_xy, o.kp_z, o.ki_xy, o.ki_z = (p["HCAS_KP_XY"], p["HCAS_KP_Z"], p["HCAS_KI_XY"],
                                            p["HCAS_KI_Z"])
        o.i_max, o.v_xy_max, o.v_z_max = p["HCAS_I_MAX"], p["HCAS_VEL_MAX"], p["HCAS_VZ_MAX"]
        self.kv_xy, self.kv_z, self.tilt_max = p["HCAS_KV_XY"], p["HCAS_KV_Z"], p["HCAS_TILT_MAX"]
        self.climb.tau_s = p["HCAS_CLIMB_TAU"]
        self._lo, self._hi = hc.safety_limits(p)

    # -- run -----------------------------------------------------------------
    def reset(self, state) -> None:
        self.outer.reset()
        e = state.euler_rad
        self._psi_ref = float(e[2]) if math.isfinite(e[2]) else 0.0
        self._z_hold = float(state.pos_ned_m[2]) if math.isfinite(state.pos_ned_m[2]) else 0.0
        vd = float(state.vel_ned_m_s[2]) if state.velocity_valid else 0.0
        self.climb.reset(self._z_hold, vd if math.isfinite(vd) else 0.0)
        self._zfb = 0.0
        self._att_only = False
        self._need_reset = False
        self._u = [0.0, 0.0, 0.0, 0.0]

    def _yaw_ref(self, yaw: float, rate: float, dt: float) -> None:
        if math.isfinite(yaw):
            self._psi_ref = yaw
        elif math.isfinite(rate):
            self._psi_ref = hc.wrap_pi(self._psi_ref + rate * dt)

    def update(self, t_us, state, setpoint, attitude_sp, mode) -> ActuatorControls:
        dt = hc.check_dt(t_us, self._last_us, self.dt_s)
        self._last_us = t_us
        if not mode.armed:
            self._need_reset = True
            return ActuatorControls(t_us, np.zeros(4), armed=False)
        e, w, v, pos = hc.read_state(state)
        if self._need_reset:
            self.reset(state)
        alt_ok = state.altitude_valid and mode.altitude
        att_only = not (mode.velocity and state.velocity_valid)
        if att_only:
            if not self._att_only:  # entering attitude-only: hold this altitude
                self._z_hold = pos[2] if alt_ok else 0.0
                self.climb.reset(pos[2] if alt_ok else 0.0, self.climb.vel_d)
            self._yaw_ref(attitude_sp.yaw_rad, attitude_sp.yaw_rate_rad_s, dt)
            phi_ref, theta_ref = attitude_sp.roll_rad, attitude_sp.pitch_rad
            d_col = 0.0
            if alt_ok:
                vd = self.climb.update(pos[2], dt)
                cr = attitude_sp.climb_rate_m_s
                if math.isfinite(cr):
                    self._z_hold = pos[2]
                    vd_ref = -cr
                else:
                    vd_ref = self.outer.kp_z * (self._z_hold - pos[2])
                d_col = -self.kv_z * (vd - vd_ref)
            elif math.isfinite(attitude_sp.thrust):
                d_col = 2.0 * attitude_sp.thrust - 1.0  # 0.5 = hover trim
        else:
            self._yaw_ref(setpoint.yaw_rad, setpoint.yaw_rate_rad_s, dt)
            use_xy = mode.position and state.position_valid
            vref = self.outer.update(pos, setpoint.pos_ned_m, setpoint.vel_ned_m_s, dt,
                                     use_xy, alt_ok)
            if alt_ok:
                self.climb.update(pos[2], dt)  # keep it warm for a GPS loss
            du, dv, dw = hc.ned_to_body(e, (v[0] - vref[0], v[1] - vref[1], v[2] - vref[2]))
            phi_ref, theta_ref = self.kv_xy * dv, -self.kv_xy * du
            d_col = -self.kv_z * dw
            self.climb.vel_d = v[2]
        self._att_only = att_only
        tm = self.tilt_max
        phi_ref = min(max(phi_ref, -tm), tm)
        theta_ref = min(max(theta_ref, -tm), tm)
        F, G = self._F, self._G
        x0, x1, x2, x3 = e[0], e[1], w[0], w[1]
        d_lat = F[0][0] * x0 + F[0][1] * x1 + F[0][2] * x2 + F[0][3] * x3 \
            + G[0][0] * phi_ref + G[0][1] * theta_ref
        d_lon = F[1][0] * x0 + F[1][1] * x1 + F[1][2] * x2 + F[1][3] * x3 \
            + G[1][0] * phi_ref + G[1][1] * theta_ref
        az, bzm, bzu, lg = self._yaw_obs
        r = w[2]
        r_fb = self._zfb + lg * r
        kp, kr, kfb = self.yaw_gains
        d_ped = kp * hc.wrap_pi(e[2] - self._psi_ref) + kr * r + kfb * r_fb
        lo, hi = self._lo, self._hi
        out = [min(max(d_lat, lo[0]), hi[0]), min(max(d_lon, lo[1]), hi[1]),
               min(max(d_col, lo[2]), hi[2]), min(max(d_ped, lo[3]), hi[3])]
        self._zfb = az * self._zfb + bzm * r + bzu * out[3]
        self._u = out
        return ActuatorControls(t_us, np.array(out), armed=True)
