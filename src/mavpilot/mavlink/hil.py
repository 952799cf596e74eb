"""The simulator link's messages (PX4 convention): topics <-> HIL messages.

Plant -> autopilot: HIL_SENSOR (its ``time_usec`` is the simulation clock),
HIL_GPS, HIL_STATE_QUATERNION (truth), BATTERY_STATUS (the plant's battery
model at 1 Hz of simulation time: pack voltage in ``voltages[0]`` mV, the
other cells UINT16_MAX as common.xml says for an unmeasured cell split,
``current_battery`` cA, ``battery_remaining`` %). Autopilot -> plant:
HIL_ACTUATOR_CONTROLS, ``mode`` carrying MAV_MODE_FLAG_SAFETY_ARMED and
``flags`` bit 0 = lockstep. A flight board on a serial port speaks the same
messages (see docs/wiring-a-board.md).

Barometric altitude travels in ``pressure_alt`` (m); ``abs_pressure`` is
filled from the ISA standard atmosphere so tools that read pressure agree.
Airspeed travels as ``diff_pressure`` (hPa) = 0.5 rho V^2 at sea-level
density.

Every frame is packed and parsed by pymavlink (the project's rule: no
hand-packed MAVLink); :class:`FrameWriter` / :class:`FrameReader` only keep
one MAVLink object per link for the stream's sequence numbers and parser
state.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.commander.status import BatteryStatus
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
    msg = mavlink2.MAVLink_hil_sensor_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    fill_sensor(msg, s)
    return msg


def fill_sensor(msg: mavlink2.MAVLink_hil_sensor_message, s: SensorSample) -> None:
    """Set every field of HIL_SENSOR ``msg`` from ``s`` (a writer re-packs one object each step)."""
    airspeed = s.airspeed_m_s
    if math.isfinite(airspeed):
        msg.diff_pressure = 0.5 * RHO_SL_KG_M3 * airspeed * airspeed / 100.0
        msg.fields_updated = _ALL_FIELDS
    else:
        msg.diff_pressure, msg.fields_updated = 0.0, _ALL_FIELDS & ~0x400
    a, g, m = s.accel_body_m_s2, s.gyro_body_rad_s, s.mag_body_gauss
    msg.time_usec = int(s.timestamp_us)
    msg.xacc, msg.yacc, msg.zacc = float(a[0]), float(a[1]), float(a[2])
    msg.xgyro, msg.ygyro, msg.zgyro = float(g[0]), float(g[1]), float(g[2])
    msg.xmag, msg.ymag, msg.zmag = float(m[0]), float(m[1]), float(m[2])
    baro = float(s.baro_alt_m)
    msg.abs_pressure, msg.pressure_alt, msg.temperature, msg.id = isa_pressure_hpa(baro), baro, 20.0, 0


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
    msg = mavlink2.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 0, 0)
    fill_actuators(msg, c, lockstep)
    return msg


def fill_actuators(msg: mavlink2.MAVLink_hil_actuator_controls_message, c: ActuatorControls,
                   lockstep: bool = True) -> None:
    """Set every field of HIL_ACTUATOR_CONTROLS ``msg`` from ``c`` (controls past the 16th dropped)."""
    controls = np.asarray(c.controls, dtype=float).ravel()[:16].tolist()
    msg.controls = controls + [0.0] * (16 - len(controls))
    msg.time_usec = int(c.timestamp_us)
    msg.mode = ARMED_FLAG if c.armed else 0
    msg.flags = LOCKSTEP_FLAG if lockstep else 0


def msg_to_actuators(msg, n: int) -> ActuatorControls:
    return ActuatorControls(int(msg.time_usec), np.array(msg.controls[:n], dtype=float),
                            bool(msg.mode & ARMED_FLAG))


_UINT16_MAX = 65535


def battery_to_msg(voltage_v: float, current_a: float, remaining_frac: float) -> mavlink2.MAVLink_battery_status_message:
    """BATTERY_STATUS of a pack: volts, amps, remaining fraction 0..1 (NaN = not measured)."""
    cells = [_UINT16_MAX] * 10
    if math.isfinite(voltage_v):
        cells[0] = int(min(max(round(voltage_v * 1000.0), 0), _UINT16_MAX - 1))
    amps_ca = int(min(max(round(current_a * 100.0), -1), 32767)) if math.isfinite(current_a) else -1
    pct = int(min(max(round(remaining_frac * 100.0), 0), 100)) if math.isfinite(remaining_frac) else -1
    return mavlink2.MAVLink_battery_status_message(
        0, mavlink2.MAV_BATTERY_FUNCTION_ALL, mavlink2.MAV_BATTERY_TYPE_LIPO, 32767, cells, amps_ca, -1, -1,
        pct, 0, mavlink2.MAV_BATTERY_CHARGE_STATE_UNDEFINED, [0, 0, 0, 0], 0, 0)


def msg_to_battery(msg, t_us: int) -> tuple[BatteryStatus, float]:
    """(BatteryStatus stamped ``t_us``, current in A or NaN) from a BATTERY_STATUS."""
    mv = msg.voltages[0]
    volts = mv * 1e-3 if mv != _UINT16_MAX else math.nan
    frac = msg.battery_remaining * 0.01 if msg.battery_remaining >= 0 else math.nan
    amps = msg.current_battery * 0.01 if msg.current_battery >= 0 else math.nan
    return BatteryStatus(int(t_us), volts, frac), amps


# -- stream codec for the simulator link ----------------------------------------
HIL_SENSOR_ID = mavlink2.MAVLINK_MSG_ID_HIL_SENSOR
HIL_GPS_ID = mavlink2.MAVLINK_MSG_ID_HIL_GPS
HIL_ACTUATOR_CONTROLS_ID = mavlink2.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
BATTERY_STATUS_ID = mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS
HEARTBEAT_ID = mavlink2.MAVLINK_MSG_ID_HEARTBEAT


class FrameWriter:
    """Packs the simulator link's messages with one pymavlink MAVLink object (one sequence).

    The every-step messages (HIL_SENSOR, HIL_ACTUATOR_CONTROLS) are one
    message object each, refilled and re-packed: building a pymavlink
    message costs as much again as packing it, on the lockstep's critical path.
    """

    def __init__(self, sysid: int, compid: int) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=int(sysid), srcComponent=int(compid))
        self._sensor = sensor_to_msg(SensorSample(0, np.zeros(3), np.zeros(3), np.zeros(3), 0.0))
        self._actuators = actuators_to_msg(ActuatorControls(0, np.zeros(0), False))

    def message(self, msg) -> bytes:
        """Any pymavlink message object, packed by this link's MAVLink object."""
        buf = msg.pack(self.mav)
        # pack() uses the sequence number; MAVLink.send() would advance it and count the packet.
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        self.mav.total_bytes_sent += len(buf)
        return buf

    def sensor(self, s: SensorSample) -> bytes:
        fill_sensor(self._sensor, s)
        return self.message(self._sensor)

    def actuators(self, c: ActuatorControls, lockstep: bool = True) -> bytes:
        fill_actuators(self._actuators, c, lockstep)
        return self.message(self._actuators)


class FrameReader:
    """Splits a byte stream into pymavlink messages, as ``(msgid, msg)`` pairs.

    :meth:`messages` decodes lazily, one message per step of the iteration,
    so a caller can act on the first message of a read (the plant's
    HIL_SENSOR) before the parser spends time on the rest; :meth:`feed`
    returns them all. Frames with a bad CRC or that do not parse are skipped
    and counted in ``crc_errors``; the parser resynchronises on the next
    start byte.
    """

    def __init__(self) -> None:
        self._mav = mavlink2.MAVLink(None)
        self._mav.robust_parsing = True
        self.crc_errors = 0

    def messages(self, data: bytes):
        """Iterate ``(msgid, msg)`` over what ``data`` completes (pymavlink's parse_buffer, lazily)."""
        m = self._mav.parse_char(data)
        while m is not None:
            if isinstance(m, mavlink2.MAVLink_bad_data):
                self.crc_errors += 1
            else:
                yield m.get_msgId(), m
            m = self._mav.parse_char(b"")

    def feed(self, data: bytes) -> list:
        return list(self.messages(data))


def gps_frame(w: FrameWriter, s: GpsSample) -> bytes:
    """HIL_GPS frame of ``s``."""
    return w.message(gps_to_msg(s))
