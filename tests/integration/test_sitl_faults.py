"""Failsafes in SITL processes: low battery from the plant's battery model, a GPS glitch from
``--gps-glitch``, a geofence breach, and a plant or autopilot crash reported by the other side
and by ``mavpilot sitl``. Positions are the plant's truth (SIM_STATE)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import fault_campaign as fc  # noqa: E402
import pymavlink_flight as ex  # noqa: E402
from mavpilot.sitl_harness import sim_state_ned  # noqa: E402
from test_sitl_serial import connect_tcp  # noqa: E402

pytestmark = pytest.mark.integration
MAV = mavutil.mavlink
RTL = 6  # ArduCopter


def _home(m):
    h = ex.recv(m, ("HOME_POSITION",), 20)
    return h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3


_ned = sim_state_ned


def _ne(msg, home):
    return tuple(_ned(msg, home)[:2])


def _statustext(m, prefix: str, timeout_s: float):
    return ex.wait_until(m, lambda msg: msg.get_type() == "STATUSTEXT" and msg.text.startswith(prefix),
                         prefix, timeout_s)


def test_low_battery_from_the_plant_triggers_rtl_and_shows_in_sys_status(sitl_factory):
    # 32 %: ~95 s of hover before the 20 % threshold, so the failsafe cannot fire during the
    # take-off (~40 s with the seed's vertical loop), before this test listens for it. Paced
    # at 20x: flat out, a slow client's take-off could outlast that budget (see the glitch test).
    s = sitl_factory("heli", "--battery-start", "0.32", speedup=20)
    m = connect_tcp(s)
    home = _home(m)
    b = ex.recv(m, ("BATTERY_STATUS",), 10)
    assert 10.5 < b.voltages[0] * 1e-3 < 12.6 and b.battery_remaining == 32
    ex.takeoff(m, 10.0)
    text = _statustext(m, "Battery failsafe", 150)
    assert text.text.endswith("RTL") and "below 20%" in text.text
    ex.wait_until(m, lambda msg: msg.get_type() == "HEARTBEAT" and msg.custom_mode == RTL, "RTL", 5)
    st = ex.recv(m, ("SYS_STATUS",), 10)
    bit = MAV.MAV_SYS_STATUS_SENSOR_BATTERY
    assert st.onboard_control_sensors_present & bit and not st.onboard_control_sensors_health & bit
    assert st.battery_remaining < 20 and st.current_battery > 0
    # Flown, on truth: RTL brings it home and lands it (heli RTL lands), then it disarms.
    ex.wait_until(m, lambda x: x.get_type() == "HEARTBEAT" and not x.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED,
                  "landed and disarmed", 180)
    n, e, d = _ned(ex.recv(m, ("SIM_STATE",), 10), home)
    assert math.hypot(n, e) < 2.0 and abs(d) < 0.5, (n, e, d)


def test_gps_glitch_in_sitl_holds_within_10_m(sitl_factory):
    # 30 s of jumps, 40-100 m, from t = 60 s: the take-off (GUIDED once the pre-arm checks pass,
    # then the seed's slow climb) takes 20-45 s of sim time depending on how fast this client
    # answers. Paced at 20x, a slow client's answers cost seconds of sim time, not the tens
    # they cost flat out on a busy host (a CI run saw the take-off end at 92 s).
    glitches = ["60:60:10:10", "70:100:25:10", "80:40:-20:10"]
    s = sitl_factory("heli", *sum((["--gps-glitch", g] for g in glitches), []), speedup=20)
    m = connect_tcp(s)
    home = _home(m)
    ex.tune(m, "EST_GLITCH_T", 40.0)  # ride through the whole 30 s glitch (see docs/failsafes.md)
    ex.takeoff(m, 10.0)
    t_s = ex.recv(m, ("ATTITUDE",), 10).time_boot_ms * 1e-3
    assert t_s < 59.0, f"the take-off ended at t = {t_s:.1f} s, after the glitches began"
    hold = None
    worst_m, worst_deg = 0.0, 0.0
    while t_s < 95.0:
        msg = ex.recv(m, ("SIM_STATE", "ATTITUDE"), 10)
        if msg.get_type() == "ATTITUDE":
            t_s = msg.time_boot_ms * 1e-3
            continue
        if t_s < 59.0:
            hold = _ne(msg, home)
            continue
        n, e = _ne(msg, home)
        worst_m = max(worst_m, math.dist((n, e), hold))
        worst_deg = max(worst_deg, math.degrees(max(abs(msg.roll), abs(msg.pitch))))
    assert hold is not None and worst_m < 10.0, worst_m
    assert worst_deg < 2.0, worst_deg
    hb = ex.recv(m, ("HEARTBEAT",), 10)
    assert hb.custom_mode == 4 and hb.system_status == MAV.MAV_STATE_ACTIVE  # GUIDED, no failsafe


def test_geofence_breach_in_sitl_returns_home(sitl_factory):
    s = sitl_factory("heli", speedup=0)
    m = connect_tcp(s)
    home = _home(m)
    for name, value in (("FENCE_ENABLE", 1.0), ("FENCE_RADIUS_M", 20.0)):
        ex.tune(m, name, value)
    ex.takeoff(m, 10.0)
    m.mav.set_position_target_local_ned_send(0, m.target_system, m.target_component, MAV.MAV_FRAME_LOCAL_NED,
                                             ex.POSITION_ONLY, 40.0, 0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0)
    text = _statustext(m, "Fence failsafe", 60)
    assert text.text.endswith("RTL")
    st = ex.recv(m, ("SYS_STATUS",), 10)
    assert not st.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_GEOFENCE
    far = 0.0
    ex.wait_until(m, lambda x: x.get_type() == "SIM_STATE" and math.hypot(*_ne(x, home)) < 2.0,
                  "back home", 90)  # raises if the vehicle never gets there
    for _ in range(20):
        far = max(far, math.hypot(*_ne(ex.recv(m, ("SIM_STATE",), 10), home)))
    assert far < 3.0


@pytest.mark.parametrize("victim", ["plant", "autopilot"])
def test_a_crashed_process_is_reported_by_the_other_and_the_launcher(victim, tmp_path):
    row = fc.sitl_crash_row(victim, tmp_path)
    assert row["passed"], row
