import numpy as np
import pytest

from mavpilot.sysid.excitation import Doublet, Sweep
from mavpilot.sysid.logread import FlightData
from mavpilot.sysid.segments import NoExcitationError, find_segments, lowpass, prepare


def _data(signals, T=110.0, fs=50.0, noise=0.003, seed=1):
    """FlightData with 3 channels: trim + excitation ``signals`` = {ch: (t_start, signal)} + noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T, 1.0 / fs)
    U = np.array([0.1, -0.05, 0.4]) + noise * rng.standard_normal((t.size, 3))
    for ch, (t0, sig) in signals.items():
        U[:, ch] += [sig.value(x - t0) if x >= t0 else 0.0 for x in t]
    y = {"p": np.cumsum(U[:, 0]) * 0.01 + 0.3}
    return FlightData(t, fs, U, ["a", "b", "c"], y, np.full(t.size, np.nan), np.full(t.size, -1.0), "test")


def test_sweep_and_doublet_found_at_the_right_times():
    d = _data({1: (10.0, Sweep(0.08, sweep_s=60.0, lead_s=0.0)), 2: (85.0, Doublet(0.06, 1.0, 0.0, 0.0))})
    segs = find_segments(d)
    kinds = [(s.kind, s.channel) for s in segs]
    assert kinds == [("sweep", 1), ("doublet", 2)]
    sw, db = segs
    assert sw.t0_s == pytest.approx(10.0, abs=0.6) and sw.t1_s == pytest.approx(70.0, abs=1.0)
    assert db.t0_s == pytest.approx(85.0, abs=0.1)
    assert db.t1_s == pytest.approx(87.0 + 5.0, abs=0.2)  # plus the kept free response
    assert sw.amplitude == pytest.approx(0.08, rel=0.15)


def test_no_excitation_is_a_clear_error():
    with pytest.raises(NoExcitationError, match=r"searched channels \['a', 'b', 'c'\]"):
        find_segments(_data({}))


def test_injection_records_are_used_when_present():
    d = _data({0: (5.0, Doublet(0.05, 0.5, 0.0, 0.0))}, T=20.0)
    t = d.t_s
    on = (t >= 5.0) & (t < 12.0)
    d.injection[on] = [Doublet(0.05, 0.5, 0.0, 0.0).value(x - 5.0) for x in t[on]]
    d.injection_chan[on] = 0
    (s,) = find_segments(d)
    assert (s.kind, s.channel, s.source) == ("doublet", 0, "injection")
    assert s.t0_s == pytest.approx(5.0, abs=0.03)


def test_lowpass_is_minus_3db_at_10hz():
    fs = 200.0
    t = np.arange(0, 5, 1 / fs)
    for f, gain in ((10.0, 1 / np.sqrt(2)), (1.0, 0.995)):
        y = lowpass(np.sin(2 * np.pi * f * t), fs, 10.0)
        m = t > 2  # steady state: amplitude by projection on sin/cos
        basis = np.column_stack([np.sin(2 * np.pi * f * t[m]), np.cos(2 * np.pi * f * t[m])])
        c, *_ = np.linalg.lstsq(basis, y[m], rcond=None)
        assert np.hypot(*c) == pytest.approx(gain, rel=0.005)


def test_prepare_removes_trim_and_filters_both_alike():
    d = _data({1: (10.0, Sweep(0.08, sweep_s=60.0, lead_s=0.0))})
    (s,) = find_segments(d)
    sd = prepare(d, s, [0, 1, 2], ["p"], pre_s=2.0)
    assert sd.trim_u == pytest.approx([0.1, -0.05, 0.4], abs=0.003)
    assert abs(np.mean(sd.u[: int(2 * 50), 1])) < 0.003
    with pytest.raises(ValueError, match="missing"):
        d.outputs["q"] = np.full(d.t_s.size, np.nan)
        prepare(d, s, [0], ["q"])
