"""Run planning: seeds and factor draws per run index, pairing, failures, parameter clipping."""

import math

import pytest

from mavpilot.campaign.plan import flight_seed, noise_fields, plan_runs
from mavpilot.campaign.spec import SpecError, parse_spec

BOUNDS = {"cascaded": {"HCAS_KV_XY": (-1.0, 0.0), "HCAS_KP_XY": (0.0, 5.0)}, "lqg": {}}


def spec(runs=4, **vary):
    return parse_spec({"name": "t", "vehicle": "heli", "laws": ["cascaded", "lqg"], "scenario": "hover",
                       "runs": runs, "base_seed": 42, "duration_s": 30.0, "measure_from_s": 10.0,
                       "vary": vary})


def plan(s):
    return plan_runs(s, bounds=BOUNDS.__getitem__)


def test_run_i_does_not_depend_on_run_count_or_other_factors():
    # GIVEN the same base seed WHEN the campaign is longer or has an extra factor
    a = plan(spec(runs=3, gusts_max_m_s={"uniform": [0, 1.5]}))
    b = plan(spec(runs=10, wind_speed_m_s={"uniform": [0, 3]}, gusts_max_m_s={"uniform": [0, 1.5]}))
    # THEN run i keeps its seed and its gust draw
    for ta, tb in zip(a, b):
        assert (ta.run_id, ta.seed) == (tb.run_id, tb.seed)
        assert ta.wind["gusts_max_m_s"] == tb.wind["gusts_max_m_s"]
    assert len(b) == 20 and len({t.seed for t in b}) == 10


def test_laws_are_paired_and_run_major():
    tasks = plan(spec(runs=2, gusts_max_m_s={"uniform": [0, 1.5]}))
    assert [t.run_id for t in tasks] == ["cascaded-0000", "lqg-0000", "cascaded-0001", "lqg-0001"]
    assert tasks[0].seed == tasks[1].seed and tasks[0].wind == tasks[1].wind
    assert tasks[0].seed == flight_seed(42, 0) != flight_seed(42, 1)


def test_param_draws_are_clipped_and_skipped_for_laws_without_them():
    tasks = plan(spec(runs=20, params={"HCAS_KV_XY": {"normal": [-0.01, 0.05]}}))
    cas = [t for t in tasks if t.law == "cascaded"]
    lqg = [t for t in tasks if t.law == "lqg"]
    vals = [t.params["HCAS_KV_XY"] for t in cas]
    assert max(vals) == 0.0  # a draw above the upper bound 0 is clipped to it
    clipped = [t for t in cas if t.params_clipped]
    assert clipped and all(t.params["HCAS_KV_XY"] == 0.0 for t in clipped)
    assert all(t.params == {} and math.isnan(t.factors["param.HCAS_KV_XY"]) for t in lqg)


def test_unknown_parameter_is_a_spec_error():
    with pytest.raises(SpecError, match="vary.params.NOPE"):
        plan(spec(params={"NOPE": 1.0}))


def test_failures_follow_probability_and_land_in_sensor_config():
    tasks = plan(spec(runs=200, failures={"probability": 0.25, "kinds": ["gps_loss", "gps_glitch"]}))
    cas = [t for t in tasks if t.law == "cascaded"]
    kinds = [t.failure for t in cas]
    n_fail = sum(k != "none" for k in kinds)
    assert 30 <= n_fail <= 70  # binomial(200, 0.25): mean 50, sd 6.1
    for t in cas:
        if t.failure == "gps_loss":
            (t0, t1), = t.sensors["gps_outages_s"]
            assert 10.0 <= t0 <= 20.0 and 5.0 <= t1 - t0 <= 15.0  # first half of the window, default length
        elif t.failure == "gps_glitch":
            g, = t.sensors["gps_glitches"]
            assert 5.0 <= math.hypot(*g["offset_ned_m"][:2]) <= 20.0
        else:
            assert "gps_outages_s" not in t.sensors and math.isnan(t.factors["failure_start_s"])


def test_sensor_noise_scale_multiplies_every_noise_figure():
    from sitl.sensors import SensorConfig

    t = plan(spec(runs=1, sensor_noise_scale=2.0))[0]
    names = noise_fields()
    assert "gyro_noise_rad_s" in names and "gps_rate_hz" not in names
    for n in names:
        assert t.sensors[n] == pytest.approx(2.0 * getattr(SensorConfig(), n))


def test_unknown_law_and_scenario_are_spec_errors():
    with pytest.raises(SpecError, match="laws"):
        plan_runs(parse_spec({"name": "t", "vehicle": "heli", "laws": ["pid"], "scenario": "hover", "runs": 1}))
    with pytest.raises(SpecError, match="scenario"):
        plan_runs(parse_spec({"name": "t", "vehicle": "heli", "scenario": "loop", "runs": 1}))
