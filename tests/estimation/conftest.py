"""Truth -> sensor generator for the estimator tests.

A trajectory is a function ``t -> (euler_rad(3), pos_ned_m(3))``; rates,
velocity and acceleration come from central differences, and the sensors
are what a strapdown IMU, magnetometer, barometer and GPS would read on it,
with seeded noise and biases (figures from sensors-and-wind.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest

from mavpilot.estimation import GRAVITY_M_S2, Estimator
from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin, ned_to_lla
from mavpilot.params import ParamStore
from mavpilot.topics import GpsSample, SensorSample

#: Earth field near Canberra (gauss, NED): declination ~11.8 deg east, inclination ~ -65 deg.
MAG_NED_GAUSS = np.array([0.24, 0.05, -0.52])
MAG_DEC_DEG = math.degrees(math.atan2(MAG_NED_GAUSS[1], MAG_NED_GAUSS[0]))


def dcm(euler) -> np.ndarray:
    """Body->NED rotation of 3-2-1 Euler angles."""
    r, p, y = euler
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# -- trajectories ---------------------------------------------------------------
def static_level(t):
    return (0.0, 0.0, 0.3), (0.0, 0.0, -5.0)


def roll_rate(rate_dps):
    w = math.radians(rate_dps)
    return lambda t: (((w * t + math.pi) % (2 * math.pi) - math.pi, 0.0, 0.0), (0.0, 0.0, -5.0))


def yaw_rate(rate_dps, roll_deg=10.0):
    w, r = math.radians(rate_dps), math.radians(roll_deg)
    return lambda t: ((r, 0.0, w * t), (0.0, 0.0, -5.0))


def _smooth_step(t, t0, dur):
    s = min(max((t - t0) / dur, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(math.pi * s)


def roll_and_back(t):
    """Roll to 20 deg over 1 s at t=5 s, hold, back to level at t=12 s (on a gimbal: no translation)."""
    roll = math.radians(20.0) * (_smooth_step(t, 5.0, 1.0) - _smooth_step(t, 12.0, 1.0))
    return (roll, 0.0, 0.5), (0.0, 0.0, -5.0)


def circle(radius_m, speed_m_s, alt_m=10.0):
    """Level coordinated circle (clockwise seen from above), heading along the track."""
    w = speed_m_s / radius_m
    bank = math.atan(speed_m_s * w / GRAVITY_M_S2)

    def traj(t):
        a = w * t
        return (bank, 0.0, a + math.pi / 2), (radius_m * math.cos(a), radius_m * math.sin(a), -alt_m)

    return traj


# -- sensors -------------------------------------------------------------------
@dataclass
class Log:
    t_s: list = field(default_factory=list)
    euler_true: list = field(default_factory=list)
    euler_est: list = field(default_factory=list)
    pos_true: list = field(default_factory=list)
    pos_est: list = field(default_factory=list)
    vel_true: list = field(default_factory=list)
    vel_est: list = field(default_factory=list)
    pos_valid: list = field(default_factory=list)
    vel_valid: list = field(default_factory=list)
    alt_valid: list = field(default_factory=list)

    def arrays(self):
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


class SensorSim:
    """Samples a trajectory into SensorSample/GpsSample streams and feeds an estimator."""

    def __init__(self, traj: Callable, seed: int = 1, imu_hz: float = 50.0, gps_hz: float = 5.0,
                 gyro_noise_dps: float = 0.35, gyro_bias_dps: float = 0.1, accel_noise_mg: float = 2.0,
                 mag_noise_gauss: float = 0.003, baro_noise_m: float = 0.5, baro_bias_m: float = 3.0,
                 gps_pos_sigma_m: float = 1.0, gps_alt_sigma_m: float = 1.5, gps_vel_sigma_m_s: float = 0.1,
                 airspeed: bool = False, origin: GeoOrigin = DEFAULT_HOME) -> None:
        self.traj = traj
        self.imu_hz, self.gps_hz = imu_hz, gps_hz
        ss = np.random.SeedSequence(seed)
        self.rng_imu, self.rng_gps, self.rng_bias = (np.random.default_rng(s) for s in ss.spawn(3))
        self.gyro_bias = np.radians(gyro_bias_dps) * self.rng_bias.choice([-1.0, 1.0], 3)
        self.gyro_sig = math.radians(gyro_noise_dps)
        self.acc_sig = accel_noise_mg * 1e-3 * GRAVITY_M_S2
        self.mag_sig, self.baro_sig, self.baro_bias = mag_noise_gauss, baro_noise_m, baro_bias_m
        self.gps_sig = np.array([gps_pos_sigma_m, gps_pos_sigma_m, gps_alt_sigma_m])
        self.gps_vel_sig = gps_vel_sigma_m_s
        self.airspeed = airspeed
        self.origin = origin

    def truth(self, t: float, h: float = 1e-3):
        e0, p0 = (np.array(v, dtype=float) for v in self.traj(t))
        e1, p1 = (np.array(v, dtype=float) for v in self.traj(t + h))
        em, pm = (np.array(v, dtype=float) for v in self.traj(t - h))
        de = wrap(e1 - em) / (2 * h)
        vel = (p1 - pm) / (2 * h)
        acc = (p1 - 2 * p0 + pm) / (h * h)
        r, p = e0[0], e0[1]
        rate = np.array([
            de[0] - de[2] * math.sin(p),
            de[1] * math.cos(r) + de[2] * math.cos(p) * math.sin(r),
            -de[1] * math.sin(r) + de[2] * math.cos(p) * math.cos(r),
        ])
        return e0, rate, p0, vel, acc

    def imu(self, t: float) -> SensorSample:
        e, rate, pos, vel, acc = self.truth(t)
        rt = dcm(e).T
        f = rt @ (acc - np.array([0.0, 0.0, GRAVITY_M_S2]))
        g = self.rng_imu
        return SensorSample(
            timestamp_us=int(round(t * 1e6)),
            gyro_body_rad_s=rate + self.gyro_bias + g.normal(0.0, self.gyro_sig, 3),
            accel_body_m_s2=f + g.normal(0.0, self.acc_sig, 3),
            mag_body_gauss=rt @ MAG_NED_GAUSS + g.normal(0.0, self.mag_sig, 3),
            baro_alt_m=self.origin.alt_m - pos[2] + self.baro_bias + g.normal(0.0, self.baro_sig),
            airspeed_m_s=float(np.linalg.norm(vel)) if self.airspeed else math.nan,
        )

    def gps(self, t: float, offset_ned_m=(0.0, 0.0, 0.0)) -> GpsSample:
        _, _, pos, vel, _ = self.truth(t)
        g = self.rng_gps
        meas = pos + g.normal(0.0, 1.0, 3) * self.gps_sig + np.asarray(offset_ned_m)
        lat, lon, alt = ned_to_lla(meas, self.origin)
        return GpsSample(
            timestamp_us=int(round(t * 1e6)), fix_type=3, lat_deg=lat, lon_deg=lon, alt_m=alt,
            vel_ned_m_s=vel + g.normal(0.0, self.gps_vel_sig, 3),
            eph_m=float(self.gps_sig[0]), epv_m=float(self.gps_sig[2]),
        )

    def run(self, est: Estimator, duration_s: float, gps_fault: Callable | None = None, t0_s: float = 0.0,
            log_every: int = 5) -> Log:
        """Feed ``duration_s`` of samples. ``gps_fault(t, sim) -> GpsSample | None`` replaces the
        GPS stream (None = no sample) when given."""
        log = Log()
        n = int(round(duration_s * self.imu_hz))
        gps_div = int(round(self.imu_hz / self.gps_hz))
        for k in range(n):
            t = t0_s + k / self.imu_hz
            est.update_imu(self.imu(t))
            if k % gps_div == 0:
                g = gps_fault(t, self) if gps_fault is not None else self.gps(t)
                if g is not None:
                    est.update_gps(g)
            if k % log_every == 0:
                e, _, pos, vel, _ = self.truth(t)
                s = est.state()
                log.t_s.append(t)
                log.euler_true.append(e)
                log.euler_est.append(s.euler_rad)
                log.pos_true.append(pos)
                log.pos_est.append(s.pos_ned_m)
                log.vel_true.append(vel)
                log.vel_est.append(s.vel_ned_m_s)
                log.pos_valid.append(s.position_valid)
                log.vel_valid.append(s.velocity_valid)
                log.alt_valid.append(s.altitude_valid)
        return log


def make_estimator(origin: GeoOrigin | None = DEFAULT_HOME, **overrides) -> Estimator:
    store = ParamStore(Estimator.param_defs())
    store.set("EST_MAG_DEC", MAG_DEC_DEG)
    for name, value in overrides.items():
        store.set(name, value)
    return Estimator(store, origin)


@pytest.fixture
def sim_tools():
    """The generator and helpers, as a namespace for the test modules."""
    import types

    return types.SimpleNamespace(
        SensorSim=SensorSim, make_estimator=make_estimator, wrap=wrap, dcm=dcm,
        static_level=static_level, roll_rate=roll_rate, yaw_rate=yaw_rate,
        roll_and_back=roll_and_back, circle=circle, MAG_DEC_DEG=MAG_DEC_DEG,
    )
