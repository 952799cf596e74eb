"""The MAVLink parameter microservice over :class:`mavpilot.params.ParamStore`.

* PARAM_REQUEST_LIST -> every parameter as PARAM_VALUE to the requester,
  with ``param_count`` = table size and ``param_index`` = declaration order.
  The list is paced: :meth:`ParamService.tick` sends at most ``per_tick``
  values (default 5) per call, shared round-robin between the sources
  that asked. Called from a 50 Hz (simulation time) telemetry task that is
  250 values/s, a 200-parameter table in 0.8 s; use ``per_tick`` 2-3 on a
  57600-baud radio (about 150 PARAM_VALUE/s). A new list request restarts
  that source's list. MAVProxy and QGC re-ask missing indices by
  PARAM_REQUEST_READ.
* PARAM_REQUEST_READ by index, or by name when ``param_index`` is -1;
  answered at once to the requester.
* PARAM_SET: checked with ``ParamStore.check``. Accepted -> set and
  PARAM_VALUE to every ground station (as ArduPilot broadcasts). Refused
  (out of range, NaN) -> the old value echoed to the setter plus a
  STATUSTEXT saying why; unknown name -> a STATUSTEXT (nothing to echo).

Every parameter is MAV_PARAM_TYPE_REAL32. A PARAM_SET declaring another
type is read as the float it carries (ArduPilot's C-cast convention, the
one MAVSDK and MAVProxy use with an ArduPilot autopilot). A value that is a
bound rounded to float32 (0.3 arrives as 0.30000001) counts as that bound.
Changes made to the store by other code (a parameter file load) are
broadcast too when ``broadcast_changes`` is set.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.statustext import WARNING, StatusTextOut, as_send
from mavpilot.params import ParamError, ParamStore

log = logging.getLogger(__name__)

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
ID_LEN = 16  # PARAM_*.param_id is char[16], NUL-padded, not terminated when full


def decode_param_id(raw) -> str:
    """Parameter name from a ``param_id`` field given as str or bytes (NUL-padded)."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\0", 1)[0].decode("ascii", errors="replace")
    else:
        raw = str(raw).split("\0", 1)[0]
    return raw[:ID_LEN].strip()


def _snap_to_bound(store: ParamStore, name: str, value: float) -> float:
    d = store.definition(name)
    for bound in (d.min, d.max):
        if math.isfinite(bound) and float(np.float32(bound)) == value:
            return float(bound)
    return value


class ParamService:
    """Answers the parameter protocol for one component.

    Parameters
    ----------
    store : ParamStore
        The parameter table (its declaration order is ``param_index``).
    sender : callable or object with ``.send``
        ``send(msg, to)``; ``to=None`` means every ground station.
    sysid, compid : int
        Our ids; requests addressed to 0 are accepted too.
    per_tick : int
        PARAM_VALUE messages per :meth:`tick` for list transfers.
    broadcast_changes : bool
        Broadcast PARAM_VALUE when the store changes for any reason.
    """

    def __init__(self, store: ParamStore, sender, sysid: int = 1, compid: int = 1,
                 per_tick: int = 5, broadcast_changes: bool = True) -> None:
        if int(per_tick) < 1:
            raise ValueError(f"per_tick must be >= 1, got {per_tick}")
        self.store = store
        self._send = as_send(sender)
        self._text = StatusTextOut(self._send)
        self.sysid, self.compid = int(sysid), int(compid)
        self.per_tick = int(per_tick)
        self._names: list[str] = []
        self._index: dict[str, int] = {}
        self._pending: dict = {}  # source -> next index of its list transfer
        self._echoed: str | None = None
        self._broadcast_changes = bool(broadcast_changes)
        store.subscribe(self._on_change)

    # -- helpers ----------------------------------------------------------------
    def _refresh(self) -> None:
        if len(self._names) != len(self.store):
            self._names = self.store.names()
            self._index = {n: i for i, n in enumerate(self._names)}

    def param_value(self, name: str):
        """PARAM_VALUE message for ``name`` (current value, REAL32)."""
        self._refresh()
        return mavlink2.MAVLink_param_value_message(
            name.encode("ascii"), float(self.store[name]), REAL32, len(self._names), self._index[name])

    def _for_us(self, msg) -> bool:
        return msg.target_system in (self.sysid, 0) and msg.target_component in (self.compid, 0)

    def _on_change(self, name: str, value: float) -> None:
        self._echoed = name
        if self._broadcast_changes:
            self._send(self.param_value(name), None)

    @property
    def busy(self) -> bool:
        """True while a list transfer is still being paced out."""
        return bool(self._pending)

    # -- router wiring ------------------------------------------------------------
    def subscribe(self, router) -> None:
        router.subscribe("PARAM_REQUEST_LIST", self.handle_PARAM_REQUEST_LIST)
        router.subscribe("PARAM_REQUEST_READ", self.handle_PARAM_REQUEST_READ)
        router.subscribe("PARAM_SET", self.handle_PARAM_SET)

    # -- message handlers -----------------------------------------------------------
    def handle_PARAM_REQUEST_LIST(self, msg, src) -> None:
        if not self._for_us(msg):
            return
        self._pending.pop(src, None)
        self._pending[src] = 0  # (re)start, and go to the back of the round-robin

    def handle_PARAM_REQUEST_READ(self, msg, src) -> None:
        if not self._for_us(msg):
            return
        self._refresh()
        index = int(msg.param_index)
        if index == -1:
            name = decode_param_id(msg.param_id)
            if name not in self._index:
                self._text.send(WARNING, f"unknown parameter {name!r}", to=src)
                return
        elif 0 <= index < len(self._names):
            name = self._names[index]
        else:
            self._text.send(WARNING, f"no parameter index {index} (count {len(self._names)})", to=src)
            return
        self._send(self.param_value(name), src)

    def handle_PARAM_SET(self, msg, src) -> None:
        if not self._for_us(msg):
            return
        name = decode_param_id(msg.param_id)
        if name not in self.store:
            self._text.send(WARNING, f"PARAM_SET: unknown parameter {name!r}", to=src)
            return
        value = _snap_to_bound(self.store, name, float(msg.param_value))
        why = self.store.check(name, value)
        if why is not None:
            self._send(self.param_value(name), src)  # the old value: nothing changed
            self._text.send(WARNING, why, to=src)  # check() names the parameter and bounds
            return
        self._echoed = None
        try:
            self.store.set(name, value)
        except ParamError as exc:  # a race with check() is not possible; keep it safe
            self._send(self.param_value(name), src)
            self._text.send(WARNING, str(exc), to=src)
            return
        except Exception:  # another listener failed; the value is set, say so
            log.exception("listener of parameter %s raised", name)
        if self._echoed != name or not self._broadcast_changes:
            self._send(self.param_value(name), None)  # unchanged value: still echo

    # -- pacing ---------------------------------------------------------------------
    def tick(self, t_us: int = 0) -> int:
        """Send up to ``per_tick`` PARAM_VALUE of pending list transfers; returns how many."""
        if not self._pending:
            return 0
        self._refresh()
        budget = self.per_tick
        sent = 0
        count = len(self._names)
        while budget > 0 and self._pending:
            for src in list(self._pending):
                i = self._pending[src]
                if i >= count:
                    del self._pending[src]
                    continue
                self._send(mavlink2.MAVLink_param_value_message(
                    self._names[i].encode("ascii"), float(self.store[self._names[i]]), REAL32,
                    count, i), src)
                sent += 1
                budget -= 1
                if i + 1 >= count:
                    del self._pending[src]
                else:
                    self._pending[src] = i + 1
                if budget == 0:
                    break
        return sent
