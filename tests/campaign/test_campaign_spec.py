"""Spec parsing and validation: every mistake names its key."""

import pytest

from mavpilot.campaign.spec import Distribution, SpecError, load_spec, parse_spec

import numpy as np

BASE = {"name": "t", "vehicle": "heli", "laws": ["cascaded", "lqg"], "scenario": "hover", "runs": 3,
        "base_seed": 1}


def spec(**over):
    d = {**BASE, **over}
    return parse_spec(d)


def test_shortcuts_map_to_wind_fields_and_tables_parse():
    s = spec(vary={"gusts_max_m_s": {"uniform": [0, 1.5]}, "wind_from_deg": 90,
                   "turbulence": {"choice": ["none", "light"]}, "sensor_noise_scale": {"loguniform": [0.5, 2]},
                   "params": {"HCAS_KV_XY": {"normal": [-0.06, 0.01]}},
                   "sensors": {"baro_noise_m": {"uniform": [0.2, 1.0]}},
                   "failures": {"probability": 0.2, "kinds": ["gps_loss"], "length_s": [2, 4]}})
    assert s.wind["gusts_max_m_s"] == Distribution("uniform", (0.0, 1.5))
    assert s.wind["direction_from_deg"] == Distribution("value", (90,))
    assert s.wind["turbulence"].kind == "choice"
    assert s.failures.probability == 0.2 and s.failures.length_s == (2.0, 4.0)
    assert s.factor_names() == ["wind.gusts_max_m_s", "wind.direction_from_deg", "wind.turbulence",
                                "sensors.baro_noise_m", "sensor_noise_scale", "param.HCAS_KV_XY"]


@pytest.mark.parametrize("over, key", [
    ({"runs": 0}, "'runs'"),                                          # no runs
    ({"runs": 2.5}, "'runs'"),                                        # not an integer
    ({"laws": ["cascaded", "cascaded"]}, "'laws'"),                   # duplicate law
    ({"base_seed": -1}, "'base_seed'"),
    ({"duration_s": 0}, "'duration_s'"),
    ({"noise": "yes"}, "'noise'"),
    ({"colour": 1}, "unknown key"),                                   # typo at top level
    ({"vary": {"gust": {"uniform": [0, 1]}}}, "vary: unknown factor"),
    ({"vary": {"gusts_max_m_s": {"uniform": [2, 1]}}}, "vary.gusts_max_m_s.uniform"),
    ({"vary": {"gusts_max_m_s": {"gauss": [0, 1]}}}, "vary.gusts_max_m_s: unknown distribution"),
    ({"vary": {"wind_speed_m_s": {"normal": [0, -1]}}}, "vary.wind_speed_m_s.normal"),
    ({"vary": {"wind": {"speeed_m_s": 1.0}}}, "vary.wind.speeed_m_s"),
    ({"vary": {"sensors": {"gyro_noise": 1.0}}}, "vary.sensors.gyro_noise"),
    ({"vary": {"params": {"HCAS_KV_XY": {"choice": ["a"]}}}}, "vary.params.HCAS_KV_XY"),
    ({"vary": {"failures": {"probability": 1.5}}}, "vary.failures.probability"),
    ({"vary": {"failures": {"kinds": ["engine"]}}}, "vary.failures.kinds"),
    ({"vary": {"failures": {"often": 1}}}, "vary.failures: unknown key"),
])
def test_bad_specs_name_the_key(over, key):
    with pytest.raises(SpecError, match=key.replace("(", r"\(").replace("[", r"\[")):
        spec(**over)


def test_missing_required_key():
    d = dict(BASE)
    del d["scenario"]
    with pytest.raises(SpecError, match="'scenario' is required"):
        parse_spec(d)


def test_load_spec_reports_file_and_toml_errors(tmp_path):
    with pytest.raises(SpecError, match="does not exist"):
        load_spec(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_spec(bad)


def test_distributions_draw_in_range_and_deterministically():
    rng = np.random.default_rng(3)
    u = [Distribution("uniform", (1.0, 2.0)).draw(rng) for _ in range(200)]
    assert 1.0 <= min(u) and max(u) <= 2.0
    lg = [Distribution("loguniform", (0.1, 10.0)).draw(np.random.default_rng(k)) for k in range(200)]
    assert 0.1 <= min(lg) and max(lg) <= 10.0 and np.median(lg) == pytest.approx(1.0, rel=0.5)
    c = Distribution("choice", ("a", "b"))
    assert c.draw(np.random.default_rng(5)) == c.draw(np.random.default_rng(5))


def test_example_specs_parse():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "examples" / "campaigns"
    files = sorted(root.glob("*.toml"))
    assert files, "examples/campaigns/*.toml missing"
    for f in files:
        s = load_spec(f)
        assert s.runs >= 1 and s.laws
