"""Commander: mode requests, arming and pre-arm checks, landed state, GPS-loss fall-back."""

import math

import numpy as np
import pytest

from mavpilot.commander import status as st
from mavpilot.commander.commander import Commander
from mavpilot.params import ParamStore
from mavpilot.topics import VehicleState

HELI, WING = "helicopter", "fixed_wing"


def vs(t_us, pos=(0, 0, 0), vel=(0, 0, 0), euler=(0, 0, 0), **kw):
    return VehicleState(t_us, np.array(euler, float), np.zeros(3), np.array(vel, float),
                        np.array(pos, float), **kw)


def make(kind=HELI, **params):
    p = ParamStore()
    c = Commander(kind, p)
    for k, v in params.items():
        p.set(k, v)
    return c


def run(c, t0_s, t1_s, rate_hz=20, nav=None, link=None, **state_kw):
    """Feed constant states from t0 to t1 (s); returns the last status."""
    status = None
    for k in range(int(round((t1_s - t0_s) * rate_hz))):
        t_us = int((t0_s + k / rate_hz) * 1e6)
        status = c.update(t_us, vs(t_us, **state_kw), nav, link)
    return status


def test_initial_mode_and_status_fields():
    c = make()
    s = run(c, 0, 0.1)
    assert (s.custom_mode, s.mode_name, s.nav_mode) == (5, "LOITER", st.NavMode.HOLD)
    assert s.landed_state == st.LANDED_ON_GROUND and not s.armed
    assert s.prearm_ok and s.prearm_failures == ()
    assert s.control_mode.position and not s.control_mode.armed


# (mode number, expected result, reason fragment)
MODE_CASES = [
    (4, st.MAV_RESULT_ACCEPTED, ""),             # GUIDED with a position estimate
    (99, st.MAV_RESULT_DENIED, "no mode 99"),    # not in the ArduCopter table
    (25, st.MAV_RESULT_ACCEPTED, ""),            # SYSTEMID holds position like LOITER
]


@pytest.mark.parametrize("number, result, why", MODE_CASES)
def test_request_mode_results(number, result, why):
    c = make()
    run(c, 0, 0.1)
    res, reason = c.request_mode(number, 100_000)
    assert res == result and why in reason


def test_gps_mode_refused_without_position_but_attitude_modes_allowed():
    c = make()
    run(c, 0, 0.1, position_valid=False)
    assert c.request_mode(0, 0) == (st.MAV_RESULT_ACCEPTED, "")  # STABILIZE
    res, why = c.request_mode(4, 0)
    assert res == st.MAV_RESULT_FAILED and "needs a position" in why
    assert c.mode.name == "STABILIZE"


def test_arm_refusals_name_the_reasons():
    c = make()
    run(c, 0, 0.5, attitude_valid=False, position_valid=False, euler=(0.7, 0, 0))
    res, why = c.request_arm(True, False, 500_000)
    assert res == st.MAV_RESULT_FAILED
    assert "attitude estimate not valid" in why
    assert "LOITER needs a position" in why
    assert "tilted 40 deg" in why
    msgs = [m for _, m in c.pop_messages()]
    assert all(m.startswith("PreArm: ") for m in msgs) and len(msgs) == 3
    assert not c.armed
    # force (21196) skips the checks
    assert c.request_arm(True, True, 500_000)[0] == st.MAV_RESULT_ACCEPTED and c.armed


def test_arming_not_allowed_in_rtl_and_status_reports_it():
    c = make()
    run(c, 0, 0.1)
    c.request_mode(6, 0)
    s = run(c, 0.1, 0.2)
    assert not s.prearm_ok and "arming not allowed in RTL" in s.prearm_failures
    assert c.request_arm(True, False, 0)[0] == st.MAV_RESULT_FAILED


def test_disarm_in_air_refused_unless_forced():
    c = make()
    run(c, 0, 0.1)
    assert c.request_arm(True, False, 0)[0] == st.MAV_RESULT_ACCEPTED
    s = run(c, 0.1, 1.0, pos=(0, 0, -10))
    assert s.landed_state == st.LANDED_IN_AIR
    res, why = c.request_arm(False, False, 1_000_000)
    assert res == st.MAV_RESULT_FAILED and "in the air" in why and c.armed
    assert c.request_arm(False, True, 1_000_000)[0] == st.MAV_RESULT_ACCEPTED and not c.armed


def test_auto_disarm_only_after_flying_and_landing():
    c = make(DISARM_DELAY_S=2.0)
    run(c, 0, 0.1)
    c.request_arm(True, False, 0)
    # Armed on the ground for a long (slow GCS) while: stays armed.
    s = run(c, 0.1, 30.0)
    assert s.armed and s.landed_state == st.LANDED_ON_GROUND
    run(c, 30.0, 40.0, pos=(0, 0, -8))  # flew
    landing = st.NavStatus(landing=True)
    s = run(c, 40.0, 41.0, pos=(0, 0, -3), vel=(0, 0, 0.5), nav=landing)
    assert s.landed_state == st.LANDED_LANDING
    touched = st.NavStatus(landed=True)
    s = run(c, 41.0, 42.9, nav=touched)
    assert s.armed and s.landed_state == st.LANDED_ON_GROUND  # 1.9 s < DISARM_DELAY_S
    s = run(c, 42.9, 43.2, nav=touched)
    assert not s.armed
    assert (st.SEV_INFO, "Disarmed (landed)") in c.pop_messages()


def test_takeoff_landed_state():
    c = make()
    run(c, 0, 0.1)
    c.request_arm(True, False, 0)
    s = run(c, 0.1, 0.5, pos=(0, 0, -0.5), nav=st.NavStatus(taking_off=True))
    assert s.landed_state == st.LANDED_TAKEOFF
    s = run(c, 0.5, 0.6, pos=(0, 0, -5))
    assert s.landed_state == st.LANDED_IN_AIR


def test_heli_gps_loss_falls_back_to_alt_hold_and_resumes():
    c = make(FS_GPS_RESUME_S=1.0)
    run(c, 0, 0.1)
    c.request_arm(True, False, 0)
    run(c, 0.1, 5.0, pos=(0, 0, -10))
    c.pop_messages()
    s = run(c, 5.0, 10.0, pos=(0, 0, -10), position_valid=False)
    cm = s.control_mode
    assert (cm.attitude, cm.velocity, cm.position, cm.altitude) == (True, False, False, True)
    assert s.nav_mode == st.NavMode.ALT_HOLD and s.mode_name == "LOITER"  # mode kept
    assert st.FS_GPS in s.failsafes
    # Valid again, but not yet for FS_GPS_RESUME_S: still degraded.
    s = run(c, 10.0, 10.9, pos=(0, 0, -10))
    assert st.FS_GPS in s.failsafes
    s = run(c, 10.9, 11.2, pos=(0, 0, -10))
    assert s.nav_mode == st.NavMode.HOLD and s.control_mode.position and not s.failsafes
    msgs = [m for _, m in c.pop_messages()]
    assert msgs == ["GPS lost: attitude + baro altitude hold", "GPS restored: resuming LOITER"]


def test_heli_gps_loss_without_baro_is_attitude_only():
    c = make()
    run(c, 0, 0.1)
    c.request_arm(True, False, 0)
    s = run(c, 0.1, 1.0, pos=(0, 0, -10), position_valid=False, altitude_valid=False)
    assert s.nav_mode == st.NavMode.ATTITUDE and not s.control_mode.altitude


def test_heli_gps_loss_action_land():
    c = make(FS_GPS_ACT=1)
    run(c, 0, 0.1)
    c.request_arm(True, False, 0)
    run(c, 0.1, 2.0, pos=(0, 0, -10))
    s = run(c, 2.0, 3.0, pos=(0, 0, -10), position_valid=False)
    assert s.mode_name == "LAND" and s.nav_mode == st.NavMode.LAND
    assert not s.control_mode.position


def test_wing_gps_loss_heading_altitude_hold():
    c = make(WING)
    run(c, 0, 0.1, pos=(0, 0, -100))
    c.request_arm(True, False, 0)
    s = run(c, 0.1, 2.0, pos=(0, 0, -100), position_valid=False)
    assert s.mode_name == "LOITER" and s.nav_mode == st.NavMode.HEADING_ALT
    assert s.landed_state == st.LANDED_IN_AIR
    assert "heading + altitude" in c.pop_messages()[-1][1]


def test_crash_detected_disarms_and_blocks_arming():
    c = make(CRASH_TILT_DEG=60, CRASH_TIME_S=1.0)
    run(c, 0, 0.1)
    c.request_arm(True, False, 0)
    s = run(c, 0.1, 1.5, euler=(1.5, 0, 0))
    assert not s.armed and st.FS_CRASH in s.failsafes
    assert "crash detected: disarm and reboot" in s.prearm_failures


def test_bad_state_type_is_a_clear_error():
    with pytest.raises(TypeError, match="VehicleState"):
        make().update(0, {"pos": 0})


def test_nan_state_fails_prearm():
    c = make()
    s = run(c, 0, 0.1, pos=(math.nan, 0, 0))
    assert any("position" in f for f in s.prearm_failures)


def test_baro_drift_on_the_ground_does_not_make_a_landed_vehicle_airborne():
    st_ = st
    p = ParamStore()
    c = Commander("helicopter", p)
    def at(alt, vz=0.0, t=0):  # noqa: E306
        return VehicleState(t, np.zeros(3), np.zeros(3), np.array([0, 0, vz]), np.array([0, 0, -alt]))
    assert c.update(0, at(0.1)).landed_state == st_.LANDED_ON_GROUND
    # GIVEN the altitude estimate drifts to 1.5 m (above LANDED_ALT_M = 1 m) while still
    for k in range(1, 20):
        s = c.update(k * 100_000, at(1.5, t=k * 100_000))
    # THEN the vehicle is still on the ground; a real climb to 4 m is seen as in the air
    assert s.landed_state == st_.LANDED_ON_GROUND
    assert c.update(3_000_000, at(4.0, t=3_000_000)).landed_state == st_.LANDED_IN_AIR
