"""Per-link telemetry stream rates on simulation time.

Every ground-station link has its own table (:class:`LinkStreams`): message
name -> interval, started from :data:`DEFAULT_RATES_HZ` and changed by that
link's SET_MESSAGE_INTERVAL (command 511), legacy REQUEST_DATA_STREAM and
one-shot REQUEST_MESSAGE (512) / REQUEST_AUTOPILOT_CAPABILITIES (520).
``due(t_us)`` says which messages the telemetry task should build for the
link now; the builders live in :mod:`mavpilot.mavlink.telemetry`.

Defaults (rates in Hz of simulation time). ArduPilot SITL streams each group
at the rate the ground station asks for (MAVProxy asks 4 Hz for every
group); these defaults give a ground station that asks for nothing (plain
pymavlink, MAVSDK) what it shows, with attitude fast enough for a horizon:
HEARTBEAT 1, SYS_STATUS 1, ATTITUDE 10, ATTITUDE_QUATERNION 4 (MAVSDK's
attitude), GLOBAL_POSITION_INT 5, LOCAL_POSITION_NED 5, GPS_RAW_INT 2,
VFR_HUD 4, EXTENDED_SYS_STATE 1, HOME_POSITION 1 (MAVSDK's home() waits
for it), BATTERY_STATUS 1, SERVO_OUTPUT_RAW 2, MISSION_CURRENT 1,
SIM_STATE 5 (SITL truth; drop it from ``defaults_hz`` on real hardware).
AUTOPILOT_VERSION is sent only on request.

HEARTBEAT is fixed at its default: a link's heartbeat is what keeps ground
stations (and their link-loss timers) alive, so it cannot be disabled or
slowed. Requested rates above ``max_rate_hz`` are clamped to it.

REQUEST_DATA_STREAM groups follow ArduPilot's SRx_ parameters
(:data:`STREAM_GROUPS`); MAV_DATA_STREAM_ALL applies to every group, and a
rate of 0 or ``start_stop = 0`` stops the group.
"""

from __future__ import annotations

import logging
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.commands import (
    ACCEPTED, DENIED, UNSUPPORTED, CommandDenied, CommandRequest, value_or)
from mavpilot.mavlink.statustext import as_send

log = logging.getLogger(__name__)

DEFAULT_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "ATTITUDE": 10.0,
    "ATTITUDE_QUATERNION": 4.0,
    "GLOBAL_POSITION_INT": 5.0,
    "LOCAL_POSITION_NED": 5.0,
    "GPS_RAW_INT": 2.0,
    "VFR_HUD": 4.0,
    "EXTENDED_SYS_STATE": 1.0,
    "HOME_POSITION": 1.0,
    "BATTERY_STATUS": 1.0,
    "SERVO_OUTPUT_RAW": 2.0,
    "MISSION_CURRENT": 1.0,
    "SIM_STATE": 5.0,
}
#: Produced only when asked for (REQUEST_MESSAGE or SET_MESSAGE_INTERVAL).
ON_REQUEST: tuple[str, ...] = ("AUTOPILOT_VERSION",)
FIXED: frozenset[str] = frozenset({"HEARTBEAT"})

#: MAV_DATA_STREAM id -> message names (ArduPilot's SRx_ groups, restricted
#: to what mavpilot can produce; names not produced are skipped).
STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    mavlink2.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_IMU", "SCALED_IMU2", "SCALED_PRESSURE"),
    mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS: (
        "SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT", "NAV_CONTROLLER_OUTPUT",
        "EXTENDED_SYS_STATE"),
    mavlink2.MAV_DATA_STREAM_RC_CHANNELS: ("SERVO_OUTPUT_RAW", "RC_CHANNELS"),
    mavlink2.MAV_DATA_STREAM_RAW_CONTROLLER: (),
    mavlink2.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink2.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE", "ATTITUDE_QUATERNION", "SIM_STATE"),
    mavlink2.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink2.MAV_DATA_STREAM_EXTRA3: ("BATTERY_STATUS", "HOME_POSITION", "SYSTEM_TIME"),
}

MSG_ID = {cls.msgname: mid for mid, cls in mavlink2.mavlink_map.items()}
MSG_NAME = {mid: name for name, mid in MSG_ID.items()}


class LinkStreams:
    """One link's stream table. Intervals are simulation-time microseconds.

    Parameters
    ----------
    defaults_us : dict
        Message name -> default interval in us (-1 = off until asked).
    min_interval_us : int
        Shortest interval a request may set (the rate cap).
    """

    __slots__ = ("_default_us", "_interval_us", "_next_us", "_once", "_min_us", "_earliest_us", "_phase_us")

    def __init__(self, defaults_us: dict[str, int], min_interval_us: int) -> None:
        self._default_us = dict(defaults_us)
        self._interval_us = dict(defaults_us)
        self._next_us: dict[str, int | None] = {n: None for n, v in defaults_us.items() if v > 0}
        # The default streams start staggered over their interval (the first, HEARTBEAT, at
        # once) rather than all on the link's first tick and every second after it: a tick
        # that builds every stream is a tick the autopilot answers the plant late.
        n = len(self._next_us)
        self._phase_us = {name: i * defaults_us[name] // n for i, name in enumerate(self._next_us)}
        self._once: list[str] = []
        self._min_us = int(min_interval_us)
        self._earliest_us: int | None = None  # None: some stream waits for its first release

    def producible(self, name: str) -> bool:
        return name in self._default_us

    def interval_us(self, name: str) -> int:
        """Current interval in us: > 0 streamed, -1 disabled, 0 not produced (MESSAGE_INTERVAL)."""
        return self._interval_us.get(name, 0)

    def set_interval(self, name: str, interval_us: int) -> int:
        """Set ``name``'s interval (-1 disable, 0 default, > 0 us); returns the interval applied.

        Raises ValueError for a message this link cannot produce, a fixed
        message (HEARTBEAT) or an interval below -1.
        """
        if name not in self._default_us:
            raise ValueError(f"{name} is not produced")
        interval_us = int(interval_us)
        if interval_us < -1:
            raise ValueError(f"interval {interval_us} us is invalid (-1 disable, 0 default, > 0 us)")
        if interval_us == 0:
            interval_us = self._default_us[name]
        elif interval_us > 0:
            interval_us = max(interval_us, self._min_us)
        if name in FIXED and interval_us != self._default_us[name]:
            raise ValueError(f"{name} rate is fixed")
        if interval_us == self._interval_us[name]:
            return interval_us
        self._interval_us[name] = interval_us
        self._phase_us.pop(name, None)  # a rate asked for starts at once
        if interval_us > 0:
            self._next_us[name] = None  # release at the next due() call
            self._earliest_us = None
        else:
            self._next_us.pop(name, None)
        return interval_us

    def request_once(self, name: str) -> None:
        """Have ``due`` return ``name`` once (REQUEST_MESSAGE)."""
        if name not in self._default_us:
            raise ValueError(f"{name} is not produced")
        if name not in self._once:
            self._once.append(name)

    def due(self, t_us: int) -> list[str]:
        """Names of the messages to send on this link at simulation time ``t_us``.

        Releases are on each stream's grid (``next += interval``), so the
        average rate holds whatever the telemetry tick; after a time jump the
        grid restarts at ``t_us``. A default stream's first release is
        its stagger phase after the first call. One-shot requests are
        returned once.
        """
        out: list[str] = []
        if self._earliest_us is None or t_us + 1 >= self._earliest_us:
            earliest = None
            for name, nxt in self._next_us.items():
                interval = self._interval_us[name]
                if nxt is None and self._phase_us:
                    phase = self._phase_us.pop(name, 0)
                    if phase:
                        nxt = self._next_us[name] = t_us + phase
                if nxt is None or t_us + 1 >= nxt:
                    out.append(name)
                    nxt = t_us + interval if nxt is None else nxt + interval
                    if nxt <= t_us:
                        nxt = t_us + interval
                    self._next_us[name] = nxt
                if earliest is None or nxt < earliest:
                    earliest = nxt
            self._earliest_us = earliest if earliest is not None else 2**62
        if self._once:
            out.extend(n for n in self._once if n not in out)
            self._once.clear()
        return out


class StreamService:
    """Stream tables for every link plus the MAVLink requests that change them.

    Parameters
    ----------
    sender : callable or object with ``.send``, optional
        Used for MESSAGE_INTERVAL replies.
    defaults_hz : dict
        Message name -> default rate in Hz (0 = produced but off by default).
    on_request : sequence of str
        Extra names produced only on request.
    max_rate_hz : float
        Cap on requested rates.
    sysid, compid : int
        Our ids, for REQUEST_DATA_STREAM addressing.
    """

    def __init__(self, sender=None, defaults_hz: dict[str, float] | None = None,
                 on_request=ON_REQUEST, max_rate_hz: float = 50.0,
                 sysid: int = 1, compid: int = 1) -> None:
        if not (math.isfinite(max_rate_hz) and max_rate_hz > 0):
            raise ValueError(f"max_rate_hz must be positive, got {max_rate_hz}")
        defaults_hz = DEFAULT_RATES_HZ if defaults_hz is None else defaults_hz
        self._defaults_us: dict[str, int] = {}
        for name, hz in defaults_hz.items():
            if name not in MSG_ID:
                raise ValueError(f"{name!r} is not a MAVLink message name")
            if not (math.isfinite(hz) and hz >= 0):
                raise ValueError(f"{name}: rate must be >= 0 Hz, got {hz}")
            self._defaults_us[name] = int(round(1e6 / hz)) if hz > 0 else -1
        for name in on_request:
            if name not in MSG_ID:
                raise ValueError(f"{name!r} is not a MAVLink message name")
            self._defaults_us.setdefault(name, -1)
        self._send = as_send(sender) if sender is not None else None
        self._min_us = int(round(1e6 / max_rate_hz))
        self._links: dict = {}
        self.sysid, self.compid = int(sysid), int(compid)

    def link(self, link_id) -> LinkStreams:
        """The stream table of ``link_id`` (created with the defaults on first use)."""
        ls = self._links.get(link_id)
        if ls is None:
            ls = self._links[link_id] = LinkStreams(self._defaults_us, self._min_us)
        return ls

    def links(self) -> list:
        return list(self._links)

    def due(self, link_id, t_us: int) -> list[str]:
        return self.link(link_id).due(t_us)

    # -- command handlers (CommandService registry) ---------------------------
    def register_commands(self, commands) -> None:
        """Register the 510/511/512/520 handlers with a CommandService."""
        commands.register(mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL, self.cmd_get_message_interval)
        commands.register(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, self.cmd_set_message_interval)
        commands.register(mavlink2.MAV_CMD_REQUEST_MESSAGE, self.cmd_request_message)
        commands.register(mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                          self.cmd_request_autopilot_capabilities)

    def _name(self, req: CommandRequest, index: int = 1) -> str:
        mid = req.param(index)
        name = MSG_NAME.get(int(mid)) if math.isfinite(mid) and mid == int(mid) else None
        if name is None:
            raise CommandDenied(f"{req.name}: {mid:g} is not a message id")
        if not self.link(req.src.link_id).producible(name):
            raise CommandDenied(f"{req.name}: {name} not produced", UNSUPPORTED)
        return name

    def _reply_interval(self, req: CommandRequest, name: str) -> None:
        if self._send is not None:
            msg = mavlink2.MAVLink_message_interval_message(
                MSG_ID[name], self.link(req.src.link_id).interval_us(name))
            self._send(msg, req.src)

    def cmd_get_message_interval(self, req: CommandRequest) -> int:
        """510: reply MESSAGE_INTERVAL for message p1 on the requesting link."""
        self._reply_interval(req, self._name(req))
        return ACCEPTED

    def cmd_set_message_interval(self, req: CommandRequest) -> int:
        """511: p1 message id, p2 interval us (-1 off, 0 default); replies MESSAGE_INTERVAL."""
        name = self._name(req)
        interval = req.p2
        if not math.isfinite(interval) or interval != int(interval):
            raise CommandDenied(f"{req.name}: interval {interval:g} us is not whole")
        try:
            self.link(req.src.link_id).set_interval(name, int(interval))
        except ValueError as exc:
            raise CommandDenied(f"{req.name}: {exc}") from None
        self._reply_interval(req, name)
        return ACCEPTED

    def cmd_request_message(self, req: CommandRequest) -> int:
        """512: send message p1 once on the requesting link."""
        self.link(req.src.link_id).request_once(self._name(req))
        return ACCEPTED

    def cmd_request_autopilot_capabilities(self, req: CommandRequest) -> int:
        """520: p1 = 1 (or NaN) sends AUTOPILOT_VERSION once."""
        if value_or(req, 1, 1.0) != 1.0:
            return ACCEPTED  # p1 0: nothing requested
        if not self.link(req.src.link_id).producible("AUTOPILOT_VERSION"):
            return DENIED
        self.link(req.src.link_id).request_once("AUTOPILOT_VERSION")
        return ACCEPTED

    # -- legacy REQUEST_DATA_STREAM -----------------------------------------
    def subscribe(self, router) -> None:
        router.subscribe("REQUEST_DATA_STREAM", self.handle_REQUEST_DATA_STREAM)

    def handle_REQUEST_DATA_STREAM(self, msg, src) -> None:
        if msg.target_system not in (self.sysid, 0) or msg.target_component not in (self.compid, 0):
            return
        stream = int(msg.req_stream_id)
        if stream == mavlink2.MAV_DATA_STREAM_ALL:
            groups = list(STREAM_GROUPS.values())
        elif stream in STREAM_GROUPS:
            groups = [STREAM_GROUPS[stream]]
        else:
            log.debug("REQUEST_DATA_STREAM for unknown stream %d ignored", stream)
            return
        rate_hz = int(msg.req_message_rate) if msg.start_stop else 0
        interval = int(round(1e6 / rate_hz)) if rate_hz > 0 else -1
        ls = self.link(src.link_id)
        for names in groups:
            for name in names:
                if ls.producible(name) and name not in FIXED:
                    ls.set_interval(name, interval)
