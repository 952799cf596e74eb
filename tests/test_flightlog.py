import subprocess
import sys

import numpy as np
import pytest
from pymavlink import mavutil

from mavpilot.flightlog import FlightLogWriter
from mavpilot.sysid.logread import read_log
from mavpilot.topics import ActuatorControls, SensorSample, VehicleState


def _state(k):
    t = k * 0.02
    return VehicleState(int(t * 1e6), np.array([0.1 * np.sin(t), 0.05, 0.3]),
                        np.array([0.1 * np.cos(t), 0.02, -0.01]), np.array([1.0, 0.5, -0.2]),
                        np.array([10.0 + t, 2.0, -30.0]), airspeed_m_s=12.0)


def _write(path, n=250, **kw):
    with FlightLogWriter(path, source_system=7, **kw) as w:
        for k in range(n):
            c = ActuatorControls(k * 20000, np.array([0.01 * k, -0.2, 0.3, 0.4]), True)
            w.log_tick(k * 20000, _state(k), c, (1, 0.05 * (-1) ** k) if k >= 100 else None)
    return path


def test_round_trip_with_logread(tmp_path):
    p = _write(tmp_path / "f.tlog")
    d = read_log(p, 50.0, ["a", "b", "c", "d"])
    assert d.source == "actuator_output_status"
    assert d.t_s.size == 250
    np.testing.assert_allclose(d.inputs[:, 0], 0.01 * np.arange(250), atol=1e-6)
    np.testing.assert_allclose(d.inputs[:, 3], 0.4, atol=1e-6)
    np.testing.assert_allclose(d.outputs["phi"], [0.1 * np.sin(k * 0.02) for k in range(250)], atol=1e-6)
    np.testing.assert_allclose(d.outputs["alt"], 30.0, atol=1e-5)
    np.testing.assert_allclose(d.outputs["airspeed"], 12.0, atol=1e-5)
    assert np.all(np.isnan(d.injection[:100])) and np.all(d.injection_chan[:100] == -1)
    np.testing.assert_allclose(np.abs(d.injection[100:]), 0.05, atol=1e-7)
    assert np.all(d.injection_chan[100:] == 1)


def test_raw_sensor_logged_as_highres_imu_and_read_as_gyro(tmp_path):
    """The sample a tick ran on goes in as HIGHRES_IMU; logread's gyro_* are its gyro (the
    estimator's p q r stay in ATTITUDE); a log without it reads NaN there."""
    path = tmp_path / "imu.tlog"
    with FlightLogWriter(path, source_system=7) as w:
        for k in range(100):
            t_us = k * 20000
            g = np.array([0.01 * k, -0.02, 0.3 + 0.001 * k])
            s = SensorSample(t_us, g, np.array([0.1, 0.2, -9.8]), np.array([0.2, 0.0, 0.4]), 120.0)
            w.log_tick(t_us, _state(k), ActuatorControls(t_us, np.zeros(4), True), sensor=s)
    m = mavutil.mavlink_connection(str(path))
    imu = m.recv_match(type="HIGHRES_IMU")
    assert imu.time_usec == 0 and imu.zacc == pytest.approx(-9.8) and imu.pressure_alt == pytest.approx(120.0)
    assert imu.abs_pressure == pytest.approx(1013.25 * (1 - 2.25577e-5 * 120.0) ** 5.25588, rel=1e-6)
    d = read_log(path, 50.0, ["a", "b", "c", "d"])
    np.testing.assert_allclose(d.outputs["gyro_p"], 0.01 * np.arange(100), atol=1e-6)
    np.testing.assert_allclose(d.outputs["gyro_r"], 0.3 + 0.001 * np.arange(100), atol=1e-6)
    np.testing.assert_allclose(d.outputs["p"], [0.1 * np.cos(k * 0.02) for k in range(100)], atol=1e-6)
    d0 = read_log(_write(tmp_path / "f.tlog"), 50.0, ["a", "b", "c", "d"])
    assert np.all(np.isnan(d0.outputs["gyro_q"]))


def test_read_by_mavutil_and_mavlogdump(tmp_path):
    p = _write(tmp_path / "f.tlog")
    m = mavutil.mavlink_connection(str(p))
    counts = {}
    while (msg := m.recv_match()) is not None:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        assert msg.get_srcSystem() == 7
    m.close()
    assert counts["ATTITUDE"] == 250 and counts["ACTUATOR_OUTPUT_STATUS"] == 250
    assert counts["NAMED_VALUE_FLOAT"] == 300 and counts["VFR_HUD"] == 250
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "ATTITUDE", str(p)],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.count("ATTITUDE") == 250


def test_flush_by_sim_time_and_decimation(tmp_path):
    p = tmp_path / "f.tlog"
    w = FlightLogWriter(p, flush_every_s=1.0, decimation=2)
    c = ActuatorControls(0, np.zeros(4))
    for k in range(40):  # 0.78 s of sim time: nothing flushed yet
        w.log_tick(k * 20000, _state(k), c)
    assert p.stat().st_size == 0
    for k in range(40, 60):  # crosses 1 s: the OS has everything written so far
        w.log_tick(k * 20000, _state(k), c)
    assert p.stat().st_size > 0
    assert w.n_ticks == 30
    with pytest.raises(ValueError, match="backwards"):
        w.log_tick(0, _state(0), c)
    w.close()


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="flush_every_s"):
        FlightLogWriter(tmp_path / "x.tlog", flush_every_s=0)
    with pytest.raises(ValueError, match="source_system"):
        FlightLogWriter(tmp_path / "x.tlog", source_system=0)
