"""One run: scenario building, derived hover metrics, failsafe outcome, failure capture."""

import io
import math

import numpy as np
import pytest

from mavpilot.campaign.plan import RunTask
from mavpilot.campaign.worker import build_scenario, execute, failsafe_outcome, hover_metrics
from sitl.metrics import FlightRecorder


def task(**over):
    d = dict(run_id="cascaded-0000", law="cascaded", index=0, seed=5, vehicle="heli", scenario="gps-loss",
             duration_s=12.0, measure_from_s=4.0, noise=True, save_record=False)
    d.update(over)
    return RunTask(**d)


def fake_record(pos_err_ne_m, position_mode, armed=True, dt_s=0.1):
    n = len(position_mode)
    rec = FlightRecorder(n, 4)
    rec.t_s[:] = np.arange(n) * dt_s
    rec.pos_sp[:] = 0.0
    rec.pos_true[:] = 0.0
    rec.pos_true[:, 0], rec.pos_true[:, 1] = pos_err_ne_m
    rec.position_mode[:] = position_mode
    rec.armed[:] = armed
    rec.n = n
    return rec


def test_build_scenario_merges_overrides_into_the_named_scenario():
    s = build_scenario(task(wind={"gusts_max_m_s": 1.2}, sensors={"baro_noise_m": 0.1}))
    assert s.name == "gps-loss" and s.duration_s == 12.0 and s.measure_from_s == 4.0
    assert s.wind["gusts_max_m_s"] == 1.2
    assert s.sensors["baro_noise_m"] == 0.1 and s.sensors["gps_outages_s"] == ((10.0, 50.0),)  # kept


def test_hover_metrics_are_horizontal_norms_over_the_window():
    n = 100
    e = np.where(np.arange(n) >= 50, 3.0, 100.0)  # large error before t = 5 s is outside the window
    rec = fake_record((np.full(n, 4.0), e), np.ones(n, bool))
    m = hover_metrics(rec, 5.0)
    assert m["hover_err_h_rms_m"] == pytest.approx(5.0)
    assert m["hover_err_h_max_m"] == pytest.approx(5.0)


@pytest.mark.parametrize("mode, armed, failure, crashed, want", [
    ([1] * 30, True, "none", False, "nominal"),
    ([1] * 30, True, "none", True, "crashed"),                      # crash overrides everything
    ([1] * 15 + [0] * 5 + [1] * 10, True, "none", False, "spurious_fallback"),
    ([1] * 30, True, "gps_loss", False, "no_fallback"),
    ([1] * 15 + [0] * 5 + [1] * 10, True, "gps_loss", False, "fallback_recovered"),
    ([1] * 15 + [0] * 15, True, "gps_loss", False, "fallback_held"),
    ([0] * 5 + [1] * 25, True, "none", False, "nominal"),           # first second ignored
    ([1] * 30, False, "none", False, "disarmed"),
])
def test_failsafe_outcome_table(mode, armed, failure, crashed, want):
    rec = fake_record((np.zeros(30), np.zeros(30)), np.array(mode, bool), armed=armed, dt_s=0.2)
    assert failsafe_outcome(rec, failure, crashed) == want


def test_a_raising_flight_is_recorded_not_raised():
    def broken(*a, **k):
        raise RuntimeError("plant exploded")

    r = execute(task(), broken)
    assert r["status"] == "failed" and r["failsafe_outcome"] == "error"
    assert r["error"] == "RuntimeError: plant exploded" and "plant exploded" in r["traceback"]
    assert r["metrics"] == {} and math.isfinite(r["wall_time_s"])


def test_real_flight_gps_loss_falls_back_and_keeps_its_record():
    # The gps-loss scenario loses GPS at 10 s: position control must drop (attitude-only fall-back).
    r = execute(task(failure="gps_loss", save_record=True))
    assert r["status"] == "ok", r["error"]
    assert r["failsafe_outcome"] in ("fallback_held", "fallback_recovered")
    assert r["metrics"]["hover_err_h_rms_m"] < 3.0
    with np.load(io.BytesIO(r["record"])) as z:
        assert z["t_s"].shape == (600,) and z["pos_true"].shape == (600, 3)
