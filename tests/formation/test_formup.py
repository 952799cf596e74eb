"""Form-up by height layers: path conflicts, layer plan, a lagging point-mass team from the ground."""

import math

import numpy as np
import pytest

from mavpilot.formation.core import FormationCore
from mavpilot.formation.formup import max_leader_speed_m_s, plan_layers, segment_distance_2d_m
from mavpilot.formation.shapes import shape_offsets

FOLLOWERS = [2, 3, 4, 5]


def test_segment_distance_crossing_parallel_and_end_point():
    assert segment_distance_2d_m((0, 0, 0), (10, 0, 0), (5, -5, 0), (5, 5, 0)) == 0.0
    assert segment_distance_2d_m((0, 0, 0), (10, 0, 0), (0, 3, -7), (10, 3, 9)) == pytest.approx(3.0)
    assert segment_distance_2d_m((0, 0, 0), (10, 0, 0), (13, 4, 0), (20, 4, 0)) == pytest.approx(5.0)


def test_layers_of_the_sitl_launch_line():
    # GIVEN the SITL team: leader at 0, followers 5, 10, 15, 20 m east; a 6 m NED wedge behind the leader
    launch = np.array([[0.0, 5.0 * k, 0.0] for k in range(1, 5)])
    slots = shape_offsets("wedge", 4, 6.0)
    layers = plan_layers(launch, slots, np.zeros(3), clear_m=7.0)
    # THEN 2 passes 5 m from the leader (layer 1), 3 crosses 2 and the leader (2), 4 crosses only 3 (0),
    # 5 crosses everyone (3)
    assert layers.tolist() == [1, 2, 0, 3]
    # AND no two conflicting paths share a layer
    for i in range(4):
        for j in range(i):
            if segment_distance_2d_m(launch[i], slots[i], launch[j], slots[j]) < 7.0:
                assert layers[i] != layers[j]


def test_plan_layers_rejects_bad_input():
    with pytest.raises(ValueError, match="clear_m"):
        plan_layers(np.zeros((1, 3)), np.zeros((1, 3)), None, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        plan_layers(np.full((1, 3), np.nan), np.zeros((1, 3)), None, 5.0)


def test_max_leader_speed_keeps_the_outer_slot_within_the_follower_limit():
    off = shape_offsets("wedge", 4, 6.0)  # outer slots (-12, +-12): 25.06 m from the far centre
    v = max_leader_speed_m_s(off, 10.0, 2.5)
    assert v == pytest.approx(2.5 * 10.0 / math.hypot(12.0, 22.0), rel=1e-9)
    # a point on the circle, turning about its centre at v / R, flies v * r / R: check it numerically
    for side in (1.0, -1.0):
        r = np.hypot(off[:, 0], off[:, 1] - side * 10.0)
        assert np.max(v * r / 10.0) <= 2.5 + 1e-9


def _form_up(layer_m: float, tau_s: float = 1.7, duration_s: float = 150.0, dt: float = 0.05):
    """Leader hovering at 10 m; followers on the ground 5 m apart east of it, climbing at 1 m/s
    to their take-off heights, then engaged. Each point mass follows its command through a
    first-order velocity lag ``tau_s`` (the helicopter coasts past a planned stop), at most 3 m/s.
    Returns (core, whole-flight min separation over all five, seconds until all formed)."""
    core = FormationCore(1, FOLLOWERS, shape="wedge", frame="ned")
    for name, value in (("FORM_SPACING_M", 6.0), ("FORM_MIN_SEP_M", 4.0), ("FORM_SPD_MAX", 1.5),
                        ("FORM_SEP_HORZ_S", 3.0), ("FORM_LAYER_M", layer_m)):
        core.p.set(name, value)
    p_l = np.array([0.0, 0.0, -10.0])
    x = {s: np.array([0.0, 5.0 * (s - 1), 0.0]) for s in FOLLOWERS}
    v = {s: np.zeros(3) for s in FOLLOWERS}
    core.observe(1, 0.0, p_l, np.zeros(3), 0.0, 0.0)
    for s in FOLLOWERS:
        core.observe(s, 0.0, x[s], v[s])
    alt = {s: core.takeoff_alt_m(s) for s in FOLLOWERS}
    cmd, min_sep, formed_s = {}, np.inf, math.nan
    for k in range(int(duration_s / dt)):
        t = k * dt
        core.starting = {s for s in FOLLOWERS if s not in core.engaged}
        core.observe(1, t, p_l, np.zeros(3), 0.0, 0.0)
        for s in FOLLOWERS:
            core.observe(s, t, x[s], v[s])
            if s not in core.engaged and -x[s][2] >= alt[s] - 0.05:
                core.engage(s)
        if core.due():
            cmd = {c.sysid: c for c in core.step()}
        for s in FOLLOWERS:
            if s in core.engaged and s in cmd:
                c = cmd[s]
                want = c.vel_ned_m_s + 1.0 * (c.pos_ned_m + c.vel_ned_m_s * (t - c.t_s) - x[s])
            else:
                want = np.array([0.0, 0.0, -1.0 if -x[s][2] < alt[s] else 0.0])
            n = np.linalg.norm(want)
            want = want * min(1.0, 3.0 / n) if n > 0 else want
            v[s] = v[s] + (want - v[s]) * dt / tau_s
            x[s] = x[s] + v[s] * dt
        allp = np.array([p_l] + [x[s] for s in FOLLOWERS])
        d = np.linalg.norm(allp[:, None] - allp[None], axis=-1) + np.eye(5) * 1e9
        min_sep = min(min_sep, d.min())
        if math.isnan(formed_s) and len(core.engaged) == 4 and max(core.slot_errors_m().values()) < 1.0:
            formed_s = t
    return core, min_sep, formed_s


def test_lagging_team_forms_up_from_the_launch_line_keeping_min_separation():
    core, min_sep, formed_s = _form_up(layer_m=6.0)
    print("layers", core.layers, "min sep", round(min_sep, 2), "formed at", formed_s)
    assert core.layers == {2: 1, 3: 2, 4: 0, 5: 3}
    assert formed_s < 120.0
    assert min_sep >= 4.0
    # the core's own whole-flight record (every vehicle, from the first report) agrees with the truth here
    assert core.metrics.summary()["flight_min_separation_m"] == pytest.approx(min_sep, abs=0.3)
    assert not core.formup.forming and {e["sysid"] for e in core.metrics.events if e["event"] == "formed"} == set(FOLLOWERS)
