"""ZOH conversions, resampling and the printed (zpk) form."""

import control
import numpy as np
import pytest

from mavpilot.control.transfer import (ConversionError, c2d_zoh, cancel_pairs, d2c_zoh, modes,
                                       resample_zoh, zpk)


def test_d2c_inverts_c2d():
    # GIVEN a continuous plant with a lightly damped pair and a real pole
    g = control.tf([2.0, 3.0], np.polymul([1, 0.5], [1, 1.2, 9.0]))
    # WHEN it is sampled with ZOH and converted back
    back = d2c_zoh(c2d_zoh(g, 0.2))
    # THEN poles and DC gain come back
    assert np.allclose(np.sort_complex(zpk(back).poles), np.sort_complex(zpk(g).poles), atol=1e-8)
    assert control.dcgain(back) == pytest.approx(control.dcgain(g), rel=1e-9)


def test_resample_integer_ratio_matches_d2c_path():
    gd = c2d_zoh(control.tf([1.0], [1, 0.7, 4.0]), 1 / 30)
    exact = resample_zoh(gd, 0.2)  # 6 steps held: exact discrete path
    via_c = c2d_zoh(d2c_zoh(gd), 0.2)
    assert np.allclose(np.sort_complex(zpk(exact).poles), np.sort_complex(zpk(via_c).poles), atol=1e-9)
    assert zpk(exact).gain == pytest.approx(zpk(via_c).gain, rel=1e-7)


def test_resample_down_works_with_pole_at_origin_but_d2c_refuses():
    c = control.tf([1.0, -0.5], [1.0, 0.0], 1 / 30)  # pole at z = 0
    assert zpk(resample_zoh(c, 0.2)).dt_s == pytest.approx(0.2)
    with pytest.raises(ConversionError, match="non-positive real axis"):
        d2c_zoh(c)
    with pytest.raises(ConversionError):
        d2c_zoh(control.tf([1.0], [1.0, 2.0]))  # continuous input


def test_cancel_pairs_takes_nearest_pair():
    # zero 0.983 sits 0.0017 from pole 0.9848 and 0.016 from pole 0.9997
    g = control.tf(np.poly([0.983, 0.5]), np.poly([0.9997, 0.9848, 0.2]), 0.1)
    red = zpk(cancel_pairs(g, 5e-3))
    assert np.allclose(np.sort(red.poles.real), [0.2, 0.9997])
    assert np.allclose(red.zeros.real, [0.5])


def test_modes_of_second_order():
    m = modes(control.tf([1.0], [1.0, 2 * 0.3 * 5.0, 25.0]))
    assert m[0]["wn_rad_s"] == pytest.approx(5.0)
    assert m[0]["zeta"] == pytest.approx(0.3)
