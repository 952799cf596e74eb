"""SensorSuite: noise and bias figures, GPS rate and faults, determinism, stream independence."""

import math

import numpy as np
import pytest

from mavpilot.navigation.geodesy import DEFAULT_HOME, lla_to_ned
from sitl.sensors import GpsGlitch, SensorConfig, SensorSuite
from sitl.truth import TruthState, euler_to_quat

G = 9.81


def _truth(t_us=0, pos=(0.0, 0.0, -10.0), vel=(0.0, 0.0, 0.0), yaw=0.0):
    return TruthState(t_us, np.array(pos, float), np.array(vel, float), np.array((0.0, 0.0, yaw)),
                      np.array(euler_to_quat(0.0, 0.0, yaw)), np.array((0.01, -0.02, 0.03)),
                      np.array((0.0, 0.0, -G)), 15.0, np.zeros(3), False, False)


def _imu_run(suite, n=4000, dt_us=20000):
    out = [suite.sample_imu(_truth(k * dt_us), k * dt_us) for k in range(n)]
    return (np.array([s.gyro_body_rad_s for s in out]), np.array([s.accel_body_m_s2 for s in out]),
            np.array([s.mag_body_gauss for s in out]), np.array([s.baro_alt_m for s in out]),
            np.array([s.airspeed_m_s for s in out]))


def test_white_noise_figures():
    c = SensorConfig(gyro_bias_rad_s=0.0, gyro_bias_walk_rad_s_sqrt_s=0.0, accel_bias_m_s2=0.0, baro_drift_m=0.0)
    g, a, m, b, v = _imu_run(SensorSuite(c, seed=1))
    assert g.std(axis=0) == pytest.approx([c.gyro_noise_rad_s] * 3, rel=0.06)
    assert g.mean(axis=0) == pytest.approx([0.01, -0.02, 0.03], abs=4 * c.gyro_noise_rad_s / math.sqrt(4000))
    assert a.std(axis=0) == pytest.approx([c.accel_noise_m_s2] * 3, rel=0.06)
    assert m.std(axis=0) == pytest.approx([c.mag_noise_gauss] * 3, rel=0.06)
    assert b.std() == pytest.approx(c.baro_noise_m, rel=0.06)
    assert b.mean() == pytest.approx(DEFAULT_HOME.alt_m + 10.0, abs=0.05)
    assert v.std() == pytest.approx(c.airspeed_noise_m_s, rel=0.06)


def test_turn_on_bias_is_constant_per_run_and_has_the_configured_spread():
    biases = np.array([SensorSuite(seed=s).gyro_bias_rad_s for s in range(400)])
    assert biases.std() == pytest.approx(SensorConfig().gyro_bias_rad_s, rel=0.08)
    c = SensorConfig(gyro_bias_walk_rad_s_sqrt_s=0.0)
    s = SensorSuite(c, seed=7)
    g = _imu_run(s)[0]
    assert g.mean(axis=0) - [0.01, -0.02, 0.03] == pytest.approx(s.gyro_bias_rad_s, abs=4 * c.gyro_noise_rad_s / 63)


def test_bias_random_walk_grows_like_sqrt_time():
    c = SensorConfig.noise_free(gyro_bias_walk_rad_s_sqrt_s=1e-3)
    ends = []
    for seed in range(100):
        s = SensorSuite(c, seed=seed)
        for k in range(101):  # 100 s at 1 Hz
            x = s.sample_imu(_truth(k * 1_000_000), k * 1_000_000)
        ends.append(x.gyro_body_rad_s - [0.01, -0.02, 0.03])
    assert np.std(ends) == pytest.approx(1e-3 * math.sqrt(100.0), rel=0.12)


def test_noise_free_reads_truth_and_mag_rotates_with_heading():
    c = SensorConfig.noise_free()
    s = SensorSuite(c, seed=0, has_pitot=False)
    x = s.sample_imu(_truth(yaw=math.pi / 2), 0)
    assert x.gyro_body_rad_s == pytest.approx([0.01, -0.02, 0.03])
    assert x.accel_body_m_s2 == pytest.approx([0, 0, -G])
    n, e, d = c.mag_field_ned_gauss
    assert x.mag_body_gauss == pytest.approx([e, -n, d])  # facing east: north is to the left
    assert math.isnan(x.airspeed_m_s)
    gps = s.sample_gps(_truth(pos=(3.0, -4.0, -10.0), vel=(1.0, 2.0, 0.5)), 0)
    assert gps.fix_type == 3
    assert lla_to_ned(gps.lat_deg, gps.lon_deg, gps.alt_m, DEFAULT_HOME) == pytest.approx([3.0, -4.0, -10.0], abs=1e-6)
    assert gps.vel_ned_m_s == pytest.approx([1.0, 2.0, 0.5])


@pytest.mark.parametrize("rate_hz, n", [(5.0, 50), (10.0, 100)])
def test_gps_rate_on_sim_time(rate_hz, n):
    s = SensorSuite(SensorConfig(gps_rate_hz=rate_hz), seed=0)
    fixes = [s.sample_gps(_truth(), k * 2000) for k in range(5000)]  # 10 s at 500 Hz
    assert sum(f is not None for f in fixes) == n


def test_gps_position_error_statistics():
    c = SensorConfig()
    errs = []
    for seed in range(20):
        s = SensorSuite(c, seed=seed)
        for k in range(300):  # 60 s at 5 Hz
            f = s.sample_gps(_truth(), k * 200_000)
            errs.append(lla_to_ned(f.lat_deg, f.lon_deg, f.alt_m, DEFAULT_HOME) - [0, 0, -10.0])
    sd = np.std(errs, axis=0)
    assert sd[:2] == pytest.approx([math.hypot(c.gps_noise_ne_m, c.gps_drift_ne_m)] * 2, rel=0.15)
    assert sd[2] == pytest.approx(math.hypot(c.gps_noise_d_m, c.gps_drift_d_m), rel=0.15)
    assert sd[:2].min() >= 0.3 and sd[2] >= 0.5  # the hover-acceptance noise floor


def test_outage_window_random_dropout_and_glitch():
    c = SensorConfig.noise_free(gps_outages_s=((2.0, 4.0),), gps_glitches=(GpsGlitch(6.0, (5.0, 0.0, 0.0), 1.0),))
    s = SensorSuite(c, seed=0)
    fixes = {k * 200_000: s.sample_gps(_truth(), k * 200_000) for k in range(50)}
    for t_us, f in fixes.items():
        t = t_us * 1e-6
        assert f.fix_type == (1 if 2.0 <= t < 4.0 else 3), t
        if f.fix_type == 1:
            assert f.satellites == 0 and f.lat_deg == 0.0
        else:
            north = lla_to_ned(f.lat_deg, f.lon_deg, f.alt_m, DEFAULT_HOME)[0]
            assert north == pytest.approx(5.0 if 6.0 <= t < 7.0 else 0.0, abs=1e-6), t
    s = SensorSuite(SensorConfig(gps_dropout_prob=0.3), seed=2)
    lost = [s.sample_gps(_truth(), k * 200_000).fix_type == 1 for k in range(2000)]
    assert np.mean(lost) == pytest.approx(0.3, abs=0.04)


def test_gps_latency_reports_the_older_position():
    s = SensorSuite(SensorConfig.noise_free(gps_latency_s=0.2), seed=0)
    for k in range(200):  # moving north at 1 m/s, sampled at 50 Hz
        t_us = k * 20_000
        f = s.sample_gps(_truth(t_us, pos=(t_us * 1e-6, 0.0, -10.0)), t_us)
    f = [s.sample_gps(_truth(t, pos=(t * 1e-6, 0.0, -10.0)), t) for t in range(200 * 20_000, 215 * 20_000, 20_000)]
    f = next(x for x in f if x is not None)
    north = lla_to_ned(f.lat_deg, f.lon_deg, f.alt_m, DEFAULT_HOME)[0]
    assert north == pytest.approx(f.timestamp_us * 1e-6 - 0.2, abs=1e-6)


def test_same_seed_same_samples_other_seed_differs():
    def run(seed, **kw):
        s = SensorSuite(SensorConfig(**kw), seed=seed)
        imu = [s.sample_imu(_truth(k * 20000), k * 20000) for k in range(300)]
        gps = [s.sample_gps(_truth(k * 20000), k * 20000) for k in range(300)]
        return imu, [g for g in gps if g is not None]
    a, b, c = run(5), run(5), run(6)
    assert all(np.array_equal(x.gyro_body_rad_s, y.gyro_body_rad_s) and x.baro_alt_m == y.baro_alt_m
               for x, y in zip(a[0], b[0]))
    assert all(x.lat_deg == y.lat_deg for x, y in zip(a[1], b[1]))
    assert not np.array_equal(a[0][0].gyro_body_rad_s, c[0][0].gyro_body_rad_s)


def test_streams_are_independent():
    # Changing the accel, baro and GPS fault settings leaves gyro and GPS noise unchanged
    def run(**kw):
        s = SensorSuite(SensorConfig(**kw), seed=11)
        g = [s.sample_imu(_truth(k * 20000), k * 20000).gyro_body_rad_s for k in range(200)]
        f = [s.sample_gps(_truth(k * 20000), k * 20000) for k in range(200)]
        return np.array(g), [x for x in f if x is not None]
    g0, f0 = run()
    g1, f1 = run(accel_noise_m_s2=0.5, baro_noise_m=3.0, gps_dropout_prob=0.5, gps_outages_s=((1.0, 2.0),))
    assert np.array_equal(g0, g1)
    kept = [(a, b) for a, b in zip(f0, f1) if b.fix_type == 3]
    assert len(kept) > 5 and all(a.lat_deg == b.lat_deg for a, b in kept)


def test_config_errors_are_clear():
    with pytest.raises(ValueError, match="gps_rate_hz"):
        SensorConfig(gps_rate_hz=50.0)
    with pytest.raises(ValueError, match="unknown sensor option"):
        SensorConfig.from_dict({"gyro_nosie": 1.0})
    with pytest.raises(ValueError, match="backwards"):
        s = SensorSuite(seed=0)
        s.sample_imu(_truth(), 1000)
        s.sample_imu(_truth(), 0)
    assert SensorConfig.from_dict({"gps_outages_s": [[10, 50]]}).gps_outages_s == ((10.0, 50.0),)


def test_a_prepared_imu_sample_is_the_one_sampled_without_preparing():
    lazy, early = SensorSuite(seed=9), SensorSuite(seed=9)
    for k in range(50):
        t = k * 20000
        early.prepare_imu(t)
        early.prepare_imu(t)  # twice for one time: nothing drawn again
        a, b = lazy.sample_imu(_truth(t), t), early.sample_imu(_truth(t), t)
        for f in ("gyro_body_rad_s", "accel_body_m_s2", "mag_body_gauss"):
            assert getattr(a, f).tolist() == getattr(b, f).tolist()
        assert (a.baro_alt_m, a.airspeed_m_s) == (b.baro_alt_m, b.airspeed_m_s)
    early.prepare_imu(2_000_000)
    with pytest.raises(ValueError, match="prepared for 2000000 us, sampled at 1000000 us"):
        early.sample_imu(_truth(), 1_000_000)
