"""Accelerometer offset calibration maths on synthetic samples: offsets, level kind, motion refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavpilot.estimation import GRAVITY_M_S2 as G
from mavpilot.estimation import calibration as cal

BIAS = np.array([0.12, -0.46, 0.08])  # m/s^2, body: seed 3's size
GYRO_SD = math.radians(1.0)


def feed(c, n_s=2.5, hz=100.0, seed=1, accel=lambda t: np.array([0.0, 0.0, -G]), gyro=lambda t: np.zeros(3),
         acc_noise=0.015, gyro_noise=math.radians(0.35)):
    """Samples until the calibration ends (or ``n_s`` runs out): its result, or None."""
    rng = np.random.default_rng(seed)
    for k in range(int(n_s * hz)):
        t = k / hz
        res = c.add(int(round(t * 1e6)) + 7_000_000, gyro(t) + rng.normal(0, gyro_noise, 3),
                    accel(t) + BIAS + rng.normal(0, acc_noise, 3), (0.24, 0.05, -0.52))
        if res is not None:
            return res
    return None


def test_offsets_make_a_level_mean_read_minus_g():
    mean = (0.3, -0.2, -G + 0.1)
    x, y, z = cal.calibration_offsets(cal.SIMPLE, mean, (9.0, 9.0, 9.0))
    assert (x, y) == (0.3, -0.2) and z == pytest.approx(0.1)
    corrected = np.array(mean) - (x, y, z)
    np.testing.assert_allclose(corrected, (0.0, 0.0, -G), atol=1e-12)
    assert cal.calibration_offsets(cal.LEVEL, mean, (9.0, 9.0, 0.25)) == (0.3, -0.2, 0.25)
    with pytest.raises(ValueError, match="not upright"):
        cal.calibration_offsets(cal.SIMPLE, (0.0, 0.0, G), (0, 0, 0))
    with pytest.raises(ValueError, match="kind"):
        cal.calibration_offsets("six-point", mean, (0, 0, 0))


def test_still_level_vehicle_recovers_the_bias_after_the_averaging_time():
    c = cal.AccelCalibration(cal.SIMPLE, 2.0, 0.1, GYRO_SD)
    res = feed(c)
    assert res is not None and res.ok and c.done, res
    assert res.n_samples == 201  # t0 .. t0 + 2 s at 100 Hz, inclusive
    np.testing.assert_allclose(res.offsets_m_s2, BIAS, atol=0.005)  # sd of the mean ~0.001
    assert res.accel_sd_m_s2 == pytest.approx(0.015, rel=0.2)
    assert res.text.startswith("Accel calibration done: 0.12")
    assert len(res.text) <= 50


def test_level_kind_keeps_the_z_offset():
    c = cal.AccelCalibration(cal.LEVEL, 1.0, 0.1, GYRO_SD, old_offsets_m_s2=(0.0, 0.0, 0.3))
    res = feed(c)
    assert res.ok and res.offsets_m_s2[2] == 0.3
    np.testing.assert_allclose(res.offsets_m_s2[:2], BIAS[:2], atol=0.005)
    assert res.text.startswith("Accel calibration done (level)")


def test_rocking_vehicle_fails_and_keeps_the_old_offsets():
    # +/-3 deg roll at 1 Hz: the accel y swings +/-0.5 m/s^2 (sd 0.36 > 0.1).
    def rocking(t):
        r = math.radians(3.0) * math.sin(2 * math.pi * t)
        return np.array([0.0, -G * math.sin(r), -G * math.cos(r)])

    old = (0.01, 0.02, 0.03)
    res = feed(cal.AccelCalibration(cal.SIMPLE, 2.0, 0.1, GYRO_SD, old), accel=rocking)
    assert not res.ok and res.offsets_m_s2 == old
    assert res.accel_sd_m_s2 > 0.3
    assert res.text == "Accel calibration FAILED: vehicle moved"


def test_turning_vehicle_fails_on_the_gyro_alone():
    # Accel steady (yaw about the vertical), rate swinging +/-10 deg/s.
    swing = lambda t: np.array([0.0, 0.0, math.radians(10.0) * math.sin(2 * math.pi * t)])  # noqa: E731
    res = feed(cal.AccelCalibration(cal.SIMPLE, 2.0, 0.1, GYRO_SD), gyro=swing)
    assert not res.ok and res.gyro_sd_rad_s > math.radians(5.0)
    assert res.accel_sd_m_s2 < 0.03


def test_tilted_vehicle_fails_as_offsets_too_large():
    tilt = math.radians(20.0)
    tilted = lambda t: np.array([0.0, -G * math.sin(tilt), -G * math.cos(tilt)])  # noqa: E731
    res = feed(cal.AccelCalibration(cal.SIMPLE, 1.0, 0.1, GYRO_SD, offset_max_m_s2=3.0), accel=tilted)
    assert not res.ok and "too large" in res.text


def test_nan_samples_are_skipped_and_too_few_samples_fail():
    c = cal.AccelCalibration(cal.SIMPLE, 0.5, 0.1, GYRO_SD)
    assert c.add(0, (math.nan, 0, 0), (0, 0, -G)) is None and c.t0_us is None
    for k in range(5):  # 5 samples spanning the window: too few
        res = c.add(k * 125_000, (0, 0, 0), (0, 0, -G))
    assert res is not None and not res.ok and "only 5" in res.text
    assert c.add(10**7, (0, 0, 0), (0, 0, -G)) is res  # finished: the same result


@pytest.mark.parametrize("kwargs, match", [
    (dict(kind="six"), "kind"), (dict(duration_s=0.0), "duration_s"),
    (dict(acc_sd_max_m_s2=-1.0), "acc_sd_max"), (dict(gyro_sd_max_rad_s=math.nan), "gyro_sd_max"),
])
def test_bad_arguments_are_named(kwargs, match):
    args = dict(kind=cal.SIMPLE, duration_s=2.0, acc_sd_max_m_s2=0.1, gyro_sd_max_rad_s=0.02) | kwargs
    with pytest.raises(ValueError, match=match):
        cal.AccelCalibration(**args)
