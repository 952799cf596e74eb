"""Minimum-separation rule: closest approach and the priority planner."""

import itertools

import numpy as np
import pytest

from mavpilot.formation.separation import closest_approach_m, plan_separated


def test_closest_approach_matches_dense_sampling():
    rng = np.random.default_rng(np.random.SeedSequence(7))
    for _ in range(50):
        a0, a1, b0, b1 = rng.uniform(-10, 10, (4, 3))
        s = np.linspace(0, 1, 20001)[:, None]
        brute = np.min(np.linalg.norm((a0 + s * (a1 - a0)) - (b0 + s * (b1 - b0)), axis=1))
        assert closest_approach_m(a0, a1, b0, b1) == pytest.approx(brute, abs=1e-3)


def _fly(start, goal, min_sep, step_m, obstacle=None, n_steps=200):
    """Execute planned segments exactly; return (min pair approach, final positions)."""
    pos = np.array(start, float)
    goal = np.array(goal, float)
    worst = np.inf
    for k in range(n_steps):
        d = goal - pos
        n = np.linalg.norm(d, axis=1, keepdims=True)
        want = pos + d * np.minimum(1.0, step_m / np.maximum(n, 1e-9))
        obs = None
        if obstacle is not None:
            o0, o1 = obstacle(k), obstacle(k + 1)
            obs = np.array([[o0, o1]])
        end, _ = plan_separated(pos, want, min_sep, obs, evade_m=step_m)
        for i, j in itertools.combinations(range(len(pos)), 2):
            worst = min(worst, float(closest_approach_m(pos[i], end[i], pos[j], end[j])))
        if obs is not None:
            for i in range(len(pos)):
                worst = min(worst, float(closest_approach_m(pos[i], end[i], obs[0, 0], obs[0, 1])))
        pos = end
    return worst, pos


def test_crossing_swap_keeps_min_separation_and_completes():
    # GIVEN four vehicles on a cross that must swap places through the centre
    start = [[20, 0, -10], [-20, 0, -10], [0, 20, -10], [0, -20, -10]]
    goal = [[-20, 0, -10], [20, 0, -10], [0, -20, -10], [0, 20, -10]]
    # WHEN they fly the planned segments exactly
    worst, final = _fly(start, goal, min_sep=4.0, step_m=1.0)
    # THEN no two predicted motions ever come closer than min_sep, and all arrive
    assert worst >= 4.0 - 1e-6
    np.testing.assert_allclose(final, goal, atol=1e-6)


def test_head_on_pair_side_steps_instead_of_deadlocking():
    worst, final = _fly([[10, 0, 0], [-10, 0, 0]], [[-10, 0, 0], [10, 0, 0]], min_sep=3.0, step_m=0.5)
    assert worst >= 3.0 - 1e-6
    np.testing.assert_allclose(final, [[-10, 0, 0], [10, 0, 0]], atol=1e-6)


def test_uncommanded_leader_crossing_the_formation_is_avoided():
    # The leader flies east through a line of three hovering followers; they must make way.
    line = [[0, -15, 0], [5, -15, 0], [-5, -15, 0]]
    leader = lambda k: np.array([0.0, -40.0 + 0.5 * k, 0.0])  # noqa: E731
    worst, _ = _fly(line, line, min_sep=4.0, step_m=1.0, obstacle=leader, n_steps=160)
    assert worst >= 4.0 - 1e-6


def test_unblocked_goals_pass_through_unchanged():
    pos = np.array([[0, 0, 0], [0, 20, 0]], float)
    want = pos + [1, 0, 0]
    end, limited = plan_separated(pos, want, 4.0)
    np.testing.assert_allclose(end, want)
    assert not limited.any()


def test_pair_already_too_close_does_not_get_closer():
    pos = np.array([[0, 0, 0], [0, 2, 0]], float)  # 2 m apart, min 4 m
    want = np.array([[0, 0, 0], [0, 0, 0]], float)   # the second wants to move onto the first
    end, limited = plan_separated(pos, want, 4.0)
    assert limited[1]
    assert np.linalg.norm(end[1] - end[0]) >= 2.0


@pytest.mark.parametrize("kwargs, match", [
    (dict(pos_m=[[0, 0, 0]], goal_m=[[0, 0, 0]], min_sep_m=0.0), "min_sep_m"),
    (dict(pos_m=[[0, 0, np.nan]], goal_m=[[0, 0, 0]], min_sep_m=1.0), "NaN"),
    (dict(pos_m=[[0, 0, 0]], goal_m=[[0, 0, 0], [1, 1, 1]], min_sep_m=1.0), "shape"),
])
def test_bad_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        plan_separated(**kwargs)
