"""Elevon flying-wing plant: the P15035 identified models as one state-space plant.

The vehicle file's 5 Hz transfer functions are realised and chained
(:mod:`sitl.elevon_model`; outputs in degrees, m/s and m as identified):

* theta = theta_q * (7) q_dA * dA, and airspeed increment = (19) v_theta * theta
* phi = phi_p * (8) p_dD * dD
* psi_id = psi_r * (9) r_dD * dD  (the identified yaw, a diagnostic output)
* altitude increment = (30) alt_throttle * throttle increment

The discrete realisation (15 states) is converted to continuous time by
the ZOH d2c ``logm([[Ad, Bd], [0, I]]) / T``
(:func:`mavpilot.control.statespace.undiscretize`), so it can be
re-discretised exactly at any step size. Kinematics on top:

* course over the air ``chi' = g tan(phi) / V`` (coordinated turn); nose
  heading ``psi = chi - c phi`` with ``c = g T / (V_trim (z0 - 1))`` where
  z0 is the zero of (26): the 5 Hz ZOH psi/phi is then
  ``-c (z - z0) / (z - 1)``, (26)'s adverse-yaw zero with its 0.9044 pole
  moved to the turn integrator. The yaw lag vanishes when wings level.
  With ``yaw_model="identified"`` the heading is the paper's own yaw
  instead, ``psi = psi_id`` (so the yaw gyro follows (9)), and the course
  follows it: a held bank then gives a heading offset ((9)/(8) ~ (26)), not
  a turn, since the identified increment models hold only near level
  flight. For identifying (9) on straight flights, not for missions.
* airspeed = V_trim + (19) response + a gust term: a change of the wind
  along the course changes airspeed at once (inertia) and decays with
  (19)'s time constant (speed stability).
* height = start height + (30) response + the pitch contribution + vertical
  wind. Pitch contribution (``pitch_altitude``): ``"energy"`` (default) the
  kinetic energy (19) takes out of the airspeed, ``-(V/g) dv_19`` (bounded:
  0.71 m per degree held); ``"path"`` the integral of ``k V sin(dtheta)``.
* ground velocity = V along (course, flight-path angle) + wind; body rates
  from the Euler-angle rates; specific force from the change of ground
  velocity, so a coordinated turn reads ~0 laterally.

See ``docs/plants.md`` for the modelling choices.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.control import matfun
from mavpilot.control.statespace import undiscretize
from mavpilot.models.vehicle_file import VehicleConfig
from sitl.common import check_dt
from sitl.elevon_model import INPUTS, OUTPUTS, assemble_discrete
from sitl.truth import Kinematics, TruthCache, TruthState, euler_to_quat

G_M_S2 = 9.81
D2R = math.pi / 180.0


class ElevonPlant(TruthCache):
    """Identified elevon wing at trim + turn/airspeed/altitude kinematics + touchdown.

    Parameters
    ----------
    vehicle : VehicleConfig
        A ``fixed_wing`` vehicle file with the models above, ``[trim]``, ``[mixing]``.
    airborne : bool
        Must be True: the wing starts flying at trim (hand launch or engaged in flight).
    alt_m : float, optional
        Start height above home (m); default ``[trim].engage_altitude_m`` (60 m).
        A hand launch is a low start, e.g. ``alt_m=2``.
    yaw_rad : float
        Start heading (rad from north).
    pos_ne_m : (float, float)
        Start north/east about home (m).
    pitch_altitude : {"energy", "path"}, optional
        How pitch moves the height (the identified models leave it open).
        ``"energy"``: the height gained is the kinetic energy (19) takes
        out of the airspeed, ``dh = -(V/g) dv_19`` (constant throttle adds
        no energy, so a held pitch gives a bounded zoom, not a climb).
        ``"path"``: the flight path follows pitch, ``h' = k V sin(dtheta)``
        with ``k = pitch_climb_gain`` (a held pitch climbs for ever).
        Default: ``[plant].pitch_altitude`` of the vehicle file, else "energy".
    yaw_model : {"kinematic", "identified"}, optional
        ``"kinematic"`` (default): coordinated turn with (26)'s adverse yaw.
        ``"identified"``: heading and course are ``psi_id`` (the yaw gyro follows
        (9)); the wing then cannot hold a turn (module docstring).
        Default: ``[plant].yaw_model`` of the vehicle file, else "kinematic".
    pitch_climb_gain : float
        ``k`` of the ``"path"`` model (1: the path follows pitch).
    substeps : int
        Each :meth:`step` is split into this many ZOH steps.
    """

    def __init__(self, vehicle: VehicleConfig, *, airborne: bool = True, alt_m: float | None = None,
                 yaw_rad: float = 0.0, pos_ne_m=(0.0, 0.0), pitch_altitude: str | None = None,
                 pitch_climb_gain: float = 1.0, substeps: int = 1, yaw_model: str | None = None) -> None:
        if vehicle.kind != "fixed_wing":
            raise ValueError(f"ElevonPlant needs a fixed_wing vehicle, {vehicle.name!r} is {vehicle.kind}")
        if not airborne:
            raise ValueError("the elevon wing has no undercarriage: it starts airborne (hand launch)")
        Ad5, Bd5, C, D, T = assemble_discrete(vehicle)
        if np.any(D != 0.0):
            raise ValueError(f"{vehicle.path}: assembled model has direct feedthrough; expected strictly proper chains")
        self.Ac, self.Bc = undiscretize(Ad5, Bd5, T)
        self.C = C
        self.T_id_s = T
        n = self.Ac.shape[0]
        self._n = n
        # y = C x, ydot = C (Ac x + Bc u): one (10 x n+3) map of [x, u].
        self._Y = np.vstack([np.hstack([C, np.zeros((5, 3))]), np.hstack([C @ self.Ac, C @ self.Bc])])
        self._disc: dict[float, np.ndarray] = {}
        self._z = np.zeros(n + 3)

        trim = vehicle.section("trim")
        self.v_trim_m_s = float(trim["airspeed_m_s"])
        self.thr_trim_units = float(trim["throttle_units"])
        self.thr_full_units = float(trim["throttle_full_units"])
        self.stall_m_s = float(trim.get("stall_airspeed_m_s", 0.0))
        self.elevon_max_deg = float(vehicle.section("mixing")["elevon_max_deg"])
        lo, hi = vehicle.actuator_limits()
        self._lo, self._hi = [float(v) for v in lo], [float(v) for v in hi]
        self.max_sink_m_s = float(vehicle.get("ground", "max_touchdown_speed_m_s", default=3.0))
        self.max_bank_rad = math.radians(float(vehicle.get("limits", "max_bank_deg", default=80.0)))
        self.max_pitch_rad = math.radians(float(vehicle.get("limits", "max_pitch_deg", default=45.0)))
        z0 = np.roots(vehicle.tf("psi_phi").num)
        if z0.size != 1 or abs(z0[0].imag) > 0 or abs(z0[0].real - 1.0) < 1e-6:
            raise ValueError(f"{vehicle.path}: [models.psi_phi] must have one real zero away from 1")
        self.adverse_yaw = G_M_S2 * T / (self.v_trim_m_s * (float(z0[0].real) - 1.0))
        (p19,) = np.roots(vehicle.tf("v_theta").den)
        self.tau_speed_s = -T / math.log(float(p19.real))
        self.pitch_climb_gain = float(pitch_climb_gain)
        mode = pitch_altitude or str(vehicle.get("plant", "pitch_altitude", default="energy"))
        if mode not in ("energy", "path"):
            raise ValueError(f"pitch_altitude must be 'energy' or 'path', got {mode!r}")
        self.pitch_altitude = mode
        yaw_model = yaw_model or str(vehicle.get("plant", "yaw_model", default="kinematic"))
        if yaw_model not in ("kinematic", "identified"):
            raise ValueError(f"yaw_model must be 'kinematic' or 'identified', got {yaw_model!r}")
        self.yaw_model = yaw_model
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.substeps = int(substeps)

        alt = float(trim["engage_altitude_m"] if alt_m is None else alt_m)
        if not alt > 0.0:
            raise ValueError(f"alt_m must be > 0 for an airborne start, got {alt}")
        self._x = np.zeros(n)
        self._y = [0.0] * 10
        self._h0, self._h_extra = alt, 0.0
        self._chi = self._psi0 = float(yaw_rad)
        self._gust_v = 0.0
        self._ne = [float(pos_ne_m[0]), float(pos_ne_m[1])]
        self._wind = (0.0, 0.0, 0.0)
        self._u = (0.0, 0.0, 0.0)
        self._vg = (self.v_trim_m_s * math.cos(self._chi), self.v_trim_m_s * math.sin(self._chi), 0.0)
        self._acc = (0.0, 0.0, 0.0)
        self._airspeed = self.v_trim_m_s
        self.on_ground = False
        self.crashed = False
        self.crash_reason = ""
        self.t_us = 0
        self._truth: TruthState | None = None
        self._kin: Kinematics | None = None

    def discrete(self, h_s: float) -> np.ndarray:
        """[Ad | Bd] (n x n+3) of the continuous plant for a ZOH step of ``h_s`` (cached)."""
        key = round(h_s, 9)
        M = self._disc.get(key)
        if M is None:
            n = self._n
            aug = np.zeros((n + 3, n + 3))
            aug[:n, :n], aug[:n, n:] = self.Ac, self.Bc
            M = np.ascontiguousarray(matfun.expm(aug * h_s)[:n, :])
            self._disc[key] = M
        return M

    def mix(self, controls, armed: bool) -> tuple[float, float, float]:
        """Normalised (elevon_left, elevon_right, throttle) -> (dA deg, dD deg, throttle increment units)."""
        c = [min(max(float(v), lo), hi) for v, lo, hi in zip(controls, self._lo, self._hi)]
        dl, dr = c[0] * self.elevon_max_deg, c[1] * self.elevon_max_deg
        thr = c[2] * self.thr_full_units if armed else 0.0  # disarmed: motor stopped
        return 0.5 * (dl + dr), dl - dr, thr - self.thr_trim_units

    def step(self, controls, armed: bool, dt_s: float, wind_ned_m_s=(0.0, 0.0, 0.0)) -> None:
        """Advance ``dt_s`` seconds with controls and wind held over the step.

        Parameters
        ----------
        controls : sequence of 3 floats
            (elevon_left, elevon_right) in -1..1 and throttle in 0..1.
        armed : bool
            Motor enabled; disarmed cuts the throttle, elevons still move.
        dt_s : float
            Step length (s).
        wind_ned_m_s : sequence of 3 floats
            Air-mass velocity over the ground, NED (m/s).
        """
        dt = check_dt(dt_s)
        c = [float(v) for v in controls]
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"controls must be 3 finite values (elevon_left, elevon_right, throttle), got {controls!r}")
        w = tuple(float(v) for v in wind_ned_m_s)
        if len(w) != 3 or not all(math.isfinite(v) for v in w):
            raise ValueError(f"wind_ned_m_s must be 3 finite values, got {wind_ned_m_s!r}")
        self._truth = self._kin = None
        self.t_us += int(round(dt * 1e6))
        if self.on_ground or self.crashed:
            self._wind = w
            return
        self._u = self.mix(c, armed)
        # Wind change along the course changes airspeed at once (the wing's inertia).
        ch, sh = math.cos(self._chi), math.sin(self._chi)
        self._gust_v -= (w[0] - self._wind[0]) * ch + (w[1] - self._wind[1]) * sh
        self._wind = w
        h = dt / self.substeps
        M = self.discrete(h)
        decay = math.exp(-h / self.tau_speed_s)
        for _ in range(self.substeps):
            self._substep(M, h, decay)
            if self.on_ground:
                break

    def _substep(self, M: np.ndarray, h: float, decay: float) -> None:
        z, n = self._z, self._n
        z[:n], z[n:] = self._x, self._u
        phi0 = self._y[2] * D2R
        self._x = M @ z
        z[:n] = self._x
        y = (self._Y @ z).tolist()
        self._y = y
        theta, dv, phi, _, dh = y[0] * D2R, y[1], y[2] * D2R, y[3], y[4]
        self._gust_v *= decay
        V = self.v_trim_m_s + dv + self._gust_v
        if V < self.stall_m_s:
            self._crash(f"stall: airspeed {V:.1f} m/s below {self.stall_m_s:.1f} m/s")
        elif abs(phi) > self.max_bank_rad or abs(theta) > self.max_pitch_rad:
            self._crash(f"loss of control: roll {math.degrees(phi):.0f} deg, pitch "
                        f"{math.degrees(theta):.0f} deg beyond the identified model's range")
        if self.crashed:
            return
        if self.yaw_model == "identified":
            self._chi = self._psi0 + y[3] * D2R  # psi_id, deg
        else:
            phim = 0.5 * (phi0 + phi)
            self._chi += G_M_S2 * math.tan(phim) / V * h
        if self.pitch_altitude == "energy":
            climb_pitch = -V / G_M_S2 * y[6]   # kinetic energy (19) removes goes into height
        else:
            climb_pitch = self.pitch_climb_gain * V * math.sin(theta)
        climb_air = y[9] + climb_pitch
        self._h_extra += climb_pitch * h - self._wind[2] * h
        sg = max(-1.0, min(1.0, climb_air / V))
        cg = math.sqrt(1.0 - sg * sg)
        wn, we, wd = self._wind
        vg = (V * cg * math.cos(self._chi) + wn, V * cg * math.sin(self._chi) + we, -V * sg + wd)
        v0 = self._vg
        self._ne[0] += 0.5 * (v0[0] + vg[0]) * h
        self._ne[1] += 0.5 * (v0[1] + vg[1]) * h
        self._acc = ((vg[0] - v0[0]) / h, (vg[1] - v0[1]) / h, (vg[2] - v0[2]) / h)
        self._vg = vg
        self._airspeed = V
        if self._h0 + dh + self._h_extra <= 0.0:  # end of the landing glide
            sink = vg[2]
            self.on_ground = True
            self._h_extra = -self._h0 - dh
            if sink > self.max_sink_m_s:
                self._crash(f"hard landing: sink {sink:.2f} m/s > max {self.max_sink_m_s:.2f} m/s")
            elif abs(phi) > math.radians(30.0):
                self._crash(f"wing-tip strike: touchdown at {math.degrees(phi):.0f} deg bank")

    def _crash(self, reason: str) -> None:
        self.crashed, self.crash_reason = True, reason

    # -- outputs -------------------------------------------------------------
    @property
    def outputs(self) -> dict[str, float]:
        """The linear model's outputs (OUTPUTS names: deg, m/s, m increments about trim)."""
        return dict(zip(OUTPUTS, self._y[:5]))

    def channel(self, output: str, input: str):
        """Continuous SISO ``control.StateSpace`` from one input (INPUTS) to one output (OUTPUTS).

        Only the states of the output's chain are kept, so the model is minimal.
        """
        if output not in OUTPUTS or input not in INPUTS:
            raise ValueError(f"output must be one of {OUTPUTS} and input one of {INPUTS}")
        import control

        i, j = OUTPUTS.index(output), INPUTS.index(input)
        keep = np.flatnonzero(np.abs(self.C[i]) > 0)
        # close the set over the states that drive the kept ones
        while True:
            more = np.flatnonzero(np.any(np.abs(self.Ac[keep]) > 0, axis=0))
            if set(more) <= set(keep):
                break
            keep = np.union1d(keep, more)
        return control.ss(self.Ac[np.ix_(keep, keep)], self.Bc[keep, j:j + 1], self.C[i:i + 1, keep], 0)

    def translate_ned(self, dn_m: float, de_m: float, dd_m: float) -> None:
        """Move the vehicle by (dn, de, dd) m NED, nothing else changed (see World.coast)."""
        self._ne[0] += float(dn_m)
        self._ne[1] += float(de_m)
        self._h_extra -= float(dd_m)
        self._truth = self._kin = None

    @property
    def pos_ned_tuple(self) -> tuple[float, float, float]:
        """Position NED (m), without building a TruthState."""
        return self._ne[0], self._ne[1], -self.altitude_m

    @property
    def airspeed_m_s(self) -> float:
        """Airspeed (m/s), without building a TruthState."""
        return 0.0 if self.on_ground else self._airspeed

    @property
    def altitude_m(self) -> float:
        """Height above home (m)."""
        return self._h0 + self._y[4] + self._h_extra

    def _build_kinematics(self) -> Kinematics:
        y = self._y
        theta, phi = y[0] * D2R, y[2] * D2R
        thd, phd = y[5] * D2R, y[7] * D2R
        V = self._airspeed
        identified = self.yaw_model == "identified"
        psi = self._chi if identified else self._chi - self.adverse_yaw * phi
        if self.on_ground:
            theta = phi = thd = phd = psd = 0.0
            vel = (0.0, 0.0, 0.0)
            acc = (0.0, 0.0, 0.0)
            V = 0.0
        else:
            psd = y[8] * D2R if identified else G_M_S2 * math.tan(phi) / V - self.adverse_yaw * phd
            vel, acc = self._vg, self._acc
        sph, cph, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
        rates = (phd - psd * sth, thd * cph + psd * sph * cth, -thd * sph + psd * cph * cth)
        quat = euler_to_quat(phi, theta, psi)
        # Specific force: R^T (a - g), with R^T from the Euler angles.
        fn, fe, fd = acc[0], acc[1], acc[2] - G_M_S2
        cps, sps = math.cos(psi), math.sin(psi)
        fx = cth * cps * fn + cth * sps * fe - sth * fd
        fy = (sph * sth * cps - cph * sps) * fn + (sph * sth * sps + cph * cps) * fe + sph * cth * fd
        fz = (cph * sth * cps + sph * sps) * fn + (cph * sth * sps - sph * cps) * fe + cph * cth * fd
        yaw = math.atan2(sps, cps)
        return Kinematics(self.t_us, (self._ne[0], self._ne[1], -self.altitude_m), tuple(vel),
                          (phi, theta, yaw), quat, rates, (fx, fy, fz), V)
