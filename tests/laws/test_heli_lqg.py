"""MIMO LQG helicopter law on the linear closed-loop harness (tests/laws/conftest.py)."""

import numpy as np
import pytest

from mavpilot.control.statespace import discretize
from mavpilot.laws import make_law
from mavpilot.models import load_vehicle
from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, ControlMode, TrajectorySetpoint, VehicleState

GUST = np.zeros(11)
GUST[1] = 1.0


def test_gust_recovery_inputs_stay_in_safety_range(heli_sim):
    out = heli_sim("lqg").run(30.0, x0=GUST)
    assert np.abs(out["u"]).max() < 0.3
    assert np.abs(out["x"][-1]).max() < 0.02
    assert np.abs(out["pos"][-1]).max() < 0.1


def test_hover_holds_position_with_noise(heli_sim):
    out = heli_sim("lqg").run(60.0, noise={"gyro": 0.005, "pos": 0.3}, seed=7)
    assert (np.abs(out["pos"]).max(axis=0) < [1.0, 2.0, 1.0]).all()  # the seed's LQG flight bounds


def test_observer_recovers_flapping_and_gyro_state(heli_sim):
    sim = heli_sim("lqg")
    out = sim.run(5.0, x0=GUST)
    law = sim.law
    # after the run the handed estimate (x_u_hat at the last tick) tracks the truth
    truth = out["x"][-1][[6, 7, 10]]
    assert np.abs(law._xu_last - truth).max() < 1e-3


def test_attitude_only_holds_attitude_and_altitude(heli_sim):
    x0 = np.zeros(11)
    x0[1] = 0.3
    mode = ControlMode(0, armed=True, position=False, velocity=False)
    out = heli_sim("lqg").run(30.0, x0=x0, mode=mode)
    assert np.degrees(np.abs(out["euler"])).max() < 3.0
    assert np.abs(out["pos"][:, 2]).max() < 0.3


def test_gps_loss_mid_flight_switches_without_upset(heli_sim):
    sim = heli_sim("lqg")

    def mode(t):
        ok = t < 5.0
        return ControlMode(0, armed=True, position=ok, velocity=ok)

    out = sim.run(20.0, x0=GUST, mode=mode)
    assert np.abs(out["u"]).max() < 0.3
    assert np.degrees(np.abs(out["euler"][250:, :2])).max() < 3.0


def test_param_change_recomputes_gains_live(heli_sim):
    sim = heli_sim("lqg")
    F0 = sim.law.main.design.F.copy()
    sim.params.set("HLQG_Q_UV", 4.0)
    assert not np.allclose(sim.law.main.design.F, F0)


def test_fallback_is_the_cascaded_attitude_loop(heli_sim):
    # With the file's defaults the LQG fall-back's attitude LQR and yaw gains are the cascaded law's.
    cas, lqg = heli_sim("cascaded").law, heli_sim("lqg").law
    np.testing.assert_allclose(lqg.fb_attitude.F, cas.attitude.F)
    np.testing.assert_allclose(lqg.fb_attitude.G, cas.attitude.G)
    for a, b in zip(lqg.fb_yaw.matrices(), cas.yaw.matrices()):
        np.testing.assert_allclose(a, b)


def test_gps_loss_with_a_velocity_does_not_diverge(heli_sim):
    # The old fall-back (LQR without u, v) let the attitude run away once the vehicle drifted.
    x0 = np.zeros(11)
    x0[0], x0[1] = 0.3, -0.3

    def mode(t):
        ok = t < 0.5
        return ControlMode(0, armed=True, position=ok, velocity=ok)

    out = heli_sim("lqg").run(30.0, x0=x0, mode=mode)
    assert np.degrees(np.abs(out["euler"][:, :2])).max() < 3.0
    assert np.abs(out["u"]).max() <= 0.3


GPS = ControlMode(0, armed=True)
NO_GPS = ControlMode(0, armed=True, velocity=False, position=False)  # baro altitude only


def _lift_off_s(tilt_deg, mode, climb_after_s=2.0, duration_s=10.0, **params):
    """Seconds from a commanded 0.8 m/s climb to lift-off on skids (None: never), last controls.

    The skids as in test_heli_cascaded.py's helper (the SITL plant's contact):
    while the heave velocity after a substep is not upward the vehicle is
    pinned, only flapping and the yaw gyro state persist; the estimator
    reports a constant tilt ``tilt_deg`` (roll, pitch) the skids do not let
    the law correct. The climb is the trajectory setpoint with GPS and the
    attitude setpoint's climb rate without.
    """
    vehicle = load_vehicle("heli")
    store = ParamStore()
    law = make_law(vehicle, "lqg", store)
    for name, value in params.items():
        store.set(name, value)
    A, B, states, _ = vehicle.state_space()
    ix = {n: i for i, n in enumerate(states)}
    keep = [ix[n] for n in ("a_s", "b_s", "r_fb")]
    dt = 1.0 / law.base_rate_hz
    Ad, Bd = discretize(A, B, dt / 4)
    hold = TrajectorySetpoint(0, np.zeros(3), np.zeros(3), 0.0)
    climb = TrajectorySetpoint(0, np.array([0.0, 0.0, -3.0]), np.array([0.0, 0.0, -0.8]), 0.0)
    euler = np.radians([tilt_deg[0], tilt_deg[1], 0.0])
    x = np.zeros(11)
    for k in range(int(round((climb_after_s + duration_s) / dt))):
        t_us = int(round(k * dt * 1e6))
        state = VehicleState(t_us, euler, np.zeros(3), np.zeros(3), np.zeros(3), attitude_valid=True,
                             velocity_valid=mode.velocity, position_valid=mode.position,
                             altitude_valid=True)
        climbing = k * dt >= climb_after_s  # armed and holding first: the flapping settles
        att_sp = AttitudeSetpoint(t_us, climb_rate_m_s=0.8 if climbing else 0.0)
        u = law.update(t_us, state, climb if climbing else hold, att_sp, mode).controls
        for _ in range(4):
            x = Ad @ x + Bd @ u
            if climbing and x[ix["w"]] < 0.0:
                return k * dt - climb_after_s, u
            pinned = np.zeros(11)
            pinned[keep] = x[keep]
            x = pinned
    return None, u


def test_fallback_take_off_breaks_ground_contact_despite_a_tilt_estimate_error():
    # Regression: GPS lost on the ground, the fall-back's P-only collective is capped at
    # |HLQG_FB_KV_Z| * 0.8 m/s = 0.032 and a ~1 deg estimated roll error's cyclic holds it down.
    t_off, u = _lift_off_s((1.3, -1.1), NO_GPS, HLQG_LIFT_RATE=0.0)
    assert t_off is None and u[2] == pytest.approx(0.032, abs=1e-3)  # without the ramp: stuck
    t_off, u = _lift_off_s((1.3, -1.1), NO_GPS)
    assert t_off is not None and t_off < 1.0  # measured 0.38 s (the cascaded law's fall-back too)
    assert u[2] < 0.1  # only the collective needed to break the contact was added
    for tilt in ((0.0, 0.0), (-1.3, 1.1), (0.0, -2.0), (2.0, 0.0)):
        t_off, _ = _lift_off_s(tilt, NO_GPS, duration_s=3.0)
        assert t_off is not None and t_off < 1.5, tilt  # (2, 0): measured 1.40 s


@pytest.mark.parametrize("tilt", [(1.3, -1.1), (2.0, 0.0)])
def test_lqr_take_off_needs_no_ramp(tilt):
    # With GPS the LQR's collective saturates on the commanded climb: off the skids at once.
    t_off, u = _lift_off_s(tilt, GPS, HLQG_LIFT_RATE=0.0, duration_s=1.0)
    assert t_off == 0.0 and u[2] == pytest.approx(0.3)  # HELI_SMAX_COL


def test_take_off_with_gps_marks_the_ramp_done_for_a_later_gps_loss(heli_sim):
    sim = heli_sim("lqg")
    climb = TrajectorySetpoint(0, np.array([0.0, 0.0, -3.0]), np.zeros(3), 0.0)
    out = sim.run(10.0, setpoint=climb)
    assert out["pos"][-1, 2] < -2.5 and sim.law.lift.airborne
    sim.run(5.0, mode=NO_GPS, attitude_sp=AttitudeSetpoint(0, climb_rate_m_s=0.8))
    assert sim.law.lift.airborne and sim.law.lift.extra == 0.0  # no ramp in flight
