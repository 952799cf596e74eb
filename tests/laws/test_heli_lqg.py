"""MIMO LQG helicopter law on the linear closed-loop harness (tests/laws/conftest.py)."""

import numpy as np

from mavpilot.topics import ControlMode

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
