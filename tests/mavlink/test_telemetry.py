"""Golden round trips: every telemetry builder packs, parses back, and carries MAVLink units."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import telemetry as T
from mavpilot.mavlink.statustext import StatusTextOut, statustext
from mavpilot.navigation.geodesy import GeoOrigin, ned_to_lla
from mavpilot.topics import ActuatorControls, GpsSample, VehicleState

HOME = GeoOrigin(-35.363262, 149.165237, 584.0)


def rt(msg):
    """Pack as the autopilot (1/1) and parse back."""
    buf = msg.pack(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1))
    out = mavlink2.MAVLink(None).parse_buffer(buf)
    assert out and len(out) == 1 and out[0].get_type() == msg.get_type()
    return out[0]


def state(**kw):
    base = dict(timestamp_us=123_456_789, euler_rad=np.array([0.1, -0.2, math.radians(271.3)]),
                rate_body_rad_s=np.array([0.01, -0.02, 0.03]),
                vel_ned_m_s=np.array([1.234, -2.3456, 0.456]), pos_ned_m=np.array([10.0, -20.0, -30.5]))
    base.update(kw)
    return VehicleState(**base)


@pytest.mark.parametrize("kind, mode, armed, mav_type, base_mode", [
    ("helicopter", 4, True, 4, 1 | 8 | 16 | 64 | 128),   # GUIDED armed
    ("helicopter", 0, False, 4, 1 | 16 | 64),            # STABILIZE disarmed
    ("fixed_wing", 0, True, 1, 1 | 64 | 128),            # MANUAL: no stabilize bit
    ("fixed_wing", 10, False, 1, 1 | 8 | 16 | 64),       # AUTO
])
def test_heartbeat_identity(kind, mode, armed, mav_type, base_mode):
    m = rt(T.heartbeat(kind, mode, armed, mavlink2.MAV_STATE_ACTIVE))
    assert (m.type, m.autopilot, m.custom_mode, m.system_status) == (mav_type, 3, mode, 4)
    assert m.base_mode == base_mode and m.mavlink_version == 3


def test_heartbeat_rejects_unknown_kind():
    with pytest.raises(ValueError, match="submarine"):
        T.heartbeat("submarine", 0, False)


def test_sys_status_prearm_and_battery_units():
    sensors = T.SENSOR_GYRO | T.SENSOR_ACCEL | T.SENSOR_GPS
    m = rt(T.sys_status(sensors, sensors, T.SENSOR_GYRO | T.SENSOR_ACCEL, prearm_ok=False,
                        voltage_v=12.345, current_a=7.89, remaining_pct=76.4, load_pct=12.3,
                        drop_rate_pct=1.5, errors_comm=3))
    assert m.onboard_control_sensors_present == sensors | T.SENSOR_PREARM
    assert m.onboard_control_sensors_enabled & T.SENSOR_PREARM
    assert not m.onboard_control_sensors_health & (T.SENSOR_PREARM | T.SENSOR_GPS)
    assert (m.voltage_battery, m.current_battery, m.battery_remaining) == (12345, 789, 76)
    assert (m.load, m.drop_rate_comm, m.errors_comm) == (123, 150, 3)
    ok = rt(T.sys_status(sensors, sensors, sensors, prearm_ok=True))
    assert ok.onboard_control_sensors_health & T.SENSOR_PREARM
    assert (ok.voltage_battery, ok.current_battery, ok.battery_remaining) == (65535, -1, -1)


def test_attitude_and_quaternion_agree():
    s = state()
    a = rt(T.attitude(s))
    assert a.time_boot_ms == 123_456
    assert (a.roll, a.pitch, a.yaw) == pytest.approx(tuple(s.euler_rad), abs=1e-6)
    assert a.yawspeed == pytest.approx(0.03, abs=1e-7)
    q = rt(T.attitude_quaternion(s))
    w, x, y, z = q.q1, q.q2, q.q3, q.q4
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0, abs=1e-6)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert (roll, pitch, yaw % (2 * math.pi)) == pytest.approx(tuple(s.euler_rad), abs=1e-6)


def test_global_position_int_scaling():
    s = state()
    m = rt(T.global_position_int(s, HOME))
    lat, lon, alt = ned_to_lla(s.pos_ned_m, HOME)
    assert (m.lat, m.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert m.lat == -353631719  # 10 m north of home: +901 degE7 (meridian radius 6.36e6 m)
    assert (m.alt, m.relative_alt) == (614_500, 30_500)
    assert (m.vx, m.vy, m.vz) == (123, -235, 46)
    assert m.hdg == 27130


def test_global_position_int_survives_nan_and_invalid_attitude():
    s = state(pos_ned_m=np.array([np.nan, 0.0, 0.0]), vel_ned_m_s=np.array([np.nan, 1e6, 0.0]),
              attitude_valid=False)
    m = rt(T.global_position_int(s, HOME))
    assert m.lat == 0 and m.vx == 0 and m.vy == 32767 and m.hdg == 65535


def test_local_position_ned():
    m = rt(T.local_position_ned(state()))
    assert (m.x, m.y, m.z, m.vx) == pytest.approx((10.0, -20.0, -30.5, 1.234), abs=1e-6)


def test_gps_raw_int_units():
    g = GpsSample(5_000_000, 3, -35.3632621, 149.1652371, 594.25, np.array([3.0, -4.0, 0.1]),
                  0.8, 1.2, 12)
    m = rt(T.gps_raw_int(g))
    assert (m.time_usec, m.fix_type, m.lat, m.lon, m.alt) == (5_000_000, 3, -353632621, 1491652371, 594250)
    assert (m.vel, m.cog, m.satellites_visible) == (500, 30687, 12)  # atan2(-4, 3) = 306.87 deg
    assert (m.eph, m.epv, m.h_acc, m.v_acc) == (80, 120, 800, 1200)


def test_vfr_hud():
    m = rt(T.vfr_hud(state(), HOME, 55.4))
    gs = math.hypot(1.234, -2.3456)
    assert (m.groundspeed, m.airspeed) == pytest.approx((gs, gs), abs=1e-5)  # no pitot: groundspeed
    assert (m.heading, m.throttle) == (271, 55)
    assert (m.alt, m.climb) == pytest.approx((614.5, -0.456), abs=1e-4)
    assert rt(T.vfr_hud(state(airspeed_m_s=20.7), HOME, 0)).airspeed == pytest.approx(20.7, abs=1e-5)


def test_extended_sys_state_and_home_position():
    assert rt(T.extended_sys_state(mavlink2.MAV_LANDED_STATE_IN_AIR)).landed_state == 2
    h = rt(T.home_position(HOME, 42))
    assert (h.latitude, h.longitude, h.altitude, h.time_usec) == (-353632620, 1491652370, 584000, 42)
    assert list(h.q) == [1.0, 0.0, 0.0, 0.0]


def test_battery_status_pack_voltage_in_cell_zero():
    b = rt(T.battery_status(11.9, 63.0, current_a=12.5, consumed_mah=850))
    assert b.voltages[0] == 11900 and set(b.voltages[1:]) == {65535}
    assert (b.current_battery, b.current_consumed, b.battery_remaining) == (1250, 850, 63)


def test_servo_output_raw_maps_vehicle_ranges_to_pwm():
    wing = ActuatorControls(7_000_123, np.array([-1.0, 0.5, 0.25]), True)
    m = rt(T.servo_output_raw(wing, [-1.0, -1.0, 0.0], [1.0, 1.0, 1.0]))
    assert (m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw) == (1000, 1750, 1250, 0)
    heli = ActuatorControls(1, np.array([0.0, 2.0, np.nan, -0.3]))
    m = rt(T.servo_output_raw(heli, [-1.0] * 4, [1.0] * 4))
    assert (m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw) == (1500, 2000, 0, 1350)


def test_sim_state_has_degE7_extensions():
    m = rt(T.sim_state(np.array([1.0, 0, 0, 0]), [0.1, 0.2, 0.3], [0, 0, -9.81], [0.01, 0, 0],
                       -35.3632621, 149.1652371, 600.25, np.array([1.0, 2.0, -0.5])))
    assert (m.lat_int, m.lon_int) == (-353632621, 1491652371)
    assert m.lat == pytest.approx(-35.3632621, abs=1e-5)  # float32: ~1e-6 deg
    assert (m.zacc, m.alt, m.vd, m.roll) == pytest.approx((-9.81, 600.25, -0.5, 0.1), abs=1e-5)


def test_autopilot_version_capabilities():
    m = rt(T.autopilot_version(T.sw_version(0, 1, 0), uid=0xDEADBEEF))
    caps = m.capabilities
    for bit in ("MISSION_INT", "COMMAND_INT", "PARAM_FLOAT", "SET_POSITION_TARGET_LOCAL_NED",
                "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET", "MAVLINK2"):
        assert caps & getattr(mavlink2, "MAV_PROTOCOL_CAPABILITY_" + bit), bit
    for bit in ("FTP", "MISSION_FENCE", "MISSION_RALLY"):
        assert not caps & getattr(mavlink2, "MAV_PROTOCOL_CAPABILITY_" + bit), bit
    assert m.flight_sw_version == 0x000100FF and m.uid == 0xDEADBEEF
    with pytest.raises(ValueError):
        T.sw_version(256, 0, 0)


# -- STATUSTEXT ---------------------------------------------------------------

def test_short_statustext_is_one_message_with_id_zero():
    (m,) = [rt(x) for x in statustext(4, "PreArm: GPS fix needed")]
    assert (m.severity, m.text, m.id, m.chunk_seq) == (4, "PreArm: GPS fix needed", 0, 0)


@pytest.mark.parametrize("length, chunks", [(50, 1), (51, 2), (100, 3), (120, 3)])
def test_long_statustext_is_chunked_and_reassembles(length, chunks):
    text = "".join(chr(ord("A") + i % 26) for i in range(length))
    msgs = [rt(x) for x in statustext(6, text, chunk_id=77)]
    assert len(msgs) == chunks
    if chunks > 1:
        assert {m.id for m in msgs} == {77} and [m.chunk_seq for m in msgs] == list(range(chunks))
    assert "".join(m.text for m in msgs) == text


def test_statustext_out_numbers_chunk_ids_and_rejects_bad_severity():
    sent = []
    out = StatusTextOut(lambda m, to: sent.append((m, to)))
    out.send(6, "x" * 60, to="peer")
    out.send(6, "y" * 60)
    assert [m.id for m, _ in sent] == [1, 1, 2, 2] and sent[0][1] == "peer"
    with pytest.raises(ValueError, match="severity"):
        statustext(9, "hi")
    assert rt(statustext(6, "caf\u00e9")[0]).text == "caf?"
