"""Helicopter MIMO LQG law (reference sheet "Control law 1", seed 4.3.2).

Discrete LQR at ``HLQG_RATE_HZ`` on the ZOH-discretised 11-state model,
``u = F x_hat + G ref`` with ``ref = [u, v, w, r]`` (body m/s, rad/s) and
``G`` the discrete tracking matrix. ``x_hat`` is the measured state
``[u, v, p, q, phi, theta, w, r]`` completed by a reduced-order observer for
``[a_s, b_s, r_fb]`` (poles at ``HLQG_OBS_POLE`` and 1.1, 1.2 times it, s-plane).

Outer loop, dynamic inversion of the kinematics: the NED velocity that
closes the position error, ``V_ref = V_ff + Kp (P_c - P) + Ki int(P_c - P)``,
is rotated into body axes (``R_nb^T V_ref``) as the [u, v, w] references;
heading closes through ``r_ref = HLQG_YAW_KP wrap(psi_ref - psi)`` plus the
yaw-rate feed-forward.

Attitude-only fall-back (velocity not valid, e.g. GPS lost): body
velocities cannot be measured, so a second LQR/observer pair is designed on
the model without u, v (their coupling becomes a disturbance) with the same
weights, tracking ``[phi, theta, w, r]``: roll/pitch from the
AttitudeSetpoint (level by default), ``w`` from the filtered baro climb
rate with an altitude hold, ``r`` from the heading loop. The observer state
is carried across the switch so the flapping estimate does not jump.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.laws import heli_common as hc
from mavpilot.laws.base import Law
from mavpilot.topics import ActuatorControls

_ROWS = [
    ("HLQG_RATE_HZ", "rate_hz", 10.0, 400.0, "Hz", "LQR/observer rate (discretisation)"),
    ("HLQG_Q_UV", "q_uv", 0.0, 1e4, "", "LQR weight on u, v"),
    ("HLQG_Q_W", "q_w", 0.0, 1e4, "", "LQR weight on w"),
    ("HLQG_Q_PQ", "q_pq", 0.0, 1e4, "", "LQR weight on p, q"),
    ("HLQG_Q_ATT", "q_att", 0.0, 1e5, "", "LQR weight on phi, theta"),
    ("HLQG_Q_FLAP", "q_flap", 0.0, 1e4, "", "LQR weight on a_s, b_s"),
    ("HLQG_Q_R", "q_r", 0.0, 1e4, "", "LQR weight on r"),
    ("HLQG_Q_RFB", "q_rfb", 0.0, 1e4, "", "LQR weight on r_fb"),
    ("HLQG_R_CYC", "r_cyc", 1e-3, 1e5, "", "LQR weight on d_lat, d_lon"),
    ("HLQG_R_COL", "r_col", 1e-3, 1e5, "", "LQR weight on d_col"),
    ("HLQG_R_PED", "r_ped", 1e-3, 1e5, "", "LQR weight on d_ped"),
    ("HLQG_OBS_POLE", "obs_pole", -200.0, -1.0, "1/s", "slowest observer pole"),
    ("HLQG_KP_XY", "kp_xy", 0.0, 5.0, "1/s", "position gain north/east"),
    ("HLQG_KP_Z", "kp_z", 0.0, 5.0, "1/s", "position gain down"),
    ("HLQG_KI_XY", "ki_xy", 0.0, 2.0, "1/s2", "position integrator north/east"),
    ("HLQG_KI_Z", "ki_z", 0.0, 2.0, "1/s2", "position integrator down"),
    ("HLQG_I_MAX", "i_max", 0.0, 5.0, "m/s", "position integrator clamp"),
    ("HLQG_VEL_MAX", "vel_max", 0.1, 20.0, "m/s", "horizontal velocity reference limit"),
    ("HLQG_VZ_MAX", "vz_max", 0.1, 10.0, "m/s", "vertical velocity reference limit"),
    ("HLQG_YAW_KP", "yaw_kp", 0.0, 10.0, "1/s", "yaw-rate reference per heading error"),
    ("HLQG_R_MAX", "r_max", 0.05, 5.0, "rad/s", "yaw-rate reference limit"),
    ("HLQG_CLIMB_TAU", "climb_tau", 0.01, 5.0, "s", "baro climb-rate filter (attitude-only)"),
]

_MEAS = ("u", "v", "p", "q", "phi", "theta", "w", "r")


def design_from_params(vehicle, params, drop=(), tracked=("u", "v", "w", "r")) -> hc.LqgDesign:
    """The LQG design the law uses for ``params`` (also called by ``mavpilot design heli``)."""
    A, B, si, _ = hc.model(vehicle)
    p = params
    w = {"u": p["HLQG_Q_UV"], "v": p["HLQG_Q_UV"], "w": p["HLQG_Q_W"], "p": p["HLQG_Q_PQ"],
         "q": p["HLQG_Q_PQ"], "phi": p["HLQG_Q_ATT"], "theta": p["HLQG_Q_ATT"],
         "a_s": p["HLQG_Q_FLAP"], "b_s": p["HLQG_Q_FLAP"], "r": p["HLQG_Q_R"],
         "r_fb": p["HLQG_Q_RFB"]}
    s0 = p["HLQG_OBS_POLE"]
    return hc.design_lqg(A, B, si, w, (p["HLQG_R_CYC"], p["HLQG_R_COL"], p["HLQG_R_PED"]),
                         [s0, 1.1 * s0, 1.2 * s0], 1.0 / p["HLQG_RATE_HZ"],
                         tracked=tracked, drop=drop)


class _Runtime:
    """Precomputed matrices of one design: ``u = Km x_m + Fz z + G ref``, ``z+ = ...``."""

    __slots__ = ("design", "meas_names", "Km", "Fz", "G", "Az", "Bzm", "Bzu", "L", "z")

    def __init__(self, d: hc.LqgDesign, names: list[str]) -> None:
        o = d.observer
        self.design = d
        self.meas_names = [names[j] for j in o.measured]
        Fm, Fu = d.F[:, list(o.measured)], d.F[:, list(o.unmeasured)]
        self.Km = Fm + Fu @ o.L  # x_u_hat = z + L x_m folded into the gain
        self.Fz, self.G = Fu, d.G
        self.Az, self.Bzm, self.Bzu, self.L = o.Az, o.Bzm, o.Bzu, o.L
        self.z = np.zeros(len(o.unmeasured))

    def set_estimate(self, xm: np.ndarray, xu_hat: np.ndarray) -> None:
        self.z = xu_hat - self.L @ xm

    def estimate(self, xm: np.ndarray) -> np.ndarray:
        return self.z + self.L @ xm


class LqgLaw(Law):
    """MIMO LQG helicopter law; gains recomputed live on ``HLQG_*`` changes."""

    name = "lqg"

    def __init__(self, vehicle, params) -> None:
        super().__init__(vehicle, params)
        self.outer = hc.OuterLoop()
        self.climb = hc.ClimbRateFromAlt(0.3)
        self._psi_ref = 0.0
        self._z_hold = 0.0
        self._att_only = False
        self._last_us: int | None = None
        self._need_reset = True
        self._xu_last = np.zeros(3)
        self.redesign()
        params.subscribe(self._on_param, "HLQG_")
        params.subscribe(self._on_param, "HELI_S")

    @classmethod
    def param_defs(cls, vehicle):
        return hc.param_table(vehicle, "lqg", _ROWS)

    @property
    def base_rate_hz(self) -> float:
        return self.params["HLQG_RATE_HZ"]

    def rates_hz(self) -> dict[str, float]:
        r = self.base_rate_hz
        return {"lqr_observer": r, "position": r, "heading": r}

    def _on_param(self, name: str, value: float) -> None:
        self.redesign()

    def redesign(self) -> None:
        """Recompute both designs and the outer-loop gains from the parameters."""
        p = self.params
        self.dt_s = 1.0 / p["HLQG_RATE_HZ"]
        old = getattr(self, "main", None)
        self.main = _Runtime(design_from_params(self.vehicle, p), list(hc.STATES))
        names_fb = [n for n in hc.STATES if n not in ("u", "v")]
        self.fallback = _Runtime(design_from_params(self.vehicle, p, drop=("u", "v"),
                                                    tracked=("phi", "theta", "w", "r")), names_fb)
        if old is not None:  # keep the flapping estimate across a redesign
            self.main.z = old.z.copy()
        o = self.outer
        o.kp_xy, o.kp_z, o.ki_xy, o.ki_z = (p["HLQG_KP_XY"], p["HLQG_KP_Z"], p["HLQG_KI_XY"],
                                            p["HLQG_KI_Z"])
        o.i_max, o.v_xy_max, o.v_z_max = p["HLQG_I_MAX"], p["HLQG_VEL_MAX"], p["HLQG_VZ_MAX"]
        self.yaw_kp, self.r_max = p["HLQG_YAW_KP"], p["HLQG_R_MAX"]
        self.climb.tau_s = p["HLQG_CLIMB_TAU"]
        lo, hi = hc.safety_limits(p)
        self._lo, self._hi = np.array(lo), np.array(hi)

    def reset(self, state) -> None:
        self.outer.reset()
        e = state.euler_rad
        self._psi_ref = float(e[2]) if math.isfinite(e[2]) else 0.0
        self._z_hold = float(state.pos_ned_m[2]) if math.isfinite(state.pos_ned_m[2]) else 0.0
        vd = float(state.vel_ned_m_s[2]) if state.velocity_valid else 0.0
        self.climb.reset(self._z_hold, vd if math.isfinite(vd) else 0.0)
        self.main.z[:] = 0.0
        self.fallback.z[:] = 0.0
        self._att_only = False
        self._need_reset = False

    def _r_ref(self, psi: float, yaw: float, rate: float, dt: float) -> float:
        ff = 0.0
        if math.isfinite(yaw):
            self._psi_ref = yaw
        elif math.isfinite(rate):
            self._psi_ref = hc.wrap_pi(self._psi_ref + rate * dt)
            ff = rate
        r = ff + self.yaw_kp * hc.wrap_pi(self._psi_ref - psi)
        return min(max(r, -self.r_max), self.r_max)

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
            if not self._att_only:
                self._z_hold = pos[2] if alt_ok else 0.0
                self.climb.reset(pos[2] if alt_ok else 0.0, self.climb.vel_d)
            rt = self.fallback
            vd = self.climb.update(pos[2], dt) if alt_ok else 0.0
            cr = attitude_sp.climb_rate_m_s
            if not alt_ok:
                vd_ref = 0.0
            elif math.isfinite(cr):
                self._z_hold, vd_ref = pos[2], -cr
            else:
                vd_ref = min(max(self.outer.kp_z * (self._z_hold - pos[2]), -self.outer.v_z_max),
                             self.outer.v_z_max)
            # [p, q, phi, theta, w, r]: w taken as the NED down rate (near level)
            xm = np.array((w[0], w[1], e[0], e[1], vd, w[2]))
            ref = np.array((attitude_sp.roll_rad, attitude_sp.pitch_rad, vd_ref,
                            self._r_ref(e[2], attitude_sp.yaw_rad,
                                        attitude_sp.yaw_rate_rad_s, dt)))
        else:
            rt = self.main
            use_xy = mode.position and state.position_valid
            vref = self.outer.update(pos, setpoint.pos_ned_m, setpoint.vel_ned_m_s, dt,
                                     use_xy, alt_ok)
            if alt_ok:
                self.climb.update(pos[2], dt)
            self.climb.vel_d = v[2]
            ub, vb, wb = hc.ned_to_body(e, v)
            urf, vrf, wrf = hc.ned_to_body(e, vref)
            xm = np.array((ub, vb, w[0], w[1], e[0], e[1], wb, w[2]))
            ref = np.array((urf, vrf, wrf,
                            self._r_ref(e[2], setpoint.yaw_rad, setpoint.yaw_rate_rad_s, dt)))
        if att_only != self._att_only:  # hand the [a_s, b_s, r_fb] estimate over
            rt.set_estimate(xm, self._xu_last)
        self._att_only = att_only
        self._xu_last = rt.estimate(xm)
        u = rt.Km @ xm + rt.Fz @ rt.z + rt.G @ ref
        np.clip(u, self._lo, self._hi, out=u)
        rt.z = rt.Az @ rt.z + rt.Bzm @ xm + rt.Bzu @ u
        return ActuatorControls(t_us, u, armed=True)
