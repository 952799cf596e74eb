"""The flight-science acceptance: both vehicles flown in-process through the real stack.

Plant, sensors (with noise), estimator, commander, navigator and law, on
simulation time; assertions are on truth. Bounds are the source designs'
flight results (heli-babylion.md, elevon-p15035.md) unless a row says why.
"""

from __future__ import annotations

import numpy as np
import pytest

from sitl.fly import fly
from sitl.metrics import FlightRecorder, score, settle_time_s

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


@pytest.mark.parametrize("law", ["cascaded", "lqg"])
def test_heli_gust_recovery_returns_to_hover_inside_the_safety_range(law):
    # The seed's simulation case: 1 m/s rightward speed at t = 0.
    r = fly("heli", law, "gust-recovery", seed=1)
    m = r.metrics
    assert not r.crashed
    for ch in ("d_lat", "d_lon", "d_col", "d_ped"):
        assert m[f"max_abs_{ch}"] <= 0.3, (ch, m[f"max_abs_{ch}"])
    rec = r.recorder
    end = rec.window(15.0)
    speed = np.linalg.norm(rec.vel_true[end], axis=1)
    assert speed.max() < 0.3, "velocity must return to hover"
    err = rec.pos_true[end] - rec.pos_sp[end]
    assert np.abs(err[:, :2]).max() < 1.0


def test_heli_cascaded_hover_meets_the_seed_flight_result():
    # 60 s scored (70 s flight), GPS noise 0.3/0.5 m, MNAV100CA-class IMU noise and bias,
    # random gusts up to 1 m/s: the seed's flown result for the cascaded law.
    r = fly("heli", "cascaded", "hover", seed=1)
    m = r.metrics
    assert not r.crashed
    assert m["pos_err_m_max_n"] <= 1.0 and m["pos_err_m_max_e"] <= 1.0, m
    assert m["pos_err_m_max_d"] <= 1.2, m
    assert m["vel_err_m_s_max_n"] <= 0.2 and m["vel_err_m_s_max_e"] <= 0.2, m
    assert m["vel_err_m_s_max_d"] <= 0.3, m
    assert m["att_deg_max_roll"] <= 3.0 and m["att_deg_max_pitch"] <= 3.0, m
    assert m["yaw_err_deg_max_yaw"] <= 3.0, m
    # What the seed's onboard logs measured: heading held against the estimate.
    assert m["est_yaw_err_deg_max_yaw"] <= 3.0, m


def test_heli_lqg_hover_meets_the_seed_flight_result():
    r = fly("heli", "lqg", "hover", seed=1)
    m = r.metrics
    assert not r.crashed
    assert m["pos_err_m_max_n"] <= 1.0 and m["pos_err_m_max_e"] <= 2.0 and m["pos_err_m_max_d"] <= 1.0, m


def test_heli_circle_is_tracked_within_the_documented_cross_track_bound():
    # README documents the bound: 1.5 m max cross-track on the 10 m circle at the default speed.
    r = fly("heli", "cascaded", "circle", seed=1)
    m = r.metrics
    assert not r.crashed
    assert m["circle_radius_m"] == pytest.approx(10.0, abs=0.2)
    assert m["cross_track_max_m"] <= 1.5, m


@pytest.mark.parametrize("law", ["cascaded", "lqg"])
def test_heli_gps_loss_falls_back_to_attitude_only_without_crashing(law):
    r = fly("heli", law, "gps-loss", seed=1)
    m = r.metrics
    assert not r.crashed
    assert m["outage_att_max_deg"] <= 3.0, m
    assert any("GPS lost" in text for text in r.messages)
    assert any("GPS restored" in text for text in r.messages)


def test_elevon_field_set_flies_the_field_mission():
    # Holds 120 m within 7.5 m (last 5 min of the 12-min mission) and 20.7 m/s; every waypoint.
    r = fly("elevon", "field", "waypoints", seed=1)
    m = r.metrics
    assert not r.crashed
    assert m["alt_err_max_m"] <= 7.5, m
    assert abs(m["airspeed_mean_m_s"] - 20.7) <= 0.5 and m["airspeed_err_m_s_max_airspeed"] <= 1.5, m
    assert m["waypoints_reached"] == m["waypoints_total"] == 6


def test_a_wing_launched_in_flight_boots_without_a_position_error():
    # The boot (PRIME_S on a frozen plant) used to leave the estimate ~60 m ahead of a wing
    # flying at 20.7 m/s until a GPS reset 7 s into the scenario; it coasts through the boot now.
    r = fly("elevon", None, "geofence", duration_s=10.0, seed=1)
    rec = r.recorder
    n = rec.n
    err = np.linalg.norm(rec.pos_est[:n, :2] - rec.pos_true[:n, :2], axis=1)
    assert err.max() < 3.0, err.max()
    assert np.linalg.norm(rec.pos_true[0, :2]) < 1.0  # the scenario starts where it says


def test_elevon_designed_set_is_stable_on_the_same_mission():
    r = fly("elevon", "designed", "waypoints", seed=1)
    m = r.metrics
    assert not r.crashed
    assert m["alt_err_max_m"] <= 7.5 and m["waypoints_reached"] == 6, m


def test_same_seed_same_flight_and_a_different_seed_differs():
    a = fly("heli", "cascaded", "hover", duration_s=8, seed=3).recorder
    b = fly("heli", "cascaded", "hover", duration_s=8, seed=3).recorder
    c = fly("heli", "cascaded", "hover", duration_s=8, seed=4).recorder
    np.testing.assert_array_equal(a.pos_true[: a.n], b.pos_true[: b.n])
    assert not np.array_equal(a.pos_true[: a.n], c.pos_true[: c.n])


@pytest.mark.parametrize("seed, uncalibrated_min_deg", [(3, 5.0), (2, 3.5)])
def test_ground_accel_calibration_removes_the_hover_heading_error(seed, uncalibrated_min_deg):
    # Accel bias b_y (seed 3: 0.46 m/s^2) is unobservable in a constant-heading hover: tilt off
    # by b/g and heading by ~2.2 b_y/g through the mag inclination. Calibrated on the ground
    # (level, still) before take-off, the estimate is right in the hover.
    from dataclasses import replace

    from sitl.metrics import wrap_pi
    from sitl.scenarios import get_scenario

    s = get_scenario("helicopter", "calibrated-hover")
    uncal = replace(s, script=tuple(e for e in s.script if e[1] != "calibrate"))
    mean_err = {}
    for tag, scenario in (("with", s), ("without", uncal)):
        r = fly("heli", "cascaded", scenario, seed=seed)
        assert not r.crashed
        rec = r.recorder
        idx = rec.window(s.measure_from_s)
        assert -rec.pos_true[idx, 2].min() > 9.0  # took off and hovers at 10 m
        mean_err[tag] = np.degrees(wrap_pi(rec.euler_est[idx] - rec.euler_true[idx])).mean(axis=0)
        assert any(t.startswith("Accel calibration done") for t in r.messages) == (tag == "with")
    assert mean_err["without"][2] > uncalibrated_min_deg, mean_err
    assert abs(mean_err["with"][2]) < 1.5 and np.abs(mean_err["with"][:2]).max() < 0.5, mean_err


def test_unknown_scenario_names_the_choices():
    with pytest.raises(ValueError, match="choose one of .*gust-recovery"):
        fly("heli", None, "backflip")


def test_score_and_settle_time_on_a_known_record():
    rec = FlightRecorder(3, 1)
    class T:  # noqa: E306 - minimal truth/state stand-ins with the recorded fields
        def __init__(self, n):
            self.pos_ned_m = np.array([n, 0.0, -10.0]); self.vel_ned_m_s = np.zeros(3)
            self.euler_rad = np.zeros(3); self.airspeed_m_s = np.nan
    class C:  # noqa: E306
        controls = np.array([0.1]); armed = True
    for i, n in enumerate((2.0, 0.5, 0.1)):
        rec.record(float(i), T(n), T(n), None, C(), None)
    m = score(rec, 0.0, ["u"])
    assert m["max_abs_u"] == pytest.approx(0.1)
    assert settle_time_s(np.array([0.0, 1.0, 2.0]), np.array([2.0, 0.5, 0.1]), 1.0) == 1.0


def test_fit_circle_is_unbiased_on_a_partial_lap():
    from sitl.fly import fit_circle

    a = np.linspace(0.3, 0.3 + 1.75 * 2 * np.pi, 400)
    pts = np.column_stack([3.0 + 10.0 * np.cos(a), -2.0 + 10.0 * np.sin(a)])
    centre, radius = fit_circle(pts)
    np.testing.assert_allclose(centre, [3.0, -2.0], atol=1e-9)
    assert radius == pytest.approx(10.0)
