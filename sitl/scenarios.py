"""Named flight scenarios for ``mavpilot fly`` (and the SITL tests).

A scenario is data: where the vehicle starts, the weather, sensor faults,
a script of typed requests to the autopilot at given simulation times, and
the window over which the flight is scored. The script uses the same
requests a ground station would send over MAVLink (arm, set mode, guided
target, mission), so the in-process flight exercises the real commander
and navigator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mavpilot.navigation import mission as ms

# ArduCopter / ArduPlane mode numbers used by the scripts (SYSTEMID: see commander.modes).
COPTER_GUIDED, COPTER_LOITER, COPTER_CIRCLE, COPTER_AUTO, COPTER_SYSTEMID = 4, 5, 7, 3, 25
PLANE_AUTO, PLANE_LOITER, PLANE_FBWB, PLANE_SYSTEMID = 10, 12, 6, 9


@dataclass(frozen=True)
class Scenario:
    """One scenario. ``script`` entries are (t_s, action, kwargs)."""

    name: str
    kind: str
    duration_s: float
    description: str
    start: dict[str, Any] = field(default_factory=dict)
    wind: dict[str, Any] = field(default_factory=dict)
    sensors: dict[str, Any] = field(default_factory=dict)
    script: tuple[tuple[float, str, dict[str, Any]], ...] = ()
    measure_from_s: float = 0.0
    mission: tuple[dict[str, Any], ...] = ()


def _copter_hover_start(alt_m: float = 10.0, **extra) -> dict[str, Any]:
    return {"airborne": True, "alt_m": alt_m, **extra}


def _wing_waypoint_mission(laps: int = 3) -> tuple[dict[str, Any], ...]:
    """The field mission's shape: climb to 120 m, then a 4.7 km circuit with right and left
    turns (metres N/E of home), flown ``laps`` times by a DO_JUMP: about 12 minutes, as in
    the paper's 3600-sample log."""
    legs = [(600, 0), (600, 700), (1300, 700), (1300, -200), (300, -600), (0, 0)]
    items = [dict(command=ms.NAV_WAYPOINT, frame=ms.FRAME_GLOBAL, north_m=0, east_m=0, alt_m=0)]
    for n, e in legs:
        items.append(dict(command=ms.NAV_WAYPOINT, frame=ms.FRAME_GLOBAL_RELATIVE_ALT_INT,
                          north_m=n, east_m=e, alt_m=120.0, param2=40.0))
    if laps > 1:
        items.append(dict(command=ms.DO_JUMP, frame=ms.FRAME_MISSION, param1=1, param2=laps - 1))
    return tuple(items)


SCENARIOS: dict[tuple[str, str], Scenario] = {}


def _add(s: Scenario) -> None:
    SCENARIOS[(s.kind, s.name)] = s


_add(Scenario(
    "hover", "helicopter", 70.0,
    "Hover at 10 m in LOITER for a minute: GPS noise, IMU noise/bias, gusts up to 1 m/s.",
    start=_copter_hover_start(),
    wind={"gusts_max_m_s": 1.0},
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": COPTER_LOITER})),
    measure_from_s=10.0,
))
_add(Scenario(
    "gust-recovery", "helicopter", 20.0,
    "The seed's simulation case: hover disturbed by a 1 m/s rightward speed at t = 0.",
    start=_copter_hover_start(vel_body_m_s=(0.0, 1.0, 0.0)),
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": COPTER_LOITER})),
    measure_from_s=0.0,
))
_add(Scenario(
    "circle", "helicopter", 75.0,
    "CIRCLE mode: a 10 m radius circle around the point 10 m ahead.",
    start=_copter_hover_start(),
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": COPTER_LOITER}),
            (5.0, "mode", {"mode": COPTER_CIRCLE})),
    measure_from_s=20.0,
))
_add(Scenario(
    "gps-loss", "helicopter", 60.0,
    "Hover in LOITER; GPS lost from t = 10 s for 40 s: attitude-only fall-back with baro altitude hold.",
    start=_copter_hover_start(),
    sensors={"gps_outages_s": ((10.0, 50.0),)},
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": COPTER_LOITER})),
    measure_from_s=10.0,
))
_add(Scenario(
    "waypoints", "fixed_wing", 720.0,
    "The field mission: engaged at 60 m, climb to 120 m, three laps of waypoints with right and "
    "left turns (12 min); held altitude scored over the last 5 min (the field altitude loop's "
    "time constant is ~170 s, so the climb takes ~6 min).",
    start={"airborne": True, "alt_m": 60.0},
    mission=_wing_waypoint_mission(),
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": PLANE_AUTO})),
    measure_from_s=420.0,
))
_add(Scenario(
    "turbulence", "fixed_wing", 240.0,
    "Level flight at 120 m through moderate Dryden turbulence, loitering over home.",
    start={"airborne": True, "alt_m": 120.0},
    wind={"turbulence": "moderate"},
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": PLANE_LOITER})),
    measure_from_s=30.0,
))
_add(Scenario(
    "circle", "fixed_wing", 240.0,
    "LOITER over home at 120 m.",
    start={"airborne": True, "alt_m": 120.0},
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": PLANE_LOITER})),
    measure_from_s=60.0,
))
_add(Scenario(
    "gps-loss", "fixed_wing", 240.0,
    "Waypoint flight; GPS lost from t = 60 s for 60 s: heading and baro altitude hold.",
    start={"airborne": True, "alt_m": 120.0},
    mission=_wing_waypoint_mission(laps=1),
    sensors={"gps_outages_s": ((60.0, 120.0),)},
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": PLANE_AUTO})),
    measure_from_s=60.0,
))


# ArduPilot's GPSGlitchLoiter offsets (deg of latitude/longitude), here in metres at CMAC.
_GLITCH_LAT_DEG = (0.0002996, 0.0006958, 0.0009431, 0.0009991, 0.0009444, 0.0007716, 0.0006221)
_GLITCH_LON_DEG = (0.0000717, 0.0000912, 0.0002761, 0.0002626, 0.0002807, 0.0002049, 0.0001304)
GLITCH_START_S, GLITCH_STEP_S, GLITCH_LEN_S = 15.0, 2.0, 30.0


def glitch_sequence(start_s: float = GLITCH_START_S, step_s: float = GLITCH_STEP_S,
                    length_s: float = GLITCH_LEN_S) -> tuple[dict[str, Any], ...]:
    """GPS jumps of 33-115 m (ArduPilot's GPSGlitchLoiter pattern, cycled), a new one every
    ``step_s`` from ``start_s`` for ``length_s`` seconds; then GPS is clean again."""
    n = int(round(length_s / step_s))
    m_per_deg_lat, m_per_deg_lon = 110_950.0, 92_000.0  # about 35 deg S
    return tuple(dict(start_s=start_s + i * step_s, duration_s=step_s,
                      offset_ned_m=(_GLITCH_LAT_DEG[i % 7] * m_per_deg_lat,
                                    _GLITCH_LON_DEG[i % 7] * m_per_deg_lon, 0.0)) for i in range(n))


_add(Scenario(
    "gps-glitch", "helicopter", 75.0,
    "Hover in LOITER at 10 m; from t = 15 s for 30 s the GPS position jumps 33-115 m (a new jump "
    "every 2 s, ArduPilot's GPSGlitchLoiter pattern), GPS velocity stays good. The estimator's gate "
    "must reject every jump (EST_GLITCH_T 40 s > the glitch, else the filter resets onto it) and "
    "hold on GPS velocity; scored from t = 12 s: within 10 m and +/-2 deg for the 30 s, then resumes.",
    start=_copter_hover_start(),
    sensors={"gps_glitches": glitch_sequence()},
    script=((0.0, "params", {"EST_GLITCH_T": 40.0}), (0.0, "arm", {}), (0.0, "mode", {"mode": COPTER_LOITER})),
    measure_from_s=12.0,
))
_add(Scenario(
    "geofence", "helicopter", 100.0,
    "LOITER at 10 m with a 15 m cylinder fence about home (FENCE_ALT_MAX_M 30 m); CIRCLE from "
    "t = 5 s flies a 10 m circle about the point 10 m ahead, out to 20 m from home: the breach "
    "must switch to RTL, which flies home and lands.",
    start=_copter_hover_start(),
    script=((0.0, "params", {"FENCE_ENABLE": 1.0, "FENCE_RADIUS_M": 15.0, "FENCE_ALT_MAX_M": 30.0}),
            (0.0, "arm", {}), (0.0, "mode", {"mode": COPTER_LOITER}), (5.0, "mode", {"mode": COPTER_CIRCLE})),
    measure_from_s=5.0,
))
_add(Scenario(
    "geofence", "fixed_wing", 240.0,
    "Waypoint flight at 120 m with a 500 m cylinder fence about home: the first leg (600 m north) "
    "breaches it and the wing must switch to RTL and loiter over home.",
    start={"airborne": True, "alt_m": 120.0},
    mission=_wing_waypoint_mission(laps=1),
    script=((0.0, "params", {"FENCE_ENABLE": 1.0, "FENCE_RADIUS_M": 500.0, "FENCE_ALT_MAX_M": 300.0}),
            (0.0, "arm", {}), (0.0, "mode", {"mode": PLANE_AUTO})),
    measure_from_s=0.0,
))


def _takeoff_hold_mission(alt_m: float) -> tuple[dict[str, Any], ...]:
    """Home, NAV_TAKEOFF to ``alt_m`` above home, then hold over home (NAV_LOITER_UNLIM)."""
    rel = ms.FRAME_GLOBAL_RELATIVE_ALT_INT
    return (dict(command=ms.NAV_WAYPOINT, frame=ms.FRAME_GLOBAL, north_m=0, east_m=0, alt_m=0),
            dict(command=ms.NAV_TAKEOFF, frame=rel, north_m=0, east_m=0, alt_m=alt_m),
            dict(command=ms.NAV_LOITER_UNLIM, frame=rel, north_m=0, east_m=0, alt_m=alt_m))


_add(Scenario(
    "calibrated-hover", "helicopter", 110.0,
    "On the ground: simple accelerometer calibration (t = 0, EST_CAL_T), arm at 5 s, AUTO "
    "take-off to 10 m and hold over home; gusts up to 1 m/s. Scored in the hover from t = 50 s "
    "(heading_est_err: the accel bias's heading error, ~2.2 b_y/g without the calibration).",
    start={"airborne": False},
    wind={"gusts_max_m_s": 1.0},
    mission=_takeoff_hold_mission(10.0),
    script=((0.0, "calibrate", {"kind": "simple"}), (5.0, "arm", {}), (5.0, "mode", {"mode": COPTER_AUTO})),
    measure_from_s=50.0,
))


def sysid_script(channels, hold_mode: int, sysid_mode: int, sid: dict[str, float],
                 start_s: float = 10.0, rest_s: float = 5.0):
    """(script, end time s): from ``start_s``, for each ``(channel, amplitude)`` set the
    ``SID_*`` (``sid`` + SID_CHAN/SID_AMP), enter SYSTEMID, return to ``hold_mode`` after
    the signal, rest ``rest_s``. The signal is sweep then doublet (SID_TYPE 2)."""
    from mavpilot.sysid.excitation import from_params

    t, script = start_s, []
    for ch, amp in channels:
        p = {**sid, "SID_CHAN": float(ch), "SID_AMP": float(amp), "SID_TYPE": 2.0}
        script += [(t, "params", p), (t, "mode", {"mode": sysid_mode})]
        t += from_params(p).duration_s + 1.0
        script.append((t, "mode", {"mode": hold_mode}))
        t += rest_s
    return tuple(script), t


# Rest before each signal (SID_LEAD_S) exceeds the 3 s the sweep record keeps after it.
_HELI_SID = {"SID_F0_HZ": 0.2, "SID_F1_HZ": 2.0, "SID_T_S": 60.0, "SID_LEAD_S": 5.0,
             "SID_DBL_S": 1.0, "SID_TAIL_S": 8.0, "SID_TAPER": 0.0, "SID_HOLD_S": 0.0}
# (7)'s phugoid-like real pole and (8)'s DC gain need excitation well below 0.1 Hz:
# f0 = 0.04 Hz over 150 s at amplitude 0.2 (docs/sysid.md, "Wing").
_WING_SID = {"SID_F0_HZ": 0.04, "SID_F1_HZ": 2.0, "SID_T_S": 150.0, "SID_LEAD_S": 5.0,
             "SID_DBL_S": 2.0, "SID_TAIL_S": 10.0, "SID_TAPER": 0.0, "SID_HOLD_S": 0.0}
_heli_sid, _heli_end = sysid_script([(0, 0.1), (1, 0.1), (2, 0.05), (3, 0.08)],
                                    COPTER_LOITER, COPTER_SYSTEMID, _HELI_SID)
_wing_sid, _wing_end = sysid_script([(0, 0.3), (1, 0.3)], PLANE_FBWB, PLANE_SYSTEMID, _WING_SID)
_add(Scenario(
    "sysid", "helicopter", _heli_end,
    "System identification: hover in LOITER at 10 m, then SYSTEMID on d_lat, d_lon, d_col, "
    "d_ped in turn (0.2-2 Hz sweep then a doublet, amplitudes 0.1 0.1 0.05 0.08, rest "
    "between); sensor noise, calm air. Fly with flight_log= for `mavpilot sysid`.",
    start=_copter_hover_start(),
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": COPTER_LOITER})) + _heli_sid,
    measure_from_s=5.0,
))
_add(Scenario(
    "sysid", "fixed_wing", _wing_end,
    "System identification: level flight at 120 m (FBWB), then SYSTEMID on elevon_left and "
    "elevon_right in turn (0.04-2 Hz 150 s sweep then a doublet, amplitude 0.2 = 4 deg, rest "
    "between); "
    "sensor noise, calm air. Fly with flight_log= for `mavpilot sysid`.",
    start={"airborne": True, "alt_m": 120.0},
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": PLANE_FBWB})) + _wing_sid,
    measure_from_s=5.0,
))
# (9): one pure dD sweep (both elevons, opposite: SID_MIX 2, dD 12 deg) puts twice the
# one-elevon dD into the yaw response, which is weaker than the roll's.
_yaw_sid, _yaw_end = sysid_script([(0, 0.3)], PLANE_FBWB, PLANE_SYSTEMID,
                                  {**_WING_SID, "SID_MIX": 2.0, "SID_CHAN2": 1.0})
_add(Scenario(
    "sysid_yaw", "fixed_wing", _yaw_end,
    "System identification of (9): level flight at 120 m (FBWB), then SYSTEMID of dD (both elevons "
    "opposite, SID_MIX 2, 0.04-2 Hz 150 s sweep then a doublet, 12 deg dD), the plant's yaw_model 'identified' "
    "(heading and yaw gyro follow the paper's (9) r/dD instead of coordinated-turn kinematics, "
    "which (9) does not describe); straight flight only. Fit with `mavpilot sysid fit --fit-yaw`.",
    start={"airborne": True, "alt_m": 120.0, "yaw_model": "identified"},
    script=((0.0, "arm", {}), (0.0, "mode", {"mode": PLANE_FBWB})) + _yaw_sid,
    measure_from_s=5.0,
))


def get_scenario(kind: str, name: str) -> Scenario:
    try:
        return SCENARIOS[(kind, name)]
    except KeyError:
        names = sorted(n for k, n in SCENARIOS if k == kind)
        raise ValueError(f"no scenario {name!r} for a {kind}: choose one of {', '.join(names)}") from None


def mission_items(s: Scenario, home) -> list[ms.MissionItem]:
    """The scenario's mission as MissionItems (positions given in metres from home)."""
    from mavpilot.navigation.geodesy import ned_to_lla

    items = []
    for i, d in enumerate(s.mission):
        if "north_m" in d:
            lat, lon, _ = ned_to_lla((d["north_m"], d["east_m"], 0.0), home)
            alt = home.alt_m if d["frame"] == ms.FRAME_GLOBAL else d["alt_m"]
        else:  # DO_ items carry no position
            lat = lon = alt = 0.0
        items.append(ms.MissionItem(
            seq=i, frame=d["frame"], command=d["command"], param1=d.get("param1", 0.0),
            param2=d.get("param2", 0.0), param3=d.get("param3", 0.0),
            param4=d.get("param4", 0.0),
            x=int(round(lat * 1e7)) if "north_m" in d else 0,
            y=int(round(lon * 1e7)) if "north_m" in d else 0, z=float(alt)))
    return items
