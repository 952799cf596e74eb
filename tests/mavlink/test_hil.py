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


# -- the fast frame codec -------------------------------------------------------
def _sample(airspeed=math.nan):
    return SensorSample(987654, np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.1, -9.7]),
                        np.array([0.21, -0.02, 0.43]), 612.5, airspeed)


@pytest.mark.parametrize("airspeed", [math.nan, 17.0])
def test_frame_writer_frames_parse_back_and_keep_one_sequence(airspeed):
    s = _sample(airspeed)
    c = ActuatorControls(42, np.array([0.1, -0.2, 0.7, 0.0]), True)
    g = GpsSample(5000, 3, -35.1, 149.2, 584.5, np.array([1.0, -2.0, 0.3]))
    w = hil.FrameWriter(7, 51)
    stream = w.sensor(s) + w.actuators(c) + hil.gps_frame(w, g)
    msgs = mavlink2.MAVLink(None).parse_buffer(stream)
    assert [m.get_type() for m in msgs] == ["HIL_SENSOR", "HIL_ACTUATOR_CONTROLS", "HIL_GPS"]
    assert [m.get_seq() for m in msgs] == [0, 1, 2]
    assert all(m.get_srcSystem() == 7 and m.get_srcComponent() == 51 for m in msgs)


def test_frame_reader_splits_fragments_resyncs_and_decodes_like_pymavlink():
    w = hil.FrameWriter(1, 1)
    s, c = _sample(12.0), ActuatorControls(9, np.array([0.25, -0.5, 0.0]), False)
    hb = mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(mavlink2.MAVLink(None, 1, 1))
    bad = bytearray(w.sensor(s))
    bad[12] ^= 0xFF  # corrupt the payload: CRC must reject it
    stream = b"\x00\x13garbage" + bytes(bad) + w.sensor(s) + hb + w.actuators(c)
    r = hil.FrameReader()
    out = []
    for i in range(0, len(stream), 7):  # arbitrary TCP segmentation
        out += r.feed(stream[i:i + 7])
    assert [mid for mid, _ in out] == [hil.HIL_SENSOR_ID, 0, hil.HIL_ACTUATOR_CONTROLS_ID]
    assert r.crc_errors >= 1
    got = hil.msg_to_sensor(out[0][1])
    assert got.timestamp_us == s.timestamp_us and got.airspeed_m_s == pytest.approx(12.0, abs=1e-3)
    assert np.allclose(got.accel_body_m_s2, s.accel_body_m_s2)
    assert out[1][1].get_type() == "HEARTBEAT"
    act = hil.msg_to_actuators(out[2][1], 3)
    assert act.armed is False and act.controls.tolist() == pytest.approx([0.25, -0.5, 0.0])


def test_frame_reader_messages_decodes_lazily_one_message_per_step():
    w = hil.FrameWriter(1, 1)
    bad = bytearray(w.sensor(_sample(12.0)))
    bad[12] ^= 0xFF
    r = hil.FrameReader()
    it = r.messages(w.sensor(_sample(math.nan)) + bytes(bad) + w.actuators(ActuatorControls(3, np.zeros(2), True)))
    assert next(it)[0] == hil.HIL_SENSOR_ID
    assert r.crc_errors == 0  # what follows the first message is not parsed yet
    assert [mid for mid, _ in it] == [hil.HIL_ACTUATOR_CONTROLS_ID]
    assert r.crc_errors >= 1


def test_frame_writer_refills_its_message_objects_without_carrying_fields_over():
    w, r = hil.FrameWriter(1, 1), hil.FrameReader()
    frames = [w.actuators(ActuatorControls(1, np.array([0.5, -0.5, 0.25, 0.0]), True)),
              w.actuators(ActuatorControls(2, np.array([0.1]), False), lockstep=False),
              w.sensor(_sample(15.0)), w.sensor(_sample(math.nan))]
    (_, a1), (_, a2), (_, s1), (_, s2) = r.feed(b"".join(frames))
    assert a1.controls[:4] == pytest.approx([0.5, -0.5, 0.25, 0.0]) and a1.mode == hil.ARMED_FLAG and a1.flags == 1
    assert a2.controls == pytest.approx([0.1] + [0.0] * 15) and (a2.mode, a2.flags, a2.time_usec) == (0, 0, 2)
    assert hil.msg_to_sensor(s1).airspeed_m_s == pytest.approx(15.0, abs=1e-3)
    assert math.isnan(hil.msg_to_sensor(s2).airspeed_m_s) and s2.diff_pressure == 0.0
