"""The ground-station side of one autopilot (ArduPilot's GCS_MAVLink job).

:class:`GcsInterface` wires the MAVLink microservices (commands,
parameters, missions, stream rates, FTP NAK) to a router, turns
ground-station commands and setpoint messages into the autopilot's typed
requests, and sends telemetry on each link's own schedule. Everything runs
from :meth:`GcsInterface.tick`, called once per control tick with the
simulation time; nothing here blocks or reads a wall clock.

Position and velocity setpoints (SET_POSITION_TARGET_*) are applied only in
GUIDED, as ArduPilot does; SET_ATTITUDE_TARGET in the helicopter's GUIDED
(ArduCopter's guided angle control) and, as the stick this SITL has no RC
for, in its STABILIZE and ALT_HOLD and the wing's MANUAL. Elsewhere they are
ignored (counted).

MAV_CMD_PREFLIGHT_CALIBRATION: param5 4 (simple accel) and 2 (board level)
start the autopilot's accelerometer calibration, ACKed IN_PROGRESS; when
it ends (a few seconds of simulation time later) a STATUSTEXT says
"Accel calibration done"/"FAILED", PARAM_VALUE carries the new
``EST_ACC_OFS_*``, and a second COMMAND_ACK gives ACCEPTED or FAILED.
Every other calibration (gyro, compass, 6-point accel, ...) is UNSUPPORTED.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.commander.modes import ModeTable
from mavpilot.commander.status import GcsLinkStatus
from mavpilot.mavlink.commands import CommandDenied, CommandService, global_position, value_or
from mavpilot.mavlink.ftp import FtpService
from mavpilot.mavlink.gcs_telemetry import Telemetry
from mavpilot.mavlink.mission_service import MissionService, mission_item_reached_msg
from mavpilot.mavlink.params_service import ParamService
from mavpilot.mavlink.statustext import StatusTextOut
from mavpilot.mavlink.streams import StreamService
from mavpilot.navigation.geodesy import lla_to_ned
from mavpilot.navigation.mission import GLOBAL_FRAMES
from mavpilot.topics import AttitudeSetpoint

_M = mavlink2
ACCEPTED, DENIED, UNSUPPORTED, FAILED = (_M.MAV_RESULT_ACCEPTED, _M.MAV_RESULT_DENIED,
                                         _M.MAV_RESULT_UNSUPPORTED, _M.MAV_RESULT_FAILED)
IN_PROGRESS = _M.MAV_RESULT_IN_PROGRESS
#: PREFLIGHT_CALIBRATION param5 -> the autopilot's accel calibration kind (4 simple, 2 board level).
_ACCEL_CAL_KINDS = {4.0: "simple", 2.0: "level"}
_YAW_IGNORE, _YAW_RATE_IGNORE = 1 << 10, 1 << 11
#: Modes that take SET_ATTITUDE_TARGET (see Navigator.set_attitude_target).
_ATTITUDE_TARGET_MODES = {"helicopter": frozenset({"GUIDED", "STABILIZE", "ALT_HOLD"}),
                          "fixed_wing": frozenset({"MANUAL"})}


def _lat_lon_ok(lat: float, lon: float) -> bool:
    """Degrees within -90..90 and -180..180 (NaN is not)."""
    return -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0


def _ignored(bits: int) -> np.ndarray:
    """x, y, z ignore flags from the low three bits of a POSITION_TARGET_TYPEMASK (shifted)."""
    return np.array((bits & 1, bits & 2, bits & 4), bool)


def _masked(values, bits: int) -> np.ndarray:
    """The three components as floats, NaN where ignored by ``bits`` or not finite."""
    v = np.array(values, float)
    v[_ignored(bits) | ~np.isfinite(v)] = np.nan
    return v


def _yaw_rotated(v: np.ndarray, c: float, s: float) -> np.ndarray:
    """Body-frame (x forward, y right) vector to NED by a yaw with cosine c, sine s; a NaN
    horizontal component counts as 0, and the pair is NaN only when both are."""
    x, y = (0.0 if math.isnan(a) else a for a in v[:2])
    if np.all(np.isnan(v[:2])):
        return np.array((math.nan, math.nan, v[2]))
    return np.array((c * x - s * y, s * x + c * y, v[2]))
_MAX_BYTES_PER_LINK = 16384  # per tick: bounds the work a flood can cause


class GcsInterface:
    """See the module docstring. ``router`` already holds the ground-station links."""

    def __init__(self, autopilot, router, sysid: int = 1) -> None:
        self.ap = autopilot
        self.router = router
        self.sysid = sysid
        self.modes = ModeTable(autopilot.kind)
        self.telemetry = Telemetry(autopilot, sysid)
        self.commands = CommandService(router, clock=self._now_us, sysid=sysid)
        self.params = ParamService(autopilot.params, router, sysid=sysid)
        self.missions = MissionService(autopilot.mission, router.send, params=autopilot.params,
                                       on_guided_goto=self._guided_goto, sysid=sysid,
                                       modes=frozenset(self.modes.mapping().values()))
        self.streams = StreamService(router, sysid=sysid)
        self.ftp = FtpService(router, sysid=sysid)
        self.text = StatusTextOut(router)
        self._cal_finished: list = []  # (request, AccelCalResult) awaiting their final COMMAND_ACK
        for svc in (self.commands, self.params, self.missions, self.streams, self.ftp):
            svc.subscribe(router)
        self.streams.register_commands(self.commands)
        for cmd_id, fn in self.missions.command_handlers().items():
            self.commands.register(cmd_id, fn)
        self._register_commands()
        router.subscribe("SET_POSITION_TARGET_LOCAL_NED", self._on_target_local)
        router.subscribe("SET_POSITION_TARGET_GLOBAL_INT", self._on_target_global)
        router.subscribe("SET_ATTITUDE_TARGET", self._on_attitude_target)
        router.subscribe("SET_MODE", self._on_set_mode)
        router.subscribe("HEARTBEAT", self._on_heartbeat)
        router.subscribe_all(self._on_any)
        self._gcs_hb_count = 0
        self._gcs_last_hb_us = -1
        self._gcs_last_msg_us = -1
        self._last_announce = None
        self.setpoints_ignored = 0

    # -- the tick ---------------------------------------------------------------
    def tick(self, t_us: int) -> None:
        """Read every link, answer, and send what is due: one datagram/write per peer per tick."""
        held = self.router.hold()  # plain calls: a generator-based `with` cost ~25 % of a tick
        try:
            self._tick(t_us)
        finally:
            self.router.release(held)

    def _tick(self, t_us: int) -> None:
        self.router.poll(t_us, _MAX_BYTES_PER_LINK)
        self.ap.gcs_link = GcsLinkStatus(self._gcs_hb_count > 0, self._gcs_last_hb_us,
                                         self._gcs_hb_count, self._gcs_last_msg_us)
        self.params.tick(t_us)
        self.missions.tick(t_us)
        self._announce(t_us)
        for req, res in self._cal_finished:  # after the STATUSTEXT saying why
            self.commands.ack(req, ACCEPTED if res.ok else FAILED)
        self._cal_finished.clear()
        built: dict[str, object] = {}  # each message is built once per tick, shared by the links
        for link_id in self.router.links():
            for name in self.streams.due(link_id, t_us):
                msg = built.get(name)
                if msg is None:
                    msg = built[name] = self.telemetry.build(name)
                if msg is not None:
                    self.router.send_link(link_id, msg)

    def _announce(self, t_us: int) -> None:
        """Events since the last tick: STATUSTEXT, MISSION_ITEM_REACHED, and an
        immediate HEARTBEAT after an arm/disarm or mode change."""
        ev = self.ap.pop_events()
        for severity, text in ev.messages:
            self.text.send(severity, text)
        for seq in ev.reached:
            self.router.send(mission_item_reached_msg(seq))
            self.router.send(self.telemetry.mission_current())
        st = self.ap.status
        if st is not None:
            key = (st.armed, st.custom_mode)
            if key != self._last_announce:
                if self._last_announce is not None:
                    self.router.send(self.telemetry.heartbeat())
                    # A command repeated after the mode or arming changed is a new request,
                    # not a retransmission of the one that led here.
                    self.commands.forget_duplicates()
                self._last_announce = key
        if self.ap.nav is not None:
            self.missions.mission_state = self.ap.nav.mission_state

    def _now_us(self) -> int:
        return self.ap.state.timestamp_us if self.ap.state is not None else 0

    # -- link status ------------------------------------------------------------
    def _on_heartbeat(self, msg, src) -> None:
        if msg.type == _M.MAV_TYPE_GCS:
            self._gcs_hb_count += 1
            self._gcs_last_hb_us = self._now_us()

    def _on_any(self, msg, src) -> None:
        self._gcs_last_msg_us = self._now_us()

    # -- commands -----------------------------------------------------------------
    def _register_commands(self) -> None:
        reg = self.commands.register
        reg(_M.MAV_CMD_COMPONENT_ARM_DISARM, self._cmd_arm)
        reg(_M.MAV_CMD_DO_SET_MODE, self._cmd_set_mode)
        reg(_M.MAV_CMD_NAV_TAKEOFF, self._cmd_takeoff)
        reg(_M.MAV_CMD_NAV_LAND, self._cmd_land)
        reg(_M.MAV_CMD_NAV_RETURN_TO_LAUNCH, self._cmd_rtl)
        reg(_M.MAV_CMD_DO_REPOSITION, self._cmd_reposition)
        reg(_M.MAV_CMD_DO_CHANGE_SPEED, self._cmd_change_speed)
        reg(_M.MAV_CMD_MISSION_START, self._cmd_mission_start)
        reg(_M.MAV_CMD_PREFLIGHT_CALIBRATION, self._cmd_preflight_calibration)

    @staticmethod
    def _result(ok_reason: tuple) -> tuple[int, str]:
        ok, reason = ok_reason
        if isinstance(ok, bool):
            return (ACCEPTED, "") if ok else (DENIED, reason)
        return int(ok), reason

    def _mode(self, name: str) -> tuple[int, str]:
        try:
            number = self.modes.number(name)
        except (KeyError, ValueError):
            return UNSUPPORTED, f"no {name} mode on a {self.ap.kind}"
        return self.ap.set_mode(number)

    def _cmd_arm(self, req):
        if req.p1 not in (0.0, 1.0):
            raise CommandDenied(f"ARM_DISARM param1 must be 0 or 1, got {req.p1:g}")
        result, _ = self.ap.arm(req.p1 == 1.0, force=value_or(req, 2, 0.0) == 21196)  # NaN: not forced
        return result, ""  # a refusal's reasons went out already ("PreArm: ...", "disarm refused ...")

    def _cmd_set_mode(self, req):
        if not int(value_or(req, 1, 0.0)) & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            raise CommandDenied("DO_SET_MODE needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in param1")
        if not (math.isfinite(req.p2) and req.p2 == round(req.p2) and req.p2 >= 0):
            raise CommandDenied(f"DO_SET_MODE param2 {req.p2:g} is not a mode number")
        return self.ap.set_mode(int(req.p2))

    def _cmd_takeoff(self, req):
        alt = value_or(req, 7, self.ap.params["NAV_TKOFF_ALT_M"])  # NaN: the default take-off altitude
        if not (math.isfinite(alt) and alt > 0):
            raise CommandDenied(f"takeoff altitude must be > 0 m, got {alt:g}")
        if self.ap.kind == "fixed_wing":
            result = self._mode("TAKEOFF")
            if result[0] != ACCEPTED:
                return result
        elif self.ap.status is None or self.ap.status.mode_name != "GUIDED":
            return DENIED, "takeoff needs GUIDED mode"
        return self._result(self.ap.takeoff(alt))

    def _cmd_land(self, req):
        if self.ap.kind == "fixed_wing":
            return UNSUPPORTED, "the wing lands by a mission ending in NAV_LAND"
        lat, lon, _ = global_position(req)
        # No position (NaN, or 0/0 as MAVSDK and MAVProxy send): land here, as LAND does.
        has_point = math.isfinite(lat) and math.isfinite(lon)
        if has_point:
            if not _lat_lon_ok(lat, lon):
                raise CommandDenied(f"NAV_LAND position {lat:g}, {lon:g} is out of range")
            ok, reason = self.ap.land_at(lla_to_ned(lat, lon, 0.0, self.ap.home))
            if not ok:
                return DENIED, reason
        result = self._mode("LAND")
        if has_point and result[0] != ACCEPTED:
            self.ap.land_at(None)  # not landing now: the point must not wait for a later LAND
        return result

    def _cmd_rtl(self, req):
        return self._mode("RTL")

    def _cmd_reposition(self, req):
        lat, lon, alt = global_position(req)
        if not (math.isfinite(lat) and math.isfinite(lon)):
            raise CommandDenied("DO_REPOSITION needs a latitude and longitude")
        if not _lat_lon_ok(lat, lon):
            raise CommandDenied(f"DO_REPOSITION position {lat:g}, {lon:g} is out of range")
        ned = lla_to_ned(lat, lon, 0.0, self.ap.home)
        if math.isfinite(alt):
            frame = req.frame if req.is_int else _M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            ned[2] = (self.ap.home.alt_m - alt) if frame in GLOBAL_FRAMES else -alt
        else:
            ned[2] = self.ap.state.pos_ned_m[2] if self.ap.state is not None else 0.0
        speed = value_or(req, 1, -1.0)  # p1 ground speed; -1 / NaN: keep the one in use
        lo, hi = self.ap.speed_range_m_s()
        if speed > 0 and not lo <= speed <= hi:  # before any mode change
            raise CommandDenied(f"DO_REPOSITION speed {speed:g} m/s outside [{lo:g}, {hi:g}]")
        if self.ap.status is None or self.ap.status.mode_name != "GUIDED":
            if not int(value_or(req, 2, 0.0)) & _M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
                return DENIED, "DO_REPOSITION outside GUIDED without the change-mode flag"
            result = self._mode("GUIDED")
            if result[0] != ACCEPTED:
                return result
        if speed > 0:
            result = self._result(self.ap.change_speed(speed))
            if result[0] != ACCEPTED:
                return result
        yaw_deg = req.p4  # NaN: keep the heading logic in use
        return self._result(self.ap.reposition(ned, math.radians(yaw_deg) if math.isfinite(yaw_deg) else math.nan))

    def _cmd_change_speed(self, req):
        # common.xml: param1 speed type (0 airspeed, 1 ground speed, 2 climb, 3 descent);
        # param2 speed, -1 no change, -2 back to the default. Climb and descent rates are
        # the NAV_ parameters' job here: refused, not applied as a horizontal speed.
        kind = value_or(req, 1, 0.0 if self.ap.kind == "fixed_wing" else 1.0)
        if kind not in (0.0, 1.0, 2.0, 3.0):
            raise CommandDenied(f"DO_CHANGE_SPEED speed type {kind:g} is not one of 0..3")
        if kind not in (0.0, 1.0):
            return UNSUPPORTED, f"DO_CHANGE_SPEED speed type {kind:g}: only air (0) and ground (1) speed"
        speed = req.p2
        if speed == -1.0 or math.isnan(speed):
            return ACCEPTED, ""
        if speed == -2.0:
            return self._result(self.ap.change_speed(0.0))  # 0: the default speed
        if not (math.isfinite(speed) and speed > 0):
            raise CommandDenied(f"DO_CHANGE_SPEED speed must be > 0 m/s, -1 or -2, got {speed:g}")
        return self._result(self.ap.change_speed(speed))

    def _cmd_mission_start(self, req):
        if len(self.ap.mission) == 0:
            return DENIED, "no mission"
        first = int(req.p1) if math.isfinite(req.p1) and req.p1 > 0 else None
        result = self._mode("AUTO")
        if result[0] != ACCEPTED:
            return result
        return self._result(self.ap.start_mission(first))

    def _cmd_preflight_calibration(self, req):
        for i in (1, 2, 3, 4, 6, 7):  # NaN = 0 = not requested
            v = req.param(i)
            if math.isfinite(v) and v != 0.0:
                return UNSUPPORTED, f"Calibration param{i} {v:g} unsupported"
        kind = _ACCEL_CAL_KINDS.get(req.p5)
        if kind is None:  # 1 = 6-point accel (needs the user to turn the vehicle), 3, 76, ...
            return UNSUPPORTED, f"Calibration param5 {req.p5:g} unsupported: use 4 or 2"
        result, reason = self.ap.start_accel_cal(kind, on_done=lambda res: self._cal_finished.append((req, res)))
        return (IN_PROGRESS, "") if result == ACCEPTED else (result, reason)

    def _on_set_mode(self, msg, src) -> None:
        """The SET_MODE message (pymavlink's set_mode): answered with COMMAND_ACK(11), as ArduPilot does."""
        if msg.target_system not in (0, self.sysid):
            return
        if msg.base_mode & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result, reason = self.ap.set_mode(int(msg.custom_mode))
        else:
            result, reason = DENIED, "SET_MODE needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED"
        self.router.send(_M.MAVLink_command_ack_message(_M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                        src.sysid, src.compid), to=src)
        if reason and result != ACCEPTED:
            self.text.send(_M.MAV_SEVERITY_WARNING, reason, to=src)

    # -- guided targets ------------------------------------------------------------
    def _guided_ok(self) -> bool:
        st = self.ap.status
        if st is None or st.mode_name != "GUIDED" or self.ap.state is None:
            self.setpoints_ignored += 1
            return False
        return True

    def _guided_goto(self, item, src) -> int:
        if not self._guided_ok():
            return _M.MAV_MISSION_DENIED
        ned = lla_to_ned(item.lat_deg, item.lon_deg, 0.0, self.ap.home)
        ned[2] = -item.alt_above_home_m(self.ap.home.alt_m)
        ok, _ = self.ap.reposition(ned)
        return _M.MAV_MISSION_ACCEPTED if ok else _M.MAV_MISSION_ERROR

    def _apply_target(self, pos, vel, mask: int, yaw: float, yaw_rate: float) -> None:
        """Hand an NED target to the navigator; NaN components (ignored or not finite) are not commanded."""
        yaw = math.nan if mask & _YAW_IGNORE else yaw
        yaw_rate = math.nan if mask & _YAW_RATE_IGNORE else yaw_rate
        pos = None if not np.any(np.isfinite(pos)) else pos
        vel = None if not np.any(np.isfinite(vel)) else vel
        ok, reason = self.ap.guided_target(pos, vel, yaw, yaw_rate)
        if not ok:
            self.setpoints_ignored += 1

    def _on_target_local(self, msg, src) -> None:
        if msg.target_system not in (0, self.sysid) or not self._guided_ok():
            return
        mask = msg.type_mask
        # Per axis (common.xml POSITION_TARGET_TYPEMASK): an ignored or non-finite component
        # is not commanded (NaN); in the body frames the other horizontal one is still rotated.
        pos = _masked((msg.x, msg.y, msg.z), mask)
        vel = _masked((msg.vx, msg.vy, msg.vz), mask >> 3)
        frame = msg.coordinate_frame
        state = self.ap.state
        if frame in (_M.MAV_FRAME_BODY_NED, _M.MAV_FRAME_BODY_OFFSET_NED, _M.MAV_FRAME_LOCAL_OFFSET_NED):
            c, s = math.cos(state.euler_rad[2]), math.sin(state.euler_rad[2])
            if frame != _M.MAV_FRAME_LOCAL_OFFSET_NED:  # body frames: rotate by yaw
                pos, vel = _yaw_rotated(pos, c, s), _yaw_rotated(vel, c, s)
            pos = pos + state.pos_ned_m  # offsets from here (ArduCopter reads BODY_NED so too)
        elif frame != _M.MAV_FRAME_LOCAL_NED:
            self.setpoints_ignored += 1
            return
        self._apply_target(pos, vel, mask, msg.yaw, msg.yaw_rate)

    def _on_target_global(self, msg, src) -> None:
        if msg.target_system not in (0, self.sysid) or not self._guided_ok():
            return
        frame = msg.coordinate_frame
        if frame not in (_M.MAV_FRAME_GLOBAL_INT, _M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                         _M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, _M.MAV_FRAME_GLOBAL,
                         _M.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            self.setpoints_ignored += 1
            return
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not _lat_lon_ok(lat, lon):
            self.setpoints_ignored += 1
            return
        pos = lla_to_ned(lat, lon, 0.0, self.ap.home)
        pos[2] = (self.ap.home.alt_m - msg.alt) if frame in GLOBAL_FRAMES else -msg.alt
        mask = msg.type_mask
        pos = np.where(_ignored(mask), np.nan, pos)
        vel = _masked((msg.vx, msg.vy, msg.vz), mask >> 3)
        self._apply_target(pos, vel, mask, msg.yaw, msg.yaw_rate)

    def _on_attitude_target(self, msg, src) -> None:
        # GUIDED (the helicopter's guided angle control) and the modes it is the stick of.
        st = self.ap.status
        if msg.target_system not in (0, self.sysid):
            return
        if st is None or st.mode_name not in _ATTITUDE_TARGET_MODES[self.ap.kind]:
            self.setpoints_ignored += 1
            return
        if msg.type_mask & 128:  # attitude ignored: rates-only targets are not supported
            self.setpoints_ignored += 1
            return
        w, x, y, z = (float(v) for v in msg.q)
        if not all(math.isfinite(v) for v in (w, x, y, z)) or abs(w * w + x * x + y * y + z * z - 1) > 0.1:
            self.setpoints_ignored += 1
            return
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        thrust = math.nan if msg.type_mask & 64 else float(msg.thrust)
        ok, _ = self.ap.attitude_target(AttitudeSetpoint(self._now_us(), roll, pitch, yaw, thrust=thrust))
        if not ok:
            self.setpoints_ignored += 1
