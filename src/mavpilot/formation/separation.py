"""Minimum-separation rule: a priority-ordered check of planned motions.

Every vehicle's motion over the next look-ahead interval is a straight
segment from where it is now to where its command takes it. Followers are
planned one at a time in priority order (slot order: follower 1 first);
vehicles the tool does not command (the leader, unknown traffic) come
before all of them and are never moved. A follower's segment is accepted
only if, against

- every uncommanded vehicle's segment,
- every higher-priority follower's already accepted segment, and
- every lower-priority follower's *current position*,

the closest approach over the interval (both moving linearly in the same
time, closed form) is at least ``min_sep_m``. Checking against the current
position of the lower-priority ones makes "hold where you are" always
acceptable to them later, so the planning step never fails and, when the
segments are flown as planned, no two vehicles come closer than
``min_sep_m`` at any instant (the invariant the tests check). A blocked
follower tries shorter moves and moves turned by up to 135 degrees (a
side-step or a backing-off turn) and, if asked, evasive moves in eight directions, and takes the
acceptable one that ends closest to its goal. If that would be "hold" while
a turn of 90 degrees or more is acceptable, it takes that turn (to the
right first, as on a road), which breaks head-on and four-way deadlocks
into a roundabout; it holds if nothing else is acceptable.

A pair that is already closer than ``min_sep_m`` (tracking error, a
vehicle appearing) only needs not to get closer, and the lower-priority
vehicle of the pair also gets an escape move straight away from the
intruder: the repulsive correction.
"""

from __future__ import annotations

import math

import numpy as np

_ANGLES_RAD = np.radians([0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0, 135.0, -135.0])
_SCALES = (1.0, 0.75, 0.5, 0.25)
_RING_RAD = np.radians(np.arange(0.0, 360.0, 45.0))


def paired_points(a, b, a_name: str, b_name: str, dist_m: float, dist_name: str) -> tuple[np.ndarray, np.ndarray]:
    """``a``, ``b`` as (n, 3) float arrays, checked: same shape, all finite, and ``dist_m``
    a positive distance; ValueError naming the argument otherwise."""
    a = np.asarray(a, dtype=float).reshape(-1, 3)
    b = np.asarray(b, dtype=float).reshape(-1, 3)
    if a.shape != b.shape:
        raise ValueError(f"{a_name} {a.shape} and {b_name} {b.shape} differ in shape")
    if not (math.isfinite(dist_m) and dist_m > 0):
        raise ValueError(f"{dist_name} must be a positive number of metres, got {dist_m!r}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError(f"{a_name} or {b_name} contain NaN or infinite values")
    return a, b


def closest_approach_m(a0, a1, b0, b1) -> np.ndarray:
    """Smallest distance between points moving linearly a0->a1 and b0->b1 over the same interval.

    Parameters
    ----------
    a0, a1 : array_like, shape (..., 3)
        Start and end of the first motion (m, any common frame); leading
        dimensions broadcast against ``b0``/``b1``.
    b0, b1 : array_like, shape (..., 3)
        Start and end of the second motion.

    Returns
    -------
    numpy.ndarray
        Minimum distance (m) over the interval, shape of the broadcast leading dimensions.
    """
    r0 = np.asarray(a0, float) - np.asarray(b0, float)
    dr = (np.asarray(a1, float) - np.asarray(b1, float)) - r0
    dd = np.sum(dr * dr, axis=-1)
    s = np.where(dd > 1e-12, -np.sum(r0 * dr, axis=-1) / np.where(dd > 1e-12, dd, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)[..., None]
    return np.linalg.norm(r0 + s * dr, axis=-1)


def _candidates(p: np.ndarray, goal: np.ndarray, escape: np.ndarray | None, ring_m: float):
    """End points to try and whether each is a side-step: the goal, shorter and turned
    moves, a ring of evasive moves, an escape move, and hold (last)."""
    d = goal - p
    out, side = [goal], [False]
    if np.linalg.norm(d) > 1e-9:
        for ang in _ANGLES_RAD:
            c, s = math.cos(ang), math.sin(ang)
            rot = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])
            for k in _SCALES:
                if ang == 0.0 and k == 1.0:
                    continue
                out.append(p + k * rot)
                side.append(abs(ang) > 1.5 and k >= 0.5)
    if ring_m > 0:
        for ang in _RING_RAD:
            for k in (1.0, 0.5):
                out.append(p + k * ring_m * np.array([math.cos(ang), math.sin(ang), 0.0]))
                side.append(False)
    if escape is not None:
        out.append(p + escape)
        side.append(False)
    out.append(p.copy())  # hold
    side.append(False)
    return np.array(out), np.array(side)


def obstacle_segments(tracks: dict, skip, lost: dict, t_s: float, horizon_s: float,
                      lost_keep_s: float) -> np.ndarray:
    """Obstacles (m, 2, 3) for :func:`plan_separated` from the vehicles' tracks at fleet time ``t_s``.

    Every known track (``tracks``: sysid -> :class:`.tracks.Track`) not in
    ``skip`` moves as reported over ``horizon_s`` (s); one in ``lost``
    (sysid -> fleet time of loss, s) stays fixed at its last report for
    ``lost_keep_s`` after the loss and is then forgotten.
    """
    obs = []
    for s, tr in tracks.items():
        if s in skip or not tr.known:
            continue
        if s in lost:
            if t_s - lost[s] <= lost_keep_s:
                obs.append((tr.pos_ned_m, tr.pos_ned_m))
        else:
            p = tr.position_at(t_s)
            obs.append((p, p + tr.vel_ned_m_s * horizon_s))
    return np.array(obs).reshape(-1, 2, 3)


def plan_separated(pos_m, goal_m, min_sep_m: float, obstacles_m=None, evade_m: float = 0.0):
    """Adjust planned end points so that no two motions come closer than ``min_sep_m``.

    Parameters
    ----------
    pos_m : array_like, shape (n, 3)
        Current positions of the commanded followers (NED, m), in priority order.
    goal_m : array_like, shape (n, 3)
        Desired end points of their motions over the look-ahead interval.
    min_sep_m : float
        Minimum separation (m), > 0.
    obstacles_m : array_like, shape (m, 2, 3), optional
        Start and end points of uncommanded vehicles' motions (the leader).
    evade_m : float
        Length (m) of the evasive moves tried in eight horizontal directions
        when the goal is not acceptable (0: none; a hovering follower then
        cannot make way for a moving leader).

    Returns
    -------
    end_m : numpy.ndarray, shape (n, 3)
        Accepted end points.
    limited : numpy.ndarray of bool, shape (n,)
        True where the end point is not the goal (held, shortened or turned).
    """
    pos, goal = paired_points(pos_m, goal_m, "pos_m", "goal_m", min_sep_m, "min_sep_m")
    obs = np.zeros((0, 2, 3)) if obstacles_m is None else np.asarray(obstacles_m, float).reshape(-1, 2, 3)
    n = pos.shape[0]
    end = pos.copy()
    limited = np.zeros(n, dtype=bool)
    for i in range(n):
        # Other motions, as (start, end) pairs: obstacles, accepted higher ones, lower ones holding.
        others0 = np.vstack([obs[:, 0], pos[:i], pos[i + 1:]])
        others1 = np.vstack([obs[:, 1], end[:i], pos[i + 1:]])
        cur = others0
        d_now = np.linalg.norm(cur - pos[i], axis=1)
        need = np.minimum(min_sep_m, d_now) - 1e-9  # already too close: only do not get closer
        escape = None
        if len(d_now) and d_now.min() < min_sep_m:
            j = int(np.argmin(d_now))
            away = pos[i] - cur[j]
            norm = np.linalg.norm(away)
            away = away / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
            escape = away * max(float(np.linalg.norm(goal[i] - pos[i])), min_sep_m - d_now[j])
        cand, side = _candidates(pos[i], goal[i], escape, evade_m)
        if len(others0) == 0:
            end[i] = goal[i]
            continue
        clear = closest_approach_m(pos[i][None, None, :], cand[:, None, :], others0[None], others1[None])
        ok = np.all(clear >= need[None, :], axis=1)
        if ok.any():
            dist = np.linalg.norm(cand - goal[i], axis=1)
            k = int(np.flatnonzero(ok)[np.argmin(dist[ok])])
            if k == len(cand) - 1 and np.any(ok & side):
                # Holding makes no progress (head-on): side-step, right first, to break the tie.
                k = int(np.flatnonzero(ok & side)[0])
        else:
            # Nothing keeps every pair apart (a higher-priority vehicle is moving in): maximise margin.
            k = int(np.argmax(np.min(clear - need[None, :], axis=1)))
        end[i] = cand[k]
        limited[i] = k != 0
    return end, limited
