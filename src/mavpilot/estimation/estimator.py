"""The estimator facade: sensor samples in, :class:`VehicleState` out.

Wires the attitude filter (:mod:`.attitude`) and the navigation filter
(:mod:`.navigation`) together, owns the GPS/baro bookkeeping (origin,
baro offset, innovation gates, glitch resets, loss timeout, airspeed dead
reckoning; the GPS side is in :mod:`.gps_fusion`), the accelerometer
offsets ``EST_ACC_OFS_*`` and their calibration (:mod:`.calibration`), and
reports health for the commander. Time is the samples' simulation
timestamps; nothing here reads a clock.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from mavpilot.navigation.geodesy import GeoOrigin
from mavpilot.params import ParamDef, ParamStore
from mavpilot.topics import SensorSample, VehicleState

from . import calibration as cal
from .attitude import GRAVITY_M_S2, AttitudeFilter, euler_to_quat, tilt_from_accel
from .gps_fusion import GpsFusion, _floats3
from .health import EstimatorHealth, RejectionGate as _Gate
from .navigation import NavFilter
from .parameters import ACC_OFS_MAX_M_S2, estimator_param_defs


class Estimator(GpsFusion):
    """Attitude, velocity and position of the vehicle from its own sensors.

    Parameters
    ----------
    params : ParamStore
        Must already hold :meth:`param_defs`; changes are applied live.
    origin : GeoOrigin or None
        Home, the origin of ``pos_ned_m``. None: the first 3D fix becomes home.
    """

    #: gaps between IMU samples longer than this integrate only this long (s)
    DT_MAX_S = 0.1
    #: airspeed dead-reckoning fuse interval (s)
    DR_PERIOD_S = 0.2

    def __init__(self, params: ParamStore, origin: GeoOrigin | None = None) -> None:
        if not isinstance(params, ParamStore):
            raise TypeError(f"params must be a ParamStore, got {type(params).__name__}")
        missing = [d.name for d in self.param_defs() if d.name not in params]
        if missing:
            raise ValueError(f"Estimator: parameters not declared in the store: {missing}")
        if origin is not None and not isinstance(origin, GeoOrigin):
            raise TypeError(f"origin must be a GeoOrigin or None, got {type(origin).__name__}")
        self._params = params
        self._given_origin = origin
        self.att = AttitudeFilter()
        self.nav = self._new_nav()
        self._cal: cal.AccelCalibration | None = None  # survives reset(): it averages raw samples
        self._cal_done: Callable[[cal.AccelCalResult], None] | None = None
        self._load_params()
        params.subscribe(self._on_param, prefix="EST_")
        self.reset()

    # -- parameters ------------------------------------------------------
    @staticmethod
    def param_defs() -> list[ParamDef]:
        """Parameters the estimator reads (declare them before constructing)."""
        return estimator_param_defs()

    def _load_params(self) -> None:
        p = self._params
        a = self.att
        a.kp_acc = p["EST_ATT_KP"]
        a.ki = p["EST_ATT_KI"]
        a.kp_mag = p["EST_MAG_KP"]
        a.set_declination(math.radians(p["EST_MAG_DEC"]))
        a.acc_tol = p["EST_ACC_TOL"]
        a.bias_max_rad_s = math.radians(p["EST_BIAS_MAX"])
        self._centrip = p["EST_CENTRIP"] >= 0.5
        self._tilt_aid_mode = int(round(p["EST_TILT_AID"]))
        self._aid_yaw_w = p["EST_AID_YAW_W"]
        self._f_h_dead = GRAVITY_M_S2 * math.sin(math.radians(p["EST_TILT_SIG0"]))
        kp = p["EST_ATT_KP"]
        self._lost_scale = p["EST_ATT_KP_LOST"] / kp if kp > 0.0 else 0.0
        self.nav.set_noise(*self._nav_noise())
        self._gps_p_nse = p["EST_GPS_P_NSE"]
        self._r_vel = p["EST_GPS_V_NSE"] ** 2
        self._r_baro = p["EST_BARO_NSE"] ** 2
        self._baro_tau_s = p["EST_BARO_TAU"]
        self._gate = p["EST_GATE_SIG"]
        self._glitch_us = int(p["EST_GLITCH_T"] * 1e6)
        self._tout_us = int(p["EST_GPS_TOUT"] * 1e6)
        self._r_dr = p["EST_DR_V_NSE"] ** 2
        self._wind_tau_s = p["EST_WIND_TAU"]
        self._acc_ofs = (p["EST_ACC_OFS_X"], p["EST_ACC_OFS_Y"], p["EST_ACC_OFS_Z"])

    def _nav_noise(self, f_h_m_s2: float = 0.0) -> tuple[float, float, float, float]:
        """Process noise of the nav filter: acceleration, vertical bias, horizontal bias and bias rate.

        ``f_h_m_s2`` is the horizontal specific force (NED), non-zero in a banked turn,
        through which a heading error leaks into the horizontal bias as well.
        """
        p = self._params
        q_b = p["EST_ABIAS_NSE"]
        if p["EST_TILT_AID"] < 0.5:
            return p["EST_ACC_NSE"], q_b, q_b, 0.0
        # The horizontal bias carries the tilt error as g * tilt, its rate the gyro bias error.
        g = GRAVITY_M_S2
        q_h = math.sqrt(q_b * q_b + (g * p["EST_TILT_NSE"]) ** 2 + (f_h_m_s2 * p["EST_YAW_NSE"]) ** 2)
        return p["EST_ACC_NSE"], q_b, q_h, g * p["EST_GBIAS_NSE"]

    def _new_nav(self) -> NavFilter:
        p = self._params
        if p["EST_TILT_AID"] < 0.5:
            return NavFilter(*self._nav_noise())
        g = GRAVITY_M_S2
        return NavFilter(*self._nav_noise(), rate_sigma0=g * math.radians(p["EST_GBIAS_SIG"]),
                         bias_sigma0_ne=g * math.sin(math.radians(p["EST_TILT_SIG0"])))

    def _on_param(self, name: str, value: float) -> None:
        self._load_params()

    # -- lifecycle ---------------------------------------------------------
    def reset(self) -> None:
        """Forget all estimates and counters. A home learnt from a fix is kept."""
        origin = getattr(self, "_origin", None) or self._given_origin
        self.att.reset()
        self.nav = self._new_nav()
        self._origin = origin
        self._ref_alt_m = origin.alt_m if origin is not None else math.nan
        self._baro_offset_m = 0.0
        self._baro_aligned = False  # offset set from GPS at least once
        self._baro_m = math.nan
        self._t_us = -1
        self._r = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._f_dt = (0.0, 0.0, 0.0)  # integral of the NED specific force since the last tilt correction
        self._fd_t = 0.0
        self._tilt_aided = False  # GPS-aided tilt has corrected the attitude (the bias is learnt)
        self._have_fix = False
        self._last_fix_us = -1
        self._last_alt_us = -1
        self._last_baro_us = -1
        self._airspeed = math.nan
        self._wind_ne = (0.0, 0.0)
        self._last_dr_us = -1
        self._dr_active = False
        self._g_pos, self._g_vel, self._g_alt, self._g_baro = _Gate(), _Gate(), _Gate(), _Gate()
        self._resets = 0
        self._recoveries = 0
        self._last_reset_us = -1
        self._bad_imu = 0
        self._cache: VehicleState | None = None
        self._baro_due: tuple[float, int] | None = None  # (baro alt m, t_us) kept for fuse_deferred

    @property
    def origin(self) -> GeoOrigin | None:
        """Home in use (None until the first 3D fix when none was given)."""
        return self._origin

    # -- IMU ---------------------------------------------------------------
    def update_imu(self, sample: SensorSample, defer_baro: bool = False) -> None:
        """Propagate with one IMU/mag/baro sample. Bad samples are dropped and counted.

        ``defer_baro``: keep the sample's baro altitude for :meth:`fuse_deferred`
        (the autopilot fuses it after the tick's controls went out, so the law
        sees the baro one base period late, as a delayed-fusion filter does).
        """
        if not isinstance(sample, SensorSample):
            raise TypeError(f"update_imu needs a SensorSample, got {type(sample).__name__}")
        if self._baro_due is not None:
            self.fuse_deferred()
        t = sample.timestamp_us
        gx, gy, gz = _floats3(sample.gyro_body_rad_s)
        fx, fy, fz = _floats3(sample.accel_body_m_s2)
        mx, my, mz = _floats3(sample.mag_body_gauss)
        if not math.isfinite(gx + gy + gz + fx + fy + fz):
            self._bad_imu += 1
            return
        if self._cal is not None:  # raw samples, before the offsets it is about to replace
            self._cal_sample(t, (gx, gy, gz), (fx, fy, fz), (mx, my, mz))
        ox, oy, oz = self._acc_ofs
        fx, fy, fz = fx - ox, fy - oy, fz - oz
        use_mag = math.isfinite(mx + my + mz)
        att = self.att
        self._cache = None
        if not att.initialised:
            att.initialise((fx, fy, fz), (mx, my, mz) if use_mag else None)
            self._r = att.dcm()
            self._t_us = t
            self._baro_sample(sample.baro_alt_m, t, first=True)
            return
        dt = (t - self._t_us) * 1e-6
        if not dt > 0.0:  # repeated or backwards timestamp
            self._bad_imu += 1
            return
        if dt > self.DT_MAX_S:
            dt = self.DT_MAX_S
        self._t_us = t
        self._airspeed = float(sample.airspeed_m_s)

        r = self._r
        vbx = vby = vbz = 0.0
        if self._centrip:
            # Airspeed first: omega x (Va, 0, 0) is exact in steady wind and, unlike
            # R^T v_gps, does not feed a yaw error back into the tilt (see docs).
            if self._airspeed > 3.0:
                vbx = self._airspeed
            elif self._have_fix:  # after a loss too: a dead-reckoned velocity beats none
                vn, ve, vd = self.nav.vel_ned()
                vbx = r[0] * vn + r[3] * ve + r[6] * vd  # R^T v
                vby = r[1] * vn + r[4] * ve + r[7] * vd
                vbz = r[2] * vn + r[5] * ve + r[8] * vd
        if self._nav_ok(t) and self._aiding_tilt():
            acc_scale = 0.0
        else:
            acc_scale = self._lost_scale if self._tilt_aided else 1.0
        att.update(gx, gy, gz, fx, fy, fz, mx, my, mz, dt, vbx, vby, vbz, use_mag, acc_scale)
        self._r = r = att.dcm()
        f_n = r[0] * fx + r[1] * fy + r[2] * fz
        f_e = r[3] * fx + r[4] * fy + r[5] * fz
        f_d = r[6] * fx + r[7] * fy + r[8] * fz
        sn, se, sd = self._f_dt
        self._f_dt = (sn + f_n * dt, se + f_e * dt, sd + f_d * dt)
        self._fd_t += dt
        self.nav.predict(f_n, f_e, f_d + GRAVITY_M_S2, dt)
        if defer_baro:
            self._baro_due = (sample.baro_alt_m, t)
        else:
            self._baro_sample(sample.baro_alt_m, t)
        if self._have_fix and t - self._last_fix_us > self._tout_us:
            self._dead_reckon(t)

    def fuse_deferred(self) -> None:
        """Fuse the baro sample that ``update_imu(defer_baro=True)`` kept, if any."""
        due = self._baro_due
        if due is not None:
            self._baro_due = None
            self._cache = None
            self._baro_sample(*due)

    def _baro_sample(self, baro_alt_m: float, t: int, first: bool = False) -> None:
        baro = float(baro_alt_m)
        if not math.isfinite(baro):
            return
        self._baro_m = baro
        self._last_baro_us = t
        if self._have_fix and not self._baro_aligned:  # first baro after the first fix
            self._baro_offset_m = baro - (self._ref_alt_m - self.nav.x_d[0])
            self._baro_aligned = True
        if math.isnan(self._ref_alt_m):  # no home yet: altitude relative to the first sample
            self._ref_alt_m = baro
        z = self._ref_alt_m - (baro - self._baro_offset_m)
        if first:
            self.nav.reset_d(0, z, self._r_baro)
            return
        nav = self.nav
        if nav.d_test(0, z, self._r_baro) <= self._gate:
            nav.fuse_d(0, z, self._r_baro)
            self._g_baro.accept()
        elif self._g_baro.reject(t, self._glitch_us):
            nav.reset_d(0, z, self._r_baro)

    def _dead_reckon(self, t: int) -> None:
        """GPS lost: fuse airspeed along the body x axis plus the last wind as NE velocity."""
        a = self._airspeed
        self._dr_active = a > 1.0
        if not self._dr_active or t - self._last_dr_us < self.DR_PERIOD_S * 1e6:
            return
        self._last_dr_us = t
        r = self._r
        self.nav.fuse_ne(1, a * r[0] + self._wind_ne[0], a * r[3] + self._wind_ne[1], self._r_dr)

    def _nav_ok(self, t: int) -> bool:
        return self._have_fix and t - self._last_fix_us <= self._tout_us

    # -- accelerometer calibration -------------------------------------------
    def start_accel_cal(self, kind: str,
                        on_done: Callable[[cal.AccelCalResult], None] | None = None) -> tuple[bool, str]:
        """Start a level-and-still accelerometer calibration (:mod:`.calibration`).

        It averages the next ``EST_CAL_T`` seconds of IMU samples (their
        time stamps); at the end the offsets go to ``EST_ACC_OFS_*`` through
        the parameter store, the attitude is re-levelled from the corrected
        mean (ArduPilot resets its AHRS; gyro bias and navigation are kept
        here), and ``on_done(result)`` is called from inside
        :meth:`update_imu`. Returns (False, why) when one is running, no IMU
        sample came yet, or the vehicle turns (``EST_CAL_GYR_SD``).
        """
        if kind not in cal.KINDS:
            raise ValueError(f"accel calibration kind must be one of {cal.KINDS}, got {kind!r}")
        if self._cal is not None:
            return False, "Accel calibration already running"
        if not self.att.initialised:
            return False, "Accel calibration: no IMU data yet"
        p = self._params
        gyr_sd = math.radians(p["EST_CAL_GYR_SD"])
        if math.sqrt(sum(w * w for w in self.att.rate)) > cal.START_RATE_SDS * gyr_sd:
            return False, "Accel calibration: vehicle moving"
        self._cal = cal.AccelCalibration(kind, p["EST_CAL_T"], p["EST_CAL_ACC_SD"], gyr_sd,
                                         self._acc_ofs, ACC_OFS_MAX_M_S2)
        self._cal_done = on_done
        return True, ""

    @property
    def accel_cal_running(self) -> bool:
        return self._cal is not None

    def _cal_sample(self, t: int, gyro, accel, mag) -> None:
        res = self._cal.add(t, gyro, accel, mag)
        if res is None:
            return
        done, self._cal, self._cal_done = self._cal_done, None, None
        if res.ok:
            for axis, value in zip("XYZ", res.offsets_m_s2):
                self._params.set(f"EST_ACC_OFS_{axis}", value)  # -> _load_params; PARAM_VALUE out
            ox, oy, oz = self._acc_ofs
            f = (res.mean_accel_m_s2[0] - ox, res.mean_accel_m_s2[1] - oy, res.mean_accel_m_s2[2] - oz)
            if math.isfinite(sum(res.mean_mag)):
                self.att.initialise(f, res.mean_mag)
            else:  # no magnetometer: level, heading kept
                self.att.q = euler_to_quat(*tilt_from_accel(*f), self.att.euler()[2])
            self._r = self.att.dcm()
            self._cache = None
        if done is not None:
            done(res)

    # -- outputs -----------------------------------------------------------
    def state(self) -> VehicleState:
        """The current estimate (cached until the next update)."""
        if self._cache is not None:
            return self._cache
        t = max(self._t_us, self._last_fix_us, 0)
        nav_ok = self._nav_ok(t)
        alt_ok = (self._last_baro_us >= 0 and t - self._last_baro_us <= self._tout_us) or nav_ok
        st = VehicleState(
            timestamp_us=t,
            euler_rad=np.array(self.att.euler()),
            rate_body_rad_s=np.array(self.att.rate),
            vel_ned_m_s=np.array(self.nav.vel_ned()),
            pos_ned_m=np.array(self.nav.pos_ned()),
            airspeed_m_s=self._airspeed,
            attitude_valid=self.att.initialised,
            velocity_valid=nav_ok,
            position_valid=nav_ok,
            altitude_valid=alt_ok,
            on_ground=False,
        )
        self._cache = st
        return st

    @property
    def gps_rejections(self) -> int:
        """GPS position samples rejected by the innovation gate."""
        return self._g_pos.count

    @property
    def last_glitch_us(self) -> int:
        """Sim time of the last rejected GPS position, -1 if none."""
        return self._g_pos.last_us

    @property
    def gyro_bias_rad_s(self) -> np.ndarray:
        """Estimated gyro bias, body axes."""
        return np.array(self.att.bias)

    @property
    def wind_ne_m_s(self) -> np.ndarray:
        """Horizontal wind estimate (airspeed vehicles; zeros otherwise)."""
        return np.array(self._wind_ne)

    def health(self) -> EstimatorHealth:
        """Counters and flags for the commander and telemetry."""
        t = max(self._t_us, self._last_fix_us, 0)
        s_h, s_v, s_vh, _ = self.nav.sigmas()
        return EstimatorHealth(
            timestamp_us=t,
            gps_lost=not self._nav_ok(t),
            gps_glitching=self._g_pos.active,
            dead_reckoning=self._dr_active and not self._nav_ok(t),
            gps_rejections=self._g_pos.count,
            gps_vel_rejections=self._g_vel.count,
            gps_alt_rejections=self._g_alt.count,
            baro_rejections=self._g_baro.count,
            gps_resets=self._resets,
            gps_recoveries=self._recoveries,
            last_glitch_us=self._g_pos.last_us,
            last_reset_us=self._last_reset_us,
            bad_imu_samples=self._bad_imu,
            accel_weight=self.att.acc_weight,
            pos_sigma_m=s_h,
            alt_sigma_m=s_v,
            vel_sigma_m_s=s_vh,
        )
