"""Sensor models: IMU (gyro, accel), magnetometer, barometer, pitot, GPS.

Defaults are the seed's Crossbow MNAV100CA class of low-cost MEMS IMU and a
u-blox class GPS; ``docs/sensors.md`` gives each figure and its source.
Every sensor draws from its own generator, spawned from one
``SeedSequence(seed)`` in the fixed order of :data:`STREAMS` (append only),
and always draws the same count per sample, so enabling, disabling or
adding a sensor never changes another's noise.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields, replace

import numpy as np

from sitl.common import reject_unknown_options

from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin, ned_to_lla
from mavpilot.scheduler import RateDivider
from mavpilot.topics import GpsSample, SensorSample
from sitl.truth import Kinematics, TruthState, quat_to_dcm
from sitl.wind import NormalStream

G_M_S2 = 9.81
_DEG = math.pi / 180.0
#: Generator names, in spawn order. Append only: reordering changes every seed's noise.
STREAMS = ("gyro", "accel", "mag", "baro", "airspeed", "gps", "gps_dropout")
_NOISE_FIELDS = ("gyro_noise_rad_s", "gyro_bias_rad_s", "gyro_bias_walk_rad_s_sqrt_s", "accel_noise_m_s2",
                 "accel_bias_m_s2", "mag_noise_gauss", "baro_noise_m", "baro_drift_m", "airspeed_noise_m_s",
                 "gps_noise_ne_m", "gps_noise_d_m", "gps_drift_ne_m", "gps_drift_d_m", "gps_vel_noise_m_s")


@dataclass(frozen=True)
class GpsGlitch:
    """A GPS position jump of ``offset_ned_m`` from ``start_s`` for ``duration_s`` seconds."""

    start_s: float
    offset_ned_m: tuple[float, float, float]
    duration_s: float = math.inf


@dataclass(frozen=True)
class SensorConfig:
    """Sensor noise, bias, rates and faults. Noise figures are 1-sigma per axis.

    IMU noise is per sample (white); the gyro bias is a turn-on value plus a
    random walk. GPS position error is a first-order Gauss-Markov drift
    plus white noise; a fix missing (outage window, random dropout) is
    delivered as a ``fix_type=1`` sample with zero position (see docs).
    """

    gyro_noise_rad_s: float = 0.35 * _DEG
    gyro_bias_rad_s: float = 0.5 * _DEG
    gyro_bias_walk_rad_s_sqrt_s: float = 0.007 * _DEG
    gyro_range_rad_s: float = 200.0 * _DEG
    accel_noise_m_s2: float = 1.5e-3 * G_M_S2
    accel_bias_m_s2: float = 20e-3 * G_M_S2
    accel_range_m_s2: float = 2.0 * G_M_S2
    mag_field_ned_gauss: tuple[float, float, float] = (0.2265, 0.0502, -0.5207)
    mag_noise_gauss: float = 0.003
    mag_range_gauss: float = 1.0
    baro_noise_m: float = 0.5
    baro_drift_m: float = 0.5
    baro_drift_tau_s: float = 300.0
    airspeed_noise_m_s: float = 0.3
    gps_rate_hz: float = 5.0
    gps_noise_ne_m: float = 0.3
    gps_noise_d_m: float = 0.5
    gps_drift_ne_m: float = 0.25
    gps_drift_d_m: float = 0.4
    gps_drift_tau_s: float = 60.0
    gps_vel_noise_m_s: float = 0.1
    gps_latency_s: float = 0.0
    gps_outages_s: tuple[tuple[float, float], ...] = ()
    gps_dropout_prob: float = 0.0
    gps_glitches: tuple[GpsGlitch, ...] = ()
    gps_satellites: int = 10

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (v >= 0.0) and f.name != "mag_field_ned_gauss":
                raise ValueError(f"SensorConfig.{f.name} must be >= 0, got {v}")
        if not 1.0 <= self.gps_rate_hz <= 20.0:
            raise ValueError(f"gps_rate_hz must be in 1..20 Hz, got {self.gps_rate_hz}")
        if not 0.0 <= self.gps_dropout_prob <= 1.0:
            raise ValueError(f"gps_dropout_prob must be in 0..1, got {self.gps_dropout_prob}")
        for w in self.gps_outages_s:
            if len(w) != 2 or not w[0] <= w[1]:
                raise ValueError(f"gps_outages_s entries must be (t1_s, t2_s) with t1 <= t2, got {w!r}")
        if self.baro_drift_tau_s <= 0 or self.gps_drift_tau_s <= 0:
            raise ValueError("drift time constants must be > 0")

    @property
    def declination_rad(self) -> float:
        """Magnetic declination (east positive) of ``mag_field_ned_gauss``."""
        return math.atan2(self.mag_field_ned_gauss[1], self.mag_field_ned_gauss[0])

    @classmethod
    def noise_free(cls, **overrides) -> "SensorConfig":
        """Perfect sensors: no noise, bias or drift. Field, rates, latency and faults as ``overrides`` give."""
        zero = dict.fromkeys(_NOISE_FIELDS, 0.0)
        return replace(cls(), **{**zero, **overrides})

    @classmethod
    def from_dict(cls, d: dict) -> "SensorConfig":
        """Build from a plain dict (scenarios, CLI); unknown keys are an error."""
        reject_unknown_options(cls, d, "sensor")
        d = dict(d)
        if "gps_glitches" in d:
            d["gps_glitches"] = tuple(g if isinstance(g, GpsGlitch) else GpsGlitch(**g) for g in d["gps_glitches"])
        if "gps_outages_s" in d:
            d["gps_outages_s"] = tuple(tuple(float(t) for t in w) for w in d["gps_outages_s"])
        return cls(**d)


def _floats(v):
    """A TruthState's ndarray as a list of floats; a Kinematics' tuple as it is."""
    return v if type(v) is tuple else v.tolist()


def _clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


class SensorSuite:
    """Samples every sensor from a :class:`~sitl.truth.TruthState` or :class:`~sitl.truth.Kinematics`.

    Parameters
    ----------
    config : SensorConfig
        Figures and faults; ``SensorConfig.noise_free()`` for perfect sensors.
    seed : int or SeedSequence
        Root of the named generators (:data:`STREAMS`).
    home : GeoOrigin
        Origin of NED: GPS lat/lon/alt and baro altitude are about it.
    has_pitot : bool
        False: ``airspeed_m_s`` is NaN (the helicopter has no pitot).
    """

    def __init__(self, config: SensorConfig | None = None, seed=0, home: GeoOrigin = DEFAULT_HOME,
                 has_pitot: bool = True) -> None:
        self.config = c = config or SensorConfig()
        self.home = home
        self.has_pitot = bool(has_pitot)
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        rngs = dict(zip(STREAMS, (np.random.default_rng(s) for s in ss.spawn(len(STREAMS)))))
        # Turn-on values first, then the noise streams.
        self.gyro_bias_rad_s = (rngs["gyro"].standard_normal(3) * c.gyro_bias_rad_s).tolist()
        self.accel_bias_m_s2 = (rngs["accel"].standard_normal(3) * c.accel_bias_m_s2).tolist()
        self._n = {k: NormalStream(rngs[k]) for k in STREAMS if k != "gps_dropout"}
        self._drop_rng = rngs["gps_dropout"]
        self._baro_drift = 0.0
        self._gps_drift = [0.0, 0.0, 0.0]
        self._last_imu_us: int | None = None
        self._pre: tuple | None = None  # (t_us, gyro, accel, mag, baro, airspeed draws) of prepare_imu
        self._last_gps_us: int | None = None
        self._gps_div = RateDivider(c.gps_rate_hz)
        self._hist: deque = deque()
        self._r_n, self._r_e = home.radii_m

    def prepare_imu(self, t_us: int) -> None:
        """Draw the noise of the IMU sample at ``t_us`` and move the biases and drifts to it.

        None of this reads the truth, so the HIL server does it while the
        autopilot computes; :meth:`sample_imu` at the same ``t_us`` then only
        adds the truth (it prepares itself when nobody did). The draws and
        results are the same either way.
        """
        c = self.config
        t_us = int(t_us)
        if self._pre is not None:
            if self._pre[0] == t_us:
                return
            raise ValueError(f"sample_imu: prepared for {self._pre[0]} us, sampled at {t_us} us")
        dt = 0.0 if self._last_imu_us is None else (t_us - self._last_imu_us) * 1e-6
        if dt < 0.0:
            raise ValueError(f"sample_imu: time went backwards ({self._last_imu_us} -> {t_us} us)")
        self._last_imu_us = t_us
        gn = self._n["gyro"].take(6)
        walk = c.gyro_bias_walk_rad_s_sqrt_s * math.sqrt(dt)
        b = self.gyro_bias_rad_s
        for i in range(3):
            b[i] += walk * gn[i]
        bn = self._n["baro"].take(2)
        a = math.exp(-dt / c.baro_drift_tau_s)
        self._baro_drift = a * self._baro_drift + c.baro_drift_m * math.sqrt(1.0 - a * a) * bn[1]
        self._pre = (t_us, gn, self._n["accel"].take(3), self._n["mag"].take(3), bn[0],
                     self._n["airspeed"].take(1)[0])

    def sample_imu(self, truth: TruthState | Kinematics, t_us: int) -> SensorSample:
        """Gyro, accel, mag, baro (and pitot) sample at ``t_us`` from ``truth``."""
        c = self.config
        t_us = int(t_us)
        self.prepare_imu(t_us)  # nothing to do when the server prepared this time already
        _, gn, an, mm, bn0, sn = self._pre
        self._pre = None
        b, lim = self.gyro_bias_rad_s, c.gyro_range_rad_s
        w = _floats(truth.rate_body_rad_s)
        gyro = [_clip(w[i] + b[i] + c.gyro_noise_rad_s * gn[3 + i], lim) for i in range(3)]
        f, ab, lim = _floats(truth.accel_body_m_s2), self.accel_bias_m_s2, c.accel_range_m_s2
        accel = [_clip(f[i] + ab[i] + c.accel_noise_m_s2 * an[i], lim) for i in range(3)]
        R = quat_to_dcm(*_floats(truth.quat_wxyz))
        mn, me, md = c.mag_field_ned_gauss
        lim = c.mag_range_gauss
        mag = [_clip(R[i] * mn + R[3 + i] * me + R[6 + i] * md + c.mag_noise_gauss * mm[i], lim)
               for i in range(3)]
        baro = self.home.alt_m - float(truth.pos_ned_m[2]) + self._baro_drift + c.baro_noise_m * bn0
        airspeed = max(0.0, truth.airspeed_m_s + c.airspeed_noise_m_s * sn) if self.has_pitot else math.nan
        return SensorSample(t_us, np.array(gyro), np.array(accel), np.array(mag), baro, airspeed)

    def sample_gps(self, truth: TruthState | Kinematics, t_us: int) -> GpsSample | None:
        """A GPS fix when one is due at ``t_us`` (``gps_rate_hz``), else None.

        Call every plant step: with ``gps_latency_s`` > 0 the suite keeps
        the recent truth and reports the position of ``latency`` ago. During
        an outage or a random dropout the fix is ``fix_type=1`` with zero
        position/velocity, eph/epv 99.99 m and no satellites.
        """
        c = self.config
        t_us = int(t_us)
        if c.gps_latency_s > 0.0:
            self._hist.append((t_us, _floats(truth.pos_ned_m), _floats(truth.vel_ned_m_s)))
        if not self._gps_div.due(t_us):
            return None
        dt = 0.0 if self._last_gps_us is None else (t_us - self._last_gps_us) * 1e-6
        self._last_gps_us = t_us
        n = self._n["gps"].take(9)  # always 9 draws and 1 uniform: faults never shift the noise
        drop = self._drop_rng.random() < c.gps_dropout_prob
        a = math.exp(-dt / c.gps_drift_tau_s)
        k = math.sqrt(1.0 - a * a)
        sig_drift = (c.gps_drift_ne_m, c.gps_drift_ne_m, c.gps_drift_d_m)
        sig_white = (c.gps_noise_ne_m, c.gps_noise_ne_m, c.gps_noise_d_m)
        d = self._gps_drift
        for i in range(3):
            d[i] = a * d[i] + sig_drift[i] * k * n[i]
        t_s = t_us * 1e-6
        if drop or any(t1 <= t_s < t2 for t1, t2 in c.gps_outages_s):
            return GpsSample(t_us, 1, 0.0, 0.0, 0.0, np.zeros(3), 99.99, 99.99, 0)
        if c.gps_latency_s > 0.0:
            target = t_us - int(round(c.gps_latency_s * 1e6))
            while len(self._hist) > 1 and self._hist[1][0] <= target:
                self._hist.popleft()
            _, pos, vel = self._hist[0]
        else:
            pos, vel = _floats(truth.pos_ned_m), _floats(truth.vel_ned_m_s)
        p = [pos[i] + d[i] + sig_white[i] * n[3 + i] for i in range(3)]
        for g in c.gps_glitches:
            if g.start_s <= t_s < g.start_s + g.duration_s:
                p = [p[i] + float(g.offset_ned_m[i]) for i in range(3)]
        lat, lon, alt = ned_to_lla(p, self.home)
        v = np.array([vel[i] + c.gps_vel_noise_m_s * n[6 + i] for i in range(3)])
        eph = max(0.1, math.hypot(c.gps_noise_ne_m, c.gps_drift_ne_m))
        epv = max(0.1, math.hypot(c.gps_noise_d_m, c.gps_drift_d_m))
        return GpsSample(t_us, 3, lat, lon, alt, v, eph, epv, int(c.gps_satellites))
