"""The wing's NAV_LAND flown in ``mavpilot sitl``: it touches down gently and disarms.

Judged by the plant's truth (SIM_STATE): on the ground at the home altitude,
stopped, not crashed, disarmed, and never climbing away after the landing.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex

from mavpilot.sitl_harness import sim_state_ned

pytestmark = pytest.mark.integration
MAV = mavutil.mavlink


def _upload(m, home):
    """Home at seq 0, then one NAV_LAND on home (frame relative alt, 0 m)."""
    rows = [(MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_NAV_WAYPOINT, home[2]),
            (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_CMD_NAV_LAND, 0.0)]
    msgs = [MAV.MAVLink_mission_item_int_message(m.target_system, m.target_component, seq, fr, cmd, 0, 1,
                                                 0, 0, 0, 0, int(home[0] * 1e7), int(home[1] * 1e7), alt)
            for seq, (fr, cmd, alt) in enumerate(rows)]
    m.mav.mission_count_send(m.target_system, m.target_component, len(msgs), MAV.MAV_MISSION_TYPE_MISSION)
    while True:
        msg = ex.recv(m, ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 10)
        if msg.get_type() == "MISSION_ACK":
            assert msg.type == MAV.MAV_MISSION_ACCEPTED
            return
        m.mav.send(msgs[msg.seq])


def test_wing_nav_land_touches_down_and_disarms(sitl_factory):
    # GIVEN the hand-launched wing at 60 m over home with a mission of one NAV_LAND at home
    s = sitl_factory("elevon", speedup=0)
    m = ex.connect(s.url())
    h = ex.recv(m, ("HOME_POSITION",))
    home = (h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3)
    _upload(m, home)
    # WHEN it is armed and flies the mission
    ex.arm(m)
    ex.set_mode(m, "AUTO")
    t_armed = None
    down, truth, boot_s = [], None, 0.0
    while True:
        msg = ex.recv(m, ("SIM_STATE", "HEARTBEAT", "SYS_STATUS", "ATTITUDE"), 60)
        if msg.get_type() == "ATTITUDE":
            boot_s = msg.time_boot_ms * 1e-3
            t_armed = boot_s if t_armed is None else t_armed
        elif msg.get_type() == "SIM_STATE":
            truth = msg
            down.append(float(sim_state_ned(msg, home)[2]))
        elif msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1 \
                and not msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED:
            break
        assert t_armed is None or boot_s - t_armed < 400.0, "the wing did not land and disarm in 400 s"
    # THEN it disarmed on the ground: SIM_STATE at the home altitude and stopped, after descending
    ex.recv(m, ("SIM_STATE",), 10)
    truth = ex.recv(m, ("SIM_STATE",), 10)
    n, e, d = sim_state_ned(truth, home)
    assert abs(d) < 0.5, f"disarmed {-d:.1f} m above the ground"
    assert math.hypot(truth.vn, truth.ve) < 0.1 and abs(truth.vd) < 0.1
    assert max(-x for x in down) < 70.0, "it must not climb away"
    assert math.hypot(n, e) < 800.0, f"touched down {math.hypot(n, e):.0f} m from the land point"
    # and stays disarmed and on the ground
    ex.recv(m, ("SIM_STATE",), 10)
    hb = ex.recv(m, ("HEARTBEAT",), 10)
    assert not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
