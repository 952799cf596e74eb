"""Run-time pieces shared by the two helicopter laws.

The heading loop with its gyro-state observer, the cyclic output of the
attitude LQR, the NED position loop, the climb rate from altitude for
attitude-only flight, the hover-trim learner, and the checks and parameter
tables both laws use. They run every control step on plain floats (a law
step is a few dozen of these operations; numpy's per-call cost would
dominate). Their gains come from :mod:`mavpilot.laws.heli_design`.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.laws.heli_design import yaw_gyro_observer


class YawLoop:
    """Heading hold on the pedal: the seed's placed law plus an optional disturbance observer.

    ``d_ped = k_psi (psi - psi_ref) + k_r r + k_fb r_fb_hat - d_hat / Nped``.
    ``r_fb_hat`` (and ``d_hat``) come from :func:`yaw_gyro_observer` driven
    by the measured r and the pedal actually applied. The placed gains
    ``[k_psi, k_r, k_fb]`` set the heading poles (seed: -4.7765 +/- 1.5482j
    plus a third pole); cancelling ``d_hat`` at the input leaves them
    unchanged (separation) and adds the observer poles, so a constant yaw
    disturbance leaves no heading error (the observer acts as integral
    action) and a gust's sideslip torque is rejected at the observer's
    bandwidth instead of the heading loop's.
    """

    __slots__ = ("kp", "kr", "kfb", "inv_nped", "Az", "Bzm", "Bzu", "L", "z", "dob")

    def __init__(self) -> None:
        self.kp = self.kr = self.kfb = 0.0
        self.inv_nped = 0.0
        self.dob = False
        self.Az, self.Bzm, self.Bzu, self.L = [[0.0]], [0.0], [0.0], [0.0]
        self.z = [0.0]

    def configure(self, A, B, si, ii, gains, fb_pole: float, dob_pole: float, dt: float) -> None:
        """Set gains ``(k_psi, k_r, k_fb)`` and design the observer; the estimate is kept."""
        obs = yaw_gyro_observer(A, B, si, ii, fb_pole, dt, dob_pole)
        old = self.estimate(0.0) if len(self.z) else [0.0]
        self.kp, self.kr, self.kfb = (float(g) for g in gains)
        self.dob = dob_pole < 0.0
        self.inv_nped = 1.0 / float(B[si["r"], ii["d_ped"]])
        self.Az = obs.Az.tolist()
        self.Bzm, self.Bzu, self.L = obs.Bzm[:, 0].tolist(), obs.Bzu[:, 0].tolist(), obs.L[:, 0].tolist()
        self.z = [0.0] * len(self.L)
        self.set_estimate(0.0, old[0], old[1] if len(old) > 1 and self.dob else 0.0)

    def matrices(self):
        """``(Az, Bzm, Bzu, L, Cz)`` as arrays: ``z+ = Az z + Bzm r + Bzu d_ped``,
        ``[r_fb, d]_hat = z + L r``, pedal ``Cz . (z + L r)`` (for the design report)."""
        cz = [self.kfb] + ([-self.inv_nped] if self.dob else [])
        return (np.array(self.Az), np.array(self.Bzm), np.array(self.Bzu), np.array(self.L),
                np.array(cz))

    def estimate(self, r: float) -> list[float]:
        """``[r_fb_hat]`` or ``[r_fb_hat, d_hat]`` for the measured rate r (rad/s)."""
        return [zi + li * r for zi, li in zip(self.z, self.L)]

    def set_estimate(self, r: float, r_fb: float, d: float = 0.0) -> None:
        """Make the estimate ``r_fb`` (and ``d``) at the measured rate r (bumpless hand-over)."""
        want = [r_fb, d][: len(self.z)]
        self.z = [w - li * r for w, li in zip(want, self.L)]

    def command(self, psi_err: float, r: float) -> float:
        """Pedal (unclipped) for the heading error ``psi - psi_ref`` (rad) and rate r (rad/s)."""
        z, L = self.z, self.L
        u = self.kp * psi_err + self.kr * r + self.kfb * (z[0] + L[0] * r)
        if self.dob:
            u -= (z[1] + L[1] * r) * self.inv_nped
        return u

    def observe(self, r: float, d_ped: float) -> None:
        """Advance the observer one period with the pedal that was applied (after clipping)."""
        z, A, bm, bu = self.z, self.Az, self.Bzm, self.Bzu
        if len(z) == 1:
            self.z = [A[0][0] * z[0] + bm[0] * r + bu[0] * d_ped]
        else:
            self.z = [A[0][0] * z[0] + A[0][1] * z[1] + bm[0] * r + bu[0] * d_ped,
                      A[1][0] * z[0] + A[1][1] * z[1] + bm[1] * r + bu[1] * d_ped]


def cyclic(F, G, e, w, phi_ref: float, theta_ref: float) -> tuple[float, float]:
    """``[d_lat, d_lon] = F [phi, theta, p, q] + G [phi_ref, theta_ref]`` (F, G nested lists)."""
    x0, x1, x2, x3 = e[0], e[1], w[0], w[1]
    return (F[0][0] * x0 + F[0][1] * x1 + F[0][2] * x2 + F[0][3] * x3
            + G[0][0] * phi_ref + G[0][1] * theta_ref,
            F[1][0] * x0 + F[1][1] * x1 + F[1][2] * x2 + F[1][3] * x3
            + G[1][0] * phi_ref + G[1][1] * theta_ref)


# -- shared runtime helpers ------------------------------------------------------
def wrap_pi(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def ned_to_body_dcm(euler) -> tuple[float, ...]:
    """Row-major 3x3 NED -> body rotation (9 floats) of 3-2-1 Euler angles (rad)."""
    cr, sr = math.cos(euler[0]), math.sin(euler[0])
    cp, sp = math.cos(euler[1]), math.sin(euler[1])
    cy, sy = math.cos(euler[2]), math.sin(euler[2])
    return (cp * cy, cp * sy, -sp,
            sr * sp * cy - cr * sy, sr * sp * sy + cr * cy, sr * cp,
            cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp)


def rotate(R, vec) -> tuple[float, float, float]:
    """``R @ vec`` for a row-major 3x3 ``R`` (9 floats) and a 3-vector."""
    n, e, d = float(vec[0]), float(vec[1]), float(vec[2])
    return (R[0] * n + R[1] * e + R[2] * d, R[3] * n + R[4] * e + R[5] * d,
            R[6] * n + R[7] * e + R[8] * d)



def read_state(state) -> tuple[list, list, list, list]:
    """(euler, rates, vel_ned, pos_ned) as float lists; ValueError on a bad valid field.

    Attitude and rates are always needed. Velocity, horizontal position and
    altitude are checked only when the estimator flags them valid.
    """
    e, w = state.euler_rad.tolist(), state.rate_body_rad_s.tolist()
    v, p = state.vel_ned_m_s.tolist(), state.pos_ned_m.tolist()
    total = e[0] + e[1] + e[2] + w[0] + w[1] + w[2]
    if state.velocity_valid:
        total += v[0] + v[1] + v[2]
    if state.position_valid:
        total += p[0] + p[1]
    if state.altitude_valid:
        total += p[2]
    if not math.isfinite(total):  # the cheap test first; name the field only on failure
        for name, arr, used in (("euler_rad", e, True), ("rate_body_rad_s", w, True),
                                ("vel_ned_m_s", v, state.velocity_valid),
                                ("pos_ned_m", p[:2], state.position_valid),
                                ("pos_ned_m[2]", p[2:], state.altitude_valid)):
            if used and not all(math.isfinite(x) for x in arr):
                raise ValueError(f"VehicleState.{name} = {arr} is not finite")
    return e, w, v, p


def check_dt(t_us: int, last_us: int | None, nominal_s: float) -> float:
    """The step in s since ``last_us``, guarded like PX4's controllers.

    Time going backwards is an error; a first call, a repeated timestamp or a
    gap over 5 nominal periods (a pause) uses the nominal period.
    """
    if last_us is None:
        return nominal_s
    d = (t_us - last_us) * 1e-6
    if d < 0:
        raise ValueError(f"t_us went backwards: {t_us} after {last_us}")
    if d == 0 or d > 5.0 * nominal_s:
        return nominal_s
    return d


def param_table(vehicle, section: str, rows, safety: bool = True, shared: dict | None = None) -> list:
    """ParamDefs from ``(NAME, toml_key, min, max, unit, description[, default])`` rows.

    Defaults come from ``[laws.<section>]`` of the vehicle file; a key the
    section lacks is looked up in ``shared`` (``{key: (other_section,
    other_key)}``: a design part one law takes from another, one number in
    the file for both); a row with a seventh element uses it when neither
    has the key (additions that older vehicle files predate); with
    ``safety`` the shared output-limit parameters ``HELI_SMIN_*`` /
    ``HELI_SMAX_*`` are added with defaults from ``[actuators].safety_min/max``.
    """
    from mavpilot.models import VehicleFileError
    from mavpilot.params import ParamDef

    table = dict(vehicle.section("laws", section))
    for key, (other, other_key) in (shared or {}).items():
        src = vehicle.section("laws", other)
        if key not in table and other_key in src:
            table[key] = src[other_key]
    defs = []
    for name, key, lo, hi, unit, text, *fallback in rows:
        if key not in table and not fallback:
            where = f" or [laws.{shared[key][0]}] {shared[key][1]!r}" if shared and key in shared else ""
            raise VehicleFileError(f"{vehicle.path}: [laws.{section}] has no {key!r}{where}")
        defs.append(ParamDef(name, float(table.get(key, fallback[0] if fallback else 0.0)), lo, hi, unit, text))
    if safety:
        act = vehicle.section("actuators")
        lo_d = act.get("safety_min", act["min"])
        hi_d = act.get("safety_max", act["max"])
        for i, ch in enumerate(("LAT", "LON", "COL", "PED")):
            defs.append(ParamDef(f"HELI_SMIN_{ch}", float(lo_d[i]), -1.0, 0.0, "",
                                 f"lower safety limit of d_{ch.lower()} (normalised)"))
            defs.append(ParamDef(f"HELI_SMAX_{ch}", float(hi_d[i]), 0.0, 1.0, "",
                                 f"upper safety limit of d_{ch.lower()} (normalised)"))
    return defs


def safety_limits(params) -> tuple[list[float], list[float]]:
    """(min, max) output limits per channel from the HELI_SMIN_/HELI_SMAX_ parameters."""
    chans = ("LAT", "LON", "COL", "PED")
    return ([params[f"HELI_SMIN_{c}"] for c in chans], [params[f"HELI_SMAX_{c}"] for c in chans])


class OuterLoop:
    """Position P + integrator in NED with velocity feed-forward and limits.

    ``vel_ref = vel_ff + kp (pos_sp - pos) + ki * integral(pos_sp - pos)``.
    NaN position components are not closed (their velocity comes from the
    feed-forward alone, zero if that is NaN too). The integrator is clamped
    to ``i_max`` m/s (anti-windup); the horizontal reference to ``v_xy_max``
    and the vertical to ``v_z_max``.
    """

    __slots__ = ("kp_xy", "kp_z", "ki_xy", "ki_z", "i_max", "v_xy_max", "v_z_max", "integ")

    def __init__(self) -> None:
        self.integ = [0.0, 0.0, 0.0]
        self.kp_xy = self.kp_z = self.ki_xy = self.ki_z = 0.0
        self.i_max = self.v_xy_max = self.v_z_max = 1.0

    def reset(self) -> None:
        self.integ = [0.0, 0.0, 0.0]

    def update(self, pos, pos_sp, vel_ff, dt: float, use_xy: bool, use_z: bool) -> list[float]:
        ref = [0.0, 0.0, 0.0]
        vel_ff, pos_sp = np.asarray(vel_ff, dtype=float).tolist(), np.asarray(pos_sp, dtype=float).tolist()
        for k in range(3):
            ff = vel_ff[k]
            if math.isfinite(ff):
                ref[k] = ff
            sp = pos_sp[k]
            if (use_xy if k < 2 else use_z) and math.isfinite(sp):
                err = sp - float(pos[k])
                kp, ki = (self.kp_xy, self.ki_xy) if k < 2 else (self.kp_z, self.ki_z)
                i = self.integ[k] + ki * err * dt
                self.integ[k] = i = min(max(i, -self.i_max), self.i_max)
                ref[k] += kp * err + i
        h = math.hypot(ref[0], ref[1])
        if h > self.v_xy_max:
            ref[0] *= self.v_xy_max / h
            ref[1] *= self.v_xy_max / h
        ref[2] = min(max(ref[2], -self.v_z_max), self.v_z_max)
        return ref


class ClimbRateFromAlt:
    """Down velocity (m/s) from altitude samples: a first-order filtered difference.

    Used in attitude-only flight, where the estimator's velocity is invalid
    but its baro altitude is not. ``tau_s`` is the filter time constant.
    """

    __slots__ = ("tau_s", "_last", "vel_d")

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self._last = math.nan
        self.vel_d = 0.0

    def reset(self, down_m: float, vel_d: float = 0.0) -> None:
        self._last = down_m
        self.vel_d = vel_d

    def update(self, down_m: float, dt: float) -> float:
        if math.isfinite(self._last):
            a = dt / (self.tau_s + dt)
            self.vel_d += a * ((down_m - self._last) / dt - self.vel_d)
        self._last = down_m
        return self.vel_d


class TrimLearner:
    """Hover trim attitude ``(roll, pitch)`` (rad) in the estimator's frame.

    While position/velocity control holds the vehicle (horizontal speed
    below ``v_max_m_s``), the estimated roll and pitch are low-passed with
    time constant ``tau_s`` (the first sample initialises it). Attitude-only
    flight then holds this attitude for a "level" setpoint instead of the
    estimator's level: the estimate's tilt is off by the accelerometer's
    bias over g (unobservable in a constant-heading hover with any of the
    sensors: GPS, accelerometer and magnetometer agree with it), and the
    true hover trim need not be level. ``tau_s`` 0: off (trim stays zero).
    """

    __slots__ = ("tau_s", "v_max_m_s", "trim", "_have")

    def __init__(self, tau_s: float = 0.0, v_max_m_s: float = 1.0) -> None:
        self.tau_s, self.v_max_m_s = tau_s, v_max_m_s
        self.reset()

    def reset(self) -> None:
        self.trim = [0.0, 0.0]
        self._have = False

    def update(self, roll: float, pitch: float, speed_m_s: float, dt: float) -> None:
        if self.tau_s <= 0.0 or not speed_m_s < self.v_max_m_s:
            return
        if not self._have:
            self.trim = [roll, pitch]
            self._have = True
            return
        a = dt / (self.tau_s + dt)
        self.trim[0] += a * (roll - self.trim[0])
        self.trim[1] += a * (pitch - self.trim[1])
