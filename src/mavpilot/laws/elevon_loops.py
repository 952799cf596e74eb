"""The P15035 elevon wing's five SISO loops (Liu, Egan, Santoso; Table II).

======== ============ ======= ================================= ============
loop     controller   rate    input -> output                    actuator
======== ============ ======= ================================= ============
pitch    C_theta      30 Hz   pitch error (deg) -> dA (deg)      elevons
airspeed C_v          5 Hz    airspeed error (m/s) -> theta_d    via pitch
roll     C_phi        30 Hz   roll error (deg) -> dD (deg)       elevons
heading  C_h          5 Hz    heading error (deg) -> phi_d       via roll
altitude C_a          5 Hz    altitude error (m) -> throttle     throttle
======== ============ ======= ================================= ============

The paper works in degrees and MP2028 fine-servo throttle units, so the law
converts at its boundary: radians in, degrees inside, normalised actuator
commands out (:mod:`mavpilot.control.mixer`). Every controller is a
:class:`~mavpilot.control.discrete_tf.DiscreteTF` built from the vehicle
file's ``[controllers.<loop>].<gain_set>`` factors; its gain and each
first-order numerator zero are parameters ``EL<S>_<LOOP>_K`` / ``_Z<i>``
(S = D designed, F field; LOOP = PIT SPD ROL HDG ALT), poles stay as the
file gives them. Changing one rebuilds that loop bumplessly. A z-form
printed on another sample grid (``[printed_grid_hz]``: the field C_theta is
a 5 Hz form, docs/elevon-design.md) runs as the same PID at the loop rate
(:func:`regrid_pid`).

Signs. C_theta < 0 with theta/dA < 0 (10), C_v < 0 with v/theta < 0 (19),
C_phi > 0 with phi/dD > 0 (12), C_a > 0 with alt/throttle > 0 (30): each
closes with negative feedback on error = command - measurement. Table II
prints C_h < 0, but with a coordinated turn (heading rate = g tan(phi)/V > 0
for right roll) negative feedback needs a positive DC gain; the identified
ratio (26) is type 0 and the MP2028 error convention is not given. So the
heading error fed to C_h is ``EL_HDG_ESIGN * wrap(h_d - h)``, default -1
(i.e. h - h_d) when the file's C_h is negative (see docs/elevon-design.md).

Modes. Unarmed: throttle 0, elevons neutral. ``ControlMode.attitude`` off
(manual): ``attitude_sp`` roll/pitch map to surfaces linearly (full
EL_ROLL_MAX / EL_PITCH_MAX = full elevon throw, nose-up pitch = negative
dA), thrust straight to throttle (NaN: trim). ``position`` off (GPS lost):
hold the heading captured at the loss, altitude from the barometer
(``altitude_valid``), airspeed from the pitot. Invalid attitude: neutral
elevons, trim throttle (the plank is open-loop stable). Invalid airspeed:
pitch command 0 deg. Invalid altitude: trim throttle. Leaving any of these
re-engages every loop bumplessly from the surfaces last applied.

Bank feed-forward. C_h's DC gain is ~0.17 deg of roll per deg of heading
error, too little to fly a loiter or a tight waypoint turn on its own. In
position guidance the navigator's bank for its lateral-acceleration demand,
``atan(a_lat / g)`` (:mod:`mavpilot.navigation.guidance`), arrives as
``attitude_sp.roll_rad``; the law adds ``EL_ROLL_FF`` times it (each clipped
to EL_ROLL_MAX) to C_h's roll command, as ArduPlane adds its L1 demand.
Heading hold (FBWB, GPS lost, a NaN target) gets none.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.control.discrete_tf import DiscreteTF
from mavpilot.control.mixer import ElevonMixer
from mavpilot.laws.base import Law
from mavpilot.models import VehicleConfig, VehicleFileError
from mavpilot.params import ParamDef, ParamStore
from mavpilot.scheduler import RateDivider
from mavpilot.topics import (ActuatorControls, AttitudeSetpoint, ControlMode,
                             TrajectorySetpoint, VehicleState)

#: vehicle-file loop name -> parameter tag
LOOP_TAGS = {"pitch": "PIT", "airspeed": "SPD", "roll": "ROL", "heading": "HDG", "altitude": "ALT"}
GAIN_SETS = {"designed": "D", "field": "F"}
_DEG = 180.0 / math.pi


def _zero_factors(factors: list) -> list[int]:
    """Indices of first-order monic numerator factors [1, -z] (their zeros are parameters)."""
    return [i for i, f in enumerate(factors) if len(f) == 2 and float(f[0]) == 1.0]


def loop_param_names(gain_set: str, loop: str, vehicle: VehicleConfig) -> tuple[str, list[str]]:
    """(gain parameter, zero parameters) of one loop and gain set."""
    prefix = f"EL{GAIN_SETS[gain_set]}_{LOOP_TAGS[loop]}"
    table = vehicle.section("controllers", loop, gain_set)
    return f"{prefix}_K", [f"{prefix}_Z{j + 1}" for j in range(len(_zero_factors(table["num"])))]


def regrid_pid(num, den, dt_from_s: float, dt_to_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The same parallel PID on another sample grid.

    ``num/den`` (descending z, den ``z (z - 1)`` for a PID or ``z - 1`` for
    a PI) is read as ``Kp + Ki T z/(z - 1) + (Kd/T) (z - 1)/z`` at
    ``T = dt_from_s``; the returned (num, den) is that PID at ``dt_to_s``
    (gains per second are rate independent, as an autopilot's PID is).
    """
    num, den = np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float))
    num, den = num / den[0], den / den[0]
    if den.size == 3 and np.allclose(den, [1.0, -1.0, 0.0]):
        a, b, c = np.concatenate([np.zeros(3 - num.size), num])
    elif den.size == 2 and np.allclose(den, [1.0, -1.0]):
        (a, b), c = np.concatenate([np.zeros(2 - num.size), num]), 0.0
    else:
        raise ValueError(f"regrid_pid: denominator {den.tolist()} is not a PI (z - 1) or PID z (z - 1)")
    kd_t = c                      # Kd / T
    kp = -b - 2.0 * kd_t
    ki = (a - kp - kd_t) / dt_from_s
    kd = kd_t * dt_from_s
    t = dt_to_s
    return np.array([kp + ki * t + kd / t, -(kp + 2.0 * kd / t), kd / t]), np.array([1.0, -1.0, 0.0])


def _wrap180(x_deg: float) -> float:
    return (x_deg + 180.0) % 360.0 - 180.0


class ElevonLoops(Law):
    """Five-loop elevon autopilot; ``gain_set`` is ``"designed"`` or ``"field"``."""

    name = "elevon"

    def __init__(self, vehicle: VehicleConfig, params: ParamStore, gain_set: str = "field") -> None:
        super().__init__(vehicle, params)
        if gain_set not in GAIN_SETS:
            raise ValueError(f"gain_set must be one of {', '.join(GAIN_SETS)}, got {gain_set!r}")
        missing = [d.name for d in self.param_defs(vehicle) if d.name not in params]
        if missing:
            raise ValueError(f"parameters not declared: {', '.join(missing[:4])}...; "
                             "declare ElevonLoops.param_defs(vehicle) first (laws.make_law does)")
        self.gain_set = gain_set
        self.mixer = ElevonMixer.from_vehicle(vehicle)
        self._rates = {loop: float(vehicle.section("controllers", loop, "rate_hz")) for loop in LOOP_TAGS}
        self._inner = RateDivider(self._rates["pitch"])
        self._outer = RateDivider(self._rates["airspeed"])
        if {self._rates["pitch"], self._rates["roll"]} != {self._rates["pitch"]} or len(
                {self._rates[k] for k in ("airspeed", "heading", "altitude")}) != 1:
            raise VehicleFileError(f"{vehicle.path}: pitch/roll and airspeed/heading/altitude "
                                   "loops must share one rate each")
        self._ctl: dict[str, DiscreteTF] = {}
        self._in = dict.fromkeys(LOOP_TAGS, 0.0)
        for loop in LOOP_TAGS:
            self._build(loop, bumpless=False)
        self._read_limits()
        params.subscribe(self._on_param, prefix="EL")
        self._t_last_us: int | None = None
        self.reset(None)

    # -- parameters ---------------------------------------------------------
    @classmethod
    def param_defs(cls, vehicle: VehicleConfig) -> list[ParamDef]:
        defs: list[ParamDef] = []
        for gs in GAIN_SETS:
            for loop in LOOP_TAGS:
                table = vehicle.section("controllers", loop, gs)
                k_name, z_names = loop_param_names(gs, loop, vehicle)
                k = float(table["gain"])
                bound = max(1000.0, 100.0 * abs(k))
                doc = vehicle.section("controllers", loop).get("doc", loop)
                defs.append(ParamDef(k_name, k, -bound, bound, "",
                                     f"{gs} {loop} gain; {doc}"))
                for name, i in zip(z_names, _zero_factors(table["num"])):
                    defs.append(ParamDef(name, -float(table["num"][i][1]), -1.0, 1.0, "",
                                         f"{gs} {loop} numerator zero (z plane)"))
        trim = vehicle.section("trim")
        lo, hi = vehicle.actuator_limits()
        i_thr = list(vehicle.section("actuators", "names")).index("throttle")
        thr_trim = float(trim["throttle_units"]) / float(trim["throttle_full_units"])
        c_h = vehicle.controller("heading", "designed")
        esign = -1.0 if float(np.sum(c_h.num)) < 0 else 1.0
        defs += [
            ParamDef("EL_AIRSPD_TRIM", float(trim["airspeed_m_s"]), 5.0, 60.0, "m/s",
                     "airspeed command when the setpoint gives none"),
            ParamDef("EL_ROLL_MAX", 30.0, 5.0, 60.0, "deg", "roll command limit (heading loop output)"),
            ParamDef("EL_PITCH_MAX", 15.0, 2.0, 40.0, "deg", "pitch command limit (airspeed loop output)"),
            ParamDef("EL_THR_MIN", float(lo[i_thr]), 0.0, 1.0, "", "lowest throttle in auto (0..1)"),
            ParamDef("EL_THR_MAX", float(hi[i_thr]), 0.0, 1.0, "", "highest throttle in auto (0..1)"),
            ParamDef("EL_THR_TRIM", thr_trim, 0.0, 1.0, "", "trim throttle (0..1); C_a adds to it"),
            ParamDef("EL_HDG_ESIGN", esign, -1.0, 1.0, "",
                     "heading error sign into C_h: +1 h_d - h, -1 h - h_d (Table II C_h < 0)"),
            ParamDef("EL_XTRK_LOOK", 150.0, 0.0, 2000.0, "m",
                     "line-following lookahead; 0 = fly the bearing to the waypoint"),
            ParamDef("EL_ROLL_FF", float(vehicle.get("guidance", "roll_ff_gain", default=1.0)),
                     0.0, 2.0, "", "gain on the guidance's bank feed-forward (attitude_sp.roll_rad) "
                     "added to C_h's roll command in position modes; 0 = C_h alone"),
            ParamDef("EL_MIX_ROLLPRI", 1.0, 0.0, 1.0, "", "1: roll keeps priority at elevon saturation, 0: pitch"),
        ]
        return defs

    def _tf_from_params(self, loop: str) -> tuple[np.ndarray, np.ndarray]:
        table = self.vehicle.section("controllers", loop, self.gain_set)
        k_name, z_names = loop_param_names(self.gain_set, loop, self.vehicle)
        factors = [list(map(float, f)) for f in table["num"]]
        for name, i in zip(z_names, _zero_factors(table["num"])):
            factors[i] = [1.0, -self.params[name]]
        num = np.array([1.0])
        for f in factors:
            num = np.polymul(num, f)
        den = np.array([1.0])
        for f in table["den"]:
            den = np.polymul(den, np.asarray(f, float))
        num = self.params[k_name] * num
        grid_hz = float(self.vehicle.get("printed_grid_hz", f"{self.gain_set}_{loop}",
                                         default=self._rates[loop]))
        if abs(grid_hz - self._rates[loop]) > 1e-9:
            # Printed on another sample grid (docs/elevon-design.md): run the same PID here.
            num, den = regrid_pid(num, den, 1.0 / grid_hz, 1.0 / self._rates[loop])
        return num, den

    def _build(self, loop: str, bumpless: bool) -> None:
        num, den = self._tf_from_params(loop)
        new = DiscreteTF(num, den, dt_s=1.0 / self._rates[loop], name=f"C_{loop}")
        old = self._ctl.get(loop)
        if old is not None:
            new.set_limits(old.out_min, old.out_max)
            if bumpless:
                new.initialize(self._in[loop], old.y)
        self._ctl[loop] = new

    def _read_limits(self) -> None:
        p = self.params
        lim = self.mixer.limit_deg
        self.mixer.roll_priority = p["EL_MIX_ROLLPRI"] >= 0.5
        full = self.mixer.throttle_full_units
        self._thr_trim_u = p["EL_THR_TRIM"] * full
        thr_lo, thr_hi = p["EL_THR_MIN"] * full, p["EL_THR_MAX"] * full
        if thr_lo > thr_hi:
            thr_lo = thr_hi
        self._ctl["pitch"].set_limits(-lim, lim)
        self._ctl["roll"].set_limits(-2.0 * lim, 2.0 * lim)
        self._ctl["airspeed"].set_limits(-p["EL_PITCH_MAX"], p["EL_PITCH_MAX"])
        self._ctl["heading"].set_limits(-p["EL_ROLL_MAX"], p["EL_ROLL_MAX"])
        self._ctl["altitude"].set_limits(thr_lo - self._thr_trim_u, thr_hi - self._thr_trim_u)
        self._roll_max_deg, self._pitch_max_deg = p["EL_ROLL_MAX"], p["EL_PITCH_MAX"]
        self._airspeed_trim = p["EL_AIRSPD_TRIM"]
        self._hdg_sign = 1.0 if p["EL_HDG_ESIGN"] >= 0 else -1.0
        self._look_m = p["EL_XTRK_LOOK"]
        self._ff_gain = p["EL_ROLL_FF"]

    def _on_param(self, name: str, value: float) -> None:
        tag = f"EL{GAIN_SETS[self.gain_set]}_"
        if name.startswith(tag):
            loop = next(k for k, v in LOOP_TAGS.items() if name.startswith(f"{tag}{v}_"))
            self._build(loop, bumpless=True)
        self._read_limits()

    # -- Law interface ------------------------------------------------------
    @property
    def base_rate_hz(self) -> float:
        return self._rates["pitch"]

    def rates_hz(self) -> dict[str, float]:
        return dict(self._rates)

    def controller(self, loop: str) -> DiscreteTF:
        """The live controller of ``loop`` (for reports and tests)."""
        return self._ctl[loop]

    def reset(self, state: VehicleState | None) -> None:
        for c in self._ctl.values():
            c.reset()
        self._in = dict.fromkeys(LOOP_TAGS, 0.0)
        self._inner.reset()
        self._outer.reset()
        self._engage = True
        self._alt_engage = False
        self._hold_hdg: float | None = None
        self._hold_alt: float | None = None
        self._leg: tuple[float, float, float, float] | None = None  # start n, e, target n, e
        self._theta_d = self._phi_d = 0.0
        self._guiding = False  # the last heading command came from position guidance
        self._thr_inc = 0.0
        self._d_a = self._d_d = 0.0
        self._out = (0.0, 0.0, self.params["EL_THR_TRIM"])
        self._t_last_us = None

    def update(self, t_us: int, state: VehicleState, setpoint: TrajectorySetpoint,
               attitude_sp: AttitudeSetpoint, mode: ControlMode) -> ActuatorControls:
        if self._t_last_us is not None and t_us < self._t_last_us:
            raise ValueError(f"elevon law: time went backwards ({t_us} < {self._t_last_us} us); call reset()")
        self._t_last_us = t_us
        if not mode.armed:
            self._engage = True
            self._d_a = self._d_d = 0.0
            self._thr_inc = 0.0
            return ActuatorControls(t_us, np.array([0.0, 0.0, 0.0]), False)
        if self._inner.due(t_us):
            if not mode.attitude:
                self._manual(attitude_sp)
            else:
                self._auto(t_us, state, setpoint, attitude_sp, mode)
        return ActuatorControls(t_us, np.array(self._out), True)

    # -- modes ----------------------------------------------------------------
    def _manual(self, sp: AttitudeSetpoint) -> None:
        lim = self.mixer.limit_deg
        pitch = sp.pitch_rad if math.isfinite(sp.pitch_rad) else 0.0
        roll = sp.roll_rad if math.isfinite(sp.roll_rad) else 0.0
        d_a = -pitch * _DEG / self._pitch_max_deg * lim
        d_d = 2.0 * roll * _DEG / self._roll_max_deg * lim
        thr = sp.thrust if math.isfinite(sp.thrust) else self.params["EL_THR_TRIM"]
        self._apply(d_a, d_d, self.mixer.throttle_units(min(max(thr, 0.0), 1.0)) - self._thr_trim_u)
        self._engage = True

    def _apply(self, d_a_deg: float, d_d_deg: float, thr_inc_units: float) -> None:
        left, right, self._d_a, self._d_d = self.mixer.surfaces(d_a_deg, d_d_deg)
        self._thr_inc = thr_inc_units
        self._out = (left, right, self.mixer.throttle_norm(self._thr_trim_u + thr_inc_units))

    def _auto(self, t_us: int, state: VehicleState, sp: TrajectorySetpoint,
              att_sp: AttitudeSetpoint, mode: ControlMode) -> None:
        roll, pitch, yaw = state.euler_rad.tolist()
        if not (state.attitude_valid and math.isfinite(roll + pitch + yaw)):
            self._apply(0.0, 0.0, 0.0)
            self._engage = True
            return
        roll_deg, pitch_deg, hdg_deg = roll * _DEG, pitch * _DEG, yaw * _DEG
        engage = self._engage
        if engage:
            self._outer.reset()  # re-engage: run the outer loops now, on a fresh 5 Hz grid
        if self._outer.due(t_us):
            self._outer_loops(state, sp, att_sp, mode, hdg_deg, engage)
        e_theta = self._theta_d - pitch_deg
        e_phi = self._phi_d - roll_deg
        c_p, c_r = self._ctl["pitch"], self._ctl["roll"]
        if engage:
            c_p.initialize(e_theta, self._d_a)
            c_r.initialize(e_phi, self._d_d)
            self._engage = False
        self._in["pitch"], self._in["roll"] = e_theta, e_phi
        d_a = c_p.update(e_theta)
        d_d = c_r.update(e_phi)
        self._apply(d_a, d_d, self._thr_inc)
        c_p.track(self._d_a)
        c_r.track(self._d_d)

    def _outer_loops(self, state: VehicleState, sp: TrajectorySetpoint, att_sp: AttitudeSetpoint,
                     mode: ControlMode, hdg_deg: float, engage: bool) -> None:
        ctl = self._ctl
        # airspeed -> pitch command
        v = state.airspeed_m_s
        v_cmd = sp.airspeed_m_s if math.isfinite(sp.airspeed_m_s) else self._airspeed_trim
        if math.isfinite(v):
            e_v = v_cmd - v
            if engage:
                ctl["airspeed"].initialize(e_v, 0.0)
            self._in["airspeed"] = e_v
            self._theta_d = ctl["airspeed"].update(e_v)
        else:
            self._theta_d = 0.0
        # heading -> roll command
        h_cmd = self._heading_command(state, sp, mode, hdg_deg)
        e_h = self._hdg_sign * _wrap180(h_cmd - hdg_deg)
        if engage:
            ctl["heading"].initialize(e_h, 0.0)
        self._in["heading"] = e_h
        phi_d = ctl["heading"].update(e_h)
        ff = att_sp.roll_rad * _DEG if self._guiding else 0.0
        if ff == ff and ff != 0.0:  # NaN: no feed-forward
            lim = self._roll_max_deg
            phi_d = min(max(phi_d + self._ff_gain * min(max(ff, -lim), lim), -lim), lim)
        self._phi_d = phi_d
        # altitude -> throttle
        alt = -float(state.pos_ned_m[2])
        if mode.altitude and state.altitude_valid and math.isfinite(alt):
            z_sp = float(sp.pos_ned_m[2])
            if math.isfinite(z_sp):
                a_cmd = -z_sp
                self._hold_alt = None
            else:
                if self._hold_alt is None:
                    self._hold_alt = alt
                a_cmd = self._hold_alt
            e_a = a_cmd - alt
            if engage or self._alt_engage:
                ctl["altitude"].initialize(e_a, self._thr_inc)
                self._alt_engage = False
            self._in["altitude"] = e_a
            self._thr_inc = ctl["altitude"].update(e_a)
        else:
            thr = att_sp.thrust if (not mode.altitude and math.isfinite(att_sp.thrust)) else None
            self._thr_inc = (self.mixer.throttle_units(thr) - self._thr_trim_u) if thr is not None else 0.0
            self._alt_engage = True

    def _heading_command(self, state: VehicleState, sp: TrajectorySetpoint,
                         mode: ControlMode, hdg_deg: float) -> float:
        """Heading command, degrees: line following to the target waypoint, or a hold."""
        n_t, e_t = float(sp.pos_ned_m[0]), float(sp.pos_ned_m[1])
        self._guiding = bool(mode.position and state.position_valid and math.isfinite(n_t + e_t))
        if self._guiding:
            n, e = float(state.pos_ned_m[0]), float(state.pos_ned_m[1])
            self._hold_hdg = None
            leg = self._leg
            if leg is None or abs(leg[2] - n_t) + abs(leg[3] - e_t) > 1e-3:
                start = (leg[2], leg[3]) if leg is not None else (n, e)
                leg = self._leg = (start[0], start[1], n_t, e_t)
            return self._guidance(n, e, leg) * _DEG
        self._leg = None
        if math.isfinite(sp.yaw_rad):
            return sp.yaw_rad * _DEG
        if self._hold_hdg is None:
            self._hold_hdg = hdg_deg
        return self._hold_hdg

    def _guidance(self, n: float, e: float, leg: tuple[float, float, float, float]) -> float:
        """Bearing (rad) to a point EL_XTRK_LOOK ahead on the leg, or to the waypoint."""
        n0, e0, n1, e1 = leg
        dn, de = n1 - n0, e1 - e0
        length = math.hypot(dn, de)
        if self._look_m <= 0.0 or length < 1.0:
            return math.atan2(e1 - e, n1 - n)
        tn, te = dn / length, de / length
        along = (n - n0) * tn + (e - e0) * te
        aim = along + self._look_m
        if aim >= length:
            return math.atan2(e1 - e, n1 - n)
        return math.atan2(e0 + te * aim - e, n0 + tn * aim - n)
