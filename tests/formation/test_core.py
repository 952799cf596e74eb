"""Formation core: slots, reconfiguration, staleness, link loss, and a point-mass team."""

import math

import numpy as np
import pytest

from mavpilot.formation.core import FormationCore
from mavpilot.formation.shapes import FormationError, default_params
from mavpilot.formation.tracks import FleetClock

FOLLOWERS = [2, 3, 4, 5]


def _core(**kw):
    core = FormationCore(1, FOLLOWERS, **kw)
    for s in FOLLOWERS:
        core.engage(s)
    return core


def _observe_all(core, t, leader_pos, leader_vel=(0, 0, 0), yaw=0.0, yaw_rate=0.0, followers=None):
    core.observe(1, t, leader_pos, leader_vel, yaw, yaw_rate)
    for s, p in (followers or {}).items():
        core.observe(s, t, p, (0, 0, 0))


def test_slot_targets_follow_leader_heading_with_feed_forward():
    core = _core(shape="column")
    core.p.set("FORM_SPD_MAX", 50.0)
    # leader at (100, 50) heading east at 2 m/s, turning at 0.2 rad/s
    _observe_all(core, 0.0, (100, 50, -10), (0, 2, 0), math.pi / 2, 0.2)
    pos, vel, yaw = core.slot_targets()
    np.testing.assert_allclose(pos[0], [100, 42, -10], atol=1e-9)  # 8 m behind = west
    # rotating-frame term: omega x r = 0.2 * (8 m) pointing north for a point west of a right-turning leader
    np.testing.assert_allclose(vel[0], [0.2 * 8, 2, 0], atol=1e-9)
    assert yaw == pytest.approx(math.pi / 2)


def test_ned_frame_slots_translate_only():
    core = _core(shape="wedge", frame="ned")
    _observe_all(core, 0.0, (0, 0, -10), (1, 0, 0), 2.0, 0.3)
    pos, vel, _ = core.slot_targets()
    np.testing.assert_allclose(pos[0], [-8, 8, -10])
    np.testing.assert_allclose(vel, np.tile([1, 0, 0], (4, 1)))


def test_reconfiguration_is_rate_limited():
    # GIVEN a wedge at 8 m and a 2 m/s reconfiguration rate
    core = _core(shape="wedge")
    start = core.offsets
    core.set_formation(shape="line", spacing_m=6.0)
    goal = core.goal_offsets
    # slots are assigned by least squared travel; the goal is a 6 m line abreast
    np.testing.assert_allclose(np.sort(goal[:, 1]), [-12, -6, 6, 12])
    # WHEN 1 s of vehicle time passes in 10 Hz steps
    for k in range(11):
        _observe_all(core, 0.1 * k, (0, 0, -10), followers={s: (-50.0 * s, 0, -10) for s in FOLLOWERS})
        core.step()
    # THEN no slot moved more than 2 m, and each moved toward its goal
    moved = np.linalg.norm(core.offsets - start, axis=1)
    assert np.all(moved <= 2.0 + 1e-9)
    assert np.all(moved > 1.9)
    assert np.all(np.linalg.norm(core.offsets - goal, axis=1) < np.linalg.norm(start - goal, axis=1))


def test_stale_leader_makes_followers_hold():
    core = _core()
    far = {s: (-40.0 * s, 0, -10) for s in FOLLOWERS}
    _observe_all(core, 0.0, (0, 0, -10), followers=far)
    assert {c.kind for c in core.step()} <= {"track", "approach", "limited"}
    # the leader goes silent; followers keep reporting for 3.5 s of their own time
    for k in range(1, 36):
        for s, p in far.items():
            core.observe(s, 0.1 * k, p, (0, 0, 0))
        cmds = core.step()
    assert core.leader_lost
    assert [c.kind for c in cmds] == ["hold"] * 4
    for c in cmds:
        np.testing.assert_allclose(c.pos_ned_m, far[c.sysid])
        np.testing.assert_allclose(c.vel_ned_m_s, 0)
    assert any(e["event"] == "leader_lost" for e in core.metrics.events)
    # the leader is heard again: tracking resumes
    _observe_all(core, 3.6, (0, 0, -10), followers=far)
    assert all(c.kind != "hold" for c in core.step())


def test_silent_follower_is_dropped_and_others_keep_their_slots():
    core = _core()
    pos = {s: (-40.0 * s, 0, -10) for s in FOLLOWERS}
    for k in range(40):
        t = 0.1 * k
        core.observe(1, t, (0, 0, -10), (0, 0, 0), 0.0, 0.0)
        for s in FOLLOWERS:
            if s != 4 or t < 0.5:  # follower 4 goes silent at 0.5 s
                core.observe(s, t, pos[s], (0, 0, 0))
        cmds = core.step()
    assert 4 in core.lost
    assert sorted(c.sysid for c in cmds) == [2, 3, 5]
    lost = [e for e in core.metrics.events if e["event"] == "link_lost"]
    assert [e["sysid"] for e in lost] == [4] and lost[0]["t_s"] == pytest.approx(3.5, abs=0.11)
    np.testing.assert_allclose(core.goal_offsets[2], [-16, 16, 0])  # the lost one keeps its slot (no close-up)


def test_close_up_moves_followers_into_the_lost_slot():
    core = _core()
    core.p.set("FORM_CLOSE_UP", 1.0)
    for k in range(40):
        t = 0.1 * k
        core.observe(1, t, (0, 0, -10), (0, 0, 0), 0.0, 0.0)
        for s in FOLLOWERS:
            if s != 2 or t < 0.5:
                core.observe(s, t, (-40.0 * s, 0, -10), (0, 0, 0))
        core.step()
    goals = core.goal_offsets[1:]  # followers 3, 4, 5 now fill a 3-slot wedge
    assert sorted(map(tuple, goals)) == sorted(map(tuple, [[-8, 8, 0], [-8, -8, 0], [-16, 16, 0]]))


def test_fleet_clock_aligns_vehicles_and_ages_the_silent_one():
    clock = FleetClock()
    clock.observe(1, 100.0)
    clock.observe(2, 5.0)          # booted later: aligned to 100
    clock.observe(1, 103.0)
    assert clock.age_s(2) == pytest.approx(3.0)
    assert clock.observe(2, 6.0) == pytest.approx(1.0)  # fleet time starts at 0 on the first sample
    clock.observe(2, 0.5)          # rebooted: re-aligned, not aged
    assert clock.age_s(2) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="not finite"):
        clock.observe(1, math.nan)


@pytest.mark.parametrize("kwargs, match", [
    (dict(leader=1, followers=[]), "at least one follower"),
    (dict(leader=1, followers=[2, 2]), "distinct"),
    (dict(leader=2, followers=[2, 3]), "distinct"),
    (dict(leader=1, followers=[2], frame="body"), "offset frame"),
    (dict(leader=1, followers=[2, 3], offsets=[[1, 2, 3]]), "1 offsets given for 2"),
])
def test_bad_construction(kwargs, match):
    with pytest.raises(FormationError, match=match):
        FormationCore(**kwargs)


def test_nan_report_is_rejected():
    core = _core()
    with pytest.raises(ValueError, match="pos_ned_m"):
        core.observe(1, 0.0, (0, math.nan, 0), (0, 0, 0))


# -- a point-mass team -------------------------------------------------------------
def _fly_circle(frame, duration_s=90.0, dt=0.05, score_after_s=30.0):
    """Leader on a 10 m circle at 2 m/s (clockwise, yaw along track); four point-mass
    followers move toward their command with at most 6 m/s. Returns (core, min separation)."""
    core = FormationCore(1, FOLLOWERS, shape="wedge", frame=frame)
    core.p.set("FORM_SPACING_M", 6.0)
    core.p.set("FORM_MIN_SEP_M", 4.0)
    radius_m, speed_m_s = 10.0, 2.0
    omega = speed_m_s / radius_m
    x = {s: np.array([0.0, 6.0 * (s - 1), 0.0]) for s in FOLLOWERS}  # on the ground, 6 m apart in a row
    v = {s: np.zeros(3) for s in FOLLOWERS}
    cmd = {}
    for s in FOLLOWERS:
        core.engage(s)
    min_sep = np.inf
    for k in range(int(duration_s / dt)):
        t = k * dt
        th = omega * t
        p_l = np.array([radius_m * math.sin(th), radius_m * (1 - math.cos(th)), -10.0])
        v_l = speed_m_s * np.array([math.cos(th), math.sin(th), 0.0])
        core.observe(1, t, p_l, v_l, th, omega)
        for s in FOLLOWERS:
            core.observe(s, t, x[s], v[s])
        if core.due():
            cmd = {c.sysid: c for c in core.step()}
        for s, c in cmd.items():
            ref = c.pos_ned_m + c.vel_ned_m_s * (t - c.t_s)
            vel = c.vel_ned_m_s + 1.0 * (ref - x[s])
            n = np.linalg.norm(vel)
            v[s] = vel * min(1.0, 6.0 / n) if n > 0 else vel
            x[s] = x[s] + v[s] * dt
        if t >= score_after_s:
            allp = np.array([p_l] + [x[s] for s in FOLLOWERS])
            d = np.linalg.norm(allp[:, None] - allp[None], axis=-1) + np.eye(5) * 1e9
            min_sep = min(min_sep, d.min())
        if abs(t - score_after_s) < dt / 2:
            core.metrics.reset_flight()
    return core, min_sep


@pytest.mark.parametrize("frame", ["heading", "ned"])
def test_point_mass_wedge_follows_a_10m_circle(frame):
    core, min_sep = _fly_circle(frame)
    summary = core.metrics.summary()
    print(frame, summary["followers"], "min sep", round(min_sep, 2))
    assert set(summary["followers"]) == {"2", "3", "4", "5"}
    for row in summary["followers"].values():
        assert row["rms_m"] < 0.5 and row["max_m"] < 1.0
    assert min_sep >= 4.0
    assert summary["min_separation_m"] >= 4.0


def test_point_mass_takeoff_assembly_keeps_min_separation():
    # followers start in a row east of the leader and cross paths to reach their wedge slots
    core, min_sep = _fly_circle("heading", duration_s=30.0, score_after_s=0.0)
    assert min_sep >= 4.0  # planned with a 1 m buffer for the point mass lagging its plan


def test_formation_heading_turns_at_a_pace_the_outer_slot_can_fly():
    # GIVEN a 6 m wedge (outer slot 17 m from the leader), followers limited to 3 m/s
    params = default_params()
    params.set("FORM_SPACING_M", 6.0)
    params.set("FORM_SPD_MAX", 3.0)
    core = FormationCore(1, FOLLOWERS, shape="wedge", params=params)
    for s in FOLLOWERS:
        core.engage(s)
    _observe_all(core, 0.0, (0, 0, -10), yaw=0.0)
    core.step()
    # WHEN the hovering leader snaps round to east
    for k in range(1, 21):
        _observe_all(core, 0.1 * k, (0, 0, -10), yaw=math.pi / 2)
        core.step()
    # THEN the formation turned at (3 m/s) / (17 m) = 10 deg/s, not at once
    reach_m = math.hypot(12.0, 12.0)
    assert core.formation_yaw() == pytest.approx(2.0 * 3.0 / reach_m, rel=0.06)
    _, vel, _ = core.slot_targets()
    assert np.max(np.linalg.norm(vel, axis=1)) <= 3.0 + 1e-9
    # AND it ends on the leader's heading
    for k in range(21, 200):
        _observe_all(core, 0.1 * k, (0, 0, -10), yaw=math.pi / 2)
        core.step()
    assert core.formation_yaw() == pytest.approx(math.pi / 2, abs=1e-3)
