import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.tlog import TlogWriter
from mavpilot.sysid.logread import LogError, read_log


class _T:
    t = 0


def _writer(path):
    clk = _T()
    return TlogWriter(path, lambda: clk.t), clk, mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def test_missing_and_empty(tmp_path):
    with pytest.raises(LogError, match="does not exist"):
        read_log(tmp_path / "nope.tlog")
    (tmp_path / "e.tlog").write_bytes(b"")
    with pytest.raises(LogError, match="empty"):
        read_log(tmp_path / "e.tlog")


def test_log_without_needed_messages(tmp_path):
    w, clk, mav = _writer(tmp_path / "h.tlog")
    for k in range(10):
        clk.t = k * 100000
        w.write(mavlink2.MAVLink_vfr_hud_message(1, 1, 1, 1, 1, 1).pack(mav))
    w.close()
    with pytest.raises(LogError, match="ATTITUDE"):
        read_log(tmp_path / "h.tlog")


def test_servo_output_raw_fallback(tmp_path):
    """A ground-station tlog has SERVO_OUTPUT_RAW only: PWM maps back through [min, max]."""
    w, clk, mav = _writer(tmp_path / "g.tlog")
    for k in range(50):
        clk.t = k * 100000
        ms = k * 100
        w.write(mavlink2.MAVLink_attitude_message(ms, 0.1, 0, 0, 0, 0, 0).pack(mav))
        w.write(mavlink2.MAVLink_local_position_ned_message(ms, 0, 0, -5, 1, 0, 0).pack(mav))
        pwm = [1750, 1500, 1000, 2000] + [0] * 12
        w.write(mavlink2.MAVLink_servo_output_raw_message(ms * 1000, 0, *pwm).pack(mav))
    w.close()
    d = read_log(tmp_path / "g.tlog", 10.0, ["a", "b", "thr", "d"], [-1, -1, 0, -1], [1, 1, 1, 1])
    assert d.source == "servo_output_raw"
    np.testing.assert_allclose(d.inputs[5], [0.5, 0.0, 0.0, 1.0], atol=1e-9)
    # body velocity: 1 m/s north, rolled 0.1 rad, yaw 0 -> u = 1
    np.testing.assert_allclose(d.outputs["u"], 1.0, atol=1e-6)
    np.testing.assert_allclose(d.outputs["alt"], 5.0, atol=1e-6)
