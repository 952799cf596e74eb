"""GuidedTask: which target kind each SET_POSITION_TARGET combination becomes, its checks,
and the timeouts that turn a stale velocity or attitude target into a hold."""

import math

import numpy as np
import pytest

from mavpilot.navigation.flight_tasks import Climber
from mavpilot.navigation.guidance import HeliFlyer, param_defs
from mavpilot.navigation.guided import GuidedTask
from mavpilot.navigation.wing_guidance import WingFlyer
from mavpilot.params import ParamStore
from mavpilot.topics import VehicleState

NAN = math.nan
REF = np.array([1.0, 2.0, -10.0])


def _task(kind="helicopter"):
    p = ParamStore()
    p.declare(param_defs(kind))
    heli = kind == "helicopter"
    f = HeliFlyer(p) if heli else WingFlyer(p)
    return GuidedTask(f, Climber(f, p, heli), p, heli), p


def _state(t_us=0, pos=(0.0, 0.0, -10.0), vel=(0.0, 0.0, 0.0)):
    return VehicleState(t_us, np.zeros(3), np.zeros(3), np.array(vel, float), np.array(pos, float))


def test_each_target_combination_becomes_its_kind():
    g, _ = _task()
    assert g.set_target([5.0, 0.0, -10.0], None, NAN, NAN, 0, REF) == (True, "") and g.kind == "goto"
    assert g.set_target(None, None, 1.0, NAN, 0, REF)[0] and g.kind == "goto"  # yaw alone keeps the goto
    assert g.set_target(None, [1.0, NAN, NAN], NAN, NAN, 0, REF)[0] and g.kind == "direct"
    sp = g.step(0, 0.1, _state(), False, NAN)
    # North flies the velocity; east and down, commanded by neither, hold the reference.
    assert sp.vel_ned_m_s[0] == 1.0 and sp.pos_ned_m[1:].tolist() == REF[1:].tolist()
    g.enter(np.array([0.0, 0.0, -10.0]))
    assert g.kind == "hold"


@pytest.mark.parametrize("pos, vel, why", [
    (None, None, "commands nothing"),
    ([math.inf, 0.0, -10.0], None, "infinite"),
    ([1e6, 0.0, -10.0], None, "NAV_GUID_MAX_M"),
    ([0.0, 0.0, -1e5], None, "NAV_GUID_ALT_M"),
    (None, [100.0, 0.0, 0.0], "NAV_SPEED_MAX"),
])
def test_bad_targets_are_refused_and_change_nothing(pos, vel, why):
    g, _ = _task()
    ok, reason = g.set_target(pos, vel, NAN, NAN, 0, REF)
    assert not ok and why in reason and g.kind == "hold"


def test_the_wing_takes_positions_only_and_keeps_its_altitude():
    g, _ = _task("fixed_wing")
    assert "position targets only" in g.set_target(None, [5.0, 0.0, 0.0], NAN, NAN, 0, REF)[1]
    assert g.set_target([500.0, 0.0, NAN], None, NAN, NAN, 0, REF)[0] and g.kind == "goto"
    assert g._pos.tolist() == [500.0, 0.0, REF[2]]
    # Without an altitude estimate there is none to keep (it used to become a 'direct'
    # target, which the wing's flyer cannot fly).
    ok, why = g.set_target([500.0, 0.0, NAN], None, NAN, NAN, 0, np.array([0.0, 0.0, NAN]))
    assert not ok and "altitude" in why and g.kind == "goto"


def test_a_stale_velocity_or_attitude_target_becomes_a_hold():
    g, p = _task()
    tmo_us = int(p["NAV_GUID_TMO_S"] * 1e6)
    g.set_target(None, [1.0, 0.0, 0.0], NAN, NAN, 0, REF)
    g.step(tmo_us, 0.1, _state(tmo_us), False, NAN)
    assert g.kind == "direct"
    g.step(tmo_us + 1, 0.1, _state(tmo_us + 1, pos=(3.0, 0.0, -10.0)), False, NAN)
    assert g.kind == "hold" and g.hold_pt[0] >= 3.0  # stopped from where it was
    g.start_attitude()
    g.step(0, 0.1, _state(), True, NAN)
    assert g.kind == "attitude"
    g.step(0, 0.1, _state(), False, NAN)
    assert g.kind == "hold"
