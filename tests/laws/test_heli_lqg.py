"""MIMO LQG helicopter law on the linear closed-loop harness (tests/laws/conftest.py)."""

import numpy as np
import pytest

from mavpilot.topics import AttitudeSetpoint, ControlMode, TrajectorySetpoint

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
    assert np.abs(law.unmeasured_estimate - truth).max() < 1e-3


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
    for a, b in zip(lqg.yaw.matrices(), cas.yaw.matrices()):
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


def test_fallback_take_off_breaks_ground_contact_despite_a_tilt_estimate_error(skid_take_off):
    # Regression: GPS lost on the ground, the fall-back's P-only collective is capped at
    # |HLQG_FB_KV_Z| * 0.8 m/s = 0.032 and a ~1 deg estimated roll error's cyclic holds it down.
    t_off, u = skid_take_off("lqg", (1.3, -1.1), NO_GPS, HLQG_LIFT_RATE=0.0)
    assert t_off is None and u[2] == pytest.approx(0.032, abs=1e-3)  # without the ramp: stuck
    t_off, u = skid_take_off("lqg", (1.3, -1.1), NO_GPS)
    assert t_off is not None and t_off < 1.0  # measured 0.38 s (the cascaded law's fall-back too)
    assert u[2] < 0.1  # only the collective needed to break the contact was added
    for tilt in ((0.0, 0.0), (-1.3, 1.1), (0.0, -2.0), (2.0, 0.0)):
        t_off, _ = skid_take_off("lqg", tilt, NO_GPS, duration_s=3.0)
        assert t_off is not None and t_off < 1.5, tilt  # (2, 0): measured 1.40 s


@pytest.mark.parametrize("tilt", [(1.3, -1.1), (2.0, 0.0)])
def test_lqr_take_off_needs_no_ramp(tilt, skid_take_off):
    # With GPS the LQR's collective saturates on the commanded climb: off the skids at once.
    t_off, u = skid_take_off("lqg", tilt, GPS, HLQG_LIFT_RATE=0.0, duration_s=1.0)
    assert t_off == 0.0 and u[2] == pytest.approx(0.3)  # HELI_SMAX_COL


def test_take_off_with_gps_marks_the_ramp_done_for_a_later_gps_loss(heli_sim):
    sim = heli_sim("lqg")
    climb = TrajectorySetpoint(0, np.array([0.0, 0.0, -3.0]), np.zeros(3), 0.0)
    out = sim.run(10.0, setpoint=climb)
    assert out["pos"][-1, 2] < -2.5 and sim.law.lift.airborne
    sim.run(5.0, mode=NO_GPS, attitude_sp=AttitudeSetpoint(0, climb_rate_m_s=0.8))
    assert sim.law.lift.airborne and sim.law.lift.extra == 0.0  # no ramp in flight
