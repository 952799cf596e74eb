"""Guidance primitives: reference shaping, circles, carrots, stop points, pass checks."""

import math

import numpy as np
import pytest

from mavpilot.navigation.guidance import (
    RefTrack, circle_point, loiter_carrot, param_defs, passed_point, stop_point_ned, wrap_pi,
)
from mavpilot.params import ParamStore


def test_reftrack_speed_bounded_and_arrives_at_rest():
    r = RefTrack()
    r.reset(np.zeros(3))
    target = np.array([30.0, 40.0, -10.0])  # 50 m horizontally
    speeds, vz = [], []
    for _ in range(2000):  # 40 s at 50 Hz
        r.step(0.02, target, 3.0, 1.0, 0.7, 1.0, r.pos, 3.0, 3.0)
        speeds.append(math.hypot(r.vel[0], r.vel[1]))
        vz.append(r.vel[2])
    assert max(speeds) == pytest.approx(3.0, abs=1e-9)
    assert min(vz) == pytest.approx(-1.0, abs=1e-9)  # climb rate bound (down negative)
    assert np.allclose(r.pos, target, atol=1e-9) and np.allclose(r.vel, 0.0)
    # accel bound: from rest it takes 3 s to reach 3 m/s
    assert speeds[100] == pytest.approx(2.02, abs=0.03)


def test_reftrack_waits_for_a_lagging_vehicle():
    r = RefTrack()
    r.reset(np.zeros(3))
    for _ in range(500):
        r.step(0.02, np.array([100.0, 0, 0]), 3.0, 1.0, 1.0, 1.0, np.zeros(3), 3.0, 3.0)
    assert 3.0 <= r.pos[0] < 3.2  # stopped at the leash


def test_circle_point_radius_and_tangent_velocity():
    c = np.array([5.0, -3.0, -10.0])
    for ang in np.linspace(-3, 3, 13):
        p, v = circle_point(c, 10.0, ang, 1.0, 2.0)
        assert math.hypot(*(p - c)[:2]) == pytest.approx(10.0)
        assert np.dot(v[:2], (p - c)[:2]) == pytest.approx(0.0, abs=1e-9)
        assert np.linalg.norm(v) == pytest.approx(2.0)
    # clockwise (+1) from north goes east
    _, v = circle_point(c, 10.0, 0.0, 1.0, 2.0)
    assert v[1] > 0


def test_loiter_carrot_leads_on_the_circle():
    c = np.zeros(3)
    pos = np.array([100.0, 0.0, -50.0])
    k = loiter_carrot(pos, c, 80.0, 1.0, math.radians(30))
    assert math.hypot(k[0], k[1]) == pytest.approx(80.0 / math.cos(math.radians(30)))
    # flying straight at it from the circle is tangent to the circle
    on = np.array([80.0, 0.0, 0.0])
    assert np.dot(loiter_carrot(on, c, 80.0, 1.0, 0.5)[:2] - on[:2], on[:2]) == pytest.approx(0.0, abs=1e-9)
    assert math.degrees(math.atan2(k[1], k[0])) == pytest.approx(30.0)
    k = loiter_carrot(pos, c, 80.0, -1.0, math.radians(30))
    assert math.degrees(math.atan2(k[1], k[0])) == pytest.approx(-30.0)


# (prev, target, pos, passed?)
PASS = [
    ((0, 0), (100, 0), (90, 50), False),   # short of the line
    ((0, 0), (100, 0), (101, -80), True),  # beyond it, far off track
    ((0, 0), (0, 0), (5, 5), False),       # degenerate track
]


@pytest.mark.parametrize("prev, target, pos, passed", PASS)
def test_passed_point(prev, target, pos, passed):
    a = lambda v: np.array([*v, 0.0])
    assert passed_point(a(prev), a(target), a(pos)) is passed


def test_stop_point_and_wrap():
    sp = stop_point_ned(np.zeros(3), np.array([2.0, -2.0, 0.0]), 1.0)
    assert np.allclose(sp, [2.0, -2.0, 0.0])
    assert wrap_pi(3 * math.pi) == pytest.approx(-math.pi)


@pytest.mark.parametrize("kind", ["helicopter", "fixed_wing"])
def test_param_tables_declare_cleanly(kind):
    p = ParamStore(param_defs(kind))
    assert all(len(n) <= 16 for n in p.names())
    if kind == "helicopter":
        assert p["NAV_CIRC_RAD_M"] == 10.0
    else:
        assert p["NAV_ASPD_CRUISE"] == 20.7
    with pytest.raises(ValueError, match="boat"):
        param_defs("boat")


# -- wing lateral guidance: L1, circle law, bank feed-forward ---------------------------
from mavpilot.navigation.guidance import (  # noqa: E402
    WingFlyer, circle_accel_m_s2, l1_accel_m_s2, l1_aim_point, l1_distance_m, turn_radius_m,
)
from mavpilot.topics import VehicleState  # noqa: E402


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
