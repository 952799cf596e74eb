"""Unit tests of the state-space design helpers (GIVEN/WHEN/THEN)."""

import control
import numpy as np
import pytest

from mavpilot.control import statespace as ss

# A lightly damped two-mass-like plant: 4 states, 2 inputs.
A = np.array([[0, 1, 0, 0], [-2, -0.1, 1, 0], [0, 0, 0, 1], [1, 0, -3, -0.2]], float)
B = np.array([[0, 0], [1, 0], [0, 0], [0, 1]], float)


def test_lqr_continuous_and_discrete_are_stable_and_match_control():
    F, S, poles = ss.lqr(A, B, np.eye(4), np.eye(2))
    K, _, _ = control.lqr(A, B, np.eye(4), np.eye(2))
    assert np.allclose(F, -K)
    assert np.all(np.linalg.eigvals(A + B @ F).real < 0)
    Ad, Bd = ss.discretize(A, B, 0.02)
    Fd, _, pz = ss.lqr(Ad, Bd, np.eye(4), np.eye(2), dt=0.02)
    assert np.all(np.abs(np.linalg.eigvals(Ad + Bd @ Fd)) < 1)
    assert np.allclose(np.sort_complex(pz), np.sort_complex(np.linalg.eigvals(Ad + Bd @ Fd)))


def test_place_gives_requested_poles():
    want = np.array([-1, -2, -3 + 1j, -3 - 1j])
    F = ss.place(A, B, want)
    got = np.sort_complex(np.linalg.eigvals(A + B @ F))
    assert np.allclose(got, np.sort_complex(want), atol=1e-8)


@pytest.mark.parametrize("dt", [None, 0.02])
def test_tracking_matrix_gives_unit_dc_gain(dt):
    C = np.eye(4)[[0, 2]]
    Ap, Bp = (A, B) if dt is None else ss.discretize(A, B, dt)
    F, _, _ = ss.lqr(Ap, Bp, np.eye(4), np.eye(2), dt=dt)
    G = ss.tracking_matrix(Ap, Bp, C, F, dt=dt)
    sys = control.ss(Ap + Bp @ F, Bp @ G, C, 0, dt if dt else 0)
    assert np.allclose(control.dcgain(sys), np.eye(2), atol=1e-9)


def test_errors_name_the_problem():
    with pytest.raises(ss.DesignError, match="rows"):
        ss.lqr(A, B[:3], np.eye(4), np.eye(2))
    with pytest.raises(ss.DesignError, match="not controllable"):
        ss.place(np.diag([-1.0, -2.0]), np.array([[1.0], [0.0]]), [-1, -3])
    with pytest.raises(ss.DesignError, match="as many outputs"):
        ss.tracking_matrix(A, B, np.eye(4)[:1], np.zeros((2, 4)))


@pytest.mark.parametrize("dt", [None, 0.01])
def test_reduced_observer_error_converges(dt):
    # GIVEN states 1 and 3 unmeasured, observer poles at -5, -6 (or z equivalents)
    Ap, Bp = (A, B) if dt is None else ss.discretize(A, B, dt)
    s_poles = np.array([-5.0, -6.0])
    poles = s_poles if dt is None else np.exp(s_poles * dt)
    obs = ss.reduced_observer(Ap, Bp, [0, 2], poles=poles, dt=dt)
    assert np.allclose(np.sort(obs.poles.real), np.sort(poles))
    # WHEN the plant runs from a state the observer does not know
    h = 0.001 if dt is None else dt
    x = np.array([0.3, -1.0, 0.2, 0.5])
    z = obs.init_z(x[[0, 2]])
    for k in range(int(3.0 / h)):
        u = np.array([np.sin(k * h), 0.5])
        xm = x[[0, 2]]
        if dt is None:  # forward Euler on both, fine step
            z = z + h * (obs.Az @ z + obs.Bzm @ xm + obs.Bzu @ u)
            x = x + h * (A @ x + B @ u)
        else:
            z = obs.Az @ z + obs.Bzm @ xm + obs.Bzu @ u
            x = Ap @ x + Bp @ u
    # THEN after 3 s (15 time constants of the slowest pole) the estimate matches
    assert np.allclose(z + obs.L @ x[[0, 2]], x[[1, 3]], atol=1e-3)


def test_reduced_observer_kalman_variant_is_stable():
    obs = ss.reduced_observer(A, B, [0, 2], qn=np.eye(2), rn=0.01 * np.eye(2))
    assert np.all(obs.poles.real < 0)


def test_input_margins_of_lqr_meet_the_classical_guarantee():
    # Continuous LQR with diagonal R: >= 60 deg phase margin at each input.
    F, _, _ = ss.lqr(A, B, np.eye(4), np.eye(2))
    plant = control.ss(A, B, np.eye(4), 0)
    ctrl = control.ss([], [], [], F)
    for m in ss.input_margins(plant, ctrl):
        assert m["pm_deg"] >= 60.0 - 1e-6
        assert m["sm"] > 0.5


def test_place_pair_static_output():
    Ay = np.array([[0, 1.0], [0, -2.0]])
    k = ss.place_pair_static_output(np.pad(Ay, ((0, 1), (0, 1))) + np.diag([0, 0, -10.0]),
                                    np.array([[0], [1.0], [1.0]]), np.eye(3)[:2], -1 + 1j)
    ev = np.linalg.eigvals(np.pad(Ay, ((0, 1), (0, 1))) + np.diag([0, 0, -10.0])
                           + np.array([[0], [1.0], [1.0]]) @ k @ np.eye(3)[:2])
    assert np.min(np.abs(ev - (-1 + 1j))) < 1e-8


def test_modes_damping_and_frequency():
    m = ss.modes([-3 + 4j, -3 - 4j])
    assert m[0]["wn_rad_s"] == pytest.approx(5.0) and m[0]["zeta"] == pytest.approx(0.6)
    md = ss.modes(np.exp(np.array([-3 + 4j]) * 0.02), dt=0.02)
    assert md[0]["wn_rad_s"] == pytest.approx(5.0)


def test_undiscretize_inverts_discretize():
    # GIVEN the plant sampled with ZOH
    Ad, Bd = ss.discretize(A, B, 0.05)
    # WHEN converted back, THEN the continuous pair returns
    Ac, Bc = ss.undiscretize(Ad, Bd, 0.05)
    np.testing.assert_allclose(Ac, A, atol=1e-9)
    np.testing.assert_allclose(Bc, B, atol=1e-9)


def test_undiscretize_refuses_a_pole_on_the_negative_real_axis():
    with pytest.raises(ss.DesignError, match="non-positive real axis"):
        ss.undiscretize(np.array([[-0.5]]), np.array([[1.0]]), 0.2)
    with pytest.raises(ss.DesignError, match="dt"):
        ss.undiscretize(np.array([[0.5]]), np.array([[1.0]]), 0.0)
