import tomllib

import numpy as np
import pytest

from mavpilot.models import load_vehicle
from mavpilot.sysid.vehicle_out import dumps, write_heli, write_wing


def test_dumps_round_trips_nested_structures():
    data = {"a": {"x": 1.5, "n": [[1, 2.5], [3, -4e-7]], "s": 'q"uote', "flag": True},
            "b": {"c": {"inline": {"gain": 2.0, "num": [[1, 0]]}, "rate_hz": 5}}}
    assert tomllib.loads(dumps(data)) == data


def test_heli_file_loads_and_round_trips(tmp_path):
    base = load_vehicle("heli")
    A, B, _, _ = base.state_space()
    A2 = A.copy()
    A2[2, 2] = -15.123456
    B2 = B.copy()
    B2[2, 0] = 98.7654
    v = write_heli(base, A2, B2, tmp_path / "h.toml", {"log": "x.tlog", "changed": ["A[p,p]"]})
    A3, B3, states, inputs = v.state_space()
    assert A3[2, 2] == pytest.approx(-15.1235, rel=1e-6) and B3[2, 0] == pytest.approx(98.7654)
    np.testing.assert_allclose(A3, A2, rtol=1e-5, atol=1e-9)
    assert states == base.state_space()[2] and v.section("laws", "cascaded") == base.section("laws", "cascaded")
    assert v.section("sysid", "changed") == ["A[p,p]"]
    with pytest.raises(ValueError, match="shapes"):
        write_heli(base, A2[:3], B2, tmp_path / "bad.toml")
    with pytest.raises(ValueError, match="not a fixed-wing"):
        write_wing(base, {}, tmp_path / "bad.toml")


def test_wing_file_replaces_models_and_keeps_the_rest(tmp_path):
    base = load_vehicle("elevon")
    num, den = [0.0, -0.78, -0.0858, 0.0], [1.0, -0.6858, 0.1695, -0.3434]
    v = write_wing(base, {"q_dA": (num, den, 0.2)}, tmp_path / "w.toml")
    tf = v.tf("q_dA")
    np.testing.assert_allclose(tf.num, num[1:])
    np.testing.assert_allclose(tf.den, den)
    assert tf.eq == "7" and tf.dt_s == 0.2
    np.testing.assert_allclose(v.tf("p_dD").den, base.tf("p_dD").den)
    np.testing.assert_allclose(v.controller("pitch", "field").num, base.controller("pitch", "field").num)
