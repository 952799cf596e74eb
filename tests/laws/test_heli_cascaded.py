"""Cascaded helicopter law on the linear closed-loop harness (tests/laws/conftest.py)."""

import math

import numpy as np
import pytest

from mavpilot.topics import ControlMode, TrajectorySetpoint, VehicleState

GUST = np.zeros(11)
GUST[1] = 1.0  # v = 1 m/s rightward (the seed's gust check)


def test_gust_recovery_inputs_stay_in_safety_range(heli_sim):
    out = heli_sim("cascaded").run(30.0, x0=GUST)
    assert np.abs(out["u"]).max() < 0.3  # strictly inside: no clipping needed
    assert np.abs(out["x"][-1]).max() < 0.02  # all states back to trim
    assert np.abs(out["pos"][-1]).max() < 0.1


def test_hover_holds_position_with_noise(heli_sim):
    out = heli_sim("cascaded").run(60.0, noise={"gyro": 0.005, "pos": 0.3}, seed=7)
    assert np.abs(out["pos"][:, :2]).max() < 0.7  # well within the seed's +/-1 m
    assert np.abs(out["pos"][:, 2]).max() < 0.8
    assert np.degrees(np.abs(out["euler"][:, :2])).max() < 3.0


def test_circle_cross_track(heli_sim):
    # 10 m radius at 0.1 rad/s (1 m/s), starting on the circle at the origin
    R, w = 10.0, 0.1

    def sp(t):
        return TrajectorySetpoint(
            0, pos_ned_m=np.array([R * math.cos(w * t) - R, R * math.sin(w * t), 0.0]),
            vel_ned_m_s=np.array([-R * w * math.sin(w * t), R * w * math.cos(w * t), 0.0]),
            yaw_rad=0.0)

    out = heli_sim("cascaded").run(80.0, setpoint=sp)
    p = out["pos"][500:]  # after 10 s
    xtrack = np.hypot(p[:, 0] + R, p[:, 1]) - R
    assert np.abs(xtrack).max() < 0.6  # measured 0.50 m
    assert np.abs(out["u"]).max() < 0.3


def test_attitude_only_holds_attitude_and_altitude(heli_sim):
    x0 = np.zeros(11)
    x0[1] = 0.3  # a little drift when the GPS goes
    mode = ControlMode(0, armed=True, position=False, velocity=False)
    out = heli_sim("cascaded").run(30.0, x0=x0, mode=mode)
    assert np.degrees(np.abs(out["euler"])).max() < 3.0
    assert np.abs(out["pos"][:, 2]).max() < 0.3


def test_disarmed_outputs_zero(heli_sim):
    out = heli_sim("cascaded").run(1.0, x0=GUST, mode=ControlMode(0, armed=False))
    assert not out["u"].any()


def test_param_change_recomputes_gains_live(heli_sim):
    sim = heli_sim("cascaded")
    law = sim.law
    F0 = law.attitude.F.copy()
    sim.params.set("HCAS_Q_ATT", 20.0)
    assert not np.allclose(law.attitude.F, F0)
    a = sim.run(10.0, x0=GUST)
    sim.params.set("HCAS_KV_XY", -0.12)
    assert law.kv_xy == -0.12
    b = sim.run(10.0, x0=GUST)
    assert np.abs(b["u"][:, 0]).max() != pytest.approx(np.abs(a["u"][:, 0]).max(), rel=1e-3)


def test_nan_state_and_time_going_back_are_rejected(heli_sim):
    law = heli_sim("cascaded").law
    sp, mode = TrajectorySetpoint(0), ControlMode(0, armed=True)
    from mavpilot.topics import AttitudeSetpoint
    st = VehicleState(0, np.zeros(3), np.array([0.0, np.nan, 0.0]), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="rate_body_rad_s"):
        law.update(10, st, sp, AttitudeSetpoint(0), mode)
    ok = VehicleState(0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    law.update(20_000, ok, sp, AttitudeSetpoint(0), mode)
    with pytest.raises(ValueError, match="backwards"):
        law.update(10_000, ok, sp, AttitudeSetpoint(0), mode)


def test_attitude_only_holds_the_trim_learnt_with_gps(heli_sim):
    sim = heli_sim("cascaded")
    mode = ControlMode(0, armed=True, position=False, velocity=False)
    sim.run(0.1, mode=mode)  # armed (arming forgets any trim)
    sim.law.trim.trim, sim.law.trim._have = [0.02, -0.01], True  # as if learnt in hover
    sim.t0_s = 0.2
    out = sim.run(10.0, mode=mode)
    # settled (1-3 s; later the growing drift speed couples in through Lv, Mu)
    np.testing.assert_allclose(out["euler"][50:150, :2].mean(axis=0), [0.02, -0.01], atol=2e-3)


def test_acceleration_feed_forward_tightens_the_circle(heli_sim):
    R, w = 10.0, 0.2  # 2 m/s: 0.4 m/s^2 centripetal

    def sp(t):
        return TrajectorySetpoint(
            0, pos_ned_m=np.array([R * math.cos(w * t) - R, R * math.sin(w * t), 0.0]),
            vel_ned_m_s=np.array([-R * w * math.sin(w * t), R * w * math.cos(w * t), 0.0]),
            yaw_rad=0.0)

    err = {}
    for gain in (0.0, 1.0):
        sim = heli_sim("cascaded")
        sim.params.set("HCAS_ACC_FF", gain)
        p = sim.run(60.0, setpoint=sp)["pos"][1000:]
        err[gain] = np.abs(np.hypot(p[:, 0] + R, p[:, 1]) - R).max()
    assert err[1.0] < 0.6 * err[0.0], err


def test_take_off_breaks_ground_contact_despite_a_tilt_estimate_error(skid_take_off):
    # Regression: with an estimated roll error of ~1 deg the ground cyclic's heave coupling
    # outweighed the P-only collective (capped at |Kv_z| * v_z_max = 0.04): no lift-off, ever.
    t_off, u = skid_take_off("cascaded", (1.3, -1.1), None, HCAS_LIFT_RATE=0.0)
    assert t_off is None and u[2] == pytest.approx(0.04, abs=1e-3)  # the seed loop alone: stuck
    t_off, u = skid_take_off("cascaded", (1.3, -1.1))
    assert t_off is not None and t_off < 1.0  # measured 0.32 s
    assert u[2] < 0.1  # only the collective needed to break the contact was added
    for tilt in ((0.0, 0.0), (-1.3, 1.1), (0.0, -2.0), (2.0, 0.0)):
        t_off, _ = skid_take_off("cascaded", tilt, None, duration_s=3.0)
        assert t_off is not None and t_off < 1.5, tilt
