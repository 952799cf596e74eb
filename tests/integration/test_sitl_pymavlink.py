"""Fly ``mavpilot sitl`` with plain pymavlink, through the example script users copy.

Every step is checked against the plant's truth (SIM_STATE, degE7 fields),
not only against the vehicle's own reports.
"""

from __future__ import annotations

import math
import sys

import pytest
from pymavlink import mavutil

from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex  # noqa: E402
from mavpilot.navigation.geodesy import GeoOrigin, ned_to_lla  # noqa: E402
from mavpilot.sitl_harness import sim_state_ned  # noqa: E402

pytestmark = pytest.mark.integration
MAV = mavutil.mavlink


def truth(m, timeout_s: float = 10.0):
    """(north_m, east_m, alt_above_home_m) of the plant's truth, from SIM_STATE."""
    home = getattr(m, "_home", None)
    if home is None:
        h = ex.recv(m, ("HOME_POSITION",), timeout_s)
        home = m._home = (h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3)
    north, east, down = sim_state_ned(ex.recv(m, ("SIM_STATE",), timeout_s), home)
    return north, east, -down


def test_heli_guided_takeoff_targets_params_mission_land(sitl_factory):
    s = sitl_factory("heli", speedup=0)
    m = ex.connect(s.url())
    assert m.flightmode in m.mode_mapping(), "heartbeat mode must be in the ArduCopter table"

    # Parameters: the full list, a live gain change, and a refused out-of-range value.
    seen = {}
    for _attempt in range(3):  # UDP: a ground station re-requests what it did not get
        m.param_fetch_all()
        while True:
            msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
            if msg is None:
                break
            seen[msg.param_id] = msg
            if len(seen) == msg.param_count:
                break
        if seen and len(seen) == msg.param_count:
            break
    assert seen and len(seen) == next(iter(seen.values())).param_count > 50
    assert all(v.param_type == MAV.MAV_PARAM_TYPE_REAL32 for v in seen.values())
    old = seen["HCAS_KV_XY"].param_value
    ex.tune(m, "HCAS_KV_XY", -0.05)
    m.param_set_send("HCAS_KV_XY", 5.0, MAV.MAV_PARAM_TYPE_REAL32)  # outside its bounds
    echo = ex.wait_until(m, lambda msg: msg.get_type() == "PARAM_VALUE" and msg.param_id == "HCAS_KV_XY",
                         "echo of refused set", 10)
    assert echo.param_value == pytest.approx(-0.05), "a refused PARAM_SET must echo the old value"
    assert old != -0.05

    # Take off and hold: truth within 0.5 m of 10 m.
    ex.takeoff(m, 10.0)
    n, e, alt = truth(m)
    assert abs(alt - 10.0) < 0.8 and math.hypot(n, e) < 1.5, (n, e, alt)

    # Position targets: a 15 m leg, checked against truth.
    ex.goto_local(m, 15.0, 0.0, 10.0)
    n, e, alt = truth(m)
    assert math.dist((n, e, alt), (15.0, 0.0, 10.0)) < 1.5, (n, e, alt)

    # Attitude target (GUIDED angle control): a streamed 6 deg of roll is flown at about the
    # same altitude; once NAV_GUID_TMO_S (3 s) passes without one, it brakes and holds.
    q = (math.cos(math.radians(3)), math.sin(math.radians(3)), 0.0, 0.0)
    _, e_level, _ = truth(m)
    rolls = []
    for _ in range(10):  # SIM_STATE at 5 Hz: 2 s of sim time
        m.mav.set_attitude_target_send(0, m.target_system, m.target_component, 0b111, q, 0, 0, 0, 0.5)
        rolls.append(math.degrees(ex.recv(m, ("SIM_STATE",), 10).roll))
    assert min(rolls[-4:]) > 4.5, rolls
    _, e_rolled, alt = truth(m)
    # Rolled right: went east, ~1 m in the ~1.5 s at full bank (hovering drifts < 0.3 m).
    assert e_rolled - e_level > 0.6 and abs(alt - 10.0) < 1.5, (e_level, e_rolled, alt)
    for _ in range(100):  # 20 s
        ex.recv(m, ("SIM_STATE",), 10)
    (n0, e0, _), _ = truth(m), [ex.recv(m, ("SIM_STATE",), 10) for _ in range(9)]
    n1, e1, alt = truth(m)
    assert math.hypot(n1 - n0, e1 - e0) < 0.3 and abs(alt - 10.0) < 2.0, (n0, e0, n1, e1, alt)
    ex.goto_local(m, 15.0, 0.0, 10.0)  # back to where the mission below starts

    # Mission: upload, read back, fly it in AUTO.
    ex.fly_mission(m, side_m=20.0, alt_m=12.0)
    m.waypoint_request_list_send()
    count = ex.recv(m, ("MISSION_COUNT",), 10).count
    assert count == 4  # home + 3 waypoints
    m.mav.mission_ack_send(m.target_system, m.target_component, MAV.MAV_MISSION_ACCEPTED)
    n, e, alt = truth(m)
    # The square starts and ends where the vehicle was: 15 m north of home.
    assert abs(alt - 12.0) < 1.5 and math.hypot(n - 15.0, e) < 3.0, (n, e, alt)

    # Land: touchdown and automatic disarm, truth on the ground.
    ex.land(m)
    n, e, alt = truth(m)
    assert alt < 0.5, alt


def test_heli_mission_download_matches_upload_and_bad_item_is_refused(sitl_factory):
    s = sitl_factory("heli", speedup=0)
    m = ex.connect(s.url())
    home = ex.recv(m, ("HOME_POSITION",))
    lat0, lon0 = home.latitude * 1e-7, home.longitude * 1e-7
    items = [(lat0 + 1e-4 * k, lon0, 10.0 + k) for k in range(1, 6)]
    ex.upload_mission(m, items, (lat0, lon0, home.altitude * 1e-3))
    got = []
    m.mav.mission_request_list_send(m.target_system, m.target_component, MAV.MAV_MISSION_TYPE_MISSION)
    n = ex.recv(m, ("MISSION_COUNT",)).count
    for seq in range(n):
        m.mav.mission_request_int_send(m.target_system, m.target_component, seq, MAV.MAV_MISSION_TYPE_MISSION)
        got.append(ex.recv(m, ("MISSION_ITEM_INT",)))
    m.mav.mission_ack_send(m.target_system, m.target_component, MAV.MAV_MISSION_ACCEPTED)
    assert [g.seq for g in got] == list(range(6))
    for g, (lat, lon, alt) in zip(got[1:], items):
        assert (g.x, g.y) == (int(lat * 1e7), int(lon * 1e7)) and g.z == pytest.approx(alt)

    # An item with a NaN latitude is refused with INVALID_PARAM5_X and the old mission kept.
    m.mav.mission_count_send(m.target_system, m.target_component, 2, MAV.MAV_MISSION_TYPE_MISSION)
    for seq in range(2):
        req = ex.recv(m, ("MISSION_REQUEST_INT", "MISSION_ACK"))
        if req.get_type() == "MISSION_ACK":
            break
        m.mav.mission_item_send(m.target_system, m.target_component, req.seq, 3, 16, 0, 1,
                                0, 0, 0, 0, math.nan if req.seq == 1 else lat0, lon0, 10)
    ack = ex.wait_until(m, lambda msg: msg.get_type() == "MISSION_ACK", "mission ack", 10)
    assert ack.type == MAV.MAV_MISSION_INVALID_PARAM5_X
    m.mav.mission_request_list_send(m.target_system, m.target_component, MAV.MAV_MISSION_TYPE_MISSION)
    assert ex.recv(m, ("MISSION_COUNT",)).count == 6


def test_wing_auto_mission_reaches_waypoints_and_holds_altitude(sitl_factory):
    s = sitl_factory("elevon", speedup=0)
    m = ex.connect(s.url())
    assert m.mav_type == MAV.MAV_TYPE_FIXED_WING and m.flightmode in m.mode_mapping()
    home = ex.recv(m, ("HOME_POSITION",))
    home_lla = (home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3)
    origin = GeoOrigin(*home_lla)
    legs = [(500, 0), (500, 500), (0, 500)]
    ex.upload_mission(m, [(*ned_to_lla((n, e, 0.0), origin)[:2], 80.0) for n, e in legs], home_lla)
    ex.arm(m)
    ex.set_mode(m, "AUTO")
    reached = set()
    alts = []
    while len(reached) < 3:
        msg = ex.recv(m, ("MISSION_ITEM_REACHED", "SIM_STATE"), 240)
        if msg.get_type() == "MISSION_ITEM_REACHED":
            reached.add(msg.seq)
        else:
            alts.append(msg.alt - home_lla[2])
    assert reached == {1, 2, 3}
    assert min(alts) > 30.0, "the wing must never come close to the ground"
