"""Take-off, land and RTL flight tasks (mavpilot.navigation.flight_tasks) on the helicopter's flyer."""

import numpy as np
import pytest

from mavpilot.navigation.flight_tasks import Climber, Lander, Returner
from mavpilot.navigation.geodesy import DEFAULT_HOME as HOME
from mavpilot.navigation.mission import Mission
from mavpilot.navigation.navigator import Navigator
from mavpilot.params import ParamStore
from mavpilot.topics import VehicleState


def _heli():
    """(params, flyer) of a helicopter navigator, its NAV_ parameters declared."""
    p = ParamStore()
    nav = Navigator("helicopter", p, Mission(), HOME)
    return p, nav.f


def _at(t_us, pos_ned_m, vel_ned_m_s=(0.0, 0.0, 0.0)):
    return VehicleState(t_us, np.zeros(3), np.zeros(3), np.array(vel_ned_m_s, float), np.array(pos_ned_m, float))


def test_land_from_a_hover_does_not_detect_touchdown_before_descending():
    # GIVEN a heli hovering at 11 m whose sink lags the descending reference
    p, flyer = _heli()
    lander = Lander(flyer, p, heli=True)
    lander.start(_at(0, [0.0, 0.0, -11.0]))
    # WHEN it is still (not yet sinking) for longer than the detection time
    t_us = 0
    for _ in range(int(3 * p["NAV_LDET_S"] * 20)):
        t_us += 50_000
        lander.step(t_us, 0.05, _at(t_us, [0.0, 0.0, -11.0]), True)
    # THEN no touchdown is declared
    assert not lander.landed


def test_land_detects_touchdown_once_still_low_for_the_detection_time():
    p, flyer = _heli()
    lander = Lander(flyer, p, heli=True)
    low = -0.5 * p["NAV_LDET_ALT_M"]
    lander.start(_at(0, [0.0, 0.0, low]))
    t_us, steps = 0, 0
    while not lander.landed and steps < 200:
        t_us += 50_000
        steps += 1
        lander.step(t_us, 0.05, _at(t_us, [0.0, 0.0, low]), True)
    assert lander.landed
    assert steps * 0.05 == pytest.approx(p["NAV_LDET_S"], abs=0.051)


def test_climb_goes_up_over_the_start_point_and_completes_within_the_acceptance():
    # GIVEN a heli on the ground at (3, 4); the "vehicle" is wherever the setpoint asks
    p, flyer = _heli()
    c = Climber(flyer, p, heli=True)
    pos = np.array([3.0, 4.0, 0.0])
    c.start(_at(0, pos), 10.0)
    assert not c.complete
    t_us = 0
    while not c.complete and t_us < 60_000_000:
        t_us += 50_000
        sp = c.step(t_us, 0.05, _at(t_us, pos))
        pos = np.array(sp.pos_ned_m, float)
    # THEN it climbed vertically and ended within NAV_ALT_ACC_M of 10 m
    assert c.complete and c.just_completed
    np.testing.assert_allclose(pos[:2], [3.0, 4.0], atol=1e-9)
    assert -pos[2] >= 10.0 - p["NAV_ALT_ACC_M"]
    c.start(_at(0, [0.0, 0.0, -12.0]), 10.0)  # already above: nothing to climb
    assert c.complete


def test_heli_rtl_climbs_returns_loiters_then_lands_at_home():
    # GIVEN a heli 40 m north at 5 m, below the RTL altitude; the "vehicle" is wherever asked
    p, flyer = _heli()
    lander = Lander(flyer, p, heli=True)
    rtl = Returner(flyer, lander, p, heli=True)
    pos = np.array([40.0, 0.0, -5.0])
    rtl.start(_at(0, pos))
    phases, t_us = [rtl.phase], 0
    while not rtl.done and t_us < 600_000_000:
        t_us += 100_000
        sp, _ = rtl.step(t_us, 0.1, _at(t_us, pos), True)
        if np.all(np.isfinite(sp.pos_ned_m)):
            step = sp.pos_ned_m - pos
            pos = pos + step * min(1.0, 1.0 / max(np.linalg.norm(step), 1e-9))  # 10 m/s at most
        if rtl.phase != phases[-1]:
            phases.append(rtl.phase)
    # THEN it went through every phase in order and landed over home
    assert phases == [Returner.CLIMB, Returner.RETURN, Returner.LOITER, Returner.LAND]
    assert rtl.done and lander.landed
    assert np.hypot(pos[0], pos[1]) < p["NAV_WP_RAD_M"]


def _wing():
    p = ParamStore()
    nav = Navigator("fixed_wing", p, Mission(), HOME)
    return p, nav.f


def _wing_at(t_us, alt_m, speed_m_s):
    return VehicleState(t_us, np.zeros(3), np.zeros(3), np.array([speed_m_s, 0.0, 0.0]),
                        np.array([100.0, 0.0, -alt_m]), airspeed_m_s=speed_m_s)


def test_wing_flying_low_and_level_is_not_a_touchdown():
    # GIVEN a wing landing, flying level at 20 m/s half a metre above the ground
    p, flyer = _wing()
    lander = Lander(flyer, p, heli=False)
    lander.start(_wing_at(0, 0.5, 20.7), np.zeros(3))
    t_us = 0
    for _ in range(int(5 * p["NAV_LDET_S"] * 10)):
        t_us += 100_000
        lander.step(t_us, 0.1, _wing_at(t_us, 0.5, 20.7), True)
    # THEN no touchdown: it is low and level, but flying
    assert not lander.landed


def test_wing_touchdown_is_stopped_on_the_ground_for_the_detection_time():
    p, flyer = _wing()
    lander = Lander(flyer, p, heli=False)
    lander.start(_wing_at(0, 0.3, 20.7), np.zeros(3))
    t_us, steps = 0, 0
    while not lander.landed and steps < 100:
        t_us += 100_000
        steps += 1
        lander.step(t_us, 0.1, _wing_at(t_us, 0.3, 0.2), True)
    assert lander.landed
    assert steps * 0.1 == pytest.approx(p["NAV_LDET_S"], abs=0.11)
