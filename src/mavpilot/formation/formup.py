"""Form-up from the ground: climb to staggered heights, wait for the team, translate, descend.

Followers launched in a row must often cross each other (and the leader) to
reach their slots. The separation planner of :mod:`.separation` keeps the
*planned* motions apart, but a vehicle with a slow velocity loop coasts past
a planned stop (the mavpilot helicopter by 1-2 m), which brought forming-up
followers to 3.2-4.7 m of each other. Form-up therefore removes the crossings
in height:

1. layers: before the first take-off, every follower's straight horizontal
   path (launch point -> slot, as the slots stand then) is compared with the
   others' and with the leader's position; two paths closer than
   ``clear_m`` conflict. A greedy colouring in priority order gives each
   follower the lowest layer no conflicting follower already has (layer 0,
   the slot height, only if its path also clears the leader). Layer ``l``
   flies ``l * FORM_LAYER_M`` above the slot height, and the follower's
   take-off goes straight to it;
2. wait: an engaged follower holds its launch column while any follower is
   still starting up (mode, arm, take-off, climb), so nobody translates
   across a column that someone is climbing through;
3. translate at its layer to above its slot, then descend into it (within
   FORM_CAPTURE_M horizontally); within FORM_CAPTURE_M of the slot in 3-D it
   is formed and flies the normal formation law from then on.

Conflicting paths are then at least FORM_LAYER_M apart vertically, whatever
the horizontal tracking does; the separation planner still checks every
move in 3-D (descents and climbs included). Followers the tool did not take
off (``--no-takeoff``) never form up this way. Form-up is a start-up rule:
later formation changes are left to the planner.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.formation.separation import closest_approach_m, paired_points


def _cross_2d(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def segment_distance_2d_m(a0, a1, b0, b1) -> float:
    """Smallest horizontal distance (m) between segments a0-a1 and b0-b1 (NED, only N and E used)."""
    a0, a1, b0, b1 = (np.array([*np.asarray(v, float)[:2], 0.0]) for v in (a0, a1, b0, b1))
    da, db = a1 - a0, b1 - b0
    d1, d2 = _cross_2d(da, b0 - a0), _cross_2d(da, b1 - a0)
    d3, d4 = _cross_2d(db, a0 - b0), _cross_2d(db, a1 - b0)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0  # proper crossing
    # Otherwise the closest pair involves an end point: point-to-segment distances (a still point
    # against a moving one is the closest approach of a0->a0 and b0->b1).
    return float(min(closest_approach_m(a0, a0, b0, b1), closest_approach_m(a1, a1, b0, b1),
                     closest_approach_m(b0, b0, a0, a1), closest_approach_m(b1, b1, a0, a1)))


def plan_layers(launch_ned_m, slot_ned_m, leader_ned_m, clear_m: float) -> np.ndarray:
    """Layer index (0 = slot height) of each follower, in priority order.

    Parameters
    ----------
    launch_ned_m, slot_ned_m : array_like, shape (n, 3)
        Where each follower starts and the slot it flies to (NED, m; only N and E used).
    leader_ned_m : array_like, shape (3,) or None
        The leader's position; a path closer than ``clear_m`` to it is not flown at slot height.
    clear_m : float
        Paths closer than this (m) conflict.

    Returns
    -------
    numpy.ndarray of int, shape (n,)
    """
    launch, slots = paired_points(launch_ned_m, slot_ned_m, "launch_ned_m", "slot_ned_m", clear_m, "clear_m")
    layers = np.zeros(len(launch), dtype=int)
    for i in range(len(launch)):
        taken = set()
        if leader_ned_m is not None:
            ldr = np.asarray(leader_ned_m, float)
            if segment_distance_2d_m(launch[i], slots[i], ldr, ldr) < clear_m:
                taken.add(0)
        for j in range(i):
            if segment_distance_2d_m(launch[i], slots[i], launch[j], slots[j]) < clear_m:
                taken.add(int(layers[j]))
        layers[i] = min(set(range(len(launch) + 1)) - taken)
    return layers


def formup_goal(pos_ned_m: np.ndarray, slot_ned_m: np.ndarray, layer: int, layer_m: float, wait: bool,
                capture_m: float) -> tuple[np.ndarray, bool]:
    """(goal NED position, moving?) of a forming-up follower; see the module docstring.

    ``wait``: some follower is still starting up, so hold the launch column (at the layer height).
    """
    transit = np.array([slot_ned_m[0], slot_ned_m[1], slot_ned_m[2] - layer * layer_m])
    if wait:
        return np.array([pos_ned_m[0], pos_ned_m[1], transit[2]]), False
    if np.hypot(*(slot_ned_m[:2] - pos_ned_m[:2])) > capture_m:
        return transit, True
    return np.asarray(slot_ned_m, float).copy(), True


class FormUp:
    """Form-up state of one formation: each follower's layer, who is still forming.

    :class:`.core.FormationCore` owns one; it plans the layers at the first
    take-off height asked for (:meth:`plan`) and applies :meth:`goals` to the
    engaged followers each step.

    Attributes
    ----------
    layers : dict of int to int
        Form-up layer of every follower taken off by the tool.
    forming : set of int
        Of those, the ones not yet formed (within FORM_CAPTURE_M of their slot once).
    """

    __slots__ = ("layers", "forming")

    def __init__(self) -> None:
        self.layers: dict[int, int] = {}
        self.forming: set[int] = set()

    def plan(self, sysids, launch_ned_m, slot_ned_m, leader_ned_m, clear_m: float) -> str:
        """Layers of ``sysids`` (see :func:`plan_layers`), all forming from now; returns the event text."""
        self.layers.update({s: int(k) for s, k in zip(sysids, plan_layers(launch_ned_m, slot_ned_m,
                                                                           leader_ned_m, clear_m))})
        self.forming.update(sysids)
        return ", ".join(f"{s}:{k}" for s, k in self.layers.items())

    def add(self, sysid: int) -> None:
        """A follower first heard after the plan: a layer of its own, above all others."""
        if sysid not in self.layers:
            self.layers[sysid] = max(self.layers.values(), default=-1) + 1
            self.forming.add(sysid)

    def goals(self, live, pos_ned_m: np.ndarray, slot_ned_m: np.ndarray, goal_ned_m: np.ndarray,
              vel_ff_ned_m_s: np.ndarray, starting, layer_m: float, capture_m: float) -> list[int]:
        """Replace, in place, the goal and velocity feed-forward of the forming followers in ``live``.

        Rows of the (k, 3) arrays follow ``live``: reported position, slot,
        goal (the slot on entry) and feed-forward (NED, m and m/s);
        ``starting``: live followers still in start-up (while any is, the
        others hold their launch column). Returns the followers formed in
        this step (no longer forming).
        """
        wait = bool(starting)
        formed = []
        for n, s in enumerate(live):
            if s in self.forming:
                goal_ned_m[n], moving = formup_goal(pos_ned_m[n], goal_ned_m[n], self.layers[s], layer_m,
                                                    wait, capture_m)
                vel_ff_ned_m_s[n] *= moving
                if np.linalg.norm(slot_ned_m[n] - pos_ned_m[n]) <= capture_m:
                    self.forming.discard(s)
                    formed.append(s)
        return formed


def max_leader_speed_m_s(offsets_m, radius_m: float, follower_speed_m_s: float) -> float:
    """Fastest leader speed (m/s) on a circle of ``radius_m`` that keeps every heading-frame slot
    at or below ``follower_speed_m_s``.

    A rigid heading-frame formation turns about the circle's centre with the
    leader's rate v / R, so a slot at distance r from the centre moves at
    v * r / R: the outermost slot sets the limit, either turn direction.
    """
    off = np.asarray(offsets_m, float).reshape(-1, 3)
    if not (math.isfinite(radius_m) and radius_m > 0 and math.isfinite(follower_speed_m_s)
            and follower_speed_m_s > 0):
        raise ValueError(f"radius_m {radius_m!r} and follower_speed_m_s {follower_speed_m_s!r} must be > 0")
    # Centre at +-R to the leader's right (heading frame); the slot farthest from either centre.
    r_m = max(float(np.max(np.hypot(off[:, 0], off[:, 1] - side * radius_m))) for side in (1.0, -1.0))
    return follower_speed_m_s * radius_m / max(r_m, radius_m)
