"""Attitude filter: conversions, initialisation, convergence, manoeuvres, centripetal compensation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavpilot.estimation import (
    GRAVITY_M_S2,
    AttitudeFilter,
    euler_to_quat,
    quat_to_dcm,
    quat_to_euler,
    tilt_from_accel,
)
from mavpilot.topics import SensorSample

G = GRAVITY_M_S2


def _err_deg(log, t_after):
    m = log["t_s"] >= t_after
    return np.degrees(np.abs(_wrap(log["euler_est"] - log["euler_true"])))[m].max(axis=0)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


@pytest.mark.parametrize(
    "euler_deg",
    [
        (0.0, 0.0, 0.0),  # identity
        (20.0, -10.0, 135.0),  # generic
        (-170.0, 45.0, -60.0),  # near inverted
        (5.0, 89.0, 10.0),  # close to the pitch singularity: yaw/roll mix, DCM must still agree
    ],
)
def test_quaternion_euler_dcm_round_trip(euler_deg, sim_tools):
    e = np.radians(euler_deg)
    q = euler_to_quat(*e)
    assert math.isclose(sum(v * v for v in q), 1.0, rel_tol=1e-12)
    r = np.array(quat_to_dcm(q)).reshape(3, 3)
    np.testing.assert_allclose(r, sim_tools.dcm(e), atol=1e-12)
    back = quat_to_euler(q)
    np.testing.assert_allclose(np.array(quat_to_dcm(euler_to_quat(*back))).reshape(3, 3), r, atol=1e-9)
    if abs(euler_deg[1]) < 80:
        np.testing.assert_allclose(_wrap(np.array(back) - e), 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "roll_deg, pitch_deg",
    [(0.0, 0.0), (30.0, 0.0), (0.0, -25.0), (-40.0, 15.0), (120.0, 10.0)],
)
def test_tilt_from_accel_inverts_gravity(roll_deg, pitch_deg, sim_tools):
    r = sim_tools.dcm(np.radians([roll_deg, pitch_deg, 0.7]))
    f = r.T @ np.array([0.0, 0.0, -G])  # specific force at rest
    roll, pitch = tilt_from_accel(*f)
    assert math.degrees(roll) == pytest.approx(roll_deg, abs=1e-9)
    assert math.degrees(pitch) == pytest.approx(pitch_deg, abs=1e-9)


def test_initialise_recovers_attitude_from_accel_and_mag(sim_tools):
    truth = np.radians([12.0, -7.0, 123.0])
    dec = math.radians(sim_tools.MAG_DEC_DEG)
    f = sim_tools.dcm(truth).T @ np.array([0.0, 0.0, -G])
    m = sim_tools.dcm(truth).T @ np.array([0.24, 0.05, -0.52])
    filt = AttitudeFilter(declination_rad=dec)
    filt.initialise(f, m)
    np.testing.assert_allclose(_wrap(np.array(filt.euler()) - truth), 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="accelerometer"):
        filt.initialise([np.nan, 0.0, -G])


def test_converges_from_a_wrong_level_start():
    # GIVEN a vehicle at rest at roll 15, pitch -10, yaw 40 deg and a filter that believes level/north
    truth = np.radians([15.0, -10.0, 40.0])
    r = np.array(quat_to_dcm(euler_to_quat(*truth))).reshape(3, 3)
    f = r.T @ np.array([0.0, 0.0, -G])
    m = r.T @ np.array([0.24, 0.0, -0.52])
    filt = AttitudeFilter(kp_acc=1.0, ki=0.05, kp_mag=0.5)
    filt.initialised = True
    # WHEN 5 s of still samples arrive at 50 Hz
    for _ in range(250):
        filt.update(0.0, 0.0, 0.0, *f, *m, 0.02)
    # THEN the tilt is within 1 deg (time constant 1/kp_acc = 1 s)
    err = np.degrees(np.abs(_wrap(np.array(filt.euler()) - truth)))
    assert err[0] < 1.0 and err[1] < 1.0, err
    assert err[2] < 2.0, err  # heading (time constant 1/kp_mag = 2 s) from 40 deg off
    # and the bias did not wind up on the large initial error
    assert np.degrees(np.abs(filt.bias)).max() < 0.2, np.degrees(filt.bias)


def test_accel_correction_fades_when_not_one_g():
    filt = AttitudeFilter(acc_tol=0.25)
    filt.initialised = True
    # 1.5 g along body y: far from 1 g, so no tilt correction at all
    for _ in range(100):
        filt.update(0.0, 0.0, 0.0, 0.0, 1.5 * G, 0.0, 0.2, 0.0, 0.5, 0.02)
    assert filt.acc_weight == 0.0
    assert np.degrees(np.abs(filt.euler()[:2])).max() < 1e-9
    filt.update(0.0, 0.0, 0.0, 0.0, 0.0, -1.1 * G, 0.2, 0.0, 0.5, 0.02)
    assert filt.acc_weight == pytest.approx(1.0 - 0.1 / 0.25)


def test_acc_scale_zero_turns_the_gravity_reference_off():
    filt = AttitudeFilter(ki=0.0)  # proportional only: the decay is exactly exp(-kp * scale * t)
    filt.initialised = True
    filt.q = euler_to_quat(math.radians(5.0), 0.0, 0.0)  # wrong: the accel says level
    for _ in range(100):
        filt.update(0.0, 0.0, 0.0, 0.0, 0.0, -G, 0.2, 0.0, 0.5, 0.02, use_mag=False, acc_scale=0.0)
    assert math.degrees(filt.euler()[0]) == pytest.approx(5.0, abs=1e-9) and filt.acc_weight == 0.0
    for _ in range(100):  # half scale: half the rate of convergence
        filt.update(0.0, 0.0, 0.0, 0.0, 0.0, -G, 0.2, 0.0, 0.5, 0.02, use_mag=False, acc_scale=0.5)
    assert math.degrees(filt.euler()[0]) == pytest.approx(5.0 * math.exp(-0.5 * 2.0), rel=0.05)


@pytest.mark.parametrize("yaw_deg", [0.0, 70.0, -150.0])
def test_correct_tilt_ned_removes_a_ned_error_and_moves_the_bias(yaw_deg, sim_tools):
    truth = np.radians([8.0, -4.0, yaw_deg])
    err = np.array([0.01, -0.02, 0.0])  # estimate = (I + [err]x) truth, NED
    ex = np.array([[0.0, -err[2], err[1]], [err[2], 0.0, -err[0]], [-err[1], err[0], 0.0]])
    r_est = (np.eye(3) + ex) @ sim_tools.dcm(truth)
    filt = AttitudeFilter(bias_max_rad_s=1.0)
    u, _, vt = np.linalg.svd(r_est)  # nearest rotation, then its quaternion via Euler angles
    r_est = u @ vt
    filt.q = euler_to_quat(math.atan2(r_est[2, 1], r_est[2, 2]), -math.asin(r_est[2, 0]),
                           math.atan2(r_est[1, 0], r_est[0, 0]))
    filt.correct_tilt_ned(err[0], err[1], 0.003, -0.001)
    r = np.array(filt.dcm()).reshape(3, 3)
    np.testing.assert_allclose(r, sim_tools.dcm(truth), atol=3e-4)  # second-order residue only
    # bias moves by R^T (rate_n, rate_e, 0): in NED that is exactly the given rate
    np.testing.assert_allclose(r_est @ np.array(filt.bias), [0.003, -0.001, 0.0], atol=1e-5)
    with pytest.raises(ValueError, match="non-finite"):
        filt.correct_tilt_ned(math.nan, 0.0)


def test_static_level_converges_and_estimates_gyro_bias(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.static_level, seed=11)
    est = sim_tools.make_estimator()
    log = sim.run(est, 90.0).arrays()
    err = _err_deg(log, 10.0)
    assert err[0] < 0.5 and err[1] < 0.5 and err[2] < 1.0, err
    bias_err_dps = np.degrees(est.gyro_bias_rad_s - sim.gyro_bias)
    assert np.abs(bias_err_dps).max() < 0.04, bias_err_dps  # true bias is 0.1 deg/s per axis
    # rate output is the bias-corrected gyro: at rest, close to zero
    assert np.degrees(np.abs(est.state().rate_body_rad_s)).max() < 1.5


@pytest.mark.parametrize(
    "traj_name, args, aid, bound_deg",
    [
        ("roll_rate", (60.0,), 0.0, (2.0, 2.0, 2.0)),  # continuous roll through inverted at 60 deg/s
        # GPS-aided: tilt better, but the yaw error times the roll rate is a tilt rate the
        # filter takes for gyro bias, so yaw settles ~2.7 deg off (a known limit, see docs)
        ("roll_rate", (60.0,), 1.0, (0.6, 0.6, 3.0)),
        ("yaw_rate", (30.0, 10.0), 0.0, (1.5, 1.5, 1.5)),  # banked pirouette at 30 deg/s
        ("yaw_rate", (30.0, 10.0), 1.0, (1.5, 1.5, 1.5)),
    ],
)
def test_constant_rate_rotation_is_tracked(traj_name, args, aid, bound_deg, sim_tools):
    sim = sim_tools.SensorSim(getattr(sim_tools, traj_name)(*args), seed=5)
    est = sim_tools.make_estimator(EST_TILT_AID=aid)
    log = sim.run(est, 40.0).arrays()
    err = _err_deg(log, 5.0)
    assert (err < np.array(bound_deg)).all(), err


def test_roll_to_20_deg_and_back(sim_tools):
    sim = sim_tools.SensorSim(sim_tools.roll_and_back, seed=6)
    est = sim_tools.make_estimator()
    log = sim.run(est, 20.0, log_every=1).arrays()
    err = _err_deg(log, 3.0)
    assert err.max() < 1.0, err
    held = (log["t_s"] > 7.0) & (log["t_s"] < 11.0)
    assert np.degrees(log["euler_est"][held, 0]).mean() == pytest.approx(20.0, abs=0.5)


def _turn(sim_tools, centrip):
    radius_m = 20.0**2 / (G * math.tan(math.radians(30.0)))
    sim = sim_tools.SensorSim(sim_tools.circle(radius_m, 20.0, 100.0), seed=7, imu_hz=30.0, airspeed=True)
    # the gravity reference (EST_TILT_AID 1 keeps it with a pitot); it also starts
    # right in the turn, where the first attitude (no acceleration assumed) is 30 deg off
    est = sim_tools.make_estimator(EST_CENTRIP=centrip, EST_TILT_AID=1.0)
    return sim.run(est, 60.0).arrays()


def _sway(amp_m=2.0, w_rad_s=1.0):
    """Helicopter-like north-south sway: thrust along body z tilts to make the acceleration,
    so the accelerometer reads about -|f| along body z, never the tilt."""

    def traj(t):
        a = -amp_m * w_rad_s**2 * math.sin(w_rad_s * t)
        return (0.0, math.atan2(-a, G), 0.3), (amp_m * math.sin(w_rad_s * t), 0.0, -10.0)

    return traj


def test_gps_aided_tilt_holds_while_tilting_to_accelerate(sim_tools):
    # GIVEN +/-2 m/s^2 of sway made by tilting +/-11.5 deg (the heli hover problem)
    def run(aid):
        sim = sim_tools.SensorSim(_sway(), seed=8)
        log = sim.run(sim_tools.make_estimator(EST_TILT_AID=aid), 60.0).arrays()
        m = log["t_s"] > 15.0
        vel_err = np.abs(log["vel_est"] - log["vel_true"])[m].max(axis=0)
        return _err_deg(log, 15.0), vel_err

    # THEN the gravity reference is pulled towards level (and the velocity with it) ...
    err_old, vel_old = run(0.0)
    assert err_old[1] > 5.0 and vel_old[0] > 2.0, (err_old, vel_old)
    # ... and the GPS-aided tilt is not
    err_new, vel_new = run(1.0)
    assert err_new[0] < 0.6 and err_new[1] < 0.6 and err_new[2] < 1.0, err_new
    assert vel_new.max() < 0.2, vel_new


def test_coordinated_turn_needs_centripetal_compensation(sim_tools):
    # 20 m/s, 30 deg bank: the accelerometer reads 1.15 g straight "down" in body axes.
    err = _err_deg(_turn(sim_tools, 1.0), 10.0)
    assert err[0] < 1.5 and err[1] < 1.5 and err[2] < 2.5, err
    err_off = _err_deg(_turn(sim_tools, 0.0), 10.0)
    assert err_off[0] > 10.0, err_off  # without it the bank is pulled towards level


def test_non_finite_imu_sample_is_dropped(sim_tools):
    est = sim_tools.make_estimator()
    sim = sim_tools.SensorSim(sim_tools.static_level, seed=1)
    sim.run(est, 2.0)
    before = est.state()
    bad = SensorSample(2_000_000, np.array([np.nan, 0.0, 0.0]), np.array([0.0, 0.0, -G]),
                       np.array([0.2, 0.0, 0.5]), 584.0)
    est.update_imu(bad)
    assert est.health().bad_imu_samples == 1
    np.testing.assert_array_equal(est.state().euler_rad, before.euler_rad)
    with pytest.raises(TypeError, match="SensorSample"):
        est.update_imu("not a sample")
