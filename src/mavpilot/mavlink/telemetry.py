"""Telemetry builders: typed topics in, pymavlink message objects out.

Pure functions, no state and no I/O: the telemetry task calls the ones
:mod:`mavpilot.mavlink.streams` says are due and hands the messages to the
router. This is the only place where SI values become MAVLink's units
(degE7, mm, cm/s, cdeg, mV, cA). Unknown values get the marker common.xml
defines for the field (UINT16_MAX, -1, ...); a NaN that has no marker is
sent as 0 rather than raising, so one bad estimate cannot stop the stream.
Times: ``time_boot_ms`` / ``time_usec`` are the topic's simulation
``timestamp_us``.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.estimation.attitude import euler_to_quat
from mavpilot.navigation.geodesy import GeoOrigin, ned_to_lla
from mavpilot.topics import ActuatorControls, GpsSample, VehicleState

_M = mavlink2
UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF

KIND_TYPES = {"helicopter": _M.MAV_TYPE_HELICOPTER, "fixed_wing": _M.MAV_TYPE_FIXED_WING}
# ArduPilot sets GUIDED_ENABLED in its position-controlled modes (ArduCopter
# and ArduPlane mode numbers, interop sheet); only base_mode cosmetics.
_GUIDED_MODES = {"helicopter": frozenset({3, 4, 5, 6, 7, 16}),
                 "fixed_wing": frozenset({1, 10, 11, 12, 13, 15})}
_MANUAL_MODES = {"helicopter": frozenset(), "fixed_wing": frozenset({0})}

#: AUTOPILOT_VERSION.capabilities: what is built. No FTP (we only NAK it),
#: no fence or rally missions.
CAPABILITIES = (
    _M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | _M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | _M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | _M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | _M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | _M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | _M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | _M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR), for callers' masks.
SENSOR_GYRO = _M.MAV_SYS_STATUS_SENSOR_3D_GYRO
SENSOR_ACCEL = _M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
SENSOR_MAG = _M.MAV_SYS_STATUS_SENSOR_3D_MAG
SENSOR_BARO = _M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
SENSOR_PITOT = _M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
SENSOR_GPS = _M.MAV_SYS_STATUS_SENSOR_GPS
SENSOR_RATE_CONTROL = _M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
SENSOR_ATTITUDE_CONTROL = _M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
SENSOR_YAW_CONTROL = _M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
SENSOR_ALT_CONTROL = _M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
SENSOR_XY_CONTROL = _M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
SENSOR_MOTORS = _M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
SENSOR_GEOFENCE = _M.MAV_SYS_STATUS_GEOFENCE
SENSOR_AHRS = _M.MAV_SYS_STATUS_AHRS
SENSOR_BATTERY = _M.MAV_SYS_STATUS_SENSOR_BATTERY
SENSOR_PREARM = _M.MAV_SYS_STATUS_PREARM_CHECK


def _int(x: float, lo: int, hi: int, unknown: int = 0) -> int:
    """Round ``x`` to an int clamped to [lo, hi]; NaN/inf -> ``unknown``."""
    if not math.isfinite(x):
        return unknown
    v = int(round(x))
    return lo if v < lo else hi if v > hi else v


def _ms(t_us: int) -> int:
    return (int(t_us) // 1000) & 0xFFFFFFFF


def _cdeg_0_36000(angle_rad: float) -> int:
    """Heading in centidegrees 0..35999, UINT16_MAX if unknown."""
    if angle_rad != angle_rad:
        return UINT16_MAX
    return int(round(math.degrees(angle_rad) * 100.0)) % 36000


def heartbeat(kind: str, custom_mode: int, armed: bool, system_status: int = _M.MAV_STATE_STANDBY):
    """HEARTBEAT with the ArduPilot identity.

    ``kind`` is the vehicle file's kind ("helicopter" or "fixed_wing");
    ``custom_mode`` the ArduCopter/ArduPlane mode number; ``system_status``
    a MAV_STATE. base_mode: CUSTOM_MODE_ENABLED always, SAFETY_ARMED when
    armed, and as ArduPilot does GUIDED_ENABLED in position-controlled modes,
    STABILIZE_ENABLED in all but the wing's MANUAL, MANUAL_INPUT_ENABLED.
    """
    mav_type = KIND_TYPES.get(kind)
    if mav_type is None:
        raise ValueError(f"vehicle kind {kind!r} is not one of {tuple(KIND_TYPES)}")
    base = _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if custom_mode in _GUIDED_MODES[kind]:
        base |= _M.MAV_MODE_FLAG_GUIDED_ENABLED
    if custom_mode not in _MANUAL_MODES[kind]:
        base |= _M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if armed:
        base |= _M.MAV_MODE_FLAG_SAFETY_ARMED
    return _M.MAVLink_heartbeat_message(mav_type, _M.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                        int(custom_mode) & 0xFFFFFFFF, int(system_status), 3)


def sys_status(present: int, enabled: int, health: int, prearm_ok: bool | None = None,
               voltage_v: float = math.nan, current_a: float = math.nan,
               remaining_pct: float = math.nan, load_pct: float = 0.0,
               drop_rate_pct: float = 0.0, errors_comm: int = 0):
    """SYS_STATUS from MAV_SYS_STATUS_SENSOR bitmasks (``SENSOR_*``).

    ``prearm_ok`` None leaves PREARM_CHECK out; True/False sets it present
    and enabled, and healthy when the pre-arm checks pass (ArduPilot's use).
    Battery: volts, amps (NaN = unknown), percent remaining (NaN = unknown).
    """
    if prearm_ok is not None:
        present |= SENSOR_PREARM
        enabled |= SENSOR_PREARM
        health = (health | SENSOR_PREARM) if prearm_ok else (health & ~SENSOR_PREARM)
    return _M.MAVLink_sys_status_message(
        present & 0xFFFFFFFF, enabled & 0xFFFFFFFF, health & 0xFFFFFFFF,
        _int(load_pct * 10.0, 0, 1000), _int(voltage_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX),
        _int(current_a * 100.0, -1, INT16_MAX, -1), _int(remaining_pct, 0, 100, -1),
        _int(drop_rate_pct * 100.0, 0, 10000), _int(errors_comm, 0, UINT16_MAX), 0, 0, 0, 0)


def attitude(state: VehicleState):
    """ATTITUDE: Euler angles (rad) and body rates (rad/s)."""
    r, p, y = state.euler_rad.tolist()
    wx, wy, wz = state.rate_body_rad_s.tolist()
    return _M.MAVLink_attitude_message(_ms(state.timestamp_us), r, p, y, wx, wy, wz)


def attitude_quaternion(state: VehicleState):
    """ATTITUDE_QUATERNION: q (w, x, y, z) body -> NED, body rates rad/s."""
    r, p, y = state.euler_rad.tolist()
    wx, wy, wz = state.rate_body_rad_s.tolist()
    q1, q2, q3, q4 = euler_to_quat(r, p, y)
    return _M.MAVLink_attitude_quaternion_message(_ms(state.timestamp_us), q1, q2, q3, q4,
                                                  wx, wy, wz, [0.0, 0.0, 0.0, 0.0])


def global_position_int(state: VehicleState, origin: GeoOrigin):
    """GLOBAL_POSITION_INT: lat/lon degE7, alt mm MSL, relative_alt mm above home,
    NED velocity cm/s, heading cdeg (UINT16_MAX when the attitude is invalid)."""
    n, e, d = state.pos_ned_m.tolist()
    vn, ve, vd = state.vel_ned_m_s.tolist()
    lat, lon, alt = ned_to_lla((n, e, d), origin)
    hdg = _cdeg_0_36000(float(state.euler_rad[2])) if state.attitude_valid else UINT16_MAX
    big = 2**31 - 1
    return _M.MAVLink_global_position_int_message(
        _ms(state.timestamp_us), _int(lat * 1e7, -big, big), _int(lon * 1e7, -big, big),
        _int(alt * 1000.0, -big, big), _int(-d * 1000.0, -big, big),
        _int(vn * 100.0, -32768, INT16_MAX), _int(ve * 100.0, -32768, INT16_MAX),
        _int(vd * 100.0, -32768, INT16_MAX), hdg)


def local_position_ned(state: VehicleState):
    """LOCAL_POSITION_NED: position (m) from home and velocity (m/s), NED."""
    n, e, d = state.pos_ned_m.tolist()
    vn, ve, vd = state.vel_ned_m_s.tolist()
    return _M.MAVLink_local_position_ned_message(_ms(state.timestamp_us), n, e, d, vn, ve, vd)


def gps_raw_int(gps: GpsSample):
    """GPS_RAW_INT from a fix: degE7, mm MSL, ground speed cm/s, course cdeg.

    ``eph``/``epv`` carry ``eph_m``/``epv_m`` x 100 (HDOP-like, as ArduPilot
    SITL reports), ``h_acc``/``v_acc`` the same in mm.
    """
    vn, ve, _ = gps.vel_ned_m_s.tolist()
    speed = math.hypot(vn, ve)
    cog = _cdeg_0_36000(math.atan2(ve, vn)) if speed == speed else UINT16_MAX
    big = 2**31 - 1
    return _M.MAVLink_gps_raw_int_message(
        int(gps.timestamp_us), int(gps.fix_type), _int(gps.lat_deg * 1e7, -big, big),
        _int(gps.lon_deg * 1e7, -big, big), _int(gps.alt_m * 1000.0, -big, big),
        _int(gps.eph_m * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
        _int(gps.epv_m * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
        _int(speed * 100.0, 0, UINT16_MAX - 1, UINT16_MAX), cog,
        _int(gps.satellites, 0, 254, 255), 0,
        _int(gps.eph_m * 1000.0, 0, 2**32 - 1), _int(gps.epv_m * 1000.0, 0, 2**32 - 1), 0, 0, 0)


def vfr_hud(state: VehicleState, origin: GeoOrigin, throttle_pct: float):
    """VFR_HUD: airspeed (ground speed when unmeasured), heading deg, throttle %,
    altitude m MSL, climb m/s (up positive)."""
    vn, ve, vd = state.vel_ned_m_s.tolist()
    gs = math.hypot(vn, ve)
    air = state.airspeed_m_s if state.airspeed_m_s == state.airspeed_m_s else gs
    hdg = _cdeg_0_36000(float(state.euler_rad[2]))
    heading = 0 if hdg == UINT16_MAX else (hdg + 50) // 100 % 360
    return _M.MAVLink_vfr_hud_message(air, gs, heading, _int(throttle_pct, 0, 100),
                                      origin.alt_m - float(state.pos_ned_m[2]), -vd)


def extended_sys_state(landed_state: int):
    """EXTENDED_SYS_STATE: MAV_LANDED_STATE; VTOL state undefined (not a VTOL)."""
    return _M.MAVLink_extended_sys_state_message(_M.MAV_VTOL_STATE_UNDEFINED, int(landed_state))


def home_position(origin: GeoOrigin, t_us: int = 0):
    """HOME_POSITION: home is the local NED origin, so x/y/z are 0."""
    return _M.MAVLink_home_position_message(
        _int(origin.lat_deg * 1e7, -2**31, 2**31 - 1), _int(origin.lon_deg * 1e7, -2**31, 2**31 - 1),
        _int(origin.alt_m * 1000.0, -2**31, 2**31 - 1), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
        0.0, 0.0, 0.0, int(t_us))


def battery_status(voltage_v: float, remaining_pct: float, current_a: float = math.nan,
                   consumed_mah: float = math.nan, battery_id: int = 0):
    """BATTERY_STATUS with the pack voltage in cell 0 (cells unmeasured, common.xml rule)."""
    cells = [UINT16_MAX] * 10
    cells[0] = _int(voltage_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX)
    return _M.MAVLink_battery_status_message(
        int(battery_id), _M.MAV_BATTERY_FUNCTION_ALL, _M.MAV_BATTERY_TYPE_LIPO, INT16_MAX, cells,
        _int(current_a * 100.0, -1, INT16_MAX, -1), _int(consumed_mah, -1, 2**31 - 1, -1), -1,
        _int(remaining_pct, 0, 100, -1), 0, _M.MAV_BATTERY_CHARGE_STATE_UNDEFINED,
        [0, 0, 0, 0], 0, 0)


def servo_output_raw(controls: ActuatorControls, ch_min, ch_max):
    """SERVO_OUTPUT_RAW: each channel's [ch_min, ch_max] range -> 1000..2000 us.

    ``ch_min``/``ch_max`` are the vehicle file's actuator limits (so a
    -1..1 servo reads 1500 at 0 and a 0..1 throttle 1000 at 0). Channels
    beyond the vehicle's are 0 (unused).
    """
    u = controls.controls.tolist()
    pwm = [0] * 16
    for i, (x, lo, hi) in enumerate(zip(u[:16], ch_min, ch_max)):
        pwm[i] = _int(1000.0 + 1000.0 * (x - lo) / (hi - lo), 1000, 2000, 0)
    return _M.MAVLink_servo_output_raw_message(int(controls.timestamp_us) & 0xFFFFFFFF, 0, *pwm)


def sim_state(q_wxyz, euler_rad, accel_body_m_s2, gyro_body_rad_s, lat_deg: float,
              lon_deg: float, alt_m: float, vel_ned_m_s,
              std_dev_horz_m: float = 0.0, std_dev_vert_m: float = 0.0):
    """SIM_STATE (108): the plant's truth, with the degE7 ``lat_int``/``lon_int``
    extensions (float32 lat/lon resolve only ~0.6 m). Plain sequences or arrays."""
    q = [float(v) for v in q_wxyz]
    r, p, y = (float(v) for v in euler_rad)
    ax, ay, az = (float(v) for v in accel_body_m_s2)
    gx, gy, gz = (float(v) for v in gyro_body_rad_s)
    vn, ve, vd = (float(v) for v in vel_ned_m_s)
    return _M.MAVLink_sim_state_message(
        q[0], q[1], q[2], q[3], r, p, y, ax, ay, az, gx, gy, gz, float(lat_deg), float(lon_deg),
        float(alt_m), std_dev_horz_m, std_dev_vert_m, vn, ve, vd,
        _int(lat_deg * 1e7, -2**31, 2**31 - 1), _int(lon_deg * 1e7, -2**31, 2**31 - 1))


def sw_version(major: int, minor: int, patch: int, fw_type: int = _M.FIRMWARE_VERSION_TYPE_OFFICIAL) -> int:
    """AUTOPILOT_VERSION.flight_sw_version word: major.minor.patch and FIRMWARE_VERSION_TYPE."""
    for v in (major, minor, patch, fw_type):
        if not 0 <= int(v) <= 255:
            raise ValueError(f"version fields must be 0..255, got {(major, minor, patch, fw_type)}")
    return (int(major) << 24) | (int(minor) << 16) | (int(patch) << 8) | int(fw_type)


def autopilot_version(flight_sw_version: int, uid: int = 0, capabilities: int = CAPABILITIES):
    """AUTOPILOT_VERSION (148) with :data:`CAPABILITIES` by default."""
    return _M.MAVLink_autopilot_version_message(
        int(capabilities), int(flight_sw_version) & 0xFFFFFFFF, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
        0, 0, int(uid) & 0xFFFFFFFFFFFFFFFF, [0] * 18)
