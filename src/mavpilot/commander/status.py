"""Typed values between the commander, the navigator and the MAVLink layer.

These live apart from :mod:`commander.commander` and :mod:`navigation.navigator`
so that each side imports only the values, not the other's code. Numbers
that the MAVLink layer sends unchanged (MAV_RESULT, MAV_SEVERITY,
MAV_LANDED_STATE, MISSION_STATE) are plain ints with the common.xml values.
Times are simulation time in microseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from mavpilot.topics import ControlMode

# MAV_RESULT
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

# MAV_SEVERITY
SEV_EMERGENCY = 0
SEV_ALERT = 1
SEV_CRITICAL = 2
SEV_ERROR = 3
SEV_WARNING = 4
SEV_NOTICE = 5
SEV_INFO = 6

# MAV_LANDED_STATE
LANDED_UNDEFINED = 0
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

# MISSION_STATE (MISSION_CURRENT.mission_state)
MISSION_UNKNOWN = 0
MISSION_NO_MISSION = 1
MISSION_NOT_STARTED = 2
MISSION_ACTIVE = 3
MISSION_PAUSED = 4
MISSION_COMPLETE = 5

#: COMMAND_LONG ARM_DISARM param2 that skips checks (ArduPilot and PX4).
ARM_FORCE_MAGIC = 21196

# Failsafe names reported in CommanderStatus.failsafes (stable strings).
FS_GPS = "gps"
FS_GCS = "gcs"
FS_BATTERY = "battery"
FS_FENCE = "fence"
FS_CRASH = "crash"


class NavMode(str, Enum):
    """What the navigator must produce (one per behaviour, not per mode number)."""

    ATTITUDE = "attitude"        # AttitudeSetpoint only (level or set_attitude_target)
    ALT_HOLD = "alt_hold"        # attitude + baro altitude hold
    HEADING_ALT = "heading_alt"  # wing: hold heading and altitude
    HOLD = "hold"                # heli: station keep; wing: loiter about the entry point
    GUIDED = "guided"            # fly to / track the guided target
    CIRCLE = "circle"            # circle about a centre ahead of the vehicle
    LAND = "land"                # descend and detect touchdown
    RTL = "rtl"                  # climb, return home, land (heli) or loiter (wing)
    MISSION = "mission"          # execute the stored mission
    TAKEOFF = "takeoff"          # wing TAKEOFF mode: climb out, then loiter


@dataclass(frozen=True, slots=True)
class GcsLinkStatus:
    """What the MAVLink layer knows about ground-station heartbeats.

    Parameters
    ----------
    seen : bool
        A heartbeat from a ground station (MAV_TYPE_GCS) has been received.
    last_heartbeat_us : int
        Simulation time at which the newest GCS heartbeat was received.
    heartbeat_count : int
        GCS heartbeats received since start (monotonic). With it the
        commander measures the heartbeat period in *simulation* time; see
        :class:`mavpilot.commander.failsafe.GcsLinkMonitor` for the rule.
    last_message_us : int
        Simulation time of the newest message of any kind from a GCS
        (-1 if unknown); any traffic counts as "alive".
    """

    seen: bool = False
    last_heartbeat_us: int = -1
    heartbeat_count: int = 0
    last_message_us: int = -1


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    """Battery monitor reading; NaN for what is not measured."""

    timestamp_us: int
    voltage_v: float = math.nan
    remaining_frac: float = math.nan  # 0..1


@dataclass(frozen=True, slots=True)
class NavStatus:
    """What the commander needs from the navigator's previous tick."""

    landed: bool = False      # touchdown detected by a landing behaviour
    landing: bool = False     # a landing descent is in progress
    taking_off: bool = False  # a takeoff climb is in progress
    attitude_control: bool = False  # GUIDED flies a SET_ATTITUDE_TARGET: attitude loops only


@dataclass(frozen=True, slots=True)
class CommanderStatus:
    """Commander output, once per tick.

    ``custom_mode`` is the selected mode number (HEARTBEAT.custom_mode) and
    does not change during a GPS-loss fall-back; ``nav_mode`` and
    ``control_mode`` do, so the navigator and the law degrade while the
    mode the pilot chose is kept and resumed.
    """

    timestamp_us: int
    armed: bool
    custom_mode: int
    mode_name: str
    control_mode: ControlMode
    nav_mode: NavMode
    landed_state: int
    failsafes: frozenset[str]
    prearm_ok: bool
    prearm_failures: tuple[str, ...]
    mode_entry_count: int = 0  # bumped on every mode entry, so re-entries are seen
