import numpy as np
import pytest
from scipy import signal

from mavpilot.sysid.excitation import Sweep
from mavpilot.sysid.freqresp import FitError, estimate_frf, fit_frf, ss_response, tf_response

WN, ZETA, K = 6.0, 0.3, 2.0


def _data(seed=0, noise=0.02):
    """Second-order system simulated at 1 kHz (no ZOH delay), logged at 50 Hz."""
    sw = Sweep(1.0, 0.2, 3.0, 60.0, lead_s=0.0)
    t = np.arange(0.0, 60.0, 0.001)
    u = np.array([sw.value(x) for x in t])
    _, y, _ = signal.lsim(([K * WN * WN], [1.0, 2 * ZETA * WN, WN * WN]), u, t)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    return u[::20], y[::20] + noise * rng.standard_normal(y[::20].size)


def test_frf_fit_recovers_second_order_with_cramer_rao_bounds():
    u, y = _data()
    F = estimate_frf(u, y, 50.0)
    mask = F.band(0.2, 3.0, 0.6)
    assert np.mean(F.coherence[mask]) > 0.9
    fit = fit_frf(tf_response(["b0"], ["d1", "d0"]), {"b0": 50.0, "d1": 3.0, "d0": 30.0}, F, mask)
    truth = {"b0": K * WN * WN, "d1": 2 * ZETA * WN, "d0": WN * WN}
    for k, v in truth.items():
        assert abs(fit.params[k] - v) < 3.0 * fit.cr[k], (k, fit.params[k], v, fit.cr[k])
        assert 0 < fit.cr_percent(k) < 5.0
        assert fit.insens[k] <= fit.cr[k] * 1.0001
    assert fit.success and fit.n_freq == int(mask.sum())


def test_fixed_parameter_and_state_space_model():
    u, y = _data(seed=1)
    F = estimate_frf(u, y, 50.0)
    model = ss_response(lambda p: ([[0, 1], [-p["k"], -p["c"]]], [[0], [p["g"]]], [[1, 0]], [[0]]))
    fit = fit_frf(model, {"k": 30.0, "c": 3.0, "g": 50.0}, F, F.band(0.2, 3, 0.6), fixed={"k": WN * WN})
    assert fit.free == ["c", "g"] and fit.params["k"] == WN * WN
    for k, v in (("c", 2 * ZETA * WN), ("g", K * WN * WN)):
        assert fit.params[k] == pytest.approx(v, rel=0.06)
        assert abs(fit.params[k] - v) < 3.0 * fit.cr[k], (k, fit.params[k], v, fit.cr[k])


def test_fit_errors():
    u, y = _data()
    F = estimate_frf(u, y, 50.0)
    m = tf_response(["b0"], ["d0"])
    with pytest.raises(FitError, match="every parameter is fixed"):
        fit_frf(m, {"b0": 1.0, "d0": 1.0}, F, fixed={"b0": 1.0, "d0": 1.0})
    with pytest.raises(FitError, match="not model parameters"):
        fit_frf(m, {"b0": 1.0, "d0": 1.0}, F, fixed={"zz": 1.0})
    with pytest.raises(FitError, match="coherent frequencies"):
        fit_frf(m, {"b0": 1.0, "d0": 1.0}, F, np.zeros(F.freq_hz.size, bool))
