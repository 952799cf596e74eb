"""The simulator link's messages (PX4 convention): topics <-> HIL messages.

Plant -> autopilot: HIL_SENSOR (its ``time_usec`` is the simulation clock),
HIL_GPS, HIL_STATE_QUATERNION (truth). Autopilot -> plant:
HIL_ACTUATOR_CONTROLS, ``mode`` carrying MAV_MODE_FLAG_SAFETY_ARMED and
``flags`` bit 0 = lockstep. A flight board on a serial port speaks the same
messages (see README, "Wiring a board").

Barometric altitude travels in ``pressure_alt`` (m); ``abs_pressure`` is
filled from the ISA standard atmosphere so tools that read pressure agree.
Airspeed travels as ``diff_pressure`` (hPa) = 0.5 rho V^2 at sea-level
density.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.topics import ActuatorControls, GpsSample, SensorSample

RHO_SL_KG_M3 = 1.225
_P0_HPA = 1013.25
# HIL_SENSOR.fields_updated bits (HIL_SENSOR_UPDATED_FLAGS)
_ALL_FIELDS = 0x1FFF
LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
ARMED_FLAG = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


def isa_pressure_hpa(alt_m: float) -> float:
    """ISA troposphere static pressure at ``alt_m`` above mean sea level."""
    return _P0_HPA * (1.0 - 2.25577e-5 * alt_m) ** 5.25588


def sensor_to_msg(s: SensorSample) -> mavlink2.MAVLink_hil_sensor_message:
    g, a, m = s.gyro_body_rad_s, s.accel_body_m_s2, s.mag_body_gauss
    airspeed = s.airspeed_m_s
    diff_hpa = 0.5 * RHO_SL_KG_M3 * airspeed * airspeed / 100.0 if math.isfinite(airspeed) else 0.0
    flags = _ALL_FIELDS if math.isfinite(airspeed) else _ALL_FIELDS & ~0x400
    return mavlink2.MAVLink_hil_sensor_message(
        int(s.timestamp_us), float(a[0]), float(a[1]), float(a[2]),
        float(g[0]), float(g[1]), float(g[2]), float(m[0]), float(m[1]), float(m[2]),
        isa_pressure_hpa(s.baro_alt_m), diff_hpa, float(s.baro_alt_m), 20.0, flags, 0)


def msg_to_sensor(msg) -> SensorSample:
    has_airspeed = bool(msg.fields_updated & 0x400)
    airspeed = math.sqrt(max(msg.diff_pressure, 0.0) * 100.0 * 2.0 / RHO_SL_KG_M3) if has_airspeed else math.nan
    return SensorSample(
        int(msg.time_usec),
        np.array((msg.xgyro, msg.ygyro, msg.zgyro)),
        np.array((msg.xacc, msg.yacc, msg.zacc)),
        np.array((msg.xmag, msg.ymag, msg.zmag)),
        float(msg.pressure_alt),
        airspeed,
    )


def gps_to_msg(s: GpsSample) -> mavlink2.MAVLink_hil_gps_message:
    v = s.vel_ned_m_s
    ground_speed = math.hypot(v[0], v[1])
    cog_cdeg = int(round(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100.0)) % 36000
    return mavlink2.MAVLink_hil_gps_message(
        int(s.timestamp_us), int(s.fix_type), int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7)),
        int(round(s.alt_m * 1000.0)), int(min(s.eph_m * 100.0, 65535)), int(min(s.epv_m * 100.0, 65535)),
        int(round(ground_speed * 100.0)), int(round(v[0] * 100.0)), int(round(v[1] * 100.0)),
        int(round(v[2] * 100.0)), cog_cdeg, int(s.satellites), 0, 0)


def msg_to_gps(msg) -> GpsSample:
    return GpsSample(
        int(msg.time_usec), int(msg.fix_type), msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3,
        np.array((msg.vn, msg.ve, msg.vd)) * 0.01, msg.eph * 0.01, msg.epv * 0.01,
        int(msg.satellites_visible))


def actuators_to_msg(c: ActuatorControls, lockstep: bool = True) -> mavlink2.MAVLink_hil_actuator_controls_message:
    controls = [0.0] * 16
    for i, v in enumerate(c.controls[:16]):
        controls[i] = float(v)
    return mavlink2.MAVLink_hil_actuator_controls_message(
        int(c.timestamp_us), controls, ARMED_FLAG if c.armed else 0, LOCKSTEP_FLAG if lockstep else 0)


def msg_to_actuators(msg, n: int) -> ActuatorControls:
    return ActuatorControls(int(msg.time_usec), np.array(msg.controls[:n], dtype=float),
                            bool(msg.mode & ARMED_FLAG))
