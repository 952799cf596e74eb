"""Output-error fit of angle chains from rates, on the P15035 models themselves (simulated, fast)."""

from __future__ import annotations

import numpy as np
import pytest

from mavpilot.sysid import output_error as oe
from mavpilot.sysid import wing_oe as wo
from mavpilot.sysid.excitation import Sweep

RATE_HZ = 30.0


def _records(vehicle, name, amp, noise, seed=0):
    num, den = wo.chain_s(vehicle, name)
    sw = Sweep(amp, 0.04, 2.0, 60.0, 2.0, 0.0)
    u = np.array([sw.value(k / RATE_HZ) for k in range(int(66 * RATE_HZ))])
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    y = oe.rate_response(num, den, u, RATE_HZ) + noise * rng.standard_normal(u.size)
    return [(u, y)], num, den


def test_euler_rates_level_and_banked():
    ph, th, ps = oe.euler_rates(0.1, 0.2, 0.3, 0.0, 0.0)
    assert (ph, th, ps) == pytest.approx((0.1, 0.2, 0.3))
    ph, th, ps = oe.euler_rates(0.0, 0.0, 1.0, np.pi / 2, 0.0)  # 90 deg bank: body r is -theta_dot
    assert th == pytest.approx(-1.0) and ps == pytest.approx(0.0, abs=1e-12)


def test_rate_response_is_the_angle_derivative():
    num, den = np.array([2.0]), np.array([1.0, 1.0])  # angle 2/(s+1): rate at a held step -> 2 e^-t
    y = oe.rate_response(num, den, np.ones(61), RATE_HZ)
    t = np.arange(61) / RATE_HZ
    assert y[0] == 0.0 and y[1:] == pytest.approx(2.0 * np.exp(-t[1:]), rel=1e-9)


# (8) on this record once stopped 25 % off: the solver's default finite-difference step
# turned the columns' round-off into gradient noise (fit_rate_oe's diff_step)
@pytest.mark.parametrize("name", ["q_dA", "p_dD", "r_dD"])
def test_paper_models_recovered_noise_free(wing, name):
    vehicle = wing[0]
    recs, num, den = _records(vehicle, name, 2.0, 0.0)
    k, zm, T = wo.angle_map(vehicle, wo.OE_MODELS[name][2])
    # start: the true free poles moved by 30 % (an a-priori model)
    start = [p * 1.3 for p in np.roots(den) if abs(p - np.log(zm) / T) > 1e-6]
    fit = oe.fit_rate_oe(recs, RATE_HZ, 3, [np.log(zm) / T], start_poles_s=start)
    # (8)'s real pole nearly cancels its zero: the cost is flat along it even without noise,
    # so for p_dD only the pair and the DC gain are held to the tolerance
    true = [p for p in np.roots(den) if name != "p_dD" or abs(p.imag) > 0]
    got = np.concatenate([fit.poles_s, fit.fixed_poles_s])
    assert max(np.min(np.abs(got - p)) / abs(p) for p in true) < 2e-3
    assert fit.dc_gain == pytest.approx(np.polyval(num, 0) / np.polyval(den, 0), rel=2e-3)
    mnum, mden, dropped = wo.to_discrete(fit, k, zm, T)
    ref = vehicle.tf(name)
    assert dropped < 1e-2
    assert wo.model_dc((mnum, mden, T)) == pytest.approx(wo.model_dc((ref.num, ref.den, T)), rel=2e-3)


def test_fixed_zero_leaves_the_near_cancelled_pole_to_the_dc_gain(wing):
    """(8)'s real pole (-0.46 rad/s) nearly cancels its zero (-0.50): free, noise moves it
    tens of % along a flat valley; with the zero fixed it is placed, and the 5 Hz model
    keeps the fit's DC gain exactly (the chain's b3 is folded, not dropped)."""
    vehicle = wing[0]
    recs, num, den = _records(vehicle, "p_dD", 2.0, 0.05, seed=5)
    k, zm, T = wo.angle_map(vehicle, "phi_p")
    z_slow = wo.chain_zeros_s(vehicle, "p_dD")[0]
    assert z_slow.real == pytest.approx(-0.5024, abs=1e-3)
    fit = oe.fit_rate_oe(recs, RATE_HZ, 3, [np.log(zm) / T], fixed_zeros_s=[z_slow])
    assert fit.extra["fixed_zeros_s"] == [z_slow]
    assert np.min(np.abs(np.roots(fit.num_s) - z_slow)) < 1e-9  # the fitted numerator has it
    real_true = [p.real for p in np.roots(den) if abs(p.imag) == 0 and abs(p - np.log(zm) / T) > 1e-6]
    real_fit = [p.real for p in fit.poles_s if abs(p.imag) == 0]
    assert real_fit[0] == pytest.approx(real_true[0], rel=0.03)
    mnum, mden, _ = wo.to_discrete(fit, k, zm, T)
    assert wo.model_dc((mnum, mden, T)) == pytest.approx(fit.dc_gain / (k / (1.0 - zm)), rel=1e-9)
    with pytest.raises(oe.OeError, match="no numerator"):
        oe.fit_rate_oe(recs, RATE_HZ, 3, [np.log(zm) / T], fixed_zeros_s=[-1.0, -2.0, -3.0, -4.0])


def test_noisy_fit_has_cramer_rao_bounds_that_cover_the_error(wing):
    vehicle = wing[0]
    recs, num, den = _records(vehicle, "q_dA", 2.0, 0.1, seed=3)
    k, zm, T = wo.angle_map(vehicle, "theta_q")
    fit = oe.fit_rate_oe(recs, RATE_HZ, 3, [np.log(zm) / T])
    dc = np.polyval(num, 0) / np.polyval(den, 0)
    err = 100 * abs(fit.dc_gain / dc - 1)
    assert 0 < fit.cr_dc_percent < 10 and err < 4 * fit.cr_dc_percent, (err, fit.cr_dc_percent)
    assert fit.sigma == pytest.approx(0.1, rel=0.1)


def test_prediction_error_fits_an_ar_noise_model(wing):
    """Coloured (AR(1), pole 0.8) output noise: the noise model is found, the residual whitened,
    the model as good as output error's and its Cramer-Rao bound honest."""
    from scipy import signal

    vehicle = wing[0]
    recs, num, den = _records(vehicle, "q_dA", 2.0, 0.0)
    u, y = recs[0]
    rng = np.random.default_rng(np.random.SeedSequence(4))
    y = y + signal.lfilter([1.0], [1.0, -0.8], 0.1 * rng.standard_normal(u.size))
    k, zm, T = wo.angle_map(vehicle, "theta_q")
    fit = oe.fit_rate_oe([(u, y)], RATE_HZ, 3, [np.log(zm) / T], noise_order=1)
    assert fit.noise_ar == pytest.approx([-0.8], abs=0.03)
    assert fit.sigma == pytest.approx(0.1, rel=0.05)  # the whitened residual is the driving noise
    dc = np.polyval(num, 0) / np.polyval(den, 0)
    err = 100 * abs(fit.dc_gain / dc - 1)
    assert err < 4 * fit.cr_dc_percent < 10, (err, fit.cr_dc_percent)
    with pytest.raises(oe.OeError, match="noise_order"):
        oe.fit_rate_oe([(u[:30], y[:30])], RATE_HZ, 3, noise_order=20)


def test_bad_input_is_refused():
    with pytest.raises(oe.OeError, match="same length"):
        oe.fit_rate_oe([(np.zeros(20), np.zeros(19))], RATE_HZ)
    with pytest.raises(oe.OeError, match="non-finite"):
        oe.fit_rate_oe([(np.full(20, np.nan), np.zeros(20))], RATE_HZ)
    with pytest.raises(oe.OeError, match="rate_hz"):
        oe.fit_rate_oe([(np.zeros(20), np.zeros(20))], 0.0)
    with pytest.raises(oe.OeError, match="no records"):
        oe.fit_rate_oe([], RATE_HZ)
