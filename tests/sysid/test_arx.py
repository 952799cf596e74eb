"""Acceptance: the P15035 paper's own models (7)-(9) through the ARX fit are reproduced."""

import numpy as np
import pytest
from scipy import signal

from mavpilot.sysid.arx import ArxError, fit_arx, resample
from mavpilot.sysid.excitation import Doublet, Sequence, Sweep

DT = 0.2  # 5 Hz, the paper's rate


def _experiments(tfs, simulate_tf, noise=0.01, seed=3):
    """One sweep + long doublet per input (dA, then dD), equation-error noise, at 5 Hz."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    sig = Sequence((Sweep(2.0, 0.2, 2.0, 90.0, lead_s=2.0, hold_s=DT), Doublet(2.0, 4.0, 1.0, 15.0, hold_s=DT)))
    t = np.arange(0.0, sig.duration_s, DT)
    x = np.array([sig.value(v) for v in t])
    z = np.zeros_like(x)

    def out(name):
        tf = tfs[name]
        y = simulate_tf(tf, x)
        e = noise * np.std(y) * rng.standard_normal(x.size)
        return y + signal.lfilter([1.0], tf.den, e)  # ARX's equation error

    def meas():
        return 0.001 * rng.standard_normal(x.size)

    set_a = (np.column_stack([x, z]), np.column_stack([out("q_dA"), meas(), meas()]))
    set_d = (np.column_stack([z, x]), np.column_stack([meas(), out("p_dD"), out("r_dD")]))
    return [set_a, set_d]


def _dc(tf):
    return float(np.polyval(tf.num, 1.0) / np.polyval(tf.den, 1.0))


def test_arx_reproduces_p15035_models(wing, simulate_tf):
    _, tfs = wing
    m = fit_arx(_experiments(tfs, simulate_tf), na=3, nb=2, nk=1, dt_s=DT,
                input_names=["dA", "dD"], output_names=["q", "p", "r"])
    for i, j, name in ((0, 0, "q_dA"), (1, 1, "p_dD"), (2, 1, "r_dD")):
        true_poles = np.sort_complex(np.roots(tfs[name].den))
        got = np.sort_complex(m.poles(i))
        assert np.max(np.abs(got - true_poles) / np.abs(true_poles)) < 0.03, (name, got, true_poles)
        assert m.dc_gain(i, j) == pytest.approx(_dc(tfs[name]), rel=0.05), name
        # and the transfer matrix element from python-control has the same DC gain
        assert float(np.real(m.tf(i, j).dcgain())) == pytest.approx(m.dc_gain(i, j), rel=1e-9)
    # the cross terms (q from dD, p and r from dA) come out negligible
    assert np.max(np.abs(m.b[0, 1])) < 0.02 and np.max(np.abs(m.b[1:, 0])) < 0.02
    # the NMP adverse-yaw zero of (9) at z = 1.25
    zeros = np.roots(m.b[2, 1])
    assert zeros[0] == pytest.approx(1.25, rel=0.05)
    assert m.tf().noutputs == 3 and m.tf().ninputs == 2
    sa, sb = m.std(0)
    assert np.all(sa > 0) and sa.shape == (3,) and sb.shape == (2, 2)


def test_one_step_prediction_and_simulation_match_the_data(wing, simulate_tf):
    _, tfs = wing
    sets = _experiments(tfs, simulate_tf, noise=0.0)
    m = fit_arx(sets, 3, 2, 1, DT)
    u, y = sets[1]
    np.testing.assert_allclose(m.simulate(u)[:, 1], y[:, 1], atol=0.02 * np.std(y[:, 1]))
    np.testing.assert_allclose(m.predict(u, y)[:, 2], y[:, 2], atol=0.02 * np.std(y[:, 2]))


def test_errors_and_resampling():
    u = np.zeros((100, 1))
    with pytest.raises(ArxError, match="rank deficient"):
        fit_arx([(u, np.random.default_rng(0).standard_normal((100, 1)))], 2, 2, 1, 0.2)
    with pytest.raises(ArxError, match="na=0"):
        fit_arx([(u, u)], 0, 2, 1, 0.2)
    with pytest.raises(ArxError, match="divide"):
        resample(u, u, 50.0, 7.0)
    a, b = resample(np.arange(100.0)[:, None], np.arange(100.0)[:, None], 50.0, 5.0)
    assert a.shape == (10, 1) and a[1, 0] == 10.0
