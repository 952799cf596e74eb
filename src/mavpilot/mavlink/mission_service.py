"""MAVLink mission protocol server: upload, download, clear, set-current, guided goto.

Transport-free: built with a ``send(msg, to)`` callable (``to`` a router
``Source``, None = all links), it exposes ``handle_<MSG>(msg, src)``
(:meth:`MissionService.subscribe` registers them) and runs its timeouts on
simulation time in :meth:`MissionService.tick`. Choices (README "Missions"):

- Each item is requested with MISSION_REQUEST_INT addressed to the uploader,
  re-sent every ``MIS_RETRY_S`` up to ``MIS_RETRIES`` times without progress,
  then MAV_MISSION_ERROR. MISSION_ITEM_INT and legacy MISSION_ITEM accepted.
- An item ahead of the expected one is dropped and the expected one
  re-requested (ArduPilot, MAVLink guide); ``MIS_RETRIES`` such strikes, or
  ``seq >= count``, end it with INVALID_SEQUENCE. A duplicate (client resend)
  is dropped silently: the next request is already out.
- A rejection keeps the old mission; success replaces it atomically; a resend
  of an item of the upload just accepted (ACK lost) gets ACCEPTED again.
- Fence/rally are not built: upload UNSUPPORTED, download count 0, clear ACCEPTED.
- Fields a command does not use are stored as 0 (as ArduPilot stores only
  what a command uses); NaN in a defaulted parameter becomes the default;
  NaN yaw is kept ("keep heading").
"""

from __future__ import annotations

import math
import functools
from dataclasses import dataclass, replace
from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.mission_items import MissionReject, check_jump, item_from_msg, item_msg
from mavpilot.navigation import mission as m
from mavpilot.params import ParamDef, ParamStore

MISSION_PARAMS = (
    ParamDef("MIS_RETRY_S", 1.5, 0.05, 30.0, "s",
             "Sim time before an unanswered mission item request is re-sent"),
    ParamDef("MIS_RETRIES", 10.0, 0.0, 100.0, "",
             "Re-sends of one item request before the upload is abandoned"),
    ParamDef("MIS_MAX_ITEMS", 500.0, 1.0, 65534.0, "", "Largest mission accepted"),
    ParamDef("MIS_MAX_ALT_M", 10000.0, 10.0, 100000.0, "m",
             "Largest |altitude| accepted in a mission item"),
)

R = mavlink2  # MAV_MISSION_* / MAV_RESULT_* constants
MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
UINT16_MAX = 65535
GUIDED_GOTO, GUIDED_CHANGE_ALT = 2, 3  # MISSION_ITEM_INT.current flags
GUIDED_COMMANDS = frozenset({m.NAV_WAYPOINT, m.NAV_LOITER_UNLIM})

Sender = Callable[[Any, Any], None]
GuidedFn = Callable[[m.MissionItem, Any], int]


def mission_current_msg(seq: int, total: int, mission_state: int = 0,
                        mission_mode: int = 0) -> Any:
    """MISSION_CURRENT with its MAVLink 2 extensions: ``total`` excludes a stored
    home (UINT16_MAX: no mission), ``mission_state`` a MISSION_STATE,
    ``mission_mode`` 1 in a mission mode, 2 suspended, 0 unknown."""
    return mavlink2.MAVLink_mission_current_message(seq, total, mission_state, mission_mode)


def mission_item_reached_msg(seq: int) -> Any:
    """MISSION_ITEM_REACHED for item ``seq``."""
    return mavlink2.MAVLink_mission_item_reached_message(seq)


def statustext_msg(severity: int, text: str) -> Any:
    """STATUSTEXT (MAV_SEVERITY ``severity``), ``text`` cut to 50 bytes."""
    return mavlink2.MAVLink_statustext_message(severity, text.encode()[:50])


@dataclass
class _Upload:
    src: Any
    count: int
    items: list
    request_us: int  # sim time of the last request sent
    retries: int = 0
    strikes: int = 0

    @property
    def expected(self) -> int:
        return len(self.items)


def _addressed(fn: Callable) -> Callable:
    """Drop messages addressed to another system (target_system 0 is everyone)."""
    @functools.wraps(fn)
    def handler(self: "MissionService", msg: Any, src: Any) -> None:
        if getattr(msg, "target_system", 0) in (0, self.sysid):
            fn(self, msg, src)
    return handler


class MissionService:
    """The mission microservice of one vehicle.

    Parameters
    ----------
    mission : Mission
        The stored mission, changed only through replace_all/clear/set_current.
    send : callable
        ``send(msg, to)``; ``to`` is the requesting Source, or None to broadcast.
    params : ParamStore, optional
        Store holding :data:`MISSION_PARAMS` (declared into it if missing).
    on_guided_goto, on_change_alt : callable, optional
        ``fn(item, src) -> MAV_MISSION_RESULT`` for MISSION_ITEM(_INT) with
        ``current`` 2 (fly to) and 3 (change altitude); absent -> UNSUPPORTED.
    on_mission_changed : callable, optional
        ``fn()`` after a successful upload or clear.
    sysid : int
        This vehicle's system id; messages for other systems are ignored.
    """

    HANDLED = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
               "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL",
               "MISSION_SET_CURRENT")

    def __init__(self, mission: m.Mission, send: Sender, *, params: ParamStore | None = None,
                 on_guided_goto: GuidedFn | None = None, on_change_alt: GuidedFn | None = None,
                 on_mission_changed: Callable[[], None] | None = None, sysid: int = 1,
                 modes: frozenset[int] | None = None) -> None:
        if not callable(send):
            raise TypeError("send must be a callable send(msg, to)")
        self.mission = mission
        self._send = send
        self.params = params if params is not None else ParamStore()
        self.params.declare(MISSION_PARAMS)
        self.on_guided_goto = on_guided_goto
        self.on_change_alt = on_change_alt
        self.on_mission_changed = on_mission_changed
        self.sysid = sysid
        self.modes = modes  # the vehicle's mode numbers: a DO_SET_MODE item must name one
        self.mission_state = R.MISSION_STATE_NO_MISSION  # navigator updates ACTIVE/PAUSED/COMPLETE
        self.mission_mode = 0
        self.now_us = 0
        self._upload: _Upload | None = None
        self._accepted: tuple[Any, int] | None = None  # (src, count) of the last upload
        self.downloader: Any = None  # source of the download in progress, if any

    # -- wiring ---------------------------------------------------------
    def subscribe(self, router: Any) -> None:
        """Register every ``handle_<MSG>`` on ``router.subscribe(msg_type, fn)``."""
        for name in self.HANDLED:
            router.subscribe(name, getattr(self, f"handle_{name}"))

    def command_handlers(self) -> dict[int, Callable[[Any], int]]:
        """COMMAND_LONG/INT handlers this service provides, by MAV_CMD id."""
        return {R.MAV_CMD_DO_SET_MISSION_CURRENT: self.cmd_do_set_mission_current}

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def tick(self, t_us: int) -> None:
        """Advance simulation time to ``t_us`` (us); re-sends or abandons a stalled upload."""
        if t_us < self.now_us:
            raise ValueError(f"sim time went backwards: {t_us} us < {self.now_us} us")
        self.now_us = int(t_us)
        up = self._upload
        if up is None or self.now_us - up.request_us < self.params["MIS_RETRY_S"] * 1e6:
            return
        if up.retries >= self.params["MIS_RETRIES"]:
            self._fail(up.src, R.MAV_MISSION_ERROR,
                       f"mission upload timed out at item {up.expected}")
        else:
            up.retries += 1
            self._request(up)

    # -- upload ---------------------------------------------------------
    @_addressed
    def handle_MISSION_COUNT(self, msg: Any, src: Any) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype != MISSION:
            self._ack(src, R.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self._busy_for(src):
            return
        self._upload = None  # a new count from the uploader restarts its upload
        self._accepted = None  # and ends the grace for repeats of the previous one
        if msg.count > self.params["MIS_MAX_ITEMS"]:
            self._fail(src, R.MAV_MISSION_NO_SPACE,
                       f"mission of {msg.count} items > {self.params['MIS_MAX_ITEMS']:.0f}")
        elif msg.count == 0:
            self._commit(src, [])
        else:
            self._upload = _Upload(src, int(msg.count), [], self.now_us)
            self._request(self._upload)

    @_addressed
    def handle_MISSION_ITEM_INT(self, msg: Any, src: Any) -> None:
        if msg.current in (GUIDED_GOTO, GUIDED_CHANGE_ALT):
            self._guided(msg, src)
            return
        if getattr(msg, "mission_type", MISSION) != MISSION:
            self._ack(src, R.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        up = self._upload
        if up is None:
            done = self._accepted
            if done is not None and done[0] == src and msg.seq < done[1]:
                self._ack(src, R.MAV_MISSION_ACCEPTED)  # our ACK was lost: repeat it
            else:
                self._ack(src, R.MAV_MISSION_ERROR)  # no upload in progress
            return
        if self._busy_for(src):
            return
        if msg.seq >= up.count:
            self._fail(src, R.MAV_MISSION_INVALID_SEQUENCE,
                       f"item seq {msg.seq} >= count {up.count}")
            return
        if msg.seq < up.expected:
            # Duplicate: dropped. The request for the next item is already out;
            # answering it again would double the traffic for the rest of the upload.
            return
        if msg.seq > up.expected:
            up.strikes += 1
            if up.strikes > self.params["MIS_RETRIES"]:
                self._fail(src, R.MAV_MISSION_INVALID_SEQUENCE,
                           f"got item {msg.seq}, expected {up.expected}")
            else:
                self._request(up)  # drop it and ask again for the one we need
            return
        try:
            item = item_from_msg(msg, self.params["MIS_MAX_ALT_M"], self.modes)
            check_jump(item, up.count)
        except MissionReject as exc:
            self._fail(src, exc.result, f"mission item {msg.seq}: {exc}")
            return
        up.items.append(item)
        up.retries = up.strikes = 0
        if up.expected == up.count:
            self._commit(src, up.items)
        else:
            self._request(up)

    handle_MISSION_ITEM = handle_MISSION_ITEM_INT  # legacy float item, same rules

    @_addressed
    def handle_MISSION_ACK(self, msg: Any, src: Any) -> None:
        up = self._upload
        if up is not None and up.src == src and msg.type != R.MAV_MISSION_ACCEPTED:
            # Client cancelled (or failed) mid-upload: drop it, keep the old mission.
            self._upload = None
            self._ack(src, R.MAV_MISSION_OPERATION_CANCELLED)
        elif src == self.downloader:
            self.downloader = None  # the client's final ACK ends its download

    def _request(self, up: _Upload) -> None:
        up.request_us = self.now_us
        self._send(mavlink2.MAVLink_mission_request_int_message(
            up.src.sysid, up.src.compid, up.expected, MISSION), up.src)

    def _commit(self, src: Any, items: list, mission_type: int = MISSION) -> None:
        self._upload = None
        self.mission.replace_all(items)
        self._accepted = (src, len(items))
        self.mission_state = R.MISSION_STATE_NOT_STARTED if items else R.MISSION_STATE_NO_MISSION
        self._ack(src, R.MAV_MISSION_ACCEPTED, mission_type)  # the type asked about (ALL stays ALL)
        if self.on_mission_changed is not None:
            self.on_mission_changed()

    def _busy_for(self, src: Any) -> bool:
        """Deny ``src`` (and say so) when another source's upload is in progress."""
        if self._upload is not None and self._upload.src != src:
            self._ack(src, R.MAV_MISSION_DENIED)
            return True
        return False

    # -- download -------------------------------------------------------
    @_addressed
    def handle_MISSION_REQUEST_LIST(self, msg: Any, src: Any) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype not in (MISSION, FENCE, RALLY):
            self._ack(src, R.MAV_MISSION_UNSUPPORTED, mtype)
            return
        count = len(self.mission) if mtype == MISSION else 0  # fence/rally: not built, empty
        self.downloader = src
        self._send(mavlink2.MAVLink_mission_count_message(src.sysid, src.compid, count, mtype),
                   src)

    @_addressed
    def handle_MISSION_REQUEST_INT(self, msg: Any, src: Any) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        n = len(self.mission) if mtype == MISSION else 0
        if not 0 <= msg.seq < n:
            self._ack(src, R.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        item = self.mission[msg.seq]
        legacy = msg.get_type() == "MISSION_REQUEST"
        self._send(item_msg(item, src, msg.seq == self.mission.current_seq, legacy), src)

    handle_MISSION_REQUEST = handle_MISSION_REQUEST_INT  # answered with a float MISSION_ITEM

    # -- clear, current ---------------------------------------------------
    @_addressed
    def handle_MISSION_CLEAR_ALL(self, msg: Any, src: Any) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype in (FENCE, RALLY):
            self._ack(src, R.MAV_MISSION_ACCEPTED, mtype)  # nothing stored to clear
        elif mtype not in (MISSION, ALL):
            self._ack(src, R.MAV_MISSION_UNSUPPORTED, mtype)
        elif not self._busy_for(src):
            self._commit(src, [], mtype)

    @_addressed
    def handle_MISSION_SET_CURRENT(self, msg: Any, src: Any) -> None:
        self.set_current(msg.seq)

    def cmd_do_set_mission_current(self, req: Any) -> int:
        """MAV_CMD_DO_SET_MISSION_CURRENT (224): ``req.params[0]`` seq (-1 or NaN: keep).

        ``param2`` (reset) must be 0 or 1; resetting jump counters is the
        navigator's job. Returns a MAV_RESULT.
        """
        seq_f, reset = float(req.params[0]), float(req.params[1])
        if math.isnan(reset):
            reset = 0.0
        if reset not in (0.0, 1.0):
            self._text(R.MAV_SEVERITY_WARNING, f"set mission current: bad reset {reset:g}")
            return R.MAV_RESULT_DENIED
        if math.isnan(seq_f) or seq_f == -1:
            seq_f = float(self.mission.current_seq)
        if seq_f != round(seq_f):
            self._text(R.MAV_SEVERITY_WARNING, f"set mission current: bad seq {seq_f:g}")
            return R.MAV_RESULT_DENIED
        return R.MAV_RESULT_ACCEPTED if self.set_current(int(seq_f)) else R.MAV_RESULT_DENIED

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` current and broadcast MISSION_CURRENT; STATUSTEXT and False if invalid."""
        try:
            self.mission.set_current(seq)
        except IndexError:
            self._text(R.MAV_SEVERITY_WARNING,
                       f"mission: no item {seq} (have {len(self.mission)})")
            return False
        self._send(self.current_msg(), None)
        return True

    def current_msg(self) -> Any:
        """MISSION_CURRENT for the stored mission; ``total`` excludes a stored home."""
        n = len(self.mission)
        total = UINT16_MAX if n == 0 else n - self.mission.first_flown_seq()
        return mission_current_msg(self.mission.current_seq, total, self.mission_state,
                                   self.mission_mode)

    # -- guided ------------------------------------------------------------
    def _guided(self, msg: Any, src: Any) -> None:
        change_alt = msg.current == GUIDED_CHANGE_ALT
        fn = self.on_change_alt if change_alt else self.on_guided_goto
        try:
            if msg.command not in GUIDED_COMMANDS:
                raise MissionReject(R.MAV_MISSION_UNSUPPORTED, f"guided command {msg.command}")
            item = item_from_msg(msg, self.params["MIS_MAX_ALT_M"], self.modes)
        except MissionReject as exc:
            self._fail(src, exc.result, f"guided: {exc}", end_upload=False)
            return
        result = R.MAV_MISSION_UNSUPPORTED if fn is None else int(fn(replace(item, seq=0), src))
        self._ack(src, result)

    # -- replies -----------------------------------------------------------
    def _ack(self, src: Any, result: int, mission_type: int = MISSION) -> None:
        self._send(mavlink2.MAVLink_mission_ack_message(src.sysid, src.compid, result,
                                                        mission_type), src)

    def _fail(self, src: Any, result: int, why: str, end_upload: bool = True) -> None:
        """Tell ``src`` why (STATUSTEXT + ACK) and end its upload; the old mission stays."""
        if end_upload and self._upload is not None and self._upload.src == src:
            self._upload = None
        self._text(R.MAV_SEVERITY_WARNING, why, src)
        self._ack(src, result)

    def _text(self, severity: int, text: str, to: Any = None) -> None:
        self._send(statustext_msg(severity, text), to)
