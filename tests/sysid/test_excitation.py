import math

import numpy as np
import pytest

from mavpilot.params import ParamStore
from mavpilot.sysid.excitation import Doublet, Sequence, Sweep, from_params, param_defs


def _samples(sig, fs=100.0):
    t = np.arange(0.0, sig.duration_s, 1.0 / fs)
    return t, np.array([sig.value(x) for x in t])


def test_sweep_two_long_periods_then_rise_to_f1():
    sw = Sweep(0.1, 0.2, 2.0, 60.0, lead_s=2.0)
    t, x = _samples(sw)
    assert np.all(x[t < 2.0] == 0.0)  # lead-in
    # the first 10 s after the lead are two 5 s periods: zero crossings every 2.5 s
    long = x[(t >= 2.0) & (t < 12.0)]
    sign_changes = np.flatnonzero(np.diff(np.sign(long[5:-5])))
    assert len(sign_changes) == 3  # interior crossings at 2.5, 5, 7.5 s
    assert sw.frequency_hz(3.0) == pytest.approx(0.2)
    assert sw.frequency_hz(12.0) == pytest.approx(0.2)
    assert sw.frequency_hz(61.999) == pytest.approx(2.0, rel=1e-3)
    f = [sw.frequency_hz(x) for x in np.linspace(12, 61.9, 50)]
    assert np.all(np.diff(f) > 0)  # smooth monotonic rise
    assert np.max(np.abs(x)) == pytest.approx(0.1, rel=1e-3)
    assert abs(x[-1]) < 1e-3  # faded out, no step at the end


def test_sweep_spectrum_covers_f0_to_f1():
    sw = Sweep(1.0, 0.2, 2.0, 60.0, lead_s=0.0)
    t, x = _samples(sw, 50.0)
    X = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 0.02)
    in_band = X[(f >= 0.15) & (f <= 2.2)].sum() / X.sum()
    assert in_band > 0.97
    for lo, hi in ((0.2, 0.5), (0.5, 1.0), (1.0, 2.0)):
        assert X[(f >= lo) & (f < hi)].sum() / X.sum() > 0.05  # every octave excited


def test_signals_are_pure_functions_of_time():
    sw = Sweep(0.2, taper=0.15, hold_s=0.2)
    ts = np.random.default_rng(0).uniform(0, sw.duration_s, 200)
    a = [sw.value(x) for x in ts]
    b = [sw.value(x) for x in ts[::-1]][::-1]
    assert a == b
    # the hold: constant within a 0.2 s cell
    assert sw.value(20.01) == sw.value(20.19)
    # the taper reduces the late amplitude by about 15 %
    t, x = _samples(sw)
    assert np.max(np.abs(x[(t > 55) & (t < 61)])) < 0.2 * 0.88


def test_doublet_is_symmetric():
    d = Doublet(0.1, width_s=1.0, lead_s=2.0, tail_s=5.0)
    t, x = _samples(d, 1000.0)
    assert d.duration_s == pytest.approx(9.0)
    assert abs(np.sum(x)) / 1000.0 < 1e-9  # zero net area
    assert d.value(2.5) == 0.1 and d.value(3.5) == -0.1
    assert d.value(1.9) == 0.0 and d.value(4.01) == 0.0 and d.value(100.0) == 0.0


def test_sequence_and_params():
    store = ParamStore(param_defs())
    assert all(len(p.name) <= 16 for p in param_defs())
    vals = {n: store[n] for n in store.names()}
    vals["SID_TYPE"] = 2
    sig = from_params(vals)
    assert isinstance(sig, Sequence)
    assert sig.duration_s == pytest.approx(62.0 + 12.0)
    vals["SID_TYPE"] = 1
    assert isinstance(from_params(vals), Doublet)
    vals["SID_TYPE"] = 7
    with pytest.raises(ValueError, match="SID_TYPE"):
        from_params(vals)


@pytest.mark.parametrize("kwargs, match", [
    (dict(amplitude=0.1, f0_hz=0.0), "f0_hz"),
    (dict(amplitude=0.1, f0_hz=1.0, f1_hz=0.5), "f1_hz"),
    (dict(amplitude=0.1, sweep_s=10.0), "sweep_s"),
    (dict(amplitude=math.nan), "amplitude"),
])
def test_bad_sweep_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Sweep(**kwargs)
