"""Run-time pieces of the helicopter laws (mavpilot.laws.heli_common)."""

import numpy as np
import pytest

from mavpilot.laws import heli_common as hc
from mavpilot.laws import heli_design as hd
from mavpilot.models import load_vehicle


def _yaw_hold(dob_pole, d_rad_s2=2.0, seconds=6.0):
    """Heading error (rad) and true/estimated r_fb of the YawLoop on the exact [psi, r, r_fb]
    model with a constant yaw-acceleration disturbance from t = 0."""
    from mavpilot.control.statespace import discretize

    veh = load_vehicle("heli")
    A, B, si, ii = hd.model(veh)
    c = veh.section("laws", "cascaded")
    dt = 1.0 / c["rate_hz"]
    Ay, By = hd.yaw_subsystem(A, B, si, ii)
    Ad, Bd = discretize(Ay, np.hstack([By, [[0.0], [1.0], [0.0]]]), dt)
    loop = hc.YawLoop()
    loop.configure(A, B, si, ii, (c["yaw_kp"], c["yaw_kr"], c["yaw_kfb"]), c["yaw_obs_pole"],
                   dob_pole, dt)
    x = np.zeros(3)
    for _ in range(int(seconds / dt)):
        u = loop.command(x[0], x[1])
        loop.observe(x[1], u)
        x = Ad @ x + Bd @ np.array([u, d_rad_s2])
    return x[0], x[2], loop.estimate(x[1])


def test_yaw_disturbance_observer_removes_the_steady_heading_error():
    # 2 rad/s^2 is the sideslip torque Nv v of a 0.23 m/s gust.
    err_seed, _, _ = _yaw_hold(0.0)
    assert abs(err_seed) > 0.035  # the seed law alone: 2.1 deg, the observed r_fb biased by d
    err, fb_true, est = _yaw_hold(-20.0)
    assert abs(err) < 1e-4
    assert est[0] == pytest.approx(fb_true, abs=1e-6)  # r_fb and d observed from r alone
    assert est[1] == pytest.approx(2.0, rel=1e-3)  # d_hat


def test_trim_learner_learns_below_the_speed_gate_and_holds_above():
    tl = hc.TrimLearner(tau_s=5.0, v_max_m_s=1.0)
    tl.update(0.05, -0.01, 0.2, 0.02)
    assert tl.trim == [0.05, -0.01]  # first sample initialises
    for _ in range(1500):  # 30 s = 6 tau
        tl.update(-0.04, 0.02, 0.2, 0.02)
    np.testing.assert_allclose(tl.trim, [-0.04, 0.02], atol=3e-4)
    tl.update(0.3, 0.3, 2.0, 0.02)  # manoeuvring: not learnt
    np.testing.assert_allclose(tl.trim, [-0.04, 0.02], atol=3e-4)
    off = hc.TrimLearner(tau_s=0.0)
    off.update(0.1, 0.1, 0.0, 0.02)
    assert off.trim == [0.0, 0.0]


class _Vehicle:
    """The two parts of a vehicle file param_table reads: ``path`` and ``section()``."""

    path = "test.toml"

    def __init__(self, laws: dict, actuators=None) -> None:
        self._laws = laws
        self._act = actuators or {"min": [-1.0] * 4, "max": [1.0] * 4}

    def section(self, *names):
        return self._act if names == ("actuators",) else self._laws.get(names[1], {})


_ROWS = [("X_GAIN", "fb_gain", 0.0, 10.0, "", "a fall-back gain")]
_SHARED = {"fb_gain": ("cascaded", "gain")}


def test_param_table_takes_a_shared_default_from_the_other_law_unless_set_here():
    # GIVEN a key only the other law's section has, THEN that value is the default
    shared = hc.param_table(_Vehicle({"lqg": {}, "cascaded": {"gain": 2.5}}), "lqg", _ROWS, False, _SHARED)
    assert [(d.name, d.default) for d in shared] == [("X_GAIN", 2.5)]
    # GIVEN the law's own section sets it, THEN its own value wins
    own = hc.param_table(_Vehicle({"lqg": {"fb_gain": 4.0}, "cascaded": {"gain": 2.5}}), "lqg", _ROWS,
                         False, _SHARED)
    assert own[0].default == 4.0


def test_param_table_names_both_places_when_neither_has_the_key():
    from mavpilot.models import VehicleFileError

    with pytest.raises(VehicleFileError, match=r"\[laws.lqg\] has no 'fb_gain' or \[laws.cascaded\] 'gain'"):
        hc.param_table(_Vehicle({"lqg": {}, "cascaded": {}}), "lqg", _ROWS, False, _SHARED)


@pytest.mark.parametrize("euler", [(0.0, 0.0, 0.0), (0.3, -0.2, 2.5), (-1.0, 0.7, -3.0)])
def test_ned_to_body_is_the_transpose_of_the_body_attitude(euler):
    r, p, y = euler
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    body_to_ned = rz @ ry @ rx  # 3-2-1
    v = np.array([1.5, -2.0, 0.5])
    R = hc.ned_to_body_dcm(euler)
    np.testing.assert_allclose(np.reshape(R, (3, 3)), body_to_ned.T, atol=1e-15)
    np.testing.assert_allclose(hc.rotate(R, v), body_to_ned.T @ v, atol=1e-14)
