"""Mission items and the stored mission (ArduPilot AP_Mission's job, minus execution).

Items mirror MISSION_ITEM_INT so a mission round-trips through MAVLink
unchanged: ``x``/``y`` are degE7 integers for global frames (metres for
local frames), ``z`` is metres in the item's frame.

Sequence rule (documented in the README): seq 0 is home, as MAVProxy and
QGroundControl upload it (frame 0, NAV_WAYPOINT at home); items from seq 1
are flown. A client that puts its first waypoint at seq 0 (MAVSDK) is
accepted too: when item 0 is not at home it is flown as well
(:meth:`Mission.first_flown_seq`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

# MAV_CMD values the navigator executes (subset of common.xml MAV_CMD).
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TURNS = 18
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
DO_SET_MODE = 176
DO_JUMP = 177
DO_CHANGE_SPEED = 178
SUPPORTED_COMMANDS = frozenset({
    NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
    NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, DO_SET_MODE, DO_JUMP, DO_CHANGE_SPEED,
})
#: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: DO_SET_MODE's param1 must carry it (param2 is the mode).
MODE_FLAG_CUSTOM = 1
NAV_COMMANDS = frozenset({
    NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
    NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF,
})

# MAV_FRAME values accepted for items.
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})
SUPPORTED_FRAMES = GLOBAL_FRAMES | RELATIVE_FRAMES | {FRAME_MISSION}


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item, fields as in MISSION_ITEM_INT."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0  # latitude degE7 (global frames)
    y: int = 0  # longitude degE7
    z: float = 0.0  # altitude m (MSL for frame 0/5, above home for 3/6)
    autocontinue: int = 1
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS

    def alt_above_home_m(self, home_alt_m: float) -> float:
        """Target altitude above home, whatever the item's frame."""
        if self.frame in GLOBAL_FRAMES:
            return self.z - home_alt_m
        return self.z

    def has_position(self) -> bool:
        """False for items whose lat/lon are 0/0 (meaning: here / current position)."""
        return not (self.x == 0 and self.y == 0)

    def finite(self) -> bool:
        """True when the fields that must be numbers are; param4 (yaw) may be NaN = keep heading."""
        return all(math.isfinite(v) for v in (self.param1, self.param2, self.param3, self.z))

    @property
    def yaw_deg(self) -> float | None:
        """Commanded yaw (param4) in degrees, or None for NaN (keep heading)."""
        return self.param4 if math.isfinite(self.param4) else None


class Mission:
    """The stored mission, with the current item index.

    Not thread-shared: owned by the autopilot, changed by the mission
    protocol (upload, clear, set-current) and read by the navigator.
    """

    def __init__(self) -> None:
        self._items: list[MissionItem] = []
        self.current_seq = 0
        self.version = 0  # bumped on every change so the navigator can notice

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, seq: int) -> MissionItem:
        return self._items[seq]

    @property
    def items(self) -> tuple[MissionItem, ...]:
        return tuple(self._items)

    def replace_all(self, items: list[MissionItem]) -> None:
        self._items = [replace(it, seq=i) for i, it in enumerate(items)]
        self.current_seq = self.first_flown_seq() if self._items else 0
        self.version += 1

    def clear(self) -> None:
        self.replace_all([])

    def set_current(self, seq: int) -> None:
        if not 0 <= seq < len(self._items):
            raise IndexError(f"mission has {len(self._items)} items, no seq {seq}")
        self.current_seq = seq
        self.version += 1

    def first_flown_seq(self) -> int:
        """Seq 0 is home (skipped) when it is a plain waypoint in frame 0, else 0."""
        if not self._items:
            return 0
        first = self._items[0]
        is_home = first.command == NAV_WAYPOINT and first.frame == FRAME_GLOBAL
        return 1 if is_home and len(self._items) > 1 else 0
