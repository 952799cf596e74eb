"""Recovery errors of an identified vehicle file against a reference (sysid/compare.py)."""

import numpy as np
import pytest

from mavpilot.models import load_vehicle
from mavpilot.sysid import compare, vehicle_out


def test_a_file_against_itself_has_no_error_and_kinds_must_match():
    heli, wing = load_vehicle("heli"), load_vehicle("elevon")
    h = compare.reference_errors(heli, heli)
    assert max(v if np.isscalar(v) else max(v) for v in h.values()) == pytest.approx(0.0, abs=1e-12)
    assert set(h) >= {"Ar[p,p]", "Br[q,lon]", "yaw_poles", "yaw_dc"}
    w = compare.reference_errors(wing, wing)
    assert max(w["q_dA"]["pole_errors"]) == 0.0 and w["p_dD"]["dc_error"] == 0.0
    assert set(w) == {"q_dA", "p_dD"}  # (9) only when it was fitted
    assert set(compare.reference_errors(wing, wing, ["p_dD", "r_dD"])) == {"p_dD", "r_dD"}
    with pytest.raises(ValueError, match="cannot compare"):
        compare.reference_errors(heli, wing)


def test_a_scaled_wing_gain_and_a_moved_pole_show_as_their_relative_errors(tmp_path):
    base = load_vehicle("elevon")
    num, den, dt = compare.tf_tuple(base, "q_dA")
    z = np.roots(den)
    real = np.argmin(np.abs(z.imag))
    s = np.log(z.astype(complex)) / dt
    s[real] *= 1.2  # the real pole 20 % faster
    den2 = np.real(np.poly(np.exp(s * dt)))
    # keep the DC gain 1.5x the reference one
    num2 = num * 1.5 * (np.polyval(den2, 1.0) / np.polyval(den, 1.0))
    new = vehicle_out.write_wing(base, {"q_dA": (num2, den2, dt)}, tmp_path / "w.toml")
    err = compare.wing_errors(new, base, names=("q_dA",))["q_dA"]
    assert sorted(err["pole_errors"])[-1] == pytest.approx(0.2, rel=1e-4)  # the file keeps ~7 digits
    assert sorted(err["pole_errors"])[:-1] == pytest.approx([0.0, 0.0], abs=1e-5)
    assert err["dc_error"] == pytest.approx(0.5, rel=1e-4)
