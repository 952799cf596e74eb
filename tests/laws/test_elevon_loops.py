"""Elevon five-loop law flown on a linear plant built from the identified models."""

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from elevon_linear_sim import LinearElevonSim  # noqa: E402

from mavpilot.control.transfer import close_unity, resample_zoh  # noqa: E402
from mavpilot.laws import make_law  # noqa: E402
from mavpilot.models import load_vehicle  # noqa: E402
from mavpilot.params import ParamStore  # noqa: E402
from mavpilot.topics import AttitudeSetpoint, ControlMode, TrajectorySetpoint  # noqa: E402

VEH = load_vehicle("elevon")
ARMED = ControlMode(0, armed=True)
ATT = AttitudeSetpoint(0)
NAN = float("nan")


def make(gain_set="field", **sim_kw):
    params = ParamStore()
    law = make_law(VEH, gain_set, params)
    return law, params, LinearElevonSim(VEH, **sim_kw)


def fly(law, sim, seconds, setpoint_fn, mode=ARMED, att=ATT):
    """Run law+plant at 30 Hz; returns arrays t, theta, phi, psi, v, alt, controls."""
    rows = []
    for _ in range(int(round(seconds * 30))):
        t_us = sim.t_us
        out = law.update(t_us, sim.state(), setpoint_fn(t_us * 1e-6, sim), att, mode)
        sim.step(out.controls)
        rows.append((sim.t_us * 1e-6, sim.theta_deg, sim.phi_deg, sim.psi_deg, sim.airspeed,
                     sim.alt_m, *out.controls))
    return np.array(rows)


def hold(alt_m=60.0, yaw_deg=NAN, airspeed=NAN):
    sp = TrajectorySetpoint(0, pos_ned_m=np.array([NAN, NAN, -alt_m]),
                            yaw_rad=math.radians(yaw_deg), airspeed_m_s=airspeed)
    return lambda t, s: sp


@pytest.mark.parametrize("gain_set", ["field", "designed"])
def test_inner_loops_settle_on_identified_models(gain_set):
    # GIVEN the law's own 30 Hz controllers and the identified plants at 30 Hz
    law, _, _ = make(gain_set)
    g_theta = resample_zoh(VEH.tf("q_dA").as_control() * VEH.tf("theta_q").as_control(), 1 / 30)
    g_phi = resample_zoh(VEH.tf("p_dD").as_control() * VEH.tf("phi_p").as_control(), 1 / 30)
    import control
    for loop, plant in (("pitch", g_theta), ("roll", g_phi)):
        c = law.controller(loop)
        cl = close_unity(control.tf(c.num, c.den, 1 / 30) * plant)
        # THEN each inner loop is stable and a unit step settles
        assert np.all(np.abs(control.poles(cl)) < 1.0), loop
        y = control.step_response(cl, T=np.arange(0, 250, 1 / 30)).outputs.squeeze()
        assert abs(y[-1] - 1.0) < 0.02, (loop, y[-1])


@pytest.mark.parametrize("gain_set", ["designed", "field"])
def test_airspeed_step_settles_to_type0_value(gain_set):
    law, _, sim = make(gain_set)
    log = fly(law, sim, 90, hold(airspeed=22.0))
    v = log[:, 4]
    # C_v has no integrator: the loop settles at L0/(1+L0) of the 1.3 m/s step
    c = law.controller("airspeed")
    l0 = c.dc_gain() * (-0.027 / (1 - 0.92))
    expected = 20.7 + 1.3 * l0 / (1 + l0)
    assert np.ptp(v[-300:]) < 0.01
    assert v[-1] == pytest.approx(expected, abs=0.02)
    assert v[-1] > 20.7


@pytest.mark.parametrize("gain_set, turn", [("field", 60.0), ("field", -60.0), ("designed", 60.0),
                                            ("designed", -60.0)])
def test_heading_changes_left_and_right(gain_set, turn):
    law, _, sim = make(gain_set, heading0_deg=10.0)
    log = fly(law, sim, 120, hold(yaw_deg=10.0 + turn))
    psi, phi = log[:, 3], log[:, 2]
    assert psi[-1] == pytest.approx(10.0 + turn, abs=1.0)
    assert np.sign(phi[np.argmax(np.abs(phi))]) == np.sign(turn)   # banks into the turn
    assert np.max(np.abs(phi)) <= 30.0 + 1.0                     # EL_ROLL_MAX


def test_heading_error_wraps_through_180():
    law, _, sim = make("field", heading0_deg=170.0)
    log = fly(law, sim, 90, hold(yaw_deg=-170.0))   # 20 deg right, not 340 left
    assert log[:, 2].max() > 1.0 and log[:, 2].min() > -0.5
    assert math.cos(math.radians(log[-1, 3] + 170.0)) > math.cos(math.radians(1.0))


def test_altitude_hold_120m_from_60m_engage_field_set():
    # GIVEN engage at 60 m, command 120 m, baro noise and vertical gusts
    law, _, sim = make("field", seed=7, baro_noise_m=0.5, alt_gust_m_s=0.5)
    log = fly(law, sim, 700, hold(alt_m=120.0))
    t, alt, thr = log[:, 0], log[:, 5], log[:, 8]
    after = t > 420
    assert np.max(np.abs(alt[after] - 120.0)) < 7.5
    assert alt.max() < 127.5 and alt[t > 100].min() > 60.0   # no overshoot, no sag below engage
    assert 0.0 <= thr.min() and thr.max() <= 1.0


def test_designed_set_stable_and_faster():
    law, _, sim = make("designed")
    log = fly(law, sim, 300, hold(alt_m=120.0, yaw_deg=45.0))
    assert abs(log[-1, 5] - 120.0) < 0.5 and abs(log[-1, 3] - 45.0) < 1.0
    assert np.max(np.abs(log[-300:, 1:3])) < 0.2       # pitch and roll back near trim


def test_waypoints_with_left_and_right_turns():
    law, params, sim = make("field", alt0_m=120.0)
    wps = [(1500.0, 0.0), (1500.0, 1500.0), (3000.0, 1000.0), (3500.0, 2500.0)]
    state = {"i": 0, "reached": []}

    def sp(t, s):
        i = state["i"]
        if i < len(wps) and math.hypot(s.ne[0] - wps[i][0], s.ne[1] - wps[i][1]) < 40.0:
            state["reached"].append(t)
            state["i"] = i = i + 1
        n, e = wps[min(i, len(wps) - 1)]
        return TrajectorySetpoint(0, pos_ned_m=np.array([n, e, -120.0]))

    log = fly(law, sim, 500, sp)
    assert len(state["reached"]) == len(wps)
    phi = log[:, 2]
    assert phi.max() > 5.0 and phi.min() < -5.0          # right and left turns flown
    assert np.max(np.abs(log[:, 5] - 120.0)) < 1.0


def test_anti_windup_throttle_saturation_recovers():
    law, _, sim = make("designed")
    log1 = fly(law, sim, 60, hold(alt_m=400.0))          # throttle pinned at max
    assert log1[-1, 8] == pytest.approx(1.0)
    alt_now = sim.alt_m
    log2 = fly(law, sim, 10, hold(alt_m=alt_now - 5.0))  # then ask to go down a little
    # THEN throttle leaves the limit within a few 5 Hz steps (no wound-up integrator)
    first_below = np.argmax(log2[:, 8] < 0.99)
    assert 0 < first_below <= 30


def test_param_change_takes_effect_bumplessly():
    law, params, sim = make("field")
    fly(law, sim, 30, hold(yaw_deg=30.0))
    before = law.controller("heading")
    y_before = before.y
    params.set("ELF_HDG_K", -3.0)
    after = law.controller("heading")
    assert after is not before and after.num[0] == pytest.approx(-3.0)
    assert after.y == pytest.approx(y_before)
    params.set("ELF_PIT_Z2", 0.0)                       # field PID -> designed-like PI
    assert law.controller("pitch").num[-1] == pytest.approx(0.0)
    log = fly(law, sim, 60, hold(yaw_deg=30.0))
    assert abs(log[-1, 3] - 30.0) < 2.0
    params.set("EL_ROLL_MAX", 10.0)
    assert law.controller("heading").out_max == 10.0


def test_unarmed_manual_and_gps_loss_modes():
    law, _, sim = make("field")
    out = law.update(0, sim.state(), hold()(0, sim), ATT, ControlMode(0, armed=False))
    assert list(out.controls) == [0.0, 0.0, 0.0] and not out.armed
    manual = ControlMode(0, armed=True, attitude=False)
    sticks = AttitudeSetpoint(0, roll_rad=math.radians(15.0), pitch_rad=0.0, thrust=0.7)
    out = law.update(40_000, sim.state(), hold()(0, sim), sticks, manual)
    left, right, thr = out.controls
    assert left == pytest.approx(0.5) and right == pytest.approx(-0.5) and thr == pytest.approx(0.7)
    # GPS lost: hold heading wings level, keep flying on baro and pitot
    law2, _, sim2 = make("field", heading0_deg=33.0)
    gps_lost = ControlMode(0, armed=True, position=False)
    sp = TrajectorySetpoint(0, pos_ned_m=np.array([5000.0, -5000.0, -60.0]))
    log = fly(law2, sim2, 60, lambda t, s: sp, mode=gps_lost)
    assert log[-1, 3] == pytest.approx(33.0, abs=0.5) and np.max(np.abs(log[:, 2])) < 0.5


def test_update_cost():
    law, _, sim = make("field")
    sp = TrajectorySetpoint(0, pos_ned_m=np.array([2000.0, 800.0, -120.0]))
    times = []
    for _ in range(3000):
        st, t_us = sim.state(), sim.t_us
        t0 = time.perf_counter_ns()
        out = law.update(t_us, st, sp, ATT, ARMED)
        times.append(time.perf_counter_ns() - t0)
        sim.step(out.controls)
    print(f"ElevonLoops.update median {np.median(times) / 1000:.1f} us")  # reported only
    assert np.all(np.isfinite(out.controls))


def test_bad_inputs():
    law, _, sim = make("field")
    law.update(100_000, sim.state(), hold()(0, sim), ATT, ARMED)
    with pytest.raises(ValueError, match="backwards"):
        law.update(50_000, sim.state(), hold()(0, sim), ATT, ARMED)
    with pytest.raises(ValueError, match="gain_set"):
        type(law)(VEH, ParamStore(type(law).param_defs(VEH)), gain_set="tuned")


def test_regrid_pid_keeps_the_pid_terms_and_field_set_runs_the_5hz_pid():
    from mavpilot.laws.elevon_loops import regrid_pid
    # GIVEN the printed field C_theta, read on the 5 Hz grid
    num5 = -0.9281 * np.polymul([1, -0.9813], [1, -0.07914])
    num30, den30 = regrid_pid(num5, [1, -1, 0], 0.2, 1 / 30)
    # THEN back to 5 Hz is the printed form, and the 30 Hz zeros are the PID's
    back, _ = regrid_pid(num30, den30, 1 / 30, 0.2)
    assert back == pytest.approx(num5, rel=1e-9)
    assert sorted(np.roots(num30).real) == pytest.approx([0.34022, 0.99683], abs=1e-4)
    law, params, _ = make("field")
    assert params["ELF_PIT_K"] == -0.9281 and params["ELF_PIT_Z1"] == 0.9813   # Table II defaults
    assert law.controller("pitch").num == pytest.approx(num30 / den30[0], rel=1e-9)
    with pytest.raises(ValueError, match="not a PI"):
        regrid_pid([1.0], [1, -0.5], 0.2, 1 / 30)


def _lifted_airspeed_radius(c_theta_30, c_v_5):
    """Largest |z| of the 5 Hz monodromy: 30 Hz C_theta on (15), held 5 Hz C_v on (19)."""
    import control
    th = resample_zoh(VEH.tf("q_dA").as_control() * VEH.tf("theta_q").as_control(), 1 / 30)
    loop = control.feedback(c_theta_30 * th, 1)                     # theta_d -> theta, 30 Hz
    inner = control.ss(loop * resample_zoh(VEH.tf("v_theta").as_control(), 1 / 30))
    a, b, c = (np.asarray(m, float) for m in (inner.A, inner.B, inner.C))
    a6 = np.linalg.matrix_power(a, 6)
    b6 = sum(np.linalg.matrix_power(a, k) @ b for k in range(6))
    cv = control.ss(c_v_5)
    ak, bk, ck, dk = (np.asarray(m, float) for m in (cv.A, cv.B, cv.C, cv.D))
    m = np.block([[a6 - b6 @ dk @ c, b6 @ ck], [-bk @ c, ak]])
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def test_field_airspeed_loop_stable_only_with_the_5hz_reading_of_c_theta():
    import control
    law, _, _ = make("field")
    c_v = VEH.controller("airspeed", "field").as_control()
    as_run = control.tf(law.controller("pitch").num, law.controller("pitch").den, 1 / 30)
    printed_at_30 = VEH.controller("pitch", "field").as_control()
    assert _lifted_airspeed_radius(as_run, c_v) == pytest.approx(0.9806, abs=2e-3)
    assert _lifted_airspeed_radius(printed_at_30, c_v) == pytest.approx(1.0114, abs=2e-3)


def test_bank_feed_forward_adds_to_c_h_in_position_modes_only_and_is_clipped():
    ahead = TrajectorySetpoint(0, pos_ned_m=np.array([5000.0, 0.0, -60.0]))  # on the nose: e_h = 0
    ff20 = AttitudeSetpoint(0, roll_rad=math.radians(20.0))
    law, params, sim = make("field")
    assert params["EL_ROLL_FF"] == 1.0  # the vehicle file's default (see its [guidance])
    params.set("EL_ROLL_FF", 0.0)
    fly(law, sim, 0.1, lambda t, s: ahead, att=ff20)
    assert law._phi_d == pytest.approx(0.0, abs=0.5)  # gain 0: C_h alone
    for gain, ff_deg, mode, want in ((1.0, 20.0, ARMED, 20.0), (1.0, 50.0, ARMED, 30.0),
                                     (0.5, 20.0, ARMED, 10.0),
                                     (1.0, 20.0, ControlMode(0, armed=True, position=False), 0.0)):
        law, params, sim = make("field")
        params.set("EL_ROLL_FF", gain)
        att = AttitudeSetpoint(0, roll_rad=math.radians(ff_deg))
        fly(law, sim, 0.1, lambda t, s: ahead, mode=mode, att=att)
        assert law._phi_d == pytest.approx(want, abs=0.5), (gain, ff_deg, mode)
    # held on, the wing banks toward 20 deg and turns right (C_h then opposes leaving the bearing)
    law, params, sim = make("field")
    params.set("EL_ROLL_FF", 1.0)
    log = fly(law, sim, 6.0, lambda t, s: ahead, att=ff20)
    assert log[:, 2].max() > 15.0 and log[-1, 3] > 5.0
