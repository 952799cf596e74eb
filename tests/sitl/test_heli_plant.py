"""HeliPlant: ground contact, agreement with the linear model, kinematics, input guards."""

import math

import control
import numpy as np
import pytest

from mavpilot.models.vehicle_file import load_vehicle
from sitl.heli_plant import HeliPlant

HELI = load_vehicle("heli")
G = 9.81


def test_rests_on_ground_disarmed_whatever_the_controls():
    # GIVEN a grounded, disarmed helicopter WHEN full collective is commanded THEN it stays put
    p = HeliPlant(HELI)
    for _ in range(200):
        p.step([0.5, -0.5, 1.0, 0.5], False, 0.02, (3.0, -2.0, 0.0))
    t = p.truth
    assert t.on_ground and not t.crashed
    assert t.pos_ned_m == pytest.approx([0.0, 0.0, -0.15])
    assert np.all(t.vel_ned_m_s == 0.0)
    assert t.accel_body_m_s2 == pytest.approx([0.0, 0.0, -G])
    assert t.airspeed_m_s == pytest.approx(math.hypot(3.0, 2.0))  # wind past a still vehicle


def test_takes_off_armed_with_positive_collective_and_not_with_negative():
    low = HeliPlant(HELI)
    for _ in range(100):
        low.step([0, 0, -0.1, 0], True, 0.02)
    assert low.on_ground and low.truth.pos_ned_m[2] == pytest.approx(-0.15)
    p = HeliPlant(HELI)
    for _ in range(100):  # 2 s
        p.step([0, 0, 0.1, 0], True, 0.02)
    t = p.truth
    assert not t.on_ground
    assert -t.pos_ned_m[2] > 1.0 and t.vel_ned_m_s[2] < -0.5


@pytest.mark.parametrize("dt_s", [0.005, 0.02, 0.1, 0.5, 1.0])
def test_never_below_ground_at_any_step_size(dt_s):
    p = HeliPlant(HELI, airborne=True, alt_m=20.0)
    for _ in range(int(10 / dt_s)):
        p.step([0, 0, 0, 0], False, dt_s)  # rotor stopped: it falls
        assert p.truth.pos_ned_m[2] <= -0.15 + 1e-12
    assert p.on_ground and p.crashed and "hard landing" in p.crash_reason


@pytest.mark.parametrize("d_col, crash", [(-0.05, False), (-0.1, False), (-0.3, True)])
def test_touchdown_detected_and_hard_landing_is_a_crash(d_col, crash):
    # terminal sink ~ Zcol d_col / Zw: 0.55, 1.1 and 3.3 m/s against a 2 m/s limit
    p = HeliPlant(HELI, airborne=True, alt_m=3.0)
    for _ in range(1500):
        p.step([0, 0, d_col, 0], True, 0.02)
        if p.on_ground:
            break
    t = p.truth
    assert t.on_ground and t.crashed is crash
    assert np.all(t.vel_ned_m_s == 0.0) and t.pos_ned_m[2] == pytest.approx(-0.15)
    if crash:
        p.step([0, 0, 1.0, 0], True, 0.02)  # a crash latches
        assert p.truth.on_ground and p.truth.crashed


@pytest.mark.parametrize("substeps", [1, 4])
def test_free_and_forced_response_match_the_linear_model(substeps):
    A, B, _, _ = HELI.state_space()
    u = np.array([0.01, -0.01, 0.005, 0.01]) * 0.05
    x0 = np.zeros(11)
    x0[[0, 1, 8]] = np.array([0.2, -0.3, 0.1]) * 0.05
    p = HeliPlant(HELI, airborne=True, alt_m=50.0, vel_body_m_s=x0[[0, 1, 8]], substeps=substeps)
    n, dt = 100, 0.02
    X = [p.state_vector]
    for _ in range(n):
        p.step(u, True, dt)
        X.append(p.state_vector)
    t = np.arange(n + 1) * dt
    Y = control.forced_response(control.ss(A, B, np.eye(11), 0), t, np.tile(u[:, None], (1, n + 1)), X0=x0).outputs.T
    rel = np.abs(np.array(X) - Y).max(axis=0) / np.abs(Y).max(axis=0)
    assert rel.max() < 0.02, dict(zip(("u v p q phi theta a_s b_s w r r_fb").split(), rel.round(4)))


def test_hover_trim_is_an_equilibrium_with_heading_unrestricted():
    p = HeliPlant(HELI, airborne=True, alt_m=10.0, yaw_rad=math.radians(170.0))
    for _ in range(100):
        p.step([0, 0, 0, 0], True, 0.02)
    t = p.truth
    assert t.pos_ned_m == pytest.approx([0, 0, -10.0], abs=1e-12)
    assert t.euler_rad[2] == pytest.approx(math.radians(170.0))
    assert t.accel_body_m_s2 == pytest.approx([0, 0, -G])


def test_ground_velocity_follows_attitude_and_wind():
    # GIVEN 1 m/s forward at heading east THEN it moves east; a new wind does not jerk it
    p = HeliPlant(HELI, airborne=True, alt_m=10.0, yaw_rad=math.pi / 2, vel_body_m_s=(1.0, 0.0, 0.0))
    p.step([0, 0, 0, 0], True, 0.01)
    assert p.truth.vel_ned_m_s == pytest.approx([0.0, 1.0, 0.0], abs=0.01)
    p.step([0, 0, 0, 0], True, 0.01, (0.0, 3.0, 0.0))
    t = p.truth
    assert t.vel_ned_m_s == pytest.approx([0.0, 1.0, 0.0], abs=0.02)  # inertia
    assert t.airspeed_m_s == pytest.approx(2.0, abs=0.02)  # the air now overtakes it


@pytest.mark.parametrize("bad", [[0, 0, math.nan, 0], [0, 0, 0], [0, 0, 0, math.inf]])
def test_bad_controls_raise(bad):
    with pytest.raises(ValueError, match="controls"):
        HeliPlant(HELI).step(bad, True, 0.02)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, 5.0])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match="dt_s"):
        HeliPlant(HELI).step([0, 0, 0, 0], True, dt)


def test_controls_clipped_to_actuator_limits():
    a, b = HeliPlant(HELI, airborne=True, alt_m=50), HeliPlant(HELI, airborne=True, alt_m=50)
    a.step([0, 0, 1.0, 0], True, 0.02)
    b.step([0, 0, 7.0, 0], True, 0.02)
    assert np.array_equal(a.state_vector, b.state_vector)


def test_open_loop_divergence_ends_in_a_crash_not_overflow():
    # the hover oscillation is unstable (0.63 +/- 0.19j): left alone it diverges
    p = HeliPlant(HELI, airborne=True, alt_m=1e5, vel_body_m_s=(0.1, 0.0, 0.0))
    for _ in range(10000):
        p.step([0, 0, 0, 0], True, 0.02)
    t = p.truth
    assert t.crashed and "loss of control" in t.crash_reason
    assert np.all(np.isfinite(t.pos_ned_m)) and t.on_ground
