"""Wing lateral guidance: L1 aim point and acceleration, circle law, bank feed-forward, flown turns."""

import math

import numpy as np
import pytest

from mavpilot.navigation.guidance import param_defs
from mavpilot.navigation.wing_guidance import (
    WingFlyer, circle_accel_m_s2, l1_accel_m_s2, l1_aim_point, l1_distance_m, turn_radius_m,
)
from mavpilot.params import ParamStore
from mavpilot.topics import VehicleState


# -- wing lateral guidance: L1, circle law, bank feed-forward ---------------------------


def test_l1_aim_point_and_accel_on_a_leg():
    start, end = np.zeros(3), np.array([1000.0, 0.0, 0.0])
    # 30 m right (east) of a northbound leg, L1 50 m: aim 40 m ahead of the foot
    aim = l1_aim_point(np.array([100.0, 30.0, 0.0]), start, end, 50.0)
    assert aim == pytest.approx([140.0, 0.0])
    assert l1_aim_point(np.array([100.0, 80.0, 0.0]), start, end, 50.0) == pytest.approx([100.0, 0.0])
    assert l1_aim_point(np.array([990.0, 0.0, 0.0]), start, end, 50.0) == pytest.approx([1000.0, 0.0])
    # heading north at 20 m/s: the aim is left (west) -> negative (left) acceleration
    a = l1_accel_m_s2(np.array([100.0, 30.0, 0.0]), np.array([20.0, 0.0, 0.0]), np.array([140.0, 0.0]), 50.0)
    assert a == pytest.approx(-2 * 400 * math.sin(math.atan2(30, 40)) / 50.0)
    # flying away: held at a full 90 deg (not sin(180) = 0)
    away = l1_accel_m_s2(np.zeros(3), np.array([-20.0, 1e-6, 0.0]), np.array([100.0, 0.0]), 50.0)
    assert abs(away) == pytest.approx(2 * 400 / 100.0)
    assert l1_accel_m_s2(np.zeros(3), np.zeros(3), np.array([100.0, 0.0]), 50.0) == 0.0
    assert l1_distance_m(20.7, 17.0) == pytest.approx(17.0 * 20.7 / (math.pi * math.sqrt(2)))


def test_circle_accel_is_centripetal_on_the_circle_and_corrects_off_it():
    c, w = np.zeros(3), 0.4
    on = circle_accel_m_s2(np.array([80.0, 0.0, 0.0]), np.array([0.0, 20.0, 0.0]), c, 80.0, 1.0, w)
    assert on == pytest.approx(400.0 / 80.0)                    # clockwise: turn right
    ccw = circle_accel_m_s2(np.array([80.0, 0.0, 0.0]), np.array([0.0, -20.0, 0.0]), c, 80.0, -1.0, w)
    assert ccw == pytest.approx(-400.0 / 80.0)
    out = circle_accel_m_s2(np.array([100.0, 0.0, 0.0]), np.array([0.0, 20.0, 0.0]), c, 80.0, 1.0, w)
    assert out == pytest.approx(400.0 / 100.0 + w * w * 20.0)  # outside: turn in harder
    assert turn_radius_m(20.7, math.radians(30)) == pytest.approx(20.7 ** 2 / (9.80665 * math.tan(math.radians(30))))


def _wing_state(pos, vel):
    return VehicleState(0, np.array([0.0, 0.0, math.atan2(vel[1], vel[0])]), np.zeros(3),
                        np.array([*vel, 0.0]), np.array([*pos, -100.0]), airspeed_m_s=20.7)


def test_wing_flyer_bank_feed_forward_for_a_loiter_and_a_turn():
    p = ParamStore(param_defs("fixed_wing"))
    f = WingFlyer(p)
    # on the 80 m clockwise loiter, flying its tangent: bank = atan(V^2 / (g R)) = 28.6 deg
    f.hold(0, 0.1, _wing_state((80.0, 0.0), (0.0, 20.7)), np.array([0.0, 0.0, -100.0]))
    assert math.degrees(f.roll_ff_rad) == pytest.approx(math.degrees(math.atan(20.7 ** 2 / (9.80665 * 80))), abs=0.1)
    # a new leg at 90 deg to the right: at least 30 deg right
    f.reset(None)
    s = _wing_state((0.0, 0.0), (20.7, 0.0))
    f.goto(0, 0.1, s, np.array([0.0, 0.0, -100.0]))
    f.goto(0, 0.1, s, np.array([0.0, 1500.0, -100.0]))
    assert math.degrees(f.roll_ff_rad) > 30.0
    f.heading_alt(0, 0.0, -100.0)
    assert f.roll_ff_rad == 0.0
    # a loiter tighter than the NAV_LOIT_BANK turn is flown at that turn's radius
    assert f.loiter_radius_m(80.0) == 80.0
    p.set("NAV_LOIT_BANK", 25.0)
    assert f.loiter_radius_m(80.0) == pytest.approx(turn_radius_m(20.7, math.radians(25.0)))


# In-process flights (sitl.fly, ~1 s each). EST_TILT_AID 2: see docs/elevon-design.md, Wing guidance.
_FF_ON = {"EL_ROLL_FF": 1.0, "EST_TILT_AID": 2.0}


def test_wing_loiter_at_home_holds_the_loiter_radius():
    from sitl.fly import fit_circle, fly
    r = fly("elevon", "field", "circle", seed=1, param_overrides=_FF_ON)
    rec = r.recorder
    idx = rec.window(120.0)
    _, radius = fit_circle(rec.pos_true[idx, :2])
    assert not r.crashed
    assert radius == pytest.approx(80.0, rel=0.2)  # NAV_LOIT_RAD_M (C_h alone: ~214 m)


def test_wing_90_degree_waypoint_turn_is_tight():
    from sitl import scenarios as sc
    from sitl.fly import fit_circle, fly
    from mavpilot.navigation import mission as ms
    wp = lambda n, e: dict(command=ms.NAV_WAYPOINT, frame=ms.FRAME_GLOBAL_RELATIVE_ALT_INT,  # noqa: E731
                           north_m=n, east_m=e, alt_m=120.0)
    items = (dict(command=ms.NAV_WAYPOINT, frame=ms.FRAME_GLOBAL, north_m=0, east_m=0, alt_m=0),
             wp(1500, 0), wp(1500, 1500))
    s = sc.Scenario("turn90", "fixed_wing", 170.0, "a right-angle right turn", mission=items,
                    start={"airborne": True, "alt_m": 120.0},
                    script=((0.0, "arm", {}), (0.0, "mode", {"mode": sc.PLANE_AUTO})))
    r = fly("elevon", "field", s, seed=1, param_overrides=_FF_ON)
    rec, n = r.recorder, r.recorder.n
    v = rec.vel_true[:n, :2]
    course = np.degrees(np.arctan2(v[:, 1], v[:, 0]))
    turning = (rec.t_s[:n] > 40.0) & (course > 15.0) & (course < 75.0)
    _, radius = fit_circle(rec.pos_true[:n, :2][turning])
    assert r.reached == [1, 2]
    assert radius < 100.0  # 30 deg at 20.7 m/s is 75.7 m; C_h alone ~194 m


# -- take-off line and landing approach ----------------------------------------------


def _flying(pos_ne, track_deg, alt_m=60.0, speed_m_s=20.7, yaw_deg=None):
    c, s = math.cos(math.radians(track_deg)), math.sin(math.radians(track_deg))
    yaw = math.radians(track_deg if yaw_deg is None else yaw_deg)
    return VehicleState(0, np.array([0.0, 0.0, yaw]), np.zeros(3), np.array([speed_m_s * c, speed_m_s * s, 0.0]),
                        np.array([*pos_ne, -alt_m]), airspeed_m_s=speed_m_s)


def test_wing_climb_out_holds_the_line_it_started_on_not_the_current_heading():
    # GIVEN a climb-out begun at home flying north
    p = ParamStore(param_defs("fixed_wing"))
    f = WingFlyer(p)
    f.reset(None)
    f.climb_out(0, 0.1, _flying((0.0, 0.0), 0.0), np.array([0.0, 0.0, -80.0]), math.nan)
    # WHEN a heading bias has turned it 30 deg right and 20 m east of the line, 500 m on
    sp = f.climb_out(0, 0.1, _flying((500.0, 20.0), 30.0), np.array([0.0, 0.0, -80.0]), math.nan)
    # THEN it still aims along the start line, NAV_CARROT_M ahead, and banks back left onto it
    assert sp.pos_ned_m == pytest.approx([500.0 + p["NAV_CARROT_M"], 0.0, -80.0])
    assert f.roll_ff_rad < 0.0
    # and a new climb (after a reset) takes its own line
    f.reset(None)
    sp = f.climb_out(0, 0.1, _flying((500.0, 20.0), 90.0), np.array([0.0, 0.0, -80.0]), math.nan)
    assert sp.pos_ned_m[:2] == pytest.approx([500.0, 20.0 + p["NAV_CARROT_M"]])


def test_wing_landing_too_high_flies_out_along_the_line_then_glides_in():
    from mavpilot.navigation.wing_landing import Approach
    p = ParamStore(param_defs("fixed_wing"))
    f = WingFlyer(p)
    glide_m = 60.0 / p["NAV_LAND_SLOPE"]
    # GIVEN the wing over the land point at 60 m, flying north: it cannot glide in from here
    f.land_start(_flying((0.0, 0.0), 0.0), np.array([0.0, 0.0, 0.0]))
    a = f.approach
    # THEN the final is the north line through the land point, begun glide_m south of it
    assert a.phase == Approach.OUTBOUND and a.dir_ne == pytest.approx([1.0, 0.0])
    assert a.fix_ned == pytest.approx([-glide_m, 0.0, -60.0])
    sp = f.descend(0, 0.1, _flying((0.0, 0.0), 0.0), None, math.nan)
    assert sp.pos_ned_m == pytest.approx(a.fix_ned)  # out to the fix, holding the altitude
    # WHEN it is back at the fix, headed in: the final aims along the line beyond the land point
    sp = f.descend(0, 0.1, _flying((-glide_m - 5.0, 0.0), 0.0), None, math.nan)
    assert a.phase == Approach.FINAL
    assert sp.pos_ned_m[:2] == pytest.approx([-glide_m - 5.0 + p["NAV_CARROT_M"], 0.0], abs=10.0)
    # and 20 m above the glide path half-way in, the altitude target is far below it (the lead)
    sp = f.descend(0, 0.1, _flying((-0.5 * glide_m, 0.0), 0.0, alt_m=50.0), None, math.nan)
    assert -sp.pos_ned_m[2] < 30.0 - 20.0 * 10.0
    # below the flare height: slow to NAV_ASPD_MIN on a slow sink
    sp = f.descend(1_000_000, 0.1, _flying((-20.0, 0.0), 0.0, alt_m=3.0), None, math.nan)
    assert a.phase == Approach.FLARE and sp.airspeed_m_s == p["NAV_ASPD_MIN"]


def test_wing_landing_from_far_away_goes_straight_in():
    from mavpilot.navigation.wing_landing import Approach
    p = ParamStore(param_defs("fixed_wing"))
    f = WingFlyer(p)
    # 1500 m south-west of the point at 60 m (600 m of glide needed): straight in from here
    s = _flying((-1500.0 / math.sqrt(2), -1500.0 / math.sqrt(2)), 90.0)
    f.land_start(s, np.array([0.0, 0.0, 0.0]))
    a = f.approach
    assert a.phase == Approach.FINAL
    assert a.dir_ne == pytest.approx([math.sqrt(0.5), math.sqrt(0.5)])
    sp = f.descend(0, 0.1, s, None, math.nan)
    # above the path's start it holds its altitude (never climbs to it); the target is on the line
    assert -sp.pos_ned_m[2] == pytest.approx(60.0)
    assert sp.pos_ned_m[0] == pytest.approx(sp.pos_ned_m[1])
