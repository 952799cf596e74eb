"""The helicopter laws' shared attitude-only flight (mavpilot.laws.heli_law)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavpilot.laws import make_law
from mavpilot.models import load_vehicle
from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, ControlMode, TrajectorySetpoint, VehicleState

ATT_ONLY = ControlMode(0, armed=True, velocity=False, position=False, altitude=True)
PREFIX = {"cascaded": "HCAS", "lqg": "HLQG"}


def _law(name: str):
    params = ParamStore()
    law = make_law(load_vehicle("heli"), name, params)
    params.set(f"{PREFIX[name]}_LIFT_RATE", 0.0)  # no take-off ramp: the collective is the loop's alone
    return law, params


def _state(t_s: float, down_m: float, euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), vel_d=0.0):
    return VehicleState(int(round(t_s * 1e6)), np.array(euler), np.array(rates), np.array([0.0, 0.0, vel_d]),
                        np.array([0.0, 0.0, down_m]), velocity_valid=False, position_valid=False)


def _sink(law, seconds: float, rate_m_s: float = 1.0) -> list[float]:
    """Attitude-only from 0 m down, the vehicle sinking at ``rate_m_s``: the collective each tick."""
    dt = 1.0 / law.base_rate_hz
    sp, att = TrajectorySetpoint(0), AttitudeSetpoint(0)
    out = []
    for k in range(int(round(seconds / dt))):
        t = k * dt
        out.append(float(law.update(int(round(t * 1e6)), _state(t, rate_m_s * t), sp, att, ATT_ONLY).controls[2]))
    return out


@pytest.mark.parametrize("name", ["cascaded", "lqg"])
def test_altitude_hold_asks_no_faster_climb_than_the_vertical_speed_limit(name):
    law, params = _law(name)
    col = _sink(law, 20.0)
    kp_z, vz_max = law.outer.kp_z, law.outer.v_z_max
    t_sat = vz_max / kp_z + 5.0  # the hold error's demand saturated, the climb filter settled
    k = int(t_sat * law.base_rate_hz)
    assert k < len(col) - 100
    assert max(col[k:]) - min(col[k:]) < 1e-6  # 5 m or 15 m below the hold: the same demand
    assert col[-1] > col[0]  # and it is more collective (sinking, Zcol < 0)


def test_both_laws_fly_one_attitude_loop_in_attitude_only_flight():
    """With the file's defaults the LQG fall-back's cyclic and pedal are the cascaded law's, tick for tick."""
    dt = 0.02
    sp = TrajectorySetpoint(0)
    att = AttitudeSetpoint(0, roll_rad=0.05, pitch_rad=-0.03, yaw_rad=0.4)
    outs = []
    for name in ("cascaded", "lqg"):
        law, _ = _law(name)
        rows = []
        for k in range(50):
            st = _state(k * dt, 0.0, euler=(0.02 * math.sin(k * 0.3), -0.01, 0.1), rates=(0.1, -0.05, 0.02))
            u = law.update(int(round(k * dt * 1e6)), st, sp, att, ATT_ONLY).controls
            rows.append(u[[0, 1, 3]])
        outs.append(np.array(rows))
    np.testing.assert_allclose(outs[0], outs[1], atol=1e-12)
    assert np.abs(outs[0]).max() > 1e-3  # they command something
