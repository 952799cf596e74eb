"""Mission items on the wire: validation of MISSION_ITEM(_INT) into MissionItems and back.

Split from :mod:`mavpilot.mavlink.mission_service` (the protocol state
machine): these are the per-item rules that produce the specific
MAV_MISSION_RESULT codes (INVALID_PARAMn, INVALID_PARAM5_X/6_Y,
UNSUPPORTED_FRAME, UNSUPPORTED), and the conversion of a stored item back
into MISSION_ITEM_INT or legacy MISSION_ITEM.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.navigation import mission as m

R = mavlink2  # MAV_MISSION_* constants
MISSION = 0  # MAV_MISSION_TYPE_MISSION
UINT16_MAX = 65535

POSITION_COMMANDS = frozenset({m.NAV_WAYPOINT, m.NAV_LOITER_UNLIM, m.NAV_LOITER_TURNS,
                               m.NAV_LOITER_TIME, m.NAV_LAND, m.NAV_TAKEOFF})
POSITION_FRAMES = m.GLOBAL_FRAMES | m.RELATIVE_FRAMES


class _Rule(NamedTuple):
    """Accepted range of one parameter. ``nan``: None rejects NaN, else NaN -> ``nan``."""

    lo: float
    hi: float
    nan: float | None = None
    integer: bool = False


_INF = math.inf
_SOFT = _Rule(-_INF, _INF, 0.0)  # any finite value, NaN means the default 0
_YAW = _Rule(-360.0, 360.0, math.nan)  # NaN kept: "keep current heading"
_NONNEG_SOFT = _Rule(0.0, _INF, 0.0)
_NONNEG = _Rule(0.0, _INF)
_FLAG = _Rule(0.0, 1.0, 0.0, True)
# param1..param4 per command; None = unused (stored as 0).
PARAM_RULES: dict[int, tuple[_Rule | None, ...]] = {
    m.NAV_WAYPOINT: (_NONNEG_SOFT, _NONNEG_SOFT, _SOFT, _YAW),  # hold s, accept m, pass m, yaw
    m.NAV_LOITER_UNLIM: (None, None, _SOFT, _YAW),  # -, -, radius m, yaw
    m.NAV_LOITER_TURNS: (_NONNEG, _FLAG, _SOFT, _SOFT),  # turns, heading req, radius, xtrack
    m.NAV_LOITER_TIME: (_NONNEG, _FLAG, _SOFT, _SOFT),  # time s, heading req, radius, xtrack
    m.NAV_RETURN_TO_LAUNCH: (None, None, None, None),
    m.NAV_LAND: (_SOFT, _Rule(0.0, 2.0, 0.0, True), None, _YAW),  # abort alt, land mode
    m.NAV_TAKEOFF: (_Rule(-90.0, 90.0, 0.0), None, None, _YAW),  # pitch deg
    m.DO_JUMP: (_Rule(0.0, UINT16_MAX, None, True),  # target seq (checked vs count)
                _Rule(-1.0, UINT16_MAX, None, True), None, None),  # repeat, -1 forever
    m.DO_CHANGE_SPEED: (_Rule(0.0, 3.0, None, True), _Rule(-2.0, _INF),  # type, m/s
                        _Rule(-2.0, 100.0, -1.0), None),  # throttle %
    m.DO_SET_MODE: (_Rule(0.0, 255.0, None, True),  # MAV_MODE flags: CUSTOM_MODE_ENABLED required
                    _Rule(0.0, 4294967295.0, None, True), None, None),  # custom mode number
}
_PARAM_RESULTS = (R.MAV_MISSION_INVALID_PARAM1, R.MAV_MISSION_INVALID_PARAM2,
                  R.MAV_MISSION_INVALID_PARAM3, R.MAV_MISSION_INVALID_PARAM4)


class MissionReject(Exception):
    """An item or request is refused; ``result`` is the MAV_MISSION_RESULT to send."""

    def __init__(self, result: int, why: str) -> None:
        super().__init__(why)
        self.result = result


def _param(i: int, value: float, rule: _Rule | None) -> float:
    if rule is None:
        return 0.0
    value = float(value)
    if math.isnan(value):
        if rule.nan is None:
            raise MissionReject(_PARAM_RESULTS[i], f"param{i + 1} is NaN")
        return rule.nan
    if not (math.isfinite(value) and rule.lo <= value <= rule.hi) or (
            rule.integer and value != round(value)):
        raise MissionReject(_PARAM_RESULTS[i], f"param{i + 1} = {value:g} out of range")
    return value


def _coord_e7(value: float | int, is_int: bool, limit_deg: float, result: int, name: str) -> int:
    if not is_int:  # legacy MISSION_ITEM: float degrees
        value = float(value)
        if not math.isfinite(value):
            raise MissionReject(result, f"{name} is {value}")
        value = round(value * 1e7)
    if abs(value) > limit_deg * 1e7:
        raise MissionReject(result, f"{name} {value * 1e-7:g} deg out of range")
    return int(value)


def item_from_msg(msg: Any, max_alt_m: float = _INF, modes: frozenset[int] | None = None) -> m.MissionItem:
    """Validate a MISSION_ITEM_INT or MISSION_ITEM and convert it to a MissionItem.

    Raises :class:`MissionReject` with the specific MAV_MISSION_RESULT.
    DO_JUMP targets are checked against the mission length separately;
    a DO_SET_MODE's mode against ``modes`` (the vehicle's mode numbers) when given.
    """
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    cmd = int(msg.command)
    if cmd not in m.SUPPORTED_COMMANDS:
        raise MissionReject(R.MAV_MISSION_UNSUPPORTED, f"command {cmd} not supported")
    has_pos = cmd in POSITION_COMMANDS
    if has_pos and msg.frame not in POSITION_FRAMES:
        raise MissionReject(R.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {msg.frame} not supported")
    p = [_param(i, v, rule) for i, (v, rule) in
         enumerate(zip((msg.param1, msg.param2, msg.param3, msg.param4), PARAM_RULES[cmd]))]
    if cmd == m.DO_SET_MODE:
        if not int(p[0]) & m.MODE_FLAG_CUSTOM:
            raise MissionReject(R.MAV_MISSION_INVALID_PARAM1,
                                f"DO_SET_MODE param1 = {p[0]:g} lacks MAV_MODE_FLAG_CUSTOM_MODE_ENABLED")
        if modes is not None and int(p[1]) not in modes:
            raise MissionReject(R.MAV_MISSION_INVALID_PARAM2, f"DO_SET_MODE: no mode {p[1]:g}")
    x, y, z = 0, 0, 0.0
    if has_pos:
        x = _coord_e7(msg.x, is_int, 90.0, R.MAV_MISSION_INVALID_PARAM5_X, "latitude")
        y = _coord_e7(msg.y, is_int, 180.0, R.MAV_MISSION_INVALID_PARAM6_Y, "longitude")
        z = float(msg.z)
        if not (math.isfinite(z) and abs(z) <= max_alt_m):
            raise MissionReject(R.MAV_MISSION_INVALID_PARAM7, f"altitude {z} m out of range")
    return m.MissionItem(seq=int(msg.seq), frame=int(msg.frame), command=cmd,
                         param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                         x=x, y=y, z=z, autocontinue=int(msg.autocontinue))


def check_jump(item: m.MissionItem, count: int) -> None:
    """DO_JUMP must target an existing item other than itself."""
    if item.command == m.DO_JUMP:
        target = int(item.param1)
        if target >= count or target == item.seq:
            raise MissionReject(R.MAV_MISSION_INVALID_PARAM1,
                                f"DO_JUMP at {item.seq} to missing/self seq {target}")


def item_msg(item: m.MissionItem, target: Any, current: bool, legacy: bool = False) -> Any:
    """MISSION_ITEM_INT for ``item`` addressed to ``target`` (MISSION_ITEM if ``legacy``)."""
    args = (target.sysid, target.compid, item.seq, item.frame, item.command, int(current),
            item.autocontinue, item.param1, item.param2, item.param3, item.param4)
    if legacy:
        return mavlink2.MAVLink_mission_item_message(*args, item.x * 1e-7, item.y * 1e-7,
                                                     item.z, MISSION)
    return mavlink2.MAVLink_mission_item_int_message(*args, item.x, item.y, item.z, MISSION)
