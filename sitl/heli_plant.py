"""Helicopter plant: the 11-state linear hover model plus nonlinear kinematics.

The vehicle file's model ``x' = A x + B u`` (states u v p q phi theta a_s
b_s w r r_fb, inputs d_lat d_lon d_col d_ped about hover trim) supplies
the rotor and airframe dynamics. Around it:

* Attitude is a quaternion propagated from the body rates p, q, r, so
  heading is unrestricted. The linear model's phi and theta are not
  integrated separately: they are always the kinematic roll and pitch.
* Gravity in the u, v, w rows is the exact body projection of g at the
  kinematic attitude, minus the trim thrust (-g along body z); this replaces
  the linear ``-g theta`` / ``+g phi`` terms (identical for small angles).
  Any other phi/theta column of A acts on the kinematic roll/pitch.
* u, v, w are air-relative. The transport term ``-omega x v`` is added, so a
  vehicle that yaws keeps its velocity over the ground, and a wind change
  changes the air-relative velocity, not the ground velocity (inertia).
  Ground velocity = R(att) v_air + wind.
* Ground contact: the reference point rests ``[ground].skid_height_m``
  above home's ground (D = -skid height). Disarmed = rotor stopped: no
  thrust. See ``docs/plants.md``.

The remaining 9 states are discretised once per step size with a
zero-order hold on the inputs (controls, gravity/transport acceleration,
roll/pitch), cached, and stepped with one 9x18 matrix product.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.control import matfun
from mavpilot.models.vehicle_file import VehicleConfig
from sitl.common import check_dt
from sitl.truth import (Kinematics, TruthCache, TruthState, euler_to_quat, quat_multiply_rate, quat_to_dcm,
                        quat_to_euler)

G_M_S2 = 9.81
STATE_NAMES = ("u", "v", "p", "q", "phi", "theta", "a_s", "b_s", "w", "r", "r_fb")
INPUT_NAMES = ("d_lat", "d_lon", "d_col", "d_ped")
# The 9 dynamic states kept (phi, theta come from the quaternion).
_DYN = ("u", "v", "p", "q", "a_s", "b_s", "w", "r", "r_fb")
_IU, _IV, _IP, _IQ, _IAS, _IBS, _IW, _IR, _IRFB = range(9)
# Validity of the linear hover model; beyond these the vehicle counts as crashed.
_MAX_RATE_RAD_S = 10.0
_MAX_AIRSPEED_M_S = 30.0
_DEFAULT_MAX_TILT_DEG = 30.0  # used only when the vehicle file has no [ground].max_touchdown_tilt_deg


class HeliPlant(TruthCache):
    """Linear hover dynamics + nonlinear kinematics + ground contact.

    Parameters
    ----------
    vehicle : VehicleConfig
        A ``helicopter`` vehicle file with ``[model]``, ``[actuators]``, ``[ground]``.
    airborne : bool
        False: rest on the ground at home, disarmed. True: hover trim at ``alt_m``.
    alt_m : float
        Start height above home (m) when airborne.
    yaw_rad : float
        Start heading (rad from north).
    pos_ne_m : (float, float)
        Start north/east about home (m).
    vel_body_m_s : (float, float, float)
        Start velocity over the ground in body axes (m/s), airborne only
        (the seed's gust case starts with (0, 1, 0)).
    substeps : int
        Each :meth:`step` is split into this many equal ZOH steps.
    """

    def __init__(self, vehicle: VehicleConfig, *, airborne: bool = False, alt_m: float = 10.0,
                 yaw_rad: float = 0.0, pos_ne_m=(0.0, 0.0), vel_body_m_s=(0.0, 0.0, 0.0),
                 substeps: int = 1) -> None:
        if vehicle.kind != "helicopter":
            raise ValueError(f"HeliPlant needs a helicopter vehicle, {vehicle.name!r} is {vehicle.kind}")
        A, B, states, inputs = vehicle.state_space()
        if sorted(states) != sorted(STATE_NAMES) or sorted(inputs) != sorted(INPUT_NAMES):
            raise ValueError(f"{vehicle.path}: [model] states/inputs must be {STATE_NAMES} / {INPUT_NAMES}, "
                             f"got {states} / {inputs}")
        si = [states.index(n) for n in STATE_NAMES]
        ii = [inputs.index(n) for n in INPUT_NAMES]
        A11, B11 = A[np.ix_(si, si)], B[np.ix_(si, ii)]
        dyn = [STATE_NAMES.index(n) for n in _DYN]
        att = [STATE_NAMES.index("phi"), STATE_NAMES.index("theta")]
        A9 = A11[np.ix_(dyn, dyn)]
        E_att = A11[np.ix_(dyn, att)].copy()
        E_att[[_IU, _IV, _IW], :] = 0.0  # gravity in u, v, w is applied exactly instead
        E_acc = np.zeros((9, 3))
        E_acc[[_IU, _IV, _IW], [0, 1, 2]] = 1.0
        # Continuous inputs z = [controls(4), body accel (3), roll, pitch]
        self._A9 = A9
        self._Bext = np.hstack([B11[dyn, :], E_acc, E_att])
        # Specific force = u, v, w rows of the model without gravity and transport.
        self._F3 = np.hstack([A9, B11[dyn, :], np.zeros((9, 3)), E_att])[[_IU, _IV, _IW], :]
        self._disc: dict[float, np.ndarray] = {}
        self._z = np.zeros(18)

        lo, hi = vehicle.actuator_limits()
        self._lo, self._hi = [float(v) for v in lo], [float(v) for v in hi]
        ground = vehicle.section("ground")
        self.skid_height_m = float(ground["skid_height_m"])
        self.max_touchdown_speed_m_s = float(ground["max_touchdown_speed_m_s"])
        self.max_touchdown_tilt_rad = math.radians(float(ground.get("max_touchdown_tilt_deg",
                                                                    _DEFAULT_MAX_TILT_DEG)))
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.substeps = int(substeps)

        self._x = [0.0] * 9
        self._q = euler_to_quat(0.0, 0.0, float(yaw_rad))
        self._pos = [float(pos_ne_m[0]), float(pos_ne_m[1]), -self.skid_height_m]
        self._wind = (0.0, 0.0, 0.0)
        self._ctrl = (0.0, 0.0, 0.0, 0.0)
        self._rotor_on = False
        self.on_ground = not airborne
        self.crashed = False
        self.crash_reason = ""
        self.t_us = 0
        if airborne:
            if not alt_m > 0.0:
                raise ValueError(f"alt_m must be > 0 for an airborne start, got {alt_m}")
            self._pos[2] = -float(alt_m)
            self._x[_IU], self._x[_IV], self._x[_IW] = (float(v) for v in vel_body_m_s)
            self._rotor_on = True
        self._truth: TruthState | None = None
        self._kin: Kinematics | None = None
        self._prep: tuple | None = None  # what prepare() computed for the next step

    def kick_velocity_body(self, dv_body_m_s) -> None:
        """Add a step to the air-relative body velocity (m/s): a gust hitting at once.

        Used by scenarios so the disturbance starts when the scenario does,
        after the autopilot has booted on a vehicle at rest in hover.
        """
        for i, dv in zip((_IU, _IV, _IW), dv_body_m_s):
            self._x[i] += float(dv)
        self._truth = self._kin = self._prep = None

    def translate_ned(self, dn_m: float, de_m: float, dd_m: float) -> None:
        """Move the vehicle by (dn, de, dd) m NED, nothing else changed (see World.coast)."""
        self._pos[0] += float(dn_m)
        self._pos[1] += float(de_m)
        self._pos[2] += float(dd_m)
        self._truth = self._kin = self._prep = None

    # -- discretisation ---------------------------------------------------
    def discrete(self, h_s: float) -> np.ndarray:
        """[Ad | Bd] (9 x 18) for a ZOH step of ``h_s`` seconds (cached per step size)."""
        key = round(h_s, 9)
        M = self._disc.get(key)
        if M is None:
            n, m = 9, self._Bext.shape[1]
            aug = np.zeros((n + m, n + m))
            aug[:n, :n], aug[:n, n:] = self._A9, self._Bext
            E = matfun.expm(aug * h_s)
            M = np.ascontiguousarray(E[:n, :])
            self._disc[key] = M
        return M

    # -- stepping ---------------------------------------------------------
    def step(self, controls, armed: bool, dt_s: float, wind_ned_m_s=(0.0, 0.0, 0.0)) -> None:
        """Advance ``dt_s`` seconds with controls and wind held over the step.

        Parameters
        ----------
        controls : sequence of 4 floats
            (d_lat, d_lon, d_col, d_ped), normalised, 0 = hover trim; clipped
            to the vehicle file's [actuators] min/max.
        armed : bool
            Rotor running. Disarmed means no thrust and no control authority.
        dt_s : float
            Step length (s); split into ``substeps`` ZOH steps.
        wind_ned_m_s : sequence of 3 floats
            Air-mass velocity over the ground, NED (m/s).
        """
        dt = check_dt(dt_s)
        c = [float(v) for v in controls]
        if len(c) != 4 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"controls must be 4 finite values (d_lat, d_lon, d_col, d_ped), got {controls!r}")
        wind = tuple(float(v) for v in wind_ned_m_s)
        prep = self._prep
        if prep is None or prep[0] != (self.t_us, dt, wind):
            prep = self._prepare(dt, wind)
        self._truth = self._kin = self._prep = None
        self.t_us += int(round(dt * 1e6))
        c = [min(max(v, lo), hi) for v, lo, hi in zip(c, self._lo, self._hi)]
        self._rotor_on = bool(armed) and not self.crashed
        self._ctrl = tuple(c) if self._rotor_on else (0.0, 0.0, 0.0, 0.0)
        _, R, v_air, first = prep
        x = self._x
        x[_IU], x[_IV], x[_IW] = v_air
        self._wind = wind
        if self.crashed or (self.on_ground and not self._rotor_on):
            self._pin_to_ground()
            return
        h = dt / self.substeps
        M = self.discrete(h)
        for k in range(self.substeps):
            self._substep(M, h, (R, first) if k == 0 else None)
            if self.crashed:
                break

    def prepare(self, dt_s: float, wind_ned_m_s=(0.0, 0.0, 0.0)) -> None:
        """Compute the part of the next :meth:`step` (same ``dt_s`` and wind) that does not
        depend on its controls; the HIL server calls it while the autopilot computes.
        ``step`` is the same with or without it (any other step discards it)."""
        self._prep = self._prepare(check_dt(dt_s), tuple(float(v) for v in wind_ned_m_s))

    def _prepare(self, dt: float, wind: tuple) -> tuple:
        """((t_us, dt, wind), R, v_air re-expressed in the new wind, the first substep's inputs)."""
        wn, we, wd = wind
        if not (math.isfinite(wn) and math.isfinite(we) and math.isfinite(wd)):
            raise ValueError(f"wind_ned_m_s must be finite, got {wind!r}")
        # A wind change moves the air, not the vehicle: re-express v_air.
        R = quat_to_dcm(*self._q)
        dn, de, dd = wn - self._wind[0], we - self._wind[1], wd - self._wind[2]
        x = self._x
        u = x[_IU] - (R[0] * dn + R[3] * de + R[6] * dd)
        v = x[_IV] - (R[1] * dn + R[4] * de + R[7] * dd)
        w = x[_IW] - (R[2] * dn + R[5] * de + R[8] * dd)
        first = self._inputs(u, v, w, 0.5 * dt / self.substeps)
        return (self.t_us, dt, wind), R, (u, v, w), first

    def _inputs(self, u: float, v: float, w: float, half_h: float) -> tuple:
        """A substep's attitude-dependent inputs: body accel (rotor running) and roll, pitch."""
        w0, x0, y0, z0 = self._q
        x = self._x
        p, q, r = x[_IP], x[_IQ], x[_IR]
        # Attitude inputs at the predicted mid-step attitude (second-order accurate hold).
        Rm = quat_to_dcm(*quat_multiply_rate(w0, x0, y0, z0, p, q, r, half_h))
        # Gravity minus trim thrust, and the transport term -omega x v_air.
        ax = G_M_S2 * Rm[6] - (q * w - r * v)
        ay = G_M_S2 * Rm[7] - (r * u - p * w)
        az = G_M_S2 * (Rm[8] - 1.0) - (p * v - q * u)
        roll = math.atan2(Rm[7], Rm[8])
        pitch = -math.asin(max(-1.0, min(1.0, Rm[6])))
        return ax, ay, az, roll, pitch

    def _substep(self, M: np.ndarray, h: float, prepared: tuple | None = None) -> None:
        x, z = self._x, self._z
        w0, x0, y0, z0 = self._q
        u, v, w, p, q, r = x[_IU], x[_IV], x[_IW], x[_IP], x[_IQ], x[_IR]
        if prepared is None:
            R = quat_to_dcm(w0, x0, y0, z0)
            ax, ay, az, roll, pitch = self._inputs(u, v, w, 0.5 * h)
        else:
            R, (ax, ay, az, roll, pitch) = prepared
        if not self._rotor_on:
            az += G_M_S2  # rotor stopped: no thrust at all
        c = self._ctrl
        z[:] = (*x, c[0], c[1], c[2], c[3], ax, ay, az, roll, pitch)
        xn = (M @ z).tolist()
        # Attitude from the mean body rate over the step, position by trapezoid.
        pm, qm, rm = 0.5 * (p + xn[_IP]), 0.5 * (q + xn[_IQ]), 0.5 * (r + xn[_IR])
        qn = quat_multiply_rate(w0, x0, y0, z0, pm, qm, rm, h)
        Rn = quat_to_dcm(*qn)
        wn, we, wd = self._wind
        v0 = (R[0] * u + R[1] * v + R[2] * w, R[3] * u + R[4] * v + R[5] * w,
              R[6] * u + R[7] * v + R[8] * w)
        un, vn, wwn = xn[_IU], xn[_IV], xn[_IW]
        v1 = (Rn[0] * un + Rn[1] * vn + Rn[2] * wwn, Rn[3] * un + Rn[4] * vn + Rn[5] * wwn,
              Rn[6] * un + Rn[7] * vn + Rn[8] * wwn)
        pos = self._pos
        ne0 = (pos[0], pos[1])
        pos[0] += 0.5 * (v0[0] + v1[0]) * h + wn * h
        pos[1] += 0.5 * (v0[1] + v1[1]) * h + we * h
        pos[2] += 0.5 * (v0[2] + v1[2]) * h + wd * h
        self._x, self._q = xn, qn
        if (max(abs(xn[_IP]), abs(xn[_IQ]), abs(xn[_IR])) > _MAX_RATE_RAD_S or Rn[8] < 0.0
                or un * un + vn * vn + wwn * wwn > _MAX_AIRSPEED_M_S ** 2):
            self._pin_to_ground()  # the wreck lies below where control was lost
            self._crash("loss of control: rates, tilt or airspeed beyond the hover model's range")
            return
        rest_d = -self.skid_height_m
        if self.on_ground:
            if v1[2] + wd < 0.0 and pos[2] < rest_d + 1e-9:
                self.on_ground = False  # net upward motion: lift-off
            else:
                pos[0], pos[1] = ne0  # skids hold the vehicle in place
                self._pin_to_ground()
            return
        if pos[2] >= rest_d:  # touchdown this step: never below the ground
            sink = v1[2] + wd
            tilt = math.acos(max(-1.0, min(1.0, Rn[8])))
            self._pin_to_ground()
            if sink > self.max_touchdown_speed_m_s:
                self._crash(f"hard landing: touchdown at {sink:.2f} m/s "
                            f"> max {self.max_touchdown_speed_m_s:.2f} m/s")
            elif tilt > self.max_touchdown_tilt_rad:
                self._crash(f"rollover: touchdown tilted {math.degrees(tilt):.1f} deg "
                            f"> max {math.degrees(self.max_touchdown_tilt_rad):.1f} deg")

    def _pin_to_ground(self) -> None:
        """Resting on the skids: level, still over the ground, at rest height."""
        self.on_ground = True
        _, _, yaw = quat_to_euler(*self._q)
        self._q = euler_to_quat(0.0, 0.0, yaw)
        R = quat_to_dcm(*self._q)
        wn, we, wd = self._wind
        x = self._x
        x[_IP] = x[_IQ] = x[_IR] = 0.0
        if not self._rotor_on:
            x[_IAS] = x[_IBS] = x[_IRFB] = 0.0
        # Still over the ground, so the air moves past at -wind.
        x[_IU] = -(R[0] * wn + R[3] * we + R[6] * wd)
        x[_IV] = -(R[1] * wn + R[4] * we + R[7] * wd)
        x[_IW] = -(R[2] * wn + R[5] * we + R[8] * wd)
        self._pos[2] = -self.skid_height_m

    def _crash(self, reason: str) -> None:
        self.crashed = True
        self.crash_reason = reason
        self._rotor_on = False

    # -- outputs ------------------------------------------------------------
    @property
    def pos_ned_tuple(self) -> tuple[float, float, float]:
        """Position NED (m), without building a TruthState."""
        return tuple(self._pos)

    @property
    def airspeed_m_s(self) -> float:
        """Airspeed (m/s), without building a TruthState."""
        x = self._x
        return math.sqrt(x[_IU] ** 2 + x[_IV] ** 2 + x[_IW] ** 2)

    @property
    def state_vector(self) -> np.ndarray:
        """The 11 linear-model states in the file's order u v p q phi theta a_s b_s w r r_fb."""
        roll, pitch, _ = quat_to_euler(*self._q)
        x = self._x
        return np.array([x[_IU], x[_IV], x[_IP], x[_IQ], roll, pitch,
                         x[_IAS], x[_IBS], x[_IW], x[_IR], x[_IRFB]])

    def _build_kinematics(self) -> Kinematics:
        x, (qw, qx, qy, qz) = self._x, self._q
        R = quat_to_dcm(qw, qx, qy, qz)
        roll, pitch, yaw = quat_to_euler(qw, qx, qy, qz)
        u, v, w = x[_IU], x[_IV], x[_IW]
        wn, we, wd = self._wind
        if self.on_ground:
            vel = (0.0, 0.0, 0.0)
            f = (G_M_S2 * R[6] * -1.0, -G_M_S2 * R[7], -G_M_S2 * R[8])  # ground reaction
        else:
            vel = (R[0] * u + R[1] * v + R[2] * w + wn, R[3] * u + R[4] * v + R[5] * w + we,
                   R[6] * u + R[7] * v + R[8] * w + wd)
            z = self._z
            c = self._ctrl
            z[:] = (*x, c[0], c[1], c[2], c[3], 0.0, 0.0, 0.0, roll, pitch)
            fx, fy, fz = (self._F3 @ z).tolist()
            f = (fx, fy, fz - G_M_S2 if self._rotor_on else fz)
        return Kinematics(self.t_us, tuple(self._pos), vel, (roll, pitch, yaw), (qw, qx, qy, qz),
                          (x[_IP], x[_IQ], x[_IR]), f, math.sqrt(u * u + v * v + w * w))
