"""Round trips of the simulator-link messages through pymavlink packing."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import hil
from mavpilot.topics import ActuatorControls, GpsSample, SensorSample


def _roundtrip(msg):
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = msg.pack(mav)
    parser = mavlink2.MAVLink(None)
    out = parser.parse_buffer(buf)
    assert out and len(out) == 1
    return out[0]


def test_sensor_roundtrip_keeps_si_values_and_airspeed():
    s = SensorSample(123456, np.array([0.1, -0.2, 0.3]), np.array([0.5, -0.1, -9.8]),
                     np.array([0.25, 0.05, 0.45]), 612.5, 20.7)
    back = hil.msg_to_sensor(_roundtrip(hil.sensor_to_msg(s)))
    assert back.timestamp_us == 123456
    np.testing.assert_allclose(back.gyro_body_rad_s, s.gyro_body_rad_s, rtol=1e-6)
    np.testing.assert_allclose(back.accel_body_m_s2, s.accel_body_m_s2, rtol=1e-6)
    assert back.baro_alt_m == pytest.approx(612.5, abs=1e-3)
    assert back.airspeed_m_s == pytest.approx(20.7, abs=1e-3)


def test_sensor_without_pitot_reports_nan_airspeed():
    s = SensorSample(1, np.zeros(3), np.array([0, 0, -9.81]), np.zeros(3), 584.0)
    assert math.isnan(hil.msg_to_sensor(_roundtrip(hil.sensor_to_msg(s))).airspeed_m_s)


def test_gps_roundtrip_resolution_is_centimetres():
    g = GpsSample(5000, 3, -35.3632621, 149.1652371, 594.25, np.array([1.23, -0.45, 0.07]), 0.8, 1.2, 12)
    back = hil.msg_to_gps(_roundtrip(hil.gps_to_msg(g)))
    assert back.fix_type == 3 and back.satellites == 12
    assert back.lat_deg == pytest.approx(g.lat_deg, abs=1.5e-7)
    assert back.lon_deg == pytest.approx(g.lon_deg, abs=1.5e-7)
    assert back.alt_m == pytest.approx(594.25, abs=1e-3)
    np.testing.assert_allclose(back.vel_ned_m_s, g.vel_ned_m_s, atol=0.006)


def test_actuator_roundtrip_carries_armed_and_lockstep():
    c = ActuatorControls(777, np.array([0.1, -0.2, 0.05, 0.0]), True)
    msg = _roundtrip(hil.actuators_to_msg(c))
    assert msg.flags & hil.LOCKSTEP_FLAG
    back = hil.msg_to_actuators(msg, 4)
    assert back.armed and back.timestamp_us == 777
    np.testing.assert_allclose(back.controls, c.controls, rtol=1e-6)
    assert not hil.msg_to_actuators(_roundtrip(hil.actuators_to_msg(
        ActuatorControls(1, np.zeros(4), False))), 4).armed


def test_isa_pressure_decreases_with_altitude():
    assert hil.isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert hil.isa_pressure_hpa(1000.0) == pytest.approx(898.7, abs=0.5)
