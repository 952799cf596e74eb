"""Discrete transfer-function controller: recursion, limits, anti-windup, bumpless, NaN."""

import math
import time

import control
import numpy as np
import pytest

from mavpilot.control.discrete_tf import DiscreteTF, pd, pi, pid
from mavpilot.models import load_vehicle

ELEVON = load_vehicle("elevon")


@pytest.mark.parametrize("loop, gain_set", [
    ("pitch", "field"),      # order 2, z(z-1)
    ("altitude", "designed"),
    ("heading", "field"),    # order 1, FIR
    ("roll", "field"),       # static gain
])
def test_matches_python_control_response(loop, gain_set):
    tf = ELEVON.controller(loop, gain_set)
    c = DiscreteTF.from_tf(tf)
    u = np.sin(np.arange(60) * 0.37) + 0.2
    ours = np.array([c.update(float(x)) for x in u])
    ref = control.forced_response(tf.as_control(), T=np.arange(60) * tf.dt_s, U=u).outputs
    assert np.allclose(ours, ref, atol=1e-10)


def test_high_order_list_path_matches():
    num, den = np.poly([0.5, 0.2, -0.3, 0.1]), np.poly([0.9, 0.8, 0.7, 0.3, 0.1])
    c = DiscreteTF(num, den, dt_s=0.1)
    u = np.cos(np.arange(40) * 0.5)
    ours = np.array([c.update(float(x)) for x in u])
    ref = control.forced_response(control.tf(num, den, 0.1), T=np.arange(40) * 0.1, U=u).outputs
    assert np.allclose(ours, ref, atol=1e-10)


def test_anti_windup_leaves_limit_at_once():
    # GIVEN an integrator saturated for a long time
    wind = DiscreteTF([0.0, 1.0], [1.0, -1.0], out_min=-1.0, out_max=1.0)
    for _ in range(500):
        wind.update(1.0)
    assert wind.y == 1.0
    # WHEN the error reverses THEN the output leaves the limit on the next step
    assert wind.update(-0.5) == pytest.approx(1.0)  # strictly proper: one-step delay
    assert wind.update(-0.5) == pytest.approx(0.5)


def test_track_replaces_stored_output():
    c = DiscreteTF([1.0, 0.0], [1.0, -1.0])
    c.update(2.0)
    c.track(0.5)          # downstream only applied 0.5
    assert c.update(0.0) == pytest.approx(0.5)


@pytest.mark.parametrize("loop, gain_set", [("pitch", "field"), ("pitch", "designed"),
                                            ("altitude", "field"), ("heading", "designed")])
def test_bumpless_initialize(loop, gain_set):
    c = DiscreteTF.from_tf(ELEVON.controller(loop, gain_set))
    c.initialize(3.0, -2.5)
    first = c.update(3.0)
    second = c.update(3.0)
    assert first == pytest.approx(-2.5)
    # next step moves by no more than an integrator step would
    assert abs(second - first) <= abs(sum(c.num)) * 3.0 + 1e-9


def test_nan_hold_and_raise():
    c = DiscreteTF([1.0, -0.5], [1.0, -1.0])
    y = c.update(1.0)
    assert c.update(float("nan")) == y and c.nan_count == 1
    assert c.update(2.0) == pytest.approx(y + 2.0 - 0.5)
    strict = DiscreteTF([1.0], [1.0], nan_policy="raise", name="C_test")
    with pytest.raises(ValueError, match="C_test: non-finite"):
        strict.update(math.inf)


def test_bad_construction():
    with pytest.raises(ValueError, match="improper"):
        DiscreteTF([1.0, 0.0, 0.0], [1.0, 0.5])
    with pytest.raises(ValueError, match="limits"):
        DiscreteTF([1.0], [1.0], out_min=1.0, out_max=-1.0)
    with pytest.raises(ValueError, match="Tustin"):
        pid(1.0, 0.0, 0.1, 0.1)


def test_pid_forms():
    c = pid(1.0, 2.0, 0.1, 0.1, method="backward")
    assert np.allclose(c.num, [2.2, -3.0, 1.0]) and np.allclose(c.den, [1.0, -1.0, 0.0])
    p = pi(1.0, 2.0, 0.1)  # Tustin: kp + ki T/2 (z+1)/(z-1)
    assert np.allclose(p.num, [1.1, -0.9]) and np.allclose(p.den, [1.0, -1.0])
    d = pd(2.0, 0.5, 0.1, tf_filter_s=0.05)
    assert d.dc_gain() == pytest.approx(2.0)


def test_update_cost_is_small():
    c = DiscreteTF.from_tf(ELEVON.controller("altitude", "field"))
    n = 20000
    t0 = time.perf_counter()
    for i in range(n):
        c.update(0.001 * i)
    per_us = (time.perf_counter() - t0) / n * 1e6
    print(f"DiscreteTF.update (order 2): {per_us:.2f} us")  # reported, not asserted (no timed asserts)
    assert math.isfinite(c.y)
