"""ParamStore: bounds, listeners, files (MAVProxy 'NAME VALUE' format)."""

import math

import pytest

from mavpilot.params import ParamDef, ParamError, ParamStore


def _store():
    return ParamStore([
        ParamDef("HCAS_KV_XY", -0.06, -1.0, 0.0, "rad/(m/s)", "velocity gain"),
        ParamDef("AP_NAV_RATE_HZ", 10.0, 1.0, 50.0, "Hz"),
    ])


def test_defaults_and_declaration_order_is_index_order():
    s = _store()
    assert s["HCAS_KV_XY"] == -0.06
    assert s.names() == ["HCAS_KV_XY", "AP_NAV_RATE_HZ"]
    assert s.index("AP_NAV_RATE_HZ") == 1


@pytest.mark.parametrize("value, why", [
    (0.5, "outside"),        # above max
    (-2.0, "outside"),       # below min
    (math.nan, "not finite"),
    (math.inf, "not finite"),
])
def test_out_of_range_set_is_refused_and_old_value_kept(value, why):
    s = _store()
    with pytest.raises(ParamError, match=why):
        s.set("HCAS_KV_XY", value)
    assert s["HCAS_KV_XY"] == -0.06


def test_unknown_name_is_an_error():
    with pytest.raises(ParamError, match="unknown parameter"):
        _store().set("NOPE", 1.0)


def test_listener_fires_on_change_with_prefix_filter():
    s = _store()
    seen = []
    s.subscribe(lambda n, v: seen.append((n, v)), prefix="HCAS_")
    s.set("HCAS_KV_XY", -0.1)
    s.set("AP_NAV_RATE_HZ", 20.0)
    s.set("HCAS_KV_XY", -0.1)  # unchanged: no call
    assert seen == [("HCAS_KV_XY", -0.1)]


def test_bad_declarations_are_rejected():
    with pytest.raises(ParamError, match="bad parameter name"):
        ParamDef("this_name_is_far_too_long", 0, 0, 1)
    with pytest.raises(ParamError, match="outside"):
        ParamDef("X", 5, 0, 1)
    s = _store()
    with pytest.raises(ParamError, match="declared twice"):
        s.declare([ParamDef("HCAS_KV_XY", -0.05, -1.0, 0.0)])


def test_save_load_roundtrip(tmp_path):
    s = _store()
    s.set("AP_NAV_RATE_HZ", 25.0)
    path = tmp_path / "p.parm"
    s.save(path)
    t = _store()
    assert t.load(path) == []
    assert t["AP_NAV_RATE_HZ"] == 25.0


def test_load_strict_names_file_and_line_and_applies_nothing(tmp_path):
    path = tmp_path / "bad.parm"
    path.write_text("AP_NAV_RATE_HZ 20\nHCAS_KV_XY 3\n")
    s = _store()
    with pytest.raises(ParamError, match=r"bad.parm:2"):
        s.load(path)
    assert s["AP_NAV_RATE_HZ"] == 10.0
    assert s.load(path, strict=False) == ["HCAS_KV_XY"]
    assert s["AP_NAV_RATE_HZ"] == 20.0
