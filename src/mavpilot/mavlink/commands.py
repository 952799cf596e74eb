"""The MAVLink command microservice: COMMAND_LONG / COMMAND_INT -> handler -> COMMAND_ACK.

Each command becomes a frozen :class:`CommandRequest` and goes to the
handler registered for its id (``fn(req) -> MAV_RESULT`` or
``(MAV_RESULT, reason)``); the sender alone gets the COMMAND_ACK, from our
component and addressed to its sysid/compid. Never silence:

* unknown command -> ``MAV_RESULT_UNSUPPORTED``;
* a parameter that must be finite and is not, or out of its range (see
  :data:`COMMANDS`), -> ``MAV_RESULT_DENIED`` plus a STATUSTEXT saying why;
* a handler that raises :class:`CommandDenied` -> its result and reason;
* any other handler exception -> ``MAV_RESULT_FAILED`` (logged).

Duplicates: MAVSDK resends an unacknowledged command 3 times at 0.5 s
(wall time). A request identical to the last one from the same source
(same command and parameters) is ACKed again with the first result and
not executed again when it comes within ``dup_window_us`` of simulation
time, or when its COMMAND_LONG ``confirmation`` counter is higher than the
one already seen (a retransmission; this also covers a sped-up SITL, where
0.5 s of wall time is many seconds of simulation time). Only accepted (or in
progress) requests are remembered, and after the vehicle's mode or arming
changed (:meth:`CommandService.forget_duplicates`) only a higher
``confirmation`` still marks a retransmission: a repeat after a refusal or a
state change is a new request.

NaN parameters mean "unchanged / use the default" (common.xml); which
parameters of each command must be finite is in :data:`COMMANDS`.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.statustext import WARNING, StatusTextOut, as_send

log = logging.getLogger(__name__)

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink2.MAV_RESULT_DENIED
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
FAILED = mavlink2.MAV_RESULT_FAILED
IN_PROGRESS = mavlink2.MAV_RESULT_IN_PROGRESS
_VALID_RESULTS = frozenset(
    k for k, e in mavlink2.enums["MAV_RESULT"].items() if not e.name.endswith("ENUM_END"))

INT32_MAX = 2**31 - 1  # COMMAND_INT x/y "unchanged" marker (common.xml)
_MAX_CACHE = 64  # duplicate-cache entries; bounded so a command flood cannot grow memory


@dataclass(frozen=True, slots=True)
class CommandRequest:
    """One command as the handlers see it.

    ``p1``..``p7`` are the seven parameters as floats. For COMMAND_INT,
    ``p5``/``p6`` are ``x``/``y`` converted to float and ``p7`` is ``z``; the
    raw integers and the frame are kept in ``x``, ``y`` and ``frame`` (use
    :func:`global_position`). ``t_us`` is the simulation time of arrival and
    ``src`` the router's Source of the sender.
    """

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    p5: float
    p6: float
    p7: float
    is_int: bool = False
    frame: int = -1  # MAV_FRAME for COMMAND_INT; -1 for COMMAND_LONG
    x: int = 0
    y: int = 0
    z: float = math.nan
    confirmation: int = 0
    src: Any = None
    t_us: int = 0

    @property
    def params(self) -> tuple[float, ...]:
        return (self.p1, self.p2, self.p3, self.p4, self.p5, self.p6, self.p7)

    def param(self, index: int) -> float:
        """Parameter ``index`` in 1..7."""
        if not 1 <= index <= 7:
            raise ValueError(f"command parameter index must be 1..7, got {index}")
        return self.params[index - 1]

    @property
    def name(self) -> str:
        return command_name(self.command)


def command_name(cmd_id: int) -> str:
    """``MAV_CMD`` name without the prefix (e.g. ``COMPONENT_ARM_DISARM``), or the number."""
    entry = mavlink2.enums["MAV_CMD"].get(cmd_id)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(cmd_id)


class CommandDenied(Exception):
    """Raised by a handler or a validation helper: refuse with ``result`` and ``reason``."""

    def __init__(self, reason: str, result: int = DENIED) -> None:
        super().__init__(reason)
        self.reason = reason
        self.result = result


# -- validation helpers for handlers ------------------------------------------
def require_finite(req: CommandRequest, *indices: int) -> None:
    """Raise :class:`CommandDenied` (DENIED) unless parameters ``indices`` (1..7) are finite."""
    for i in indices:
        if not math.isfinite(req.param(i)):
            raise CommandDenied(f"{req.name}: param{i} must be set (got {req.param(i)})")


def in_range(req: CommandRequest, index: int, lo: float, hi: float) -> float:
    """Return parameter ``index`` if finite and in [lo, hi], else raise :class:`CommandDenied`."""
    v = req.param(index)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise CommandDenied(f"{req.name}: param{index} {v:g} outside [{lo:g}, {hi:g}]")
    return v


def value_or(req: CommandRequest, index: int, default: float) -> float:
    """Parameter ``index``, or ``default`` when it is NaN ("unchanged")."""
    v = req.param(index)
    return default if math.isnan(v) else v


def global_position(req: CommandRequest) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m) of a positional command; NaN where "unchanged".

    COMMAND_INT carries degE7 in ``x``/``y`` (INT32_MAX = unchanged, and both
    zero is taken as unset); COMMAND_LONG carries float degrees in p5/p6
    (float32: about 1 m resolution). The altitude is in ``req.frame``'s
    datum for COMMAND_INT.
    """
    if req.is_int:
        if req.x == INT32_MAX or req.y == INT32_MAX or (req.x == 0 and req.y == 0):
            lat = lon = math.nan
        else:
            lat, lon = req.x * 1e-7, req.y * 1e-7
        return lat, lon, req.z
    lat, lon = req.p5, req.p6
    if lat == 0.0 and lon == 0.0:
        lat = lon = math.nan
    return lat, lon, req.p7


@dataclass(frozen=True, slots=True)
class CommandSpec:
    """What a command's parameters must satisfy before its handler runs.

    ``finite``: parameter indices that must not be NaN; ``ranges``:
    index -> (lo, hi) inclusive bounds (also requires finite);
    ``doc``: the meaning of each parameter and what NaN means.
    """

    finite: tuple[int, ...] = ()
    ranges: dict[int, tuple[float, float]] = field(default_factory=dict)
    doc: str = ""

    def check(self, req: CommandRequest) -> None:
        require_finite(req, *self.finite)
        for i, (lo, hi) in self.ranges.items():
            in_range(req, i, lo, hi)


_MSG_ID_RANGE = (0.0, 16777215.0)  # MAVLink 2 message ids are 24-bit

#: Parameter rules of the commands the clients use (interop sheet), checked
#: by :meth:`CommandService.register` before the handler runs.
COMMANDS: dict[int, CommandSpec] = {
    mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: CommandSpec(
        finite=(1,), ranges={1: (0.0, 1.0)},
        doc="p1 1 arm / 0 disarm; p2 21196 = force (NaN or other = not forced)."),
    mavlink2.MAV_CMD_DO_SET_MODE: CommandSpec(
        finite=(1, 2), ranges={1: (0.0, 255.0), 2: (0.0, 255.0)},
        doc="p1 base mode (needs CUSTOM_MODE_ENABLED, 1); p2 custom mode number; p3 NaN = no sub-mode."),
    mavlink2.MAV_CMD_NAV_TAKEOFF: CommandSpec(
        doc="p7 altitude m (NaN = the vehicle's default takeoff altitude); p4 yaw deg (NaN = current)."),
    mavlink2.MAV_CMD_NAV_LAND: CommandSpec(
        doc="p5/p6 lat/lon (NaN or 0 = land here); p4 yaw deg (NaN = current)."),
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandSpec(doc="no parameters."),
    mavlink2.MAV_CMD_DO_REPOSITION: CommandSpec(
        doc="p1 ground speed m/s (-1 or NaN = keep the one in use); p2 bit 0 = switch to guided; "
            "p4 yaw deg (NaN = unchanged); x/y (INT32_MAX or NaN = current horizontal "
            "position); z altitude in the frame (NaN = current)."),
    mavlink2.MAV_CMD_DO_CHANGE_SPEED: CommandSpec(  # the handler checks: NaN has meanings here
        doc="p1 speed type (0 air, 1 ground, NaN = the vehicle's own; 2 climb / 3 descent unsupported); "
            "p2 speed m/s (-1 or NaN = no change, -2 = default); p3 throttle % (ignored)."),
    mavlink2.MAV_CMD_MISSION_START: CommandSpec(
        doc="p1 first item (NaN = 0), p2 last item (NaN or 0 = last)."),
    mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL: CommandSpec(
        finite=(1,), ranges={1: _MSG_ID_RANGE}, doc="p1 message id."),
    mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL: CommandSpec(
        finite=(1, 2), ranges={1: _MSG_ID_RANGE},
        doc="p1 message id; p2 interval us (-1 disable, 0 default); p7 response target (ignored: this link)."),
    mavlink2.MAV_CMD_REQUEST_MESSAGE: CommandSpec(
        finite=(1,), ranges={1: _MSG_ID_RANGE}, doc="p1 message id; p2.. message-specific (NaN = unused)."),
    mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: CommandSpec(
        doc="p1 1 = request AUTOPILOT_VERSION (NaN taken as 1)."),
    mavlink2.MAV_CMD_PREFLIGHT_CALIBRATION: CommandSpec(
        doc="p5 4 simple accel calibration, 2 board level (ACK IN_PROGRESS, then the final ACK); "
            "p1-p4, p6, p7 (NaN = 0) and other p5 values: UNSUPPORTED."),
}

Handler = Callable[[CommandRequest], Any]


@dataclass(slots=True)
class _Seen:
    key: tuple
    result: int
    reason: str
    t_first_us: int
    confirmation: int
    epoch: int  # CommandService's state epoch when it ran (see forget_duplicates)


def _param_key(values) -> tuple:
    # NaN != NaN, so map it to None for the duplicate comparison.
    return tuple(None if v != v else v for v in values)


class CommandService:
    """Answers COMMAND_LONG and COMMAND_INT addressed to us.

    Parameters
    ----------
    sender : callable or object with ``.send``
        ``send(msg, to)``; see :mod:`mavpilot.mavlink.statustext`.
    clock : callable
        Returns the current simulation time in us.
    sysid, compid : int
        Our system and component ids (targets 0 are accepted too).
    dup_window_us : int
        Simulation-time window in which an identical request from the same
        source is a retransmission (default 2 s: MAVSDK's 3 retries at 0.5 s).
    statustext : bool
        Send a STATUSTEXT with the reason when a command is refused.
    """

    def __init__(self, sender, clock: Callable[[], int], sysid: int = 1, compid: int = 1,
                 dup_window_us: int = 2_000_000, statustext: bool = True) -> None:
        if not callable(clock):
            raise TypeError("clock must be a callable returning simulation time in us")
        if dup_window_us < 0:
            raise ValueError(f"dup_window_us must be >= 0, got {dup_window_us}")
        self._send = as_send(sender)
        self._text = StatusTextOut(self._send) if statustext else None
        self._clock = clock
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.dup_window_us = int(dup_window_us)
        self._handlers: dict[int, tuple[Handler, CommandSpec | None]] = {}
        self._seen: OrderedDict[tuple, _Seen] = OrderedDict()
        self._epoch = 0
        self.executed = 0  # handler calls (duplicates and refusals excluded)
        self.duplicates = 0

    # -- registry -------------------------------------------------------------
    def register(self, cmd_id: int, fn: Handler, validate: bool = True) -> None:
        """Call ``fn(req)`` for command ``cmd_id``; with ``validate`` apply :data:`COMMANDS` rules first."""
        if not callable(fn):
            raise TypeError(f"handler for command {cmd_id} is not callable")
        cmd_id = int(cmd_id)
        if cmd_id in self._handlers:
            raise ValueError(f"command {command_name(cmd_id)} ({cmd_id}) already has a handler")
        self._handlers[cmd_id] = (fn, COMMANDS.get(cmd_id) if validate else None)

    def registered(self) -> list[int]:
        return sorted(self._handlers)

    def subscribe(self, router) -> None:
        """Register the message handlers with ``router.subscribe(msg_type, fn)``."""
        router.subscribe("COMMAND_LONG", self.handle_COMMAND_LONG)
        router.subscribe("COMMAND_INT", self.handle_COMMAND_INT)

    # -- message handlers -----------------------------------------------------
    def _for_us(self, msg) -> bool:
        return msg.target_system in (self.sysid, 0) and msg.target_component in (self.compid, 0)

    def handle_COMMAND_LONG(self, msg, src) -> None:
        if not self._for_us(msg):
            return
        req = CommandRequest(
            int(msg.command), float(msg.param1), float(msg.param2), float(msg.param3),
            float(msg.param4), float(msg.param5), float(msg.param6), float(msg.param7),
            confirmation=int(msg.confirmation), src=src, t_us=int(self._clock()))
        self._process(req)

    def handle_COMMAND_INT(self, msg, src) -> None:
        if not self._for_us(msg):
            return
        req = CommandRequest(
            int(msg.command), float(msg.param1), float(msg.param2), float(msg.param3),
            float(msg.param4), float(msg.x), float(msg.y), float(msg.z), is_int=True,
            frame=int(msg.frame), x=int(msg.x), y=int(msg.y), z=float(msg.z),
            src=src, t_us=int(self._clock()))
        self._process(req)

    # -- core -----------------------------------------------------------------
    def _process(self, req: CommandRequest) -> None:
        src = req.src
        who = (getattr(src, "link_id", None), getattr(src, "sysid", None),
               getattr(src, "compid", None), req.command)
        key = (req.is_int, req.frame, req.x, req.y, _param_key(req.params))
        seen = self._seen.get(who)
        if seen is not None and seen.key == key and (
                (seen.epoch == self._epoch and req.t_us - seen.t_first_us <= self.dup_window_us)
                or req.confirmation > seen.confirmation):
            seen.confirmation = max(seen.confirmation, req.confirmation)
            self.duplicates += 1
            self.ack(req, seen.result)
            return
        result, reason = self._execute(req)
        if result in (ACCEPTED, IN_PROGRESS):
            self._seen[who] = _Seen(key, result, reason, req.t_us, req.confirmation, self._epoch)
            self._seen.move_to_end(who)
            while len(self._seen) > _MAX_CACHE:
                self._seen.popitem(last=False)
        else:  # a refusal is not remembered: a repeat is tried again (the state may allow it now)
            self._seen.pop(who, None)
        self.ack(req, result)
        if reason and result not in (ACCEPTED, IN_PROGRESS) and self._text is not None:
            self._text.send(WARNING, reason, to=src)

    def forget_duplicates(self) -> None:
        """The vehicle's state changed: a repeat with the same ``confirmation`` is a new request
        from now on (a higher one is still a retransmission of what was accepted)."""
        self._epoch += 1

    def _execute(self, req: CommandRequest) -> tuple[int, str]:
        entry = self._handlers.get(req.command)
        if entry is None:
            return UNSUPPORTED, ""
        fn, spec = entry
        try:
            if spec is not None:
                spec.check(req)
            self.executed += 1
            out = fn(req)
        except CommandDenied as exc:
            return int(exc.result), exc.reason
        except Exception:  # a handler bug must not take the link down
            log.exception("handler for command %s raised", req.name)
            return FAILED, f"{req.name}: internal error"
        reason = ""
        if isinstance(out, tuple) and len(out) == 2:
            out, reason = out
        try:
            result = int(out)
        except (TypeError, ValueError):
            log.error("handler for command %s returned %r, not a MAV_RESULT", req.name, out)
            return FAILED, f"{req.name}: internal error"
        if result not in _VALID_RESULTS:
            log.error("handler for command %s returned unknown MAV_RESULT %d", req.name, result)
            return FAILED, f"{req.name}: internal error"
        return result, str(reason or "")

    def ack(self, req: CommandRequest, result: int, progress: int = 0) -> None:
        """Send COMMAND_ACK for ``req`` to its sender, e.g. the final result after IN_PROGRESS.

        ``progress`` is 0..100 (255 = unknown) and only meaningful with IN_PROGRESS.
        """
        src = req.src
        ack = mavlink2.MAVLink_command_ack_message(
            req.command, int(result), int(progress) & 0xFF, 0,
            int(getattr(src, "sysid", 0)), int(getattr(src, "compid", 0)))
        self._send(ack, src)
