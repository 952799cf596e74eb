"""Leader-follower formation core: slots, targets, separation, staleness. No sockets.

Each engaged follower k gets, at fleet time t (see :mod:`.tracks`),

    slot_k   = p_L(t) + R(psi_L(t)) c_k
    vel_ff_k = v_L + omega_L x (R c_k) + R dc_k/dt          (clipped to FORM_SPD_MAX)
    yaw_k    = psi_L(t)

with the leader dead-reckoned to t from its last report, ``R`` the yaw
rotation (identity for NED offsets), ``omega_L = (0, 0, yaw rate)`` (the
rotating-frame term keeps outer slots on a turn from lagging) and ``c_k``
the slot offset, which moves toward its commanded value at no more than
FORM_RECFG_M_S (a rate-limited reconfiguration; new slots are assigned to
followers by least total squared travel, scipy's ``linear_sum_assignment``).

The separation rule (:mod:`.separation`, with FORM_MIN_SEP_M + FORM_SEP_BUF_M:
the buffer covers the vehicles' tracking lag behind the planned motion) then
checks every follower's planned motion over FORM_SEP_HORZ_S, ``(vel_ff + FORM_KP * error) * horizon``,
against the leader, the followers not yet engaged, recently lost ones, and
each other. A follower within FORM_CAPTURE_M of its slot whose motion was
accepted is sent the slot itself (kind "track"); any other is sent the
accepted motion as a short trajectory step (kind "approach", or "limited"
when the separation rule changed it; a hold when nothing was acceptable),
so the vehicle flies the motion that was checked rather than its own
approach to a far-away slot.

Leader silent for more than FORM_LDR_TMO_S: every engaged follower holds the
point where it was (kind ``"hold"``) until the leader is heard again.
Follower silent for more than FORM_FOL_TMO_S: dropped (event ``link_lost``),
its slot kept empty (or, with FORM_CLOSE_UP = 1, the others move up);
it stays a fixed obstacle at its last position for 10 timeouts.

Followers the tool takes off form up by height layers (:class:`.formup.FormUp`):
:meth:`FormationCore.takeoff_alt_m` plans them, :attr:`FormationCore.starting`
(set by the caller: followers still in start-up) makes the others wait.
Minimum separation is recorded twice (:class:`.metrics.FormationMetrics`):
among the leader and engaged followers (reset with the flight metrics) and
among *every* vehicle heard (the whole flight, never reset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from mavpilot.formation.formup import FormUp
from mavpilot.formation.metrics import FormationMetrics
from mavpilot.formation.separation import obstacle_segments, plan_separated
from mavpilot.formation.shapes import (FormationError, check_frame, check_offsets, default_params,
                                       ned_to_frame, offsets_to_ned, shape_offsets)
from mavpilot.formation.tracks import FleetClock, FormationHeading, Track, check_vec3
from mavpilot.params import ParamStore

_LOST_OBSTACLE_TIMEOUTS = 10.0  # a lost follower stays an obstacle for this many FORM_FOL_TMO_S


@dataclass(frozen=True, slots=True)
class FollowerCommand:
    """One follower's target at fleet time ``t_s``: NED position (m) about the common
    origin, NED velocity (m/s), yaw (rad, from north). ``kind``: "track" (its slot),
    "approach" (planned motion toward it), "limited" (changed by the separation
    rule), "hold" (leader lost)."""

    sysid: int
    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    yaw_rad: float
    kind: str


class FormationCore:
    """Pure formation logic for one leader and an ordered list of followers.

    Parameters
    ----------
    leader : int
        Leader system id.
    followers : sequence of int
        Follower system ids in priority order (follower 1 first).
    shape : str, optional
        "line", "wedge" or "column" (ignored when ``offsets`` is given).
    offsets : array_like, optional
        Custom slot offsets (n, 3) in metres, one per follower.
    frame : str
        "heading" or "ned" (see :mod:`.shapes`).
    params : ParamStore, optional
        Holds :func:`.shapes.param_defs` (defaults if omitted).
    """

    def __init__(self, leader: int, followers, shape: str = "wedge", offsets=None, frame: str = "heading",
                 params: ParamStore | None = None) -> None:
        followers = [int(f) for f in followers]
        if not followers:
            raise FormationError("a formation needs at least one follower")
        if len(set(followers)) != len(followers) or int(leader) in followers:
            raise FormationError(f"leader {leader} and followers {followers} must be distinct system ids")
        self.p = params if params is not None else default_params()
        self.leader = int(leader)
        self.followers = followers
        self.clock = FleetClock()
        self.tracks = {s: Track(s) for s in [self.leader, *followers]}
        self.metrics = FormationMetrics()
        self.engaged: set[int] = set()
        self.lost: dict[int, float] = {}  # sysid -> fleet time of loss
        self.leader_lost = False
        self._holds: dict[int, np.ndarray] = {}
        self._last_step_s = math.nan
        self.frame = check_frame(frame)
        self.shape, self._custom = shape, None
        self._cur = np.zeros((len(followers), 3))   # current slot offsets, in self.frame
        self._goal = np.zeros((len(followers), 3))  # commanded slot offsets
        self._rate = np.zeros((len(followers), 3))  # d(offset)/dt, m/s, in self.frame
        self._assigned = False
        self.heading = FormationHeading()
        self.starting: set[int] = set()  # followers still in start-up (caller's state machine)
        self.formup = FormUp()
        self.set_formation(shape=shape, offsets=offsets, frame=frame)
        self.p.subscribe(self._on_param, "FORM_")

    def _on_param(self, name: str, _value: float) -> None:
        # Spacing and close-up are live: a parameter set reshapes the formation smoothly.
        if name in ("FORM_SPACING_M", "FORM_CLOSE_UP"):
            self._slots_changed(reassign=name == "FORM_SPACING_M")

    # -- inputs ------------------------------------------------------------------
    def observe(self, sysid: int, t_vehicle_s: float, pos_ned_m, vel_ned_m_s, yaw_rad: float = math.nan,
                yaw_rate_rad_s: float = math.nan) -> None:
        """A position report (NED about the common origin, m and m/s; yaw rad) at the vehicle's time (s)."""
        if sysid not in self.tracks:
            return
        pos, vel = check_vec3("pos_ned_m", pos_ned_m), check_vec3("vel_ned_m_s", vel_ned_m_s)
        tr = self.tracks[sysid]
        t = self.clock.observe(sysid, t_vehicle_s)
        if tr.known and t < tr.t_s:
            return  # reordered packet
        tr.t_s, tr.pos_ned_m, tr.vel_ned_m_s = t, pos, vel
        if math.isfinite(yaw_rad):
            tr.yaw_rad = float(yaw_rad)
        if math.isfinite(yaw_rate_rad_s):
            tr.yaw_rate_rad_s = float(yaw_rate_rad_s)
        if sysid in self.lost:
            del self.lost[sysid]
            self.metrics.add_event(t, sysid, "link_regained")
            self._slots_changed()
        if sysid != self.leader and sysid in self.engaged:
            self._score(sysid, t)

    def observe_attitude(self, sysid: int, t_vehicle_s: float, yaw_rad: float, yaw_rate_rad_s: float) -> None:
        """Heading (rad) and yaw rate (rad/s) report (ATTITUDE) at the vehicle's time (s)."""
        if sysid not in self.tracks or not (math.isfinite(yaw_rad) and math.isfinite(yaw_rate_rad_s)):
            return
        self.clock.observe(sysid, t_vehicle_s)
        tr = self.tracks[sysid]
        tr.yaw_rad, tr.yaw_rate_rad_s = float(yaw_rad), float(yaw_rate_rad_s)

    def observe_truth(self, sysid: int, pos_ned_m, vel_ned_m_s, t_fleet_s: float | None = None) -> None:
        """Simulator truth (SIM_STATE), stamped with the vehicle's latest report time (or
        ``t_fleet_s``: truth of a vehicle whose own reports are not heard, e.g. a cut link)."""
        if sysid not in self.tracks or not self.tracks[sysid].known:
            return
        tr = self.tracks[sysid]
        tr.truth_pos_ned_m = check_vec3("truth pos_ned_m", pos_ned_m)
        tr.truth_vel_ned_m_s = check_vec3("truth vel_ned_m_s", vel_ned_m_s)
        tr.truth_t_s = self.clock.latest_s(sysid) if t_fleet_s is None else float(t_fleet_s)

    # -- form-up (see :mod:`.formup`) ------------------------------------------------
    @property
    def layers(self) -> dict[int, int]:
        """Form-up layer of every follower taken off by the tool."""
        return self.formup.layers

    def ready_for_takeoff(self) -> bool:
        """Layers can be planned (the leader is known), or form-up by layers is off."""
        return self.p["FORM_LAYER_M"] <= 0 or (self.tracks[self.leader].known and math.isfinite(self.clock.now_s))

    def takeoff_alt_m(self, sysid: int) -> float:
        """Take-off height (m above its home) of follower ``sysid``: FORM_TKOFF_ALT plus its layer.

        The first call plans the layers of every follower known then (slots
        as they stand, launch points where the followers are); a follower
        first heard later gets a layer of its own. It then forms up by layer.
        """
        layer_m, fu = self.p["FORM_LAYER_M"], self.formup
        if sysid not in self.followers:
            raise FormationError(f"{sysid} is not a follower of this formation")
        if layer_m > 0 and sysid not in fu.layers and self.ready_for_takeoff():
            if not fu.layers:
                known = [s for s in self.followers if self.tracks[s].known]
                slots, _, _ = self._slots(self.clock.now_s)
                clear_m = self.p["FORM_MIN_SEP_M"] + self.p["FORM_SEP_BUF_M"] + self.p["FORM_CAPTURE_M"]
                text = fu.plan(known, [self.tracks[s].pos_ned_m for s in known],
                               [slots[self.followers.index(s)] for s in known],
                               self.tracks[self.leader].pos_ned_m, clear_m)
                self.metrics.add_event(self.clock.now_s, self.leader, "formup_layers", text)
            fu.add(sysid)
        return self.p["FORM_TKOFF_ALT"] + fu.layers.get(sysid, 0) * layer_m

    def engage(self, sysid: int, on: bool = True) -> None:
        """Mark a follower ready for formation targets (airborne, in its guided mode)."""
        if sysid not in self.followers:
            raise FormationError(f"{sysid} is not a follower of this formation")
        (self.engaged.add if on else self.engaged.discard)(sysid)

    # -- formation changes -------------------------------------------------------
    def set_formation(self, shape: str | None = None, spacing_m: float | None = None, offsets=None,
                      frame: str | None = None) -> None:
        """Change shape, spacing, custom offsets or frame; slots move at FORM_RECFG_M_S."""
        if spacing_m is not None:
            self.p.set("FORM_SPACING_M", float(spacing_m))
        if frame is not None and check_frame(frame) != self.frame:
            if frame == "heading":
                # NED -> heading: the NED offsets are heading offsets for a formation heading of
                # north, so restart the heading there; it then turns toward the leader's at the
                # rate of formation_yaw (a rigid turn, not slots cut across the formation).
                self.heading.restart(0.0, self.clock.now_s)
            else:
                # Heading -> NED: re-express the current offsets so nothing jumps.
                yaw = self.formation_yaw()
                self._cur = ned_to_frame(offsets_to_ned(self._cur, self.frame, yaw), frame, yaw)
            self.frame = frame
        if offsets is not None:
            self._custom = check_offsets(offsets, len(self.followers))
            self.shape = "custom"
        elif shape is not None:
            shape_offsets(shape, 1, 1.0)  # validates the name
            self.shape, self._custom = shape, None
        self._slots_changed(reassign=True)

    def _slots_changed(self, reassign: bool = False) -> None:
        n = len(self.followers)
        close_up = self.p["FORM_CLOSE_UP"] >= 0.5
        members = [i for i, s in enumerate(self.followers) if not (close_up and s in self.lost)]
        if self._custom is not None:
            slots = self._custom if not close_up else self._custom[:len(members)]
        else:
            slots = shape_offsets(self.shape, max(len(members), 1), self.p["FORM_SPACING_M"])
        goal = self._goal.copy() if not reassign else np.zeros((n, 3))
        if not self._assigned:  # the first formation: slot k to follower k, taken at once
            self._goal, self._cur, self._assigned = slots.copy(), slots.copy(), True
            return
        if close_up or reassign:
            idx = np.array(members)
            cost = np.sum((self._cur[idx][:, None, :] - slots[None, : len(idx), :]) ** 2, axis=-1)
            rows, cols = linear_sum_assignment(cost)
            goal[idx[rows]] = slots[cols]
        self._goal = goal

    # -- the control step --------------------------------------------------------
    def due(self) -> bool:
        """True when FORM_RATE_HZ of fleet time has passed since the last step."""
        now = self.clock.now_s
        return math.isfinite(now) and self.tracks[self.leader].known and (
            math.isnan(self._last_step_s) or now - self._last_step_s >= 1.0 / self.p["FORM_RATE_HZ"] - 1e-9)

    def step(self) -> list[FollowerCommand]:
        """Targets for every engaged, live follower at the current fleet time."""
        now = self.clock.now_s
        if not (math.isfinite(now) and self.tracks[self.leader].known):
            return []
        dt = 0.0 if math.isnan(self._last_step_s) else min(max(now - self._last_step_s, 0.0), 1.0)
        self._last_step_s = now
        self._check_links(now)
        self._advance_heading(now)
        self._advance_offsets(dt)
        self.metrics.record_formation_separation(now, self.tracks, [
            s for s, tr in self.tracks.items() if tr.known and s not in self.lost
            and (s == self.leader or s in self.engaged)])
        self.metrics.record_fleet_separation(now, self.tracks, self.p["FORM_FOL_TMO_S"])
        live = [s for s in self.followers if s in self.engaged and s not in self.lost and self.tracks[s].known]
        if not live:
            return []
        if self.leader_lost:
            return [self._hold(s, now) for s in live]
        for s in live:
            self._holds.pop(s, None)
        slot_pos, slot_vel, yaw = self._slots(now)
        idx = [self.followers.index(s) for s in live]
        horizon = self.p["FORM_SEP_HORZ_S"]
        pos = np.array([self.tracks[s].position_at(now) for s in live])
        goal, vel_ff = slot_pos[idx].copy(), slot_vel[idx].copy()
        capture_m = self.p["FORM_CAPTURE_M"]
        for s in self.formup.goals(live, pos, slot_pos[idx], goal, vel_ff, self.starting - set(self.lost),
                                   self.p["FORM_LAYER_M"], capture_m):
            self.metrics.add_event(now, s, "formed", f"from layer {self.layers[s]}")
        move = (vel_ff + self.p["FORM_KP"] * (goal - pos)) * horizon
        norm = np.linalg.norm(move, axis=1, keepdims=True)
        cap = self.p["FORM_SPD_MAX"] * horizon
        move *= np.minimum(1.0, cap / np.maximum(norm, 1e-9))
        sep_m = self.p["FORM_MIN_SEP_M"] + self.p["FORM_SEP_BUF_M"]
        obstacles = obstacle_segments(self.tracks, live, self.lost, now, horizon,
                                      _LOST_OBSTACLE_TIMEOUTS * self.p["FORM_FOL_TMO_S"])
        end, limited = plan_separated(pos, pos + move, sep_m, obstacles, evade_m=min(cap, sep_m))
        out = []
        step_s = 1.0 / self.p["FORM_RATE_HZ"]
        for n, (s, i) in enumerate(zip(live, idx)):
            if s not in self.formup.forming and not limited[n] and np.linalg.norm(slot_pos[i] - pos[n]) <= capture_m:
                # Aim FORM_LEAD_S ahead along the slot's motion: the vehicle's own loops lag a moving target.
                lead_pos = slot_pos[i] + slot_vel[i] * self.p["FORM_LEAD_S"]
                out.append(FollowerCommand(s, now, lead_pos, slot_vel[i], yaw, "track"))
            else:
                # Fly the planned motion itself, so the vehicle moves as the separation check assumed.
                vel = (end[n] - pos[n]) / horizon
                out.append(FollowerCommand(s, now, pos[n] + vel * step_s, vel, yaw,
                                           "limited" if limited[n] else "approach"))
        return out

    def slot_errors_m(self) -> dict[int, float]:
        """Distance (m) of each engaged, live follower from its slot now (reported positions)."""
        now = self.clock.now_s
        if not (math.isfinite(now) and self.tracks[self.leader].known):
            return {}
        slots, _, _ = self._slots(now)
        return {s: float(np.linalg.norm(self.tracks[s].position_at(now) - slots[i]))
                for i, s in enumerate(self.followers)
                if s in self.engaged and s not in self.lost and self.tracks[s].known}

    def slot_targets(self, t_s: float | None = None):
        """(positions (n, 3), velocities (n, 3), yaw) of every slot at fleet time ``t_s``."""
        return self._slots(self.clock.now_s if t_s is None else t_s)

    def _slots(self, t_s: float, truth: bool = False):
        ldr = self.tracks[self.leader]
        yaw = self.formation_yaw(t_s)
        off_ned = offsets_to_ned(self._cur, self.frame, yaw)
        p_l = ldr.position_at(t_s, truth)
        v_l = ldr.truth_vel_ned_m_s if truth and ldr.truth_vel_ned_m_s is not None else ldr.vel_ned_m_s
        vel = np.broadcast_to(v_l, off_ned.shape) + offsets_to_ned(self._rate, self.frame, yaw)
        if self.frame == "heading":
            r = self.heading.rate(ldr)
            vel = vel + np.column_stack([-r * off_ned[:, 1], r * off_ned[:, 0], np.zeros(len(off_ned))])
        norm = np.linalg.norm(vel, axis=1, keepdims=True)
        vel = vel * np.minimum(1.0, self.p["FORM_SPD_MAX"] / np.maximum(norm, 1e-9))
        return p_l + off_ned, vel, yaw

    def formation_yaw(self, t_s: float | None = None) -> float:
        """Formation heading (rad from north) at fleet time ``t_s`` (default now): the frame of
        heading offsets (see :class:`.tracks.FormationHeading`)."""
        return self.heading.at(self.clock.now_s if t_s is None else t_s, self.tracks[self.leader])

    def _advance_heading(self, now: float) -> None:
        ldr = self.tracks[self.leader]
        lim = math.radians(self.p["FORM_YAW_RATE_DS"])
        reach_m = float(np.max(np.linalg.norm(np.vstack([self._cur, self._goal])[:, :2], axis=1)))
        if self.frame == "heading" and reach_m > 1e-6:
            # Turning the formation moves a slot at (leader speed + rate x its reach): keep the
            # outermost within FORM_SPD_MAX, or the followers could not fly their slots.
            spare_m_s = self.p["FORM_SPD_MAX"] - float(np.hypot(*ldr.vel_ned_m_s[:2]))
            lim = min(lim, max(spare_m_s, 0.0) / reach_m)
        self.heading.advance(now, ldr, self.p["FORM_YAW_TC_S"], lim)

    def _advance_offsets(self, dt: float) -> None:
        err = self._goal - self._cur
        norm = np.linalg.norm(err, axis=1, keepdims=True)
        step = self.p["FORM_RECFG_M_S"] * dt
        scale = np.minimum(1.0, step / np.maximum(norm, 1e-12))
        delta = err * scale
        self._cur = self._cur + delta
        self._rate = delta / dt if dt > 0 else np.zeros_like(delta)

    @property
    def offsets(self) -> np.ndarray:
        """Current (interpolated) slot offsets (n, 3), m, in :attr:`frame`."""
        return self._cur.copy()

    @property
    def goal_offsets(self) -> np.ndarray:
        """Commanded slot offsets (n, 3), m, in :attr:`frame`."""
        return self._goal.copy()

    def _hold(self, sysid: int, now: float) -> FollowerCommand:
        if sysid not in self._holds:
            self._holds[sysid] = self.tracks[sysid].position_at(now)
        return FollowerCommand(sysid, now, self._holds[sysid].copy(), np.zeros(3), self.tracks[sysid].yaw_rad
                               if math.isfinite(self.tracks[sysid].yaw_rad) else 0.0, "hold")

    def _check_links(self, now: float) -> None:
        age = self.clock.age_s(self.leader)
        if not self.leader_lost and age > self.p["FORM_LDR_TMO_S"]:
            self.leader_lost = True
            self.metrics.add_event(now, self.leader, "leader_lost", f"silent {age:.1f} s: followers hold")
        elif self.leader_lost and age <= self.p["FORM_LDR_TMO_S"]:
            self.leader_lost = False
            self.metrics.add_event(now, self.leader, "leader_regained")
        for s in self.followers:
            if s in self.lost or not self.tracks[s].known:
                continue
            age = self.clock.age_s(s)
            if age > self.p["FORM_FOL_TMO_S"]:
                self.lost[s] = now
                self._holds.pop(s, None)
                self.metrics.add_event(now, s, "link_lost", f"silent {age:.1f} s: dropped from the formation")
                self._slots_changed()

    # -- metrics -----------------------------------------------------------------
    def _score(self, sysid: int, t_s: float) -> None:
        if self.leader_lost or sysid in self.lost:
            return
        tr, ldr = self.tracks[sysid], self.tracks[self.leader]
        truth = tr.truth_pos_ned_m is not None and ldr.truth_pos_ned_m is not None
        slots, _, _ = self._slots(t_s, truth)
        err = np.linalg.norm(tr.position_at(t_s, truth) - slots[self.followers.index(sysid)])
        self.metrics.add_error(sysid, err, "truth" if truth else "reported")
