"""The formation over MAVLink: track every vehicle, bring followers up, stream guided targets.

Works with any autopilot that flies SET_POSITION_TARGET_GLOBAL_INT in its
guided mode: ArduPilot (mode GUIDED, number from pymavlink's mode table for
the heartbeat's vehicle type) and PX4 (OFFBOARD; that path is written to
PX4's documented order but not yet flown). Followers, per autopilot:

- ArduPilot: GUIDED -> arm -> MAV_CMD_NAV_TAKEOFF (if on the ground) -> climb -> formation
- PX4: arm -> MAV_CMD_NAV_TAKEOFF -> climb -> setpoints streaming + OFFBOARD -> formation

The take-off height is the follower's form-up layer (:mod:`.formup`), and
the take-off waits until the leader is heard (the layers need its position).
:meth:`FormationController.land` ends the flight: followers to LAND (then
released), scored for separation until they are down.

Targets go at FORM_RATE_HZ of *vehicle* time (the fleet clock of
:mod:`.tracks`) as SET_POSITION_TARGET_GLOBAL_INT, frame
GLOBAL_RELATIVE_ALT_INT (altitude above that follower's own home),
position + velocity + yaw, to each follower's sysid / compid 1. The leader is
never commanded (except :meth:`FormationController.start_leader_mission`).
A follower that leaves its guided mode or disarms (a pilot, a failsafe) is
released and not fought over. Positions are GLOBAL_POSITION_INT (LOCAL_POSITION_NED
is about each vehicle's own origin, which differ between vehicles); heading
and yaw rate are ATTITUDE; truth for scoring is SIM_STATE with ``lat_int``.

The tool is a client, so two things use the wall clock: command retries
(every 0.5 s, as MAVSDK does) and the 1 Hz GCS heartbeat, which arms the
vehicles' own GCS-link failsafe (a follower whose link is lost fails safe by
itself). Every control decision and staleness test runs on vehicle time.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.formation.core import FollowerCommand, FormationCore
from mavpilot.formation.link import MavRouter, VehicleLink
from mavpilot.formation.shapes import default_params
from mavpilot.navigation.geodesy import GeoOrigin, lla_to_ned, ned_to_lla
from mavpilot.params import ParamStore

_M = mavlink2
_RETRY_WALL_S = 0.5
_MAX_TRIES = 40
_TYPE_MASK = (_M.POSITION_TARGET_TYPEMASK_AX_IGNORE | _M.POSITION_TARGET_TYPEMASK_AY_IGNORE
              | _M.POSITION_TARGET_TYPEMASK_AZ_IGNORE | _M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
_SEQ_ARDUPILOT = ("mode", "arm", "takeoff", "climb", "formation")
_SEQ_PX4 = ("arm", "takeoff", "climb", "mode", "formation")
_MAX_FALLBACKS = 5
_STARTING = ("wait", "mode", "arm", "takeoff", "climb")
_AIRBORNE = (_M.MAV_LANDED_STATE_TAKEOFF, _M.MAV_LANDED_STATE_IN_AIR)


class FormationController:
    """Leader-follower formation over one MAVLink endpoint carrying every vehicle.

    Parameters
    ----------
    connect : str
        Address(es), comma separated: ``udpin:0.0.0.0:14550`` (default SITL
        team port), ``tcp:HOST:PORT``, ``udpout:HOST:PORT``...
    leader, followers : int, sequence of int
        System ids; followers in priority order.
    shape, offsets, frame :
        As :class:`.core.FormationCore`.
    spacing_m, min_sep_m : float, optional
        Override FORM_SPACING_M / FORM_MIN_SEP_M.
    params : ParamStore, optional
        Holds :func:`.shapes.param_defs`.
    takeoff : bool
        Bring followers up (guided mode, arm, take off) if they are not.
    log : callable, optional
        Called with one line of text per event.
    """

    def __init__(self, connect: str, leader: int, followers, shape: str = "wedge", offsets=None,
                 frame: str = "heading", spacing_m: float | None = None, min_sep_m: float | None = None,
                 params: ParamStore | None = None, takeoff: bool = True, log=None) -> None:
        self.p = params if params is not None else default_params()
        if spacing_m is not None:
            self.p.set("FORM_SPACING_M", float(spacing_m))
        if min_sep_m is not None:
            self.p.set("FORM_MIN_SEP_M", float(min_sep_m))
        self.core = FormationCore(leader, followers, shape=shape, offsets=offsets, frame=frame, params=self.p)
        self.router = MavRouter(connect)
        self.vehicles = {s: VehicleLink(s) for s in [int(leader), *self.core.followers]}
        self.takeoff = bool(takeoff)
        self.origin: GeoOrigin | None = None
        self.log = log or (lambda line: None)
        self.setpoints_sent = 0
        self._next_hb_wall_s = 0.0
        self._events_logged = 0
        self._start_fleet_s = math.nan

    # -- API ---------------------------------------------------------------------
    def set_formation(self, shape=None, spacing_m=None, offsets=None, frame=None) -> None:
        """Change shape / spacing / offsets / frame at run time (slots move at FORM_RECFG_M_S)."""
        self.core.set_formation(shape=shape, spacing_m=spacing_m, offsets=offsets, frame=frame)
        self.core.metrics.add_event(self.now_s, self.core.leader, "reconfigure",
                                    f"{self.core.shape} spacing {self.p['FORM_SPACING_M']:g} m, {self.core.frame}")

    def cut_link(self, sysid: int) -> None:
        """Simulate a lost radio link to one vehicle: drop its traffic both ways."""
        self.router.cut(sysid)

    def restore_link(self, sysid: int) -> None:
        self.router.restore(sysid)

    def land(self, sysids=None) -> None:
        """Send followers (default: every one in formation) to LAND; they are released from then on."""
        for s in self.in_formation() if sysids is None else [int(x) for x in sysids]:
            v = self.vehicles[s]
            if s in self.core.followers and v.phase != "released":
                self.core.engage(s, False)
                self._set_phase(v, "land")

    def landed(self) -> list[int]:
        """Vehicles seen disarmed after having been armed (landed and auto-disarmed)."""
        return sorted(s for s, v in self.vehicles.items() if v.was_armed and not v.armed)

    def reset_metrics(self) -> None:
        """Score from now on (call once the formation has assembled)."""
        self.core.metrics.reset_flight()

    def start_leader_mission(self) -> None:
        """MAV_CMD_MISSION_START to the leader (the only command it ever gets)."""
        self._command(self.core.leader, _M.MAV_CMD_MISSION_START, 0, 0)

    @property
    def now_s(self) -> float:
        """Fleet (vehicle) time, s."""
        return self.core.clock.now_s

    def phases(self) -> dict[int, str]:
        return {s: v.phase for s, v in self.vehicles.items() if s != self.core.leader}

    def in_formation(self) -> list[int]:
        """Followers engaged and live."""
        return [s for s in self.core.followers if s in self.core.engaged and s not in self.core.lost]

    def summary(self) -> dict:
        """Metrics (see :class:`.metrics.FormationMetrics`) plus phases and counters."""
        out = self.core.metrics.summary()
        out.update({"phases": {str(k): v for k, v in self.phases().items()},
                    "lost": sorted(self.core.lost), "setpoints_sent": self.setpoints_sent,
                    "flight_s": None if math.isnan(self._start_fleet_s) else round(self.now_s - self._start_fleet_s, 2),
                    "shape": self.core.shape, "frame": self.core.frame,
                    "spacing_m": self.p["FORM_SPACING_M"], "min_sep_m": self.p["FORM_MIN_SEP_M"]})
        return out

    def run(self, duration_s: float | None = None, wall_timeout_s: float = 600.0, until=None,
            pump=None) -> dict:
        """Poll until ``duration_s`` of vehicle time has passed (from the first message),
        ``until(self)`` is true, or the wall-clock backstop expires; returns :meth:`summary`.

        ``pump()``, if given, is called every loop (e.g. another link's reader
        that ``until`` looks at, so both run in one thread)."""
        wall_end = time.monotonic() + wall_timeout_s
        start = self.now_s
        while time.monotonic() < wall_end:
            self.poll(0.01)
            if pump is not None:
                pump()
            if math.isnan(start):
                start = self.now_s
            if duration_s is not None and math.isfinite(start) and self.now_s - start >= duration_s:
                break
            if until is not None and until(self):
                break
        return self.summary()

    def close(self) -> None:
        self.router.close()

    # -- the loop ----------------------------------------------------------------
    def poll(self, timeout_s: float = 0.01) -> None:
        """Handle what arrived, advance the followers' start-up, send due targets."""
        for msg in self.router.poll(timeout_s):
            sid = msg.get_srcSystem()
            if sid in self.vehicles and msg.get_srcComponent() == 1:
                self._handle(self.vehicles[sid], msg)
        for msg in self.router.take_cut_truth():  # truth only, stamped on arrival: its clock is not heard
            if msg.get_srcSystem() in self.vehicles and self.origin is not None and (msg.lat_int or msg.lon_int):
                try:
                    self.core.observe_truth(msg.get_srcSystem(), lla_to_ned(
                        msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt, self.origin), [msg.vn, msg.ve, msg.vd],
                        t_fleet_s=self.now_s)
                except ValueError:
                    pass
        wall = time.monotonic()
        if wall >= self._next_hb_wall_s:
            self._next_hb_wall_s = wall + 1.0
            self.router.broadcast(_M.MAVLink_heartbeat_message(
                _M.MAV_TYPE_GCS, _M.MAV_AUTOPILOT_INVALID, 0, 0, _M.MAV_STATE_ACTIVE, 3))
        for v in self.vehicles.values():
            if v.sysid != self.core.leader and v.sysid not in self.router.cut_ids:
                self._advance(v, wall)
        self.core.starting = {s for s, v in self.vehicles.items() if v.phase in _STARTING and s != self.core.leader}
        if self.core.due():
            if math.isnan(self._start_fleet_s):
                self._start_fleet_s = self.now_s
            for cmd in self.core.step():
                self._send_target(cmd)
        events = self.core.metrics.events
        while self._events_logged < len(events):
            ev = events[self._events_logged]
            self._events_logged += 1
            self.log(f"t={ev['t_s']:.1f} s vehicle {ev['sysid']}: {ev['event']} {ev['detail']}".rstrip())

    def _handle(self, v: VehicleLink, msg) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.type == _M.MAV_TYPE_GCS:
                return
            v.mav_type, v.autopilot, v.custom_mode = msg.type, msg.autopilot, msg.custom_mode
            v.armed = bool(msg.base_mode & _M.MAV_MODE_FLAG_SAFETY_ARMED)
            v.was_armed = v.was_armed or v.armed
            if not v.rates_requested:
                v.rates_requested = True
                for mid in (_M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _M.MAVLINK_MSG_ID_ATTITUDE):
                    self._command(v.sysid, _M.MAV_CMD_SET_MESSAGE_INTERVAL, mid,
                                  1e6 / self.p["FORM_RATE_HZ"])
        elif kind == "GLOBAL_POSITION_INT":
            v.time_boot_ms = msg.time_boot_ms
            alt_m = msg.alt * 1e-3
            v.rel_alt_m, v.home_alt_m = msg.relative_alt * 1e-3, alt_m - msg.relative_alt * 1e-3
            lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
            if self.origin is None:
                self.origin = GeoOrigin(lat, lon, alt_m)
            yaw = math.radians(msg.hdg * 0.01) if msg.hdg != 65535 and not v.has_attitude else math.nan
            try:
                self.core.observe(v.sysid, msg.time_boot_ms * 1e-3, lla_to_ned(lat, lon, alt_m, self.origin),
                                  np.array([msg.vx, msg.vy, msg.vz]) * 0.01, yaw)
            except ValueError:
                pass  # a corrupt report is ignored; silence is what counts as loss
        elif kind == "ATTITUDE":
            v.has_attitude = True
            self.core.observe_attitude(v.sysid, msg.time_boot_ms * 1e-3, msg.yaw, msg.yawspeed)
        elif kind == "SIM_STATE" and self.origin is not None and (msg.lat_int or msg.lon_int):
            try:
                self.core.observe_truth(v.sysid, lla_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt,
                                                            self.origin), [msg.vn, msg.ve, msg.vd])
            except ValueError:
                pass
        elif kind == "EXTENDED_SYS_STATE":
            v.landed_state = msg.landed_state
        elif kind == "COMMAND_ACK":
            v.acks[msg.command] = msg.result
            if msg.result in (_M.MAV_RESULT_ACCEPTED, _M.MAV_RESULT_IN_PROGRESS):
                return
            self.core.metrics.add_event(self.now_s, v.sysid, "command_refused",
                                        f"command {msg.command} result {msg.result}")

    def _set_phase(self, v: VehicleLink, phase: str) -> None:
        v.phase, v.tries, v.next_try_wall_s = phase, 0, 0.0
        v.phase_since_s, v.acks = self.now_s, {}

    def _fall_back(self, v: VehicleLink, phase: str, why: str) -> None:
        """Undo start-up to ``phase`` (bounded: a vehicle that keeps refusing is given up)."""
        v.fallbacks += 1
        if v.fallbacks > _MAX_FALLBACKS:
            v.phase = "released"
            self.core.metrics.add_event(self.now_s, v.sysid, "start_failed", f"{why}, {_MAX_FALLBACKS} times")
            return
        self.core.metrics.add_event(self.now_s, v.sysid, "start_retry", f"{why}: back to {phase}")
        self._set_phase(v, phase)

    def _took_off(self, v: VehicleLink) -> bool:
        """Take-off under way: accepted, or the vehicle says it left the ground.

        Altitude alone is not proof: a grounded vehicle's baro drifts by a
        metre, so without a landed state it takes half the take-off height.
        """
        if v.acks.get(_M.MAV_CMD_NAV_TAKEOFF) == _M.MAV_RESULT_ACCEPTED or v.landed_state in _AIRBORNE:
            return True
        return v.landed_state == _M.MAV_LANDED_STATE_UNDEFINED and v.rel_alt_m > 0.5 * self.p["FORM_TKOFF_ALT"]

    def _advance(self, v: VehicleLink, wall: float) -> None:
        seq = _SEQ_PX4 if v.px4 else _SEQ_ARDUPILOT
        if v.phase == "wait":
            if v.mav_type < 0 or not self.core.tracks[v.sysid].known:
                return
            self._set_phase(v, seq[0] if self.takeoff else "formation")
            if not self.takeoff:
                self.core.engage(v.sysid)
        if v.phase == "formation":
            if (not v.guided or not v.armed) and v.sysid in self.core.engaged and v.sysid not in self.core.lost:
                self.core.engage(v.sysid, False)
                v.phase = "released"
                self.core.metrics.add_event(self.now_s, v.sysid, "released",
                                            f"left guided mode (custom_mode {v.custom_mode}, armed {v.armed})")
            return
        if v.phase == "released":
            return
        if v.phase == "land":
            if not v.armed or not v.guided:
                v.phase = "released"  # in its own LAND now; not commanded again
                self.core.metrics.add_event(self.now_s, v.sysid, "released", "landing")
            elif wall >= v.next_try_wall_s:
                v.next_try_wall_s = wall + _RETRY_WALL_S
                self._command(v.sysid, _M.MAV_CMD_DO_SET_MODE, *v.land_request())
            return
        k = seq.index(v.phase)
        # A step already done can come undone (auto-disarm on the ground, a mode change): redo it.
        if k > seq.index("arm") and not v.armed:
            self._fall_back(v, "arm", "disarmed during start-up")
            return
        if not v.px4 and k > seq.index("mode") and not v.guided:
            self._fall_back(v, "mode", f"left guided mode (custom_mode {v.custom_mode})")
            return
        if v.phase == "climb" and v.on_ground and self.now_s - v.phase_since_s > self.p["FORM_TKOFF_TMO_S"]:
            self._fall_back(v, "takeoff", f"still on the ground {self.p['FORM_TKOFF_TMO_S']:g} s after take-off")
            return
        if v.phase == "takeoff" and not self.core.ready_for_takeoff():
            return  # the form-up layers need the leader's position
        done = {"mode": v.guided, "arm": v.armed, "takeoff": self._took_off(v),
                "climb": v.rel_alt_m >= self.core.takeoff_alt_m(v.sysid) - 1.0}[v.phase]
        if v.phase == "arm" and v.armed and not v.on_ground and not v.px4:
            self._set_phase(v, "formation")  # already flying in guided: nothing to take off
            self.core.engage(v.sysid)
            return
        if done:
            nxt = seq[k + 1]
            self._set_phase(v, nxt)
            if nxt == "formation" or (v.px4 and nxt == "mode"):
                self.core.engage(v.sysid)  # PX4 needs setpoints streaming before OFFBOARD
            return
        if v.phase == "climb" or wall < v.next_try_wall_s:
            return
        if v.tries >= _MAX_TRIES:
            self.core.metrics.add_event(self.now_s, v.sysid, "start_failed", f"no success at step {v.phase}")
            v.phase = "released"
            return
        v.tries += 1
        v.next_try_wall_s = wall + _RETRY_WALL_S
        if v.phase == "mode":
            self._command(v.sysid, _M.MAV_CMD_DO_SET_MODE, *v.guided_request())
        elif v.phase == "arm":
            self._command(v.sysid, _M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        elif v.phase == "takeoff":
            self._command(v.sysid, _M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                          self.core.takeoff_alt_m(v.sysid))

    def _command(self, sysid: int, command: int, *params: float) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.router.send(_M.MAVLink_command_long_message(sysid, 1, int(command), 0, *p[:7]), sysid)

    def _send_target(self, cmd: FollowerCommand) -> None:
        v = self.vehicles[cmd.sysid]
        if self.origin is None or not math.isfinite(v.home_alt_m):
            return
        lat, lon, alt_msl = ned_to_lla(cmd.pos_ned_m, self.origin)
        vel = cmd.vel_ned_m_s
        msg = _M.MAVLink_set_position_target_global_int_message(
            v.time_boot_ms & 0xFFFFFFFF, cmd.sysid, 1, _M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, _TYPE_MASK,
            int(round(lat * 1e7)), int(round(lon * 1e7)), float(alt_msl - v.home_alt_m),
            float(vel[0]), float(vel[1]), float(vel[2]), 0.0, 0.0, 0.0, float(cmd.yaw_rad), 0.0)
        if self.router.send(msg, cmd.sysid):
            self.setpoints_sent += 1
