"""Estimator facade: parameters, navigation accuracy, GPS glitch and loss handling, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavpilot.estimation import Estimator
from mavpilot.navigation.geodesy import DEFAULT_HOME
from mavpilot.params import ParamStore
from mavpilot.topics import GpsSample


def test_param_defs_are_valid_and_required():
    defs = Estimator.param_defs()
    names = [d.name for d in defs]
    assert len(set(names)) == len(names)
    assert all(len(n) <= 16 and n.startswith("EST_") for n in names)
    with pytest.raises(ValueError, match="EST_GPS_TOUT"):
        Estimator(ParamStore([d for d in defs if d.name != "EST_GPS_TOUT"]))


def test_hover_position_and_velocity_errors_are_bounded(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.static_level, seed=21, gps_pos_sigma_m=1.0, baro_bias_m=4.0)
    est = sim_tools.make_estimator()
    log = sim.run(est, 60.0).arrays()
    m = log["t_s"] > 5.0
    pos_err = np.abs(log["pos_est"] - log["pos_true"])[m].max(axis=0)
    vel_err = np.abs(log["vel_est"] - log["vel_true"])[m].max(axis=0)
    assert pos_err.max() < 1.0, pos_err  # includes removing the 4 m baro bias
    assert vel_err.max() < 0.3, vel_err
    assert log["pos_valid"].all() and log["alt_valid"].all()


def test_circle_10m_at_3m_s(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.circle(10.0, 3.0), seed=22, gps_pos_sigma_m=2.0)
    est = sim_tools.make_estimator()
    log = sim.run(est, 60.0).arrays()
    m = log["t_s"] > 10.0
    pos_err = np.linalg.norm((log["pos_est"] - log["pos_true"])[m, :2], axis=1)
    vel_err = np.linalg.norm((log["vel_est"] - log["vel_true"])[m, :2], axis=1)
    att_err = np.degrees(np.abs(sim_tools.wrap(log["euler_est"] - log["euler_true"])))[m]
    assert pos_err.max() < 1.5 and np.sqrt(np.mean(pos_err**2)) < 0.8, pos_err.max()
    assert vel_err.max() < 0.35, vel_err.max()
    assert att_err.max() < 1.5, att_err.max(axis=0)


def _glitch(start_s, dur_s, offset=(20.0, 0.0, 0.0)):
    def fault(t, sim):
        return sim.gps(t, offset if start_s <= t < start_s + dur_s else (0.0, 0.0, 0.0))

    return fault


@pytest.mark.parametrize("traj", ["static_level", "circle"])
def test_20m_glitch_is_rejected(traj, sim_tools):
    path = getattr(sim_tools, traj)
    sim = sim_tools.SensorSim(path if traj == "static_level" else path(10.0, 3.0), seed=23, gps_pos_sigma_m=2.0)
    est = sim_tools.make_estimator()
    sim.run(est, 30.0)
    p0_err = est.state().pos_ned_m - sim.truth(30.0 - 0.02)[2]
    log = sim.run(est, 5.0, gps_fault=_glitch(30.0, 5.0), t0_s=30.0, log_every=1).arrays()
    h = est.health()
    assert h.gps_glitching and h.gps_rejections == 25  # every 5 Hz sample of the glitch
    assert 34.0e6 <= h.last_glitch_us <= 35.0e6
    err = log["pos_est"] - log["pos_true"]
    assert np.abs(err - p0_err).max() < 2.0, np.abs(err - p0_err).max(axis=0)
    assert log["pos_valid"].all()  # velocity-aided: still a good estimate
    sim.run(est, 10.0, t0_s=35.0)
    h = est.health()
    assert not h.gps_glitching and h.gps_resets == 0 and h.gps_rejections == 25


def test_persistent_jump_resets_to_gps_after_glitch_time(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.static_level, seed=24, gps_pos_sigma_m=1.0)
    est = sim_tools.make_estimator(EST_GLITCH_T=4.0)
    sim.run(est, 20.0)
    sim.run(est, 10.0, gps_fault=_glitch(20.0, 1e9, (0.0, 30.0, 0.0)), t0_s=20.0)
    h = est.health()
    assert h.gps_resets == 1
    assert 24.0e6 < h.last_reset_us <= 24.4e6 + 1  # first rejection at 20.0 s, + 4 s, next sample
    assert est.state().pos_ned_m[1] == pytest.approx(30.0, abs=3.0)  # now follows the new GPS solution
    assert not h.gps_glitching


def test_gps_loss_flags_and_recovery(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.circle(10.0, 3.0), seed=25)
    est = sim_tools.make_estimator(EST_GPS_TOUT=1.0)

    def fault(t, s):
        return None if 30.0 <= t < 40.0 else s.gps(t)

    log = sim.run(est, 50.0, gps_fault=fault, log_every=1).arrays()
    t = log["t_s"]
    invalid = t[~log["pos_valid"]]
    # last fix at 29.8 s: invalid once 1 s has passed, valid again at the first fix at 40.0 s
    assert invalid.min() == pytest.approx(30.82, abs=0.021)
    assert invalid.max() == pytest.approx(39.98, abs=0.021)
    np.testing.assert_array_equal(log["vel_valid"], log["pos_valid"])
    assert log["alt_valid"].all()
    alt_err = np.abs(log["pos_est"][:, 2] - log["pos_true"][:, 2])
    assert alt_err[t > 5.0].max() < 1.0  # baro carries the altitude through the loss
    after = t > 41.0
    assert np.abs(log["pos_est"] - log["pos_true"])[after].max() < 1.5
    h = est.health()
    assert h.gps_recoveries == 1 and not h.gps_lost and h.gps_rejections == 0


def test_no_fix_and_bad_fixes_count_as_loss(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.static_level, seed=26)
    est = sim_tools.make_estimator()
    sim.run(est, 10.0)

    def fault(t, s):
        g = s.gps(t)
        if t < 15.0:  # 2D fix only
            return GpsSample(g.timestamp_us, 2, g.lat_deg, g.lon_deg, g.alt_m, g.vel_ned_m_s)
        return GpsSample(g.timestamp_us, 3, math.nan, g.lon_deg, g.alt_m, g.vel_ned_m_s)

    sim.run(est, 10.0, gps_fault=fault, t0_s=10.0)
    assert est.health().gps_lost and not est.state().position_valid
    with pytest.raises(TypeError, match="GpsSample"):
        est.update_gps(None)


def test_first_fix_becomes_home_without_origin(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.circle(10.0, 3.0), seed=27)
    est = sim_tools.make_estimator(origin=None)
    st0 = est.state()
    assert not st0.position_valid and est.origin is None
    log = sim.run(est, 20.0).arrays()
    home_true = sim.truth(0.0)[2]
    o = est.origin
    assert o is not None and o.lat_deg != DEFAULT_HOME.lat_deg
    # positions are relative to where the first fix was taken (GPS noise of that one fix aside)
    err = (log["pos_est"] - (log["pos_true"] - home_true))[log["t_s"] > 5.0]
    assert np.abs(err[:, :2]).max() < 3.0 and np.abs(err[:, 2]).max() < 4.0


def test_live_parameter_change_applies(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.static_level, seed=28)
    est = sim_tools.make_estimator()
    sim.run(est, 20.0)
    yaw0 = est.state().euler_rad[2]
    est._params.set("EST_MAG_DEC", sim_tools.MAG_DEC_DEG + 10.0)
    sim.run(est, 20.0, t0_s=20.0)
    assert math.degrees(est.state().euler_rad[2] - yaw0) == pytest.approx(10.0, abs=1.0)


def test_wing_dead_reckons_on_airspeed_during_gps_loss(sim_tools):
    radius_m = 20.0**2 / (9.80665 * math.tan(math.radians(30.0)))
    sim = sim_tools.SensorSim(sim_tools.circle(radius_m, 20.0, 100.0), seed=29, imu_hz=30.0, airspeed=True)
    est = sim_tools.make_estimator()
    sim.run(est, 30.0)
    log = sim.run(est, 20.0, gps_fault=lambda t, s: None, t0_s=30.0).arrays()
    h = est.health()
    assert h.gps_lost and h.dead_reckoning
    drift = np.linalg.norm((log["pos_est"] - log["pos_true"])[-1, :2])
    assert drift < 15.0, drift  # 400 m flown on airspeed + heading alone


def test_same_seed_same_estimate(sim_tools):
    def run():
        sim = sim_tools.SensorSim(sim_tools.circle(10.0, 3.0), seed=30)
        est = sim_tools.make_estimator()
        return sim.run(est, 10.0, gps_fault=_glitch(5.0, 2.0)).arrays()

    a, b = run(), run()
    for key in ("euler_est", "pos_est", "vel_est"):
        np.testing.assert_array_equal(a[key], b[key])


def test_a_deferred_baro_is_fused_by_fuse_deferred_or_the_next_sample_and_none_is_lost(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.circle(10.0, 3.0), seed=32)
    now, later = sim_tools.make_estimator(), sim_tools.make_estimator()
    for k in range(252):  # the last (251) is neither fused nor followed by a fix
        t = k * 0.02
        imu = sim.imu(t)
        now.update_imu(imu)
        later.update_imu(imu, defer_baro=True)
        if k % 3 == 0 or k % 10 == 0:  # otherwise the next update_imu fuses it first
            later.fuse_deferred()  # before a fix, as Autopilot.post_tick
        if k % 10 == 0:
            fix = sim.gps(t)
            now.update_gps(fix)
            later.update_gps(fix)
    assert later.state().pos_ned_m[2] != now.state().pos_ned_m[2]  # the last sample's baro waits
    later.fuse_deferred()
    later.fuse_deferred()  # nothing left: no second fusion
    for f in ("pos_ned_m", "vel_ned_m_s", "euler_rad"):
        np.testing.assert_array_equal(getattr(later.state(), f), getattr(now.state(), f))


def test_repeated_timestamp_is_dropped_and_reset_forgets(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.static_level, seed=31)
    est = sim_tools.make_estimator()
    sim.run(est, 5.0)
    est.update_imu(sim.imu(4.98))  # same timestamp as the last sample
    assert est.health().bad_imu_samples == 1
    est.reset()
    h = est.health()
    assert h.bad_imu_samples == 0 and h.gps_lost and not est.state().attitude_valid
    assert est.origin == DEFAULT_HOME


# -- accelerometer offsets and their calibration ---------------------------------
ACC_BIAS = np.array([0.2, -0.4, 0.1])  # m/s^2, body


def _biased(sim):
    """Add ACC_BIAS to every accel sample of ``sim`` (the test generator has none)."""
    from dataclasses import replace

    imu = sim.imu
    sim.imu = lambda t: replace(imu(t), accel_body_m_s2=imu(t).accel_body_m_s2 + ACC_BIAS)
    return sim


def _tilt_err_deg(est, sim, t):
    return np.degrees(est.state().euler_rad[:2] - np.asarray(sim.truth(t)[0][:2]))


def test_accel_offsets_are_subtracted_from_every_sample(sim_tools):
    errs = {}
    for ofs in ((0.0, 0.0, 0.0), tuple(ACC_BIAS)):
        sim = _biased(sim_tools.SensorSim(sim_tools.static_level, seed=31))
        est = sim_tools.make_estimator(EST_ACC_OFS_X=ofs[0], EST_ACC_OFS_Y=ofs[1], EST_ACC_OFS_Z=ofs[2])
        sim.run(est, 20.0)
        errs[ofs[0]] = _tilt_err_deg(est, sim, 20.0 - 1 / 50)
    # Uncalibrated the bias is taken for tilt: roll +b_y/g... (atan2(-f_y, -f_z)), pitch +b_x/g.
    np.testing.assert_allclose(errs[0.0], np.degrees([0.4, 0.2]) / 9.8, atol=0.3)
    assert np.abs(errs[ACC_BIAS[0]]).max() < 0.25, errs


def test_accel_calibration_sets_the_offsets_and_relevels(sim_tools):
    sim = _biased(sim_tools.SensorSim(sim_tools.static_level, seed=32))
    est = sim_tools.make_estimator()
    changed, results = [], []
    est._params.subscribe(lambda n, v: changed.append(n), prefix="EST_ACC_OFS")
    assert est.start_accel_cal("simple") == (False, "Accel calibration: no IMU data yet")
    sim.run(est, 5.0)
    assert abs(_tilt_err_deg(est, sim, 5.0 - 1 / 50)[0]) > 1.5  # the bias as roll
    assert est.start_accel_cal("simple", results.append) == (True, "")
    assert est.start_accel_cal("level") == (False, "Accel calibration already running")
    sim.run(est, 1.9, t0_s=5.0)
    assert est.accel_cal_running and not results
    sim.run(est, 0.2, t0_s=6.9)
    assert not est.accel_cal_running and len(results) == 1 and results[0].ok, results
    p = est._params
    np.testing.assert_allclose([p["EST_ACC_OFS_X"], p["EST_ACC_OFS_Y"], p["EST_ACC_OFS_Z"]], ACC_BIAS, atol=0.01)
    assert sorted(changed) == ["EST_ACC_OFS_X", "EST_ACC_OFS_Y", "EST_ACC_OFS_Z"]
    assert np.abs(_tilt_err_deg(est, sim, 7.1 - 1 / 50)).max() < 0.1  # re-levelled at once
    sim.run(est, 10.0, t0_s=7.1)
    assert np.abs(_tilt_err_deg(est, sim, 17.1 - 1 / 50)).max() < 0.25


def test_accel_calibration_refuses_a_turning_vehicle_and_fails_a_moved_one(sim_tools):
    est = sim_tools.make_estimator()
    sim_tools.SensorSim(sim_tools.roll_rate(20.0), seed=33).run(est, 2.0)
    assert est.start_accel_cal("simple") == (False, "Accel calibration: vehicle moving")
    with pytest.raises(ValueError, match="kind"):
        est.start_accel_cal("gyro")
    # Still at the request, then rolled to 20 deg during the averaging window (t = 5..6 s).
    est, results = sim_tools.make_estimator(), []
    sim = sim_tools.SensorSim(sim_tools.roll_and_back, seed=34)
    sim.run(est, 4.5)
    assert est.start_accel_cal("simple", results.append)[0]
    sim.run(est, 3.0, t0_s=4.5)
    assert len(results) == 1 and not results[0].ok and "moved" in results[0].text
    assert all(est._params[f"EST_ACC_OFS_{a}"] == 0.0 for a in "XYZ")


def _sideslip_circle(sim_tools, speed_m_s=20.7, bank_deg=30.0, yaw_per_bank=0.38):
    """Level circle whose nose lags the course by ``yaw_per_bank * bank`` (the wing plant's adverse yaw)."""
    bank = math.radians(bank_deg)
    base = sim_tools.circle(speed_m_s**2 / (9.80665 * math.tan(bank)), speed_m_s, 100.0)

    def traj(t):
        (r, p, y), pos = base(t)
        return (r, p, y - yaw_per_bank * r), pos

    return traj


def _banked_loiter_errors(sim_tools, **params):
    sim = sim_tools.SensorSim(_sideslip_circle(sim_tools), seed=31, imu_hz=30.0, airspeed=True)
    est = sim_tools.make_estimator(**params)
    log = sim.run(est, 120.0).arrays()
    late = log["t_s"] > 20.0
    att = np.degrees(np.abs(sim_tools.wrap(log["euler_est"] - log["euler_true"])[late]))
    pos = np.linalg.norm((log["pos_est"] - log["pos_true"])[late, :2], axis=1)
    return att.max(axis=0), pos.max(), est.health().gps_rejections


def test_sideslipping_banked_loiter_holds_attitude_and_position(sim_tools):
    # 30 deg bank, 11 deg of steady sideslip: the GPS-aided tilt splits the leaked
    # acceleration into tilt and heading (EST_AID_YAW_W), so the magnetometer's
    # tilt-to-heading coupling (inclination -65 deg) cannot run away.
    att, pos, rej = _banked_loiter_errors(sim_tools)
    assert np.all(att < [1.5, 2.5, 4.0]), att  # measured 0.7, 1.5, 2.4 deg
    assert pos < 3.0 and rej == 0, (pos, rej)
    # the former defaults: gravity + (Va, 0, 0) centripetal misses the sideslip term
    att_old, pos_old, _ = _banked_loiter_errors(sim_tools, EST_TILT_AID=1.0)
    assert att_old[1] > 3.0 * att[1], (att_old, att)  # 6.5 deg pitch, 13.6 deg yaw
    assert pos_old > 100.0, pos_old  # GPS gated out: the estimate drifts off
