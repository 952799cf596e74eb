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
