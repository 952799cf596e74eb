"""Pre-flight accelerometer offset calibration (ArduPilot's simple accel cal and board level).

The vehicle stands level and still. :class:`AccelCalibration` averages the
raw accelerometer (before ``EST_ACC_OFS_*``) over ``EST_CAL_T`` seconds of
*simulation time*, one sample per estimator IMU update, and checks that
neither the accelerometer nor the gyro moved (per-axis standard deviation
within ``EST_CAL_ACC_SD`` / ``EST_CAL_GYR_SD``). The offsets it returns are
absolute (what to store, not a correction of the stored ones):

* ``SIMPLE`` (MAV_CMD_PREFLIGHT_CALIBRATION param5 = 4): x and y so the
  level mean reads 0, z so it reads -g, i.e. the corrected mean is
  (0, 0, -g) and ``|f| = g`` (ArduPilot ``simple_accel_cal``).
* ``LEVEL`` (param5 = 2, QGC "Level Horizon", MAVProxy ``ahrstrim``): the same
  x and y, z kept. ArduPilot stores board level as an AHRS trim angle
  (``AHRS_TRIM_X/Y``) instead; here the x/y offsets do that job (at level a
  trim of ``b/g`` rad and an offset ``b`` are the same correction), see
  docs/estimator.md.

No MAVLink here: the estimator feeds samples and applies the result; the
vehicle code maps it to COMMAND_ACK and STATUSTEXT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .attitude import GRAVITY_M_S2

SIMPLE = "simple"
LEVEL = "level"
KINDS = (SIMPLE, LEVEL)
#: A vehicle turning faster than this many EST_CAL_GYR_SD at the request is "moving"
#: (generous: the rate is one sample, and the gyro bias may not be learnt yet).
START_RATE_SDS = 5.0
_MIN_SAMPLES = 10


@dataclass(frozen=True)
class AccelCalResult:
    """Outcome of one calibration.

    ``offsets_m_s2``: body-axis offsets to store (the old ones when it
    failed); ``mean_accel_m_s2``: raw mean over the window; ``accel_sd_m_s2``
    and ``gyro_sd_rad_s``: the largest per-axis standard deviations seen;
    ``text``: a STATUSTEXT-length report (ArduPilot-like wording).
    """

    kind: str
    ok: bool
    offsets_m_s2: tuple[float, float, float]
    mean_accel_m_s2: tuple[float, float, float]
    mean_mag: tuple[float, float, float]
    accel_sd_m_s2: float
    gyro_sd_rad_s: float
    n_samples: int
    text: str


def calibration_offsets(kind: str, mean_accel_m_s2, old_offsets_m_s2,
                        g_m_s2: float = GRAVITY_M_S2) -> tuple[float, float, float]:
    """Offsets (m/s^2, body) that make a level, still mean read (0, 0, -g).

    ``LEVEL`` keeps the old z offset. The vehicle must be upright (mean z
    below -g/2), else ValueError.
    """
    if kind not in KINDS:
        raise ValueError(f"accel calibration kind must be one of {KINDS}, got {kind!r}")
    fx, fy, fz = (float(v) for v in mean_accel_m_s2)
    if not math.isfinite(fx + fy + fz):
        raise ValueError(f"mean accel {mean_accel_m_s2!r} is not finite")
    if not fz < -0.5 * g_m_s2:
        raise ValueError(f"mean accel z {fz:.2f} m/s^2: the vehicle is not upright")
    oz = fz + g_m_s2 if kind == SIMPLE else float(old_offsets_m_s2[2])
    return fx, fy, oz


class AccelCalibration:
    """One running calibration; :meth:`add` each raw IMU sample until it returns a result.

    Parameters
    ----------
    kind : str
        :data:`SIMPLE` or :data:`LEVEL`.
    duration_s : float
        Averaging time (simulation time from the first sample).
    acc_sd_max_m_s2, gyro_sd_max_rad_s : float
        Largest per-axis standard deviation of a still vehicle.
    old_offsets_m_s2 : 3 floats
        The stored offsets (kept on failure; ``LEVEL`` keeps their z).
    offset_max_m_s2 : float
        Bound of each offset (the parameters' range): a larger one fails.
    """

    def __init__(self, kind: str, duration_s: float, acc_sd_max_m_s2: float, gyro_sd_max_rad_s: float,
                 old_offsets_m_s2=(0.0, 0.0, 0.0), offset_max_m_s2: float = math.inf) -> None:
        if kind not in KINDS:
            raise ValueError(f"accel calibration kind must be one of {KINDS}, got {kind!r}")
        for name, v in (("duration_s", duration_s), ("acc_sd_max_m_s2", acc_sd_max_m_s2),
                        ("gyro_sd_max_rad_s", gyro_sd_max_rad_s), ("offset_max_m_s2", offset_max_m_s2)):
            if not float(v) > 0.0:
                raise ValueError(f"AccelCalibration: {name} must be > 0, got {v!r}")
        self.kind = kind
        self.duration_us = int(round(float(duration_s) * 1e6))
        self.acc_sd_max = float(acc_sd_max_m_s2)
        self.gyro_sd_max = float(gyro_sd_max_rad_s)
        self.old_offsets = tuple(float(v) for v in old_offsets_m_s2)
        self.offset_max = float(offset_max_m_s2)
        self.t0_us: int | None = None
        self._n = 0
        self._n_mag = 0
        self._s = [0.0] * 12  # sums: accel xyz, gyro xyz, accel^2 xyz, gyro^2 xyz
        self._m = [0.0, 0.0, 0.0]
        self.result: AccelCalResult | None = None

    @property
    def done(self) -> bool:
        return self.result is not None

    def add(self, t_us: int, gyro_rad_s, accel_m_s2, mag=(math.nan,) * 3) -> AccelCalResult | None:
        """Take one raw sample (body axes; mag may be NaN); the result once the window is full."""
        if self.result is not None:
            return self.result
        gx, gy, gz = gyro_rad_s
        fx, fy, fz = accel_m_s2
        if not math.isfinite(gx + gy + gz + fx + fy + fz):
            return None  # the estimator counts bad samples; a hole just shortens the average
        t_us = int(t_us)
        if self.t0_us is None:
            self.t0_us = t_us
        s = self._s
        for i, v in enumerate((fx, fy, fz, gx, gy, gz)):
            s[i] += v
            s[6 + i] += v * v
        self._n += 1
        mx, my, mz = mag
        if math.isfinite(mx + my + mz):
            self._m = [self._m[0] + mx, self._m[1] + my, self._m[2] + mz]
            self._n_mag += 1
        if t_us - self.t0_us >= self.duration_us:
            self.result = self._finish()
        return self.result

    def _finish(self) -> AccelCalResult:
        n, s = self._n, self._s
        mean = [s[i] / n for i in range(6)]
        sd = [math.sqrt(max(0.0, s[6 + i] / n - mean[i] * mean[i])) for i in range(6)]
        acc_sd, gyro_sd = max(sd[:3]), max(sd[3:])
        mag = tuple(v / self._n_mag for v in self._m) if self._n_mag else (math.nan,) * 3
        f = (mean[0], mean[1], mean[2])
        why = ""
        offsets = self.old_offsets
        if n < _MIN_SAMPLES:
            why = f"only {n} IMU samples"
        elif acc_sd > self.acc_sd_max or gyro_sd > self.gyro_sd_max:
            why = "vehicle moved"
        else:
            try:
                new = calibration_offsets(self.kind, f, self.old_offsets)
            except ValueError:
                why = "vehicle not upright"
            else:
                if max(abs(v) for v in new) > self.offset_max:
                    why = "offsets too large"
                else:
                    offsets = new
        if why:
            text = f"Accel calibration FAILED: {why}"
        elif self.kind == SIMPLE:
            text = f"Accel calibration done: {offsets[0]:.3f} {offsets[1]:.3f} {offsets[2]:.3f}"
        else:
            text = f"Accel calibration done (level): {offsets[0]:.3f} {offsets[1]:.3f}"
        return AccelCalResult(self.kind, not why, offsets, f, mag, acc_sd, gyro_sd, n, text)
