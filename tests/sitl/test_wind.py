"""WindModel: constant wind, 1-cosine gusts, random gusts, Dryden statistics."""

import math

import numpy as np
import pytest

from sitl.wind import Gust, WindConfig, WindModel, dryden_sigma_length


def _series(model, n, dt=0.02, alt=120.0, airspeed=20.7):
    return np.array([model.wind_tuple((k + 1) * dt, (0.0, 0.0, -alt), dt, airspeed) for k in range(n)])


def test_constant_wind_blows_from_its_direction():
    w = WindModel(WindConfig(speed_m_s=5.0, direction_from_deg=90.0)).wind_ned_m_s(1.0, (0, 0, -10), 0.02)
    assert w == pytest.approx([0.0, -5.0, 0.0], abs=1e-12)  # from the east: air moves west


def test_one_minus_cosine_gust_shape():
    m = WindModel(WindConfig(gusts=(Gust(2.0, 2.0, 1.0, direction_from_deg=270.0, down_m_s=-0.5),)))
    at = lambda t: m.wind_ned_m_s(t, (0, 0, -10), 0.02)
    assert at(1.9) == pytest.approx([0, 0, 0])
    assert at(3.0) == pytest.approx([0.0, 1.0, -0.5], abs=1e-12)  # peak mid-gust, from the west
    assert at(2.5) == pytest.approx([0.0, 0.5, -0.25], abs=1e-12)
    assert at(4.1) == pytest.approx([0, 0, 0])


def test_random_gusts_up_to_the_maximum_and_seeded():
    cfg = WindConfig(gusts_max_m_s=1.0)
    a, b, c = (_series(WindModel(cfg, seed=s), 15000, alt=10.0) for s in (4, 4, 5))
    speed = np.linalg.norm(a, axis=1)
    assert speed.max() <= 1.0 + 1e-12 and speed.max() > 0.5
    assert 0.1 < np.mean(speed > 0.01) < 0.5  # gusts come and go (duty ~2.5 s in 10.5 s)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_random_gust_sequence_does_not_depend_on_step_size():
    cfg = WindConfig(gusts_max_m_s=2.0)
    fine, coarse = WindModel(cfg, seed=3), WindModel(cfg, seed=3)
    f = [fine.wind_tuple(k * 0.01, (0, 0, -5), 0.01) for k in range(1, 3001)]
    c = [coarse.wind_tuple(k * 0.1, (0, 0, -5), 0.1) for k in range(1, 301)]
    assert np.allclose(f[9::10], c, atol=1e-12)


def test_dryden_parameters_match_mil_f_8785c_reference_values():
    s_uv, s_w, l_uv, l_w = dryden_sigma_length(6.1, "light")
    assert (s_uv, s_w, l_uv, l_w) == pytest.approx((1.49, 0.77, 43.8, 6.1), rel=0.01)
    s_uv, s_w, l_uv, l_w = dryden_sigma_length(120.0, "light")
    assert (s_uv, s_w, l_uv, l_w) == pytest.approx((1.02, 0.77, 275.0, 120.0), rel=0.01)
    assert dryden_sigma_length(120.0, "severe")[1] == pytest.approx(3 * 0.7717, rel=0.01)


@pytest.mark.parametrize("dt", [0.02, 0.1])
def test_dryden_standard_deviation_matches_sigma(dt):
    s_uv, s_w, _, _ = dryden_sigma_length(120.0, "moderate")
    x = _series(WindModel(WindConfig(turbulence="moderate"), seed=9), int(6000 / dt), dt=dt)
    assert x.std(axis=0) == pytest.approx([s_uv, s_uv, s_w], rel=0.15)
    assert np.abs(x.mean(axis=0)).max() < 0.3 * s_uv


def test_ardupilot_scaling_below_60m():
    m = WindModel(WindConfig(speed_m_s=4.0, scale_below_60m=True))
    assert m.wind_ned_m_s(0.1, (0, 0, -15.0), 0.02) == pytest.approx([-2.0, 0, 0])
    assert m.wind_ned_m_s(0.2, (0, 0, -90.0), 0.02) == pytest.approx([-4.0, 0, 0])


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="turbulence"):
        WindConfig(turbulence="hurricane")
    with pytest.raises(ValueError, match="unknown wind option"):
        WindConfig.from_dict({"gust_max": 1})
    with pytest.raises(ValueError, match="dt_s"):
        WindModel().wind_ned_m_s(0.0, (0, 0, 0), 0.0)
    with pytest.raises(ValueError, match="pos_ned_m"):
        WindModel().wind_ned_m_s(0.0, (0, 0, math.nan), 0.02)


@pytest.mark.parametrize("r", [1e-5, 1e-3, 0.05, 0.1, 0.7, 3.0, 20.0])
@pytest.mark.filterwarnings("ignore:The occurrence of roundoff")  # quad at r = 20: an off-diagonal ~1e-15
def test_turbulence_filter_discretisation_is_exact(r):
    from scipy.integrate import quad
    from scipy.linalg import expm, solve_continuous_lyapunov

    from sitl.wind import _second_order

    Ad, L, C = _second_order(r)
    A = np.array([[0.0, 1.0], [-1.0, -2.0]])
    np.testing.assert_allclose(np.reshape(Ad, (2, 2)), expm(A * r), rtol=1e-13, atol=1e-300)
    # Q = int_0^r e^(At) B B^T e^(A^T t) dt, with e^(At) B = e^-t (t, 1 - t), by quadrature.
    Lm = np.reshape(L, (2, 2))
    q = [quad(lambda t, f=f: math.exp(-2.0 * t) * f(t), 0.0, r, epsabs=1e-18, epsrel=1e-12,
              limit=200)[0]
         for f in (lambda t: t * t, lambda t: t * (1.0 - t), lambda t: (1.0 - t) ** 2)]
    np.testing.assert_allclose(Lm @ Lm.T, [[q[0], q[1]], [q[1], q[2]]], rtol=1e-10, atol=1e-14 * max(q))
    P = solve_continuous_lyapunov(A, -np.diag([0.0, 1.0]))  # stationary: C gives unit variance
    assert np.array(C) @ P @ np.array(C) == pytest.approx(1.0, rel=1e-14)
