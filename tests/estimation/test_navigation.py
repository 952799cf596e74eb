"""Navigation filter: exact covariance propagation, updates, bias estimation, gating ratios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from mavpilot.estimation import NavFilter
from mavpilot.estimation.navigation import _propagate, _propagate_h


def _full(p):
    p00, p01, p02, p11, p12, p22 = p
    return np.array([[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]])


def _van_loan(p0, t, q_acc, q_bias):
    """Reference: exact discretisation by Van Loan's matrix exponential."""
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    qc = np.diag([0.0, q_acc, q_bias])
    m = np.zeros((6, 6))
    m[:3, :3] = -a
    m[:3, 3:] = qc
    m[3:, 3:] = a.T
    e = expm(m * t)
    f = e[3:, 3:].T
    qd = f @ e[:3, 3:]
    return f @ p0 @ f.T + qd


@pytest.mark.parametrize("t", [0.02, 0.2, 3.0])
def test_covariance_propagation_is_exact(t):
    p = [4.0, 0.3, -0.01, 0.5, 0.02, 0.04]
    ref = _van_loan(_full(p), t, 0.09, 1e-4)
    _propagate(p, t, 0.09, 1e-4)
    np.testing.assert_allclose(_full(p), ref, rtol=1e-10, atol=1e-14)


def _van_loan_h(p0, t, q_acc, q_bias, q_rate):
    """Reference for the horizontal (p, v, b, c) model."""
    a = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    qc = np.diag([0.0, q_acc, q_bias, q_rate])
    m = np.zeros((8, 8))
    m[:4, :4] = -a
    m[:4, 4:] = qc
    m[4:, 4:] = a.T
    e = expm(m * t)
    f = e[4:, 4:].T
    return f @ p0 @ f.T + f @ e[:4, 4:]


@pytest.mark.parametrize("t", [0.02, 0.2, 3.0])
def test_horizontal_covariance_propagation_is_exact(t):
    rng = np.random.default_rng(np.random.SeedSequence(4))
    l = np.tril(rng.normal(size=(4, 4))) * 0.5 + np.eye(4)
    p0 = l @ l.T
    p = p0.tolist()
    _propagate_h(p, t, 0.09, 1e-4, 4e-6)
    np.testing.assert_allclose(np.array(p), _van_loan_h(p0, t, 0.09, 1e-4, 4e-6), rtol=1e-10, atol=1e-13)


def test_bias_rate_is_estimated_and_handed_over():
    # GIVEN a North acceleration error growing at 0.05 m/s^3 (a tilt drifting on a gyro bias)
    nav = NavFilter(acc_psd=0.05, bias_psd=0.005, bias_psd_ne=0.01, rate_psd_ne=0.001, rate_sigma0=0.1)
    rng = np.random.default_rng(np.random.SeedSequence(5))
    dt, rate = 0.02, 0.05
    for k in range(1, 1501):
        t = k * dt
        nav.predict(rate * t + rng.normal(0.0, 0.02), 0.0, 0.0, dt)  # true motion: none
        if k % 10 == 0:
            nav.fuse_ne(1, rng.normal(0.0, 0.1), 0.0, 0.01)
            nav.fuse_ne(0, rng.normal(0.0, 0.5), 0.0, 0.25)
    # THEN both the error and its rate are recovered
    b_n, b_e, c_n, c_e = nav.take_bias_ne()
    assert b_n == pytest.approx(rate * 30.0, abs=0.05)
    assert c_n == pytest.approx(rate, abs=0.01)
    assert abs(b_e) < 0.05 and abs(c_e) < 0.01
    # and the hand-over zeroed them (the caller removes the cause)
    assert nav.bias_ned()[:2] == (0.0, 0.0) and nav.bias_rate_ne() == (0.0, 0.0)


def test_without_rate_noise_the_rate_state_stays_zero():
    nav = NavFilter()  # rate_psd_ne = rate_sigma0 = 0: the old (p, v, b) filter
    for k in range(1, 501):
        nav.predict(0.3, 0.0, 0.0, 0.02)
        if k % 10 == 0:
            nav.fuse_ne(1, 0.0, 0.0, 0.01)
    assert nav.bias_rate_ne() == (0.0, 0.0)
    assert nav.x_n[2] == pytest.approx(0.3, abs=0.05)


def test_lazy_propagation_equals_step_by_step():
    p_one = [4.0, 0.3, -0.01, 0.5, 0.02, 0.04]
    p_many = list(p_one)
    _propagate(p_one, 0.2, 0.04, 2.5e-5)
    for _ in range(10):
        _propagate(p_many, 0.02, 0.04, 2.5e-5)
    np.testing.assert_allclose(p_many, p_one, rtol=1e-9)


def test_position_update_shrinks_variance_and_moves_state():
    nav = NavFilter()
    p0 = nav.p_h[0][0]
    nav.fuse_ne(0, 3.0, -4.0, 1.0)
    k0 = p0 / (p0 + 1.0)
    assert nav.x_n[0] == pytest.approx(3.0 * k0)
    assert nav.x_e[0] == pytest.approx(-4.0 * k0)
    assert nav.p_h[0][0] == pytest.approx(p0 * 1.0 / (p0 + 1.0))


def test_test_ratio_is_innovation_in_sigmas():
    nav = NavFilter()
    nav.reset_ne(0, 0.0, 0.0, 1.0)
    # S = 1 + 3 = 4 -> sigma 2; a (6, 8) innovation has length 10 -> ratio 5
    assert nav.ne_test(0, 6.0, 8.0, 3.0) == pytest.approx(5.0)
    nav.reset_d(1, 0.5, 0.25)
    assert nav.d_test(1, 2.0, 0.0) == pytest.approx(1.5 / 0.5)


def test_accel_bias_is_estimated_from_gps():
    # GIVEN a vehicle accelerating 0.5 m/s^2 north whose accelerometer reads 0.2 m/s^2 high
    nav = NavFilter(acc_psd=0.1, bias_psd=0.01)
    rng = np.random.default_rng(np.random.SeedSequence(3))
    dt, a_true, bias = 0.02, 0.5, 0.2
    for k in range(1, 3001):
        t = k * dt
        nav.predict(a_true + bias + rng.normal(0.0, 0.02), 0.0, 0.0, dt)
        if k % 10 == 0:  # 5 Hz GPS
            nav.fuse_ne(1, a_true * t + rng.normal(0.0, 0.1), 0.0, 0.01)
            nav.fuse_ne(0, 0.5 * a_true * t * t + rng.normal(0.0, 1.0), 0.0, 1.0)
    # THEN the bias and the state are recovered
    assert nav.x_n[2] == pytest.approx(bias, abs=0.02)
    t = 3000 * dt
    assert nav.x_n[1] == pytest.approx(a_true * t, abs=0.1)
    assert nav.x_n[0] == pytest.approx(0.5 * a_true * t * t, abs=1.0)
    assert abs(nav.x_e[2]) < 0.02
    s_h, s_v, s_vh, s_vv = nav.sigmas()
    assert s_h < 0.5 and s_vh < 0.1
    assert s_v > s_h  # vertical saw no measurement at all
    assert math.isfinite(s_vv)
