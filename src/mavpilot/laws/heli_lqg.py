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

Attitude-only fall-back (velocity not valid, e.g. GPS lost): the seed's
fall-back is the cascaded law's attitude loop, and so is this one, flown by
the same code (:class:`~mavpilot.laws.heli_law.HeliLaw`) with its own
``HLQG_FB_*`` parameters (defaults taken from ``[laws.cascaded]`` unless
``[laws.lqg]`` sets ``fb_<key>``; no climb feed-forward, no tilt limit): coupled
roll/pitch LQR with tracking on the residualised attitude model, the placed
yaw law with gyro-state and disturbance observer (:class:`heli_common.YawLoop`),
collective from the filtered baro climb rate with an altitude hold, and
roll/pitch references from the AttitudeSetpoint plus the hover trim learnt
with GPS (:class:`heli_common.TrimLearner`), and the cascaded law's
once-per-arming take-off collective ramp (:class:`heli_liftoff.LiftOffRamp`,
``HLQG_LIFT_*``): the fall-back's P-only collective is capped at
``|HLQG_FB_KV_Z| * climb rate`` and, as in the cascaded law, a ~1 deg
estimated-tilt cyclic on the skids outweighs it. The LQR path needs no ramp
(its collective saturates at once on a commanded climb) but keeps the ramp's
bookkeeping, so a take-off with GPS marks it done. A second LQR on the model
without u, v (their strong coupling Lu, Lv, Mu, Mv left as a disturbance)
was tried first and is not used: with the LQG weights it let the attitude
drift 8 deg and the vehicle crash after a GPS loss. The hand-over is
bumpless: the yaw observer runs in both modes (warm), the attitude loop is
static, and on GPS return the LQG observer restarts from the fall-back's
``r_fb`` estimate (flapping 0; its poles settle it in ~0.15 s).
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.laws import heli_common as hc
from mavpilot.laws import heli_design as hd
from mavpilot.laws.heli_law import HeliLaw
from mavpilot.laws.heli_liftoff import lift_rows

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
    ("HLQG_FB_Q_ATT", "fb_q_att", 1e-3, 1e5, "", "fall-back attitude LQR weight on roll/pitch"),
    ("HLQG_FB_Q_RATE", "fb_q_rate", 0.0, 1e4, "", "fall-back attitude LQR weight on p, q"),
    ("HLQG_FB_R_CYC", "fb_r_cyc", 1e-3, 1e4, "", "fall-back attitude LQR weight on cyclic"),
    ("HLQG_FB_YAW_KP", "fb_yaw_kp", -5.0, 0.0, "1/rad", "fall-back pedal per heading error"),
    ("HLQG_FB_YAW_KR", "fb_yaw_kr", -5.0, 5.0, "s/rad", "fall-back pedal per yaw rate"),
    ("HLQG_FB_YAW_KFB", "fb_yaw_kfb", -10.0, 10.0, "", "fall-back pedal per gyro state r_fb"),
    ("HLQG_FB_YAW_OBS", "fb_yaw_obs_pole", -200.0, -1.0, "1/s", "fall-back gyro-state observer pole"),
    ("HLQG_FB_YAW_DOB", "fb_yaw_dob_pole", -200.0, 0.0, "1/s",
     "fall-back yaw disturbance-observer pole (0 = off)"),
    ("HLQG_FB_KV_Z", "fb_kv_z", -1.0, 0.0, "s/m", "fall-back collective per climb-rate error"),
    ("HLQG_TRIM_TAU", "trim_tau", 0.0, 100.0, "s", "hover-trim attitude filter (0 = off, level)"),
    ("HLQG_TRIM_VMAX", "trim_vmax", 0.0, 5.0, "m/s", "trim is learnt below this ground speed"),
    *lift_rows("HLQG"),  # fall-back take-off ramp (addition; see LiftOffRamp)
]

#: The fall-back is the cascaded law's attitude loop: its defaults are [laws.cascaded]'s
#: unless [laws.lqg] sets a key of its own (the HLQG_ parameters still tune it apart).
_FROM_CASCADED = {
    **{f"fb_{k}": ("cascaded", k) for k in ("q_att", "q_rate", "r_cyc", "yaw_kp", "yaw_kr", "yaw_kfb",
                                            "yaw_obs_pole", "yaw_dob_pole", "kv_z")},
    **{k: ("cascaded", k) for k in ("trim_tau", "trim_vmax", "lift_rate", "lift_max", "lift_alt_m")},
}

_MEAS = ("u", "v", "p", "q", "phi", "theta", "w", "r")


def design_from_params(vehicle, params, drop=(), tracked=("u", "v", "w", "r")) -> hd.LqgDesign:
    """The LQG design the law uses for ``params`` (also called by ``mavpilot design heli``)."""
    A, B, si, _ = hd.model(vehicle)
    p = params
    w = {"u": p["HLQG_Q_UV"], "v": p["HLQG_Q_UV"], "w": p["HLQG_Q_W"], "p": p["HLQG_Q_PQ"],
         "q": p["HLQG_Q_PQ"], "phi": p["HLQG_Q_ATT"], "theta": p["HLQG_Q_ATT"],
         "a_s": p["HLQG_Q_FLAP"], "b_s": p["HLQG_Q_FLAP"], "r": p["HLQG_Q_R"],
         "r_fb": p["HLQG_Q_RFB"]}
    s0 = p["HLQG_OBS_POLE"]
    return hd.design_lqg(A, B, si, w, (p["HLQG_R_CYC"], p["HLQG_R_COL"], p["HLQG_R_PED"]),
                         [s0, 1.1 * s0, 1.2 * s0], 1.0 / p["HLQG_RATE_HZ"],
                         tracked=tracked, drop=drop)


class _Runtime:
    """Precomputed matrices of one design: ``u = Km x_m + Fz z + G ref``, ``z+ = ...``."""

    __slots__ = ("design", "meas_names", "Km", "Fz", "G", "Az", "Bzm", "Bzu", "L", "z")

    def __init__(self, d: hd.LqgDesign, names: list[str]) -> None:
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

    def estimate(self, xm: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """x_u_hat = z + L x_m (``z``: an earlier observer state, default the current one)."""
        return (self.z if z is None else z) + self.L @ xm


class LqgLaw(HeliLaw):
    """MIMO LQG helicopter law; gains recomputed live on ``HLQG_*`` changes.

    ``yaw`` is the fall-back's yaw loop (the LQR closes r in full flight).
    """

    name = "lqg"

    def __init__(self, vehicle, params) -> None:
        super().__init__(vehicle, params)
        self._est_in: tuple | None = None  # (observer z, measured x) of the last tick
        self.redesign()
        params.subscribe(self._on_param, "HLQG_")
        params.subscribe(self._on_param, "HELI_S")

    @classmethod
    def param_defs(cls, vehicle):
        return hc.param_table(vehicle, "lqg", _ROWS, shared=_FROM_CASCADED)

    @property
    def unmeasured_estimate(self) -> np.ndarray:
        """The observer's (a_s, b_s, r_fb) at the last full-state tick (rad, rad, rad/s); zeros before one."""
        if self._est_in is None:
            return np.zeros(3)
        z, xm = self._est_in
        return self.main.estimate(xm, z)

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
        self.main = _Runtime(design_from_params(self.vehicle, p), list(hd.STATES))
        A, B, si, ii = self._A, self._B, self._si, self._ii
        self.fb_attitude = hd.design_attitude(A, B, si, ii, p["HLQG_FB_Q_ATT"], p["HLQG_FB_Q_RATE"],
                                              p["HLQG_FB_R_CYC"], self.dt_s)
        self.att_F, self.att_G = self.fb_attitude.F.tolist(), self.fb_attitude.G.tolist()
        self.yaw.configure(A, B, si, ii, (p["HLQG_FB_YAW_KP"], p["HLQG_FB_YAW_KR"], p["HLQG_FB_YAW_KFB"]),
                           p["HLQG_FB_YAW_OBS"], p["HLQG_FB_YAW_DOB"], self.dt_s)
        self.kv_z = p["HLQG_FB_KV_Z"]  # no climb feed-forward, no tilt limit in the fall-back
        self.trim.tau_s, self.trim.v_max_m_s = p["HLQG_TRIM_TAU"], p["HLQG_TRIM_VMAX"]
        self.lift.configure(p, "HLQG")
        if old is not None:  # keep the flapping estimate across a redesign
            self.main.z = old.z.copy()
        o = self.outer
        o.kp_xy, o.kp_z, o.ki_xy, o.ki_z = (p["HLQG_KP_XY"], p["HLQG_KP_Z"], p["HLQG_KI_XY"],
                                            p["HLQG_KI_Z"])
        o.i_max, o.v_xy_max, o.v_z_max = p["HLQG_I_MAX"], p["HLQG_VEL_MAX"], p["HLQG_VZ_MAX"]
        self.yaw_kp, self.r_max = p["HLQG_YAW_KP"], p["HLQG_R_MAX"]
        self.climb.tau_s = p["HLQG_CLIMB_TAU"]
        self._lo, self._hi = hc.safety_limits(p)
        self._lo_arr, self._hi_arr = np.array(self._lo), np.array(self._hi)

    def reset(self, state) -> None:
        super().reset(state)
        self.main.z[:] = 0.0

    def _r_ref(self, psi: float, yaw: float, rate: float, dt: float) -> float:
        r = self._heading(yaw, rate, dt) + self.yaw_kp * hc.wrap_pi(self._psi_ref - psi)
        return min(max(r, -self.r_max), self.r_max)

    def _closed_loop(self, e, w, v, pos, state, setpoint, mode, alt_ok: bool, dt: float) -> np.ndarray:
        rt = self.main
        use_xy = mode.position and state.position_valid
        vref = self.outer.update(pos, setpoint.pos_ned_m, setpoint.vel_ned_m_s, dt, use_xy, alt_ok)
        if alt_ok:
            self.climb.update(pos[2], dt)
            self.lift.update(pos[2], v[2], vref[2], dt)  # bookkeeping only: see the docstring
        self.climb.vel_d = v[2]
        self.trim.update(e[0], e[1], math.hypot(v[0], v[1]), dt)
        to_body = hc.ned_to_body_dcm(e)
        ub, vb, wb = hc.rotate(to_body, v)
        urf, vrf, wrf = hc.rotate(to_body, vref)
        xm = np.array((ub, vb, w[0], w[1], e[0], e[1], wb, w[2]))
        ref = np.array((urf, vrf, wrf, self._r_ref(e[2], setpoint.yaw_rad, setpoint.yaw_rate_rad_s, dt)))
        if self._att_only:  # back from the fall-back: restart the observer from its r_fb
            rt.set_estimate(xm, np.array((0.0, 0.0, self.yaw.estimate(w[2])[0])))
        self._est_in = (rt.z, xm)  # z is replaced below, not updated in place
        u = rt.Km @ xm + rt.Fz @ rt.z + rt.G @ ref
        np.clip(u, self._lo_arr, self._hi_arr, out=u)
        rt.z = rt.Az @ rt.z + rt.Bzm @ xm + rt.Bzu @ u
        return u
