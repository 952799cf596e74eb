"""Flight-mode tables as data: ArduCopter numbers for the helicopter, ArduPlane for the wing.

The numbers are what HEARTBEAT.custom_mode carries, so pymavlink's
``mode_mapping()``, MAVProxy ``mode X`` and MAVSDK work unchanged. Each
:class:`ModeSpec` says which loops the law closes (ControlMode flags), whether
the mode needs a position estimate (GPS), whether arming is allowed in it,
what the navigator does (:class:`NavMode`), and what it degrades to when the
position estimate is lost.

How the seeds' behaviours map onto the tables
---------------------------------------------
Helicopter (BabyLion seed):

========================  ==============  ==========================================
seed behaviour            mode            loops closed
========================  ==============  ==========================================
attitude-only control     STABILIZE 0     attitude
attitude + baro altitude  ALT_HOLD 2      attitude, altitude (the GPS-loss fall-back)
position hold             LOITER 5,       attitude, velocity, position, altitude
                          POSHOLD 16      (POSHOLD = LOITER here: no sticks to mix)
guided (GCS targets)      GUIDED 4        all
mission                   AUTO 3          all
return / land             RTL 6, LAND 9   all (LAND degrades to attitude + descent)
circle (10 m scenario)    CIRCLE 7        all
system identification     SYSTEMID 25     all (holds where it was entered, as LOITER)
                                          + the SID_* excitation on one actuator
========================  ==============  ==========================================

Wing (P15035 seed):

========================  ==============  ==========================================
manual (RC pass-through)  MANUAL 0        none: the law holds trim / maps the
                                          AttitudeSetpoint as stick input
inner loops (roll/pitch)  STABILIZE 2,    attitude (fly-by-wire A; throttle from
                          FBWA 5          AttitudeSetpoint.thrust or cruise)
+ altitude, heading       FBWB 6,         attitude, altitude; heading hold
                          CRUISE 7        (also the GPS-loss fall-back)
waypoint following        AUTO 10,        all five loops
                          GUIDED 15
loiter / circle           LOITER 12,      all
                          CIRCLE 1
return home and loiter    RTL 11          all
climb-out                 TAKEOFF 13      all (hand-launched airborne in SITL)
system identification     SYSTEMID 9      attitude, altitude: level flight holding
                                          the entry heading and altitude (as FBWB,
                                          no GPS needed) + the SID_* excitation
========================  ==============  ==========================================

SYSTEMID (both vehicles) is the mode that injects the ``SID_*`` excitation
(:mod:`mavpilot.sysid.excitation`) on actuator ``SID_CHAN`` after the law's
output; the injection itself lives in :class:`mavpilot.autopilot.Autopilot`.
ArduCopter numbers it 25. ArduPlane has no such mode: the wing uses 9, a
number ArduPlane's table leaves unused (8 AUTOTUNE, 10 AUTO), so no ground
station shows it as another plane mode; pymavlink's ``mode_mapping()`` does
not know it, so scripts set it by number. The wing flies straight and level
in it (heading + altitude hold) rather than loitering, so a sweep is not
flown through a turn's coupling. Arming in SYSTEMID is refused: enter it from
a flying hold.

Deviation from ArduPlane: CIRCLE here is a GPS loiter about a centre beside
the vehicle (ArduPlane's is a GPS-less bank), because the elevon law flies
toward a position target.
"""

from __future__ import annotations

from dataclasses import dataclass

from mavpilot.commander.status import NavMode

KINDS = ("helicopter", "fixed_wing")


@dataclass(frozen=True, slots=True)
class ModeSpec:
    """One flight mode.

    ``attitude``/``velocity``/``position``/``altitude`` are the ControlMode
    flags when the mode runs normally. ``gps_loss_nav`` is the navigator
    behaviour while the position estimate is invalid (its loops: attitude,
    plus altitude when the barometer is valid). ``available`` False means
    the number is known but refused with ``unavailable_reason``.
    """

    number: int
    name: str
    nav: NavMode
    attitude: bool
    velocity: bool
    position: bool
    altitude: bool
    needs_position: bool
    arming_allowed: bool
    gps_loss_nav: NavMode | None = None
    available: bool = True
    unavailable_reason: str = ""


_A = NavMode


def _full(number, name, nav, arming, gps_loss, needs_position=True):
    return ModeSpec(number, name, nav, True, True, True, True, needs_position, arming, gps_loss)


HELI_MODES: tuple[ModeSpec, ...] = (
    ModeSpec(0, "STABILIZE", _A.ATTITUDE, True, False, False, False, False, True),
    ModeSpec(2, "ALT_HOLD", _A.ALT_HOLD, True, False, False, True, False, True),
    _full(3, "AUTO", _A.MISSION, True, _A.ALT_HOLD),
    _full(4, "GUIDED", _A.GUIDED, True, _A.ALT_HOLD),
    _full(5, "LOITER", _A.HOLD, True, _A.ALT_HOLD),
    _full(6, "RTL", _A.RTL, False, _A.ALT_HOLD),
    _full(7, "CIRCLE", _A.CIRCLE, False, _A.ALT_HOLD),
    # LAND works without GPS: it keeps descending on attitude + baro.
    _full(9, "LAND", _A.LAND, False, _A.LAND, needs_position=False),
    _full(16, "POSHOLD", _A.HOLD, True, _A.ALT_HOLD),
    # SYSTEMID: LOITER's loops hold the entry point while the excitation runs.
    _full(25, "SYSTEMID", _A.HOLD, False, _A.ALT_HOLD),
)

WING_MODES: tuple[ModeSpec, ...] = (
    ModeSpec(0, "MANUAL", _A.ATTITUDE, False, False, False, False, False, True),
    _full(1, "CIRCLE", _A.CIRCLE, True, _A.HEADING_ALT),
    ModeSpec(2, "STABILIZE", _A.ATTITUDE, True, False, False, False, False, True),
    ModeSpec(5, "FBWA", _A.ATTITUDE, True, False, False, False, False, True),
    ModeSpec(6, "FBWB", _A.HEADING_ALT, True, False, False, True, False, True),
    ModeSpec(7, "CRUISE", _A.HEADING_ALT, True, False, False, True, False, True),
    _full(10, "AUTO", _A.MISSION, True, _A.HEADING_ALT),
    _full(11, "RTL", _A.RTL, False, _A.HEADING_ALT),
    _full(12, "LOITER", _A.HOLD, True, _A.HEADING_ALT),
    _full(13, "TAKEOFF", _A.TAKEOFF, True, _A.HEADING_ALT),
    _full(15, "GUIDED", _A.GUIDED, True, _A.HEADING_ALT),
    # SYSTEMID (not an ArduPlane mode, see the module docstring): FBWB's loops, level flight.
    ModeSpec(9, "SYSTEMID", _A.HEADING_ALT, True, False, False, True, False, False),
)

class ModeTable:
    """Lookup by number and by name for one vehicle kind."""

    def __init__(self, kind: str) -> None:
        if kind not in KINDS:
            raise ValueError(f"vehicle kind {kind!r} is not one of {KINDS}")
        self.kind = kind
        self.modes = HELI_MODES if kind == "helicopter" else WING_MODES
        self._by_number = {m.number: m for m in self.modes}
        self._by_name = {m.name: m for m in self.modes}

    def get(self, number: int) -> ModeSpec | None:
        return self._by_number.get(int(number))

    def by_name(self, name: str) -> ModeSpec:
        try:
            return self._by_name[name.upper()]
        except KeyError:
            raise KeyError(f"{self.kind} has no mode {name!r}: one of {', '.join(self._by_name)}") from None

    def number(self, name: str) -> int:
        return self.by_name(name).number

    def mapping(self) -> dict[str, int]:
        """name -> number, as pymavlink's ``mode_mapping()`` returns."""
        return {m.name: m.number for m in self.modes}

    def __iter__(self):
        return iter(self.modes)
