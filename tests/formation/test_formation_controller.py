"""Follower start-up state machine of the MAVLink controller, without a SITL (commands captured)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mavpilot.formation.controller import FormationController

GUIDED = 4


@pytest.fixture
def ctl():
    c = FormationController("udpin:127.0.0.1:0", 1, [2], log=None)
    c.sent = []
    c._command = lambda sysid, command, *p: c.sent.append((sysid, command))
    yield c
    c.close()


def _grounded_follower(ctl, rel_alt_m):
    """Follower 2 seen, armed and guided on the ground, its baro reading ``rel_alt_m``."""
    v = ctl.vehicles[2]
    v.mav_type, v.autopilot, v.custom_mode, v.armed = M.MAV_TYPE_HELICOPTER, M.MAV_AUTOPILOT_ARDUPILOTMEGA, GUIDED, True
    v.landed_state, v.rel_alt_m = M.MAV_LANDED_STATE_ON_GROUND, rel_alt_m
    ctl.core.observe(1, 1.0, (0, 0, 0), (0, 0, 0))  # the leader: take-off waits for it (form-up layers)
    ctl.core.observe(2, 1.0, (0, 5, -rel_alt_m), (0, 0, 0))
    return v


def _tick(ctl, v, t_s):
    ctl.core.observe(2, t_s, (0, 5, -v.rel_alt_m), (0, 0, 0))
    ctl._advance(v, wall=1e9 + t_s)  # wall far past every retry time: a command may go each tick


def test_baro_drift_on_the_ground_does_not_count_as_take_off(ctl):
    # GIVEN a grounded follower whose baro drifted 0.9 m (sysid 5 in the SITL team did this)
    v = _grounded_follower(ctl, 0.9)
    for k in range(4):  # wait -> mode -> arm -> takeoff (done at once: guided and armed already)
        _tick(ctl, v, 1.0 + 0.1 * k)
    # THEN it stays in "takeoff" and NAV_TAKEOFF is sent, rather than waiting in "climb" for ever
    assert v.phase == "takeoff"
    assert (2, M.MAV_CMD_NAV_TAKEOFF) in ctl.sent
    # WHEN the take-off is accepted THEN it climbs
    v.acks[M.MAV_CMD_NAV_TAKEOFF] = M.MAV_RESULT_ACCEPTED
    _tick(ctl, v, 2.0)
    assert v.phase == "climb"


def test_a_follower_that_never_leaves_the_ground_is_sent_the_take_off_again(ctl):
    v = _grounded_follower(ctl, 0.0)
    for k in range(4):
        _tick(ctl, v, 1.0 + 0.1 * k)
    v.acks[M.MAV_CMD_NAV_TAKEOFF] = M.MAV_RESULT_ACCEPTED
    _tick(ctl, v, 2.0)
    assert v.phase == "climb"
    tmo = ctl.p["FORM_TKOFF_TMO_S"]
    _tick(ctl, v, 2.0 + 0.5 * tmo)
    assert v.phase == "climb"
    _tick(ctl, v, 2.1 + tmo)
    assert v.phase == "takeoff"
    assert any(e["event"] == "start_retry" for e in ctl.core.metrics.events)
    # it climbs this time and reaches formation height: engaged
    v.landed_state, v.rel_alt_m = M.MAV_LANDED_STATE_IN_AIR, ctl.core.takeoff_alt_m(2)
    _tick(ctl, v, 3.0 + tmo)
    _tick(ctl, v, 3.1 + tmo)
    assert v.phase == "formation" and 2 in ctl.core.engaged


def test_disarming_during_start_up_goes_back_to_arming(ctl):
    v = _grounded_follower(ctl, 0.0)
    for k in range(4):
        _tick(ctl, v, 1.0 + 0.1 * k)
    v.armed = False  # e.g. an auto-disarm on the ground
    _tick(ctl, v, 2.0)
    assert v.phase == "arm"
    _tick(ctl, v, 2.1)
    assert ctl.sent[-1] == (2, M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert math.isfinite(v.phase_since_s) and np.isfinite(ctl.now_s)


def test_take_off_waits_for_the_leader_and_goes_to_the_form_up_layer(ctl):
    # GIVEN a grounded follower 5 m east of a leader not yet heard
    v = ctl.vehicles[2]
    v.mav_type, v.autopilot, v.custom_mode, v.armed = M.MAV_TYPE_HELICOPTER, M.MAV_AUTOPILOT_ARDUPILOTMEGA, GUIDED, True
    v.landed_state, v.rel_alt_m = M.MAV_LANDED_STATE_ON_GROUND, 0.0
    ctl.core.observe(2, 1.0, (0, 5, 0), (0, 0, 0))
    for k in range(4):
        _tick(ctl, v, 1.0 + 0.1 * k)
    # THEN no take-off is sent
    assert v.phase == "takeoff" and (2, M.MAV_CMD_NAV_TAKEOFF) not in ctl.sent
    # WHEN the leader is heard THEN it goes, to layer 1: its path to the (-8, 8) slot passes 5 m from the leader
    ctl.core.observe(1, 1.5, (0, 0, 0), (0, 0, 0))
    _tick(ctl, v, 1.5)
    assert (2, M.MAV_CMD_NAV_TAKEOFF) in ctl.sent
    assert ctl.core.layers == {2: 1}
    assert ctl.core.takeoff_alt_m(2) == ctl.p["FORM_TKOFF_ALT"] + ctl.p["FORM_LAYER_M"]


def test_land_sends_land_mode_and_releases_the_follower(ctl):
    v = ctl.vehicles[2]
    v.mav_type, v.autopilot, v.custom_mode, v.armed = M.MAV_TYPE_HELICOPTER, M.MAV_AUTOPILOT_ARDUPILOTMEGA, GUIDED, True
    ctl.core.engage(2)
    v.phase = "formation"
    ctl.land()
    assert 2 not in ctl.core.engaged and v.phase == "land"
    ctl._advance(v, wall=1e9)
    assert ctl.sent[-1] == (2, M.MAV_CMD_DO_SET_MODE)
    v.custom_mode = 9  # LAND
    ctl._advance(v, wall=1e9 + 1)
    assert v.phase == "released"
