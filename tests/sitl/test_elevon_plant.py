"""ElevonPlant: identified poles and DC gains kept, (15) reproduced, turns, gusts, touchdown;
the real in-process waypoints flight (sitl.fly) with both Table II sets."""

import math

import control
import numpy as np
import pytest

from mavpilot.models.vehicle_file import load_vehicle
from sitl.elevon_plant import ElevonPlant
from sitl.fly import fly as sitl_fly
from sitl.truth import quat_multiply_rate, quat_to_euler

WING = load_vehicle("elevon")
G = 9.81
TRIM_THR = 16384 / 32767


def _tf(*names):
    sys = 1
    for n in names:
        sys = sys * WING.tf(n).as_control()
    return sys


def test_continuous_poles_are_the_identified_poles_mapped_by_log():
    p = ElevonPlant(WING)
    z = np.concatenate([np.roots(WING.tf(n).den) for n in
                        ("q_dA", "theta_q", "v_theta", "p_dD", "phi_p", "r_dD", "psi_r", "alt_throttle")])
    want = np.sort_complex(np.log(z.astype(complex)) / 0.2)
    got = np.sort_complex(np.linalg.eigvals(p.Ac))
    assert np.allclose(got, want, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("output, inp, names", [
    ("theta_deg", "dA_deg", ("q_dA", "theta_q")),               # (10)
    ("dv_m_s", "dA_deg", ("q_dA", "theta_q", "v_theta")),       # (10) then (19)
    ("phi_deg", "dD_deg", ("p_dD", "phi_p")),                   # (12)
    ("psi_id_deg", "dD_deg", ("r_dD", "psi_r")),                # (13)
    ("dh_m", "throttle_units", ("alt_throttle",)),              # (30)
])
def test_dc_gains_match_the_identified_transfer_functions(output, inp, names):
    p = ElevonPlant(WING)
    assert control.dcgain(p.channel(output, inp)) == pytest.approx(control.dcgain(_tf(*names)), rel=1e-6)


def test_alt_throttle_dc_gain_is_the_papers_001_m_per_unit():
    assert control.dcgain(ElevonPlant(WING).channel("dh_m", "throttle_units")) == pytest.approx(0.01, rel=0.03)


def test_resampled_to_30hz_reproduces_printed_eq15():
    d = control.ss2tf(control.c2d(ElevonPlant(WING).channel("theta_deg", "dA_deg"), 1 / 30, "zoh"))
    assert d.num[0][0][0] == pytest.approx(-0.001434, rel=0.005)
    want_p = np.concatenate([[0.9847, 0.9982], np.roots([1, -1.765, 0.8498])])
    want_z = np.concatenate([[0.7867], np.roots([1, -1.581, 0.67167])])
    assert np.allclose(np.sort_complex(d.poles()), np.sort_complex(want_p), rtol=0.002)
    assert np.allclose(np.sort_complex(d.zeros()), np.sort_complex(want_z), rtol=0.002)


@pytest.mark.parametrize("dt_s", [0.02, 0.2 / 6, 0.1])
def test_stepping_matches_the_5hz_model_at_its_samples(dt_s):
    # dA = 0.1 deg, dD = 0.02 deg, throttle +500 units: compare at multiples of 0.2 s for 10 s
    p = ElevonPlant(WING, alt_m=500.0)
    el, thr = 0.1 / 20.0, TRIM_THR + 500 / 32767
    d = 0.02 / 20.0
    ctrl = [el + d / 2, el - d / 2, thr]
    k = int(round(0.2 / dt_s))
    got = {"theta_deg": [], "phi_deg": [], "dh_m": []}
    for i in range(50 * k + 1):
        if i % k == 0:
            for key in got:
                got[key].append(p.outputs[key])
        p.step(ctrl, True, dt_s)
    t = np.arange(51) * 0.2
    for key, sys, u in (("theta_deg", _tf("q_dA", "theta_q"), 0.1), ("phi_deg", _tf("p_dD", "phi_p"), 0.02),
                        ("dh_m", _tf("alt_throttle"), 500 * (1 + 1e-5))):
        y = control.forced_response(sys, t, np.full(t.size, u)).outputs
        assert np.allclose(got[key], y, rtol=1e-3, atol=1e-4 * np.abs(y).max()), key


def _banked_turn(phi_ref_deg=20.0, seconds=20.0, dt=1 / 30, **plant):
    """Hold a bank with a proportional roll loop (C_phi = 0.65) and record truth."""
    p = ElevonPlant(WING, alt_m=200.0, **plant)
    rec = []
    for _ in range(int(seconds / dt)):
        dd = 0.65 * (phi_ref_deg - p.outputs["phi_deg"]) / 20.0
        p.step([dd / 2, -dd / 2, TRIM_THR], True, dt)
        rec.append(p.truth)
    return p, rec


def test_banked_flight_turns_coordinated():
    p, rec = _banked_turn()
    t = rec[-1]
    phi = t.euler_rad[0]
    assert math.degrees(phi) == pytest.approx(20.0, abs=0.5)
    yaw_rate = (np.unwrap([r.euler_rad[2] for r in rec[-31:]]))
    yaw_rate = (yaw_rate[-1] - yaw_rate[0]) / 1.0
    assert yaw_rate == pytest.approx(G * math.tan(phi) / t.airspeed_m_s, rel=0.01)
    # body rates of a level coordinated turn, and ~0 lateral specific force
    assert t.rate_body_rad_s[1] == pytest.approx(yaw_rate * math.sin(phi), rel=0.02)
    assert t.rate_body_rad_s[2] == pytest.approx(yaw_rate * math.cos(phi), rel=0.02)
    assert abs(t.accel_body_m_s2[1]) < 0.05
    assert t.accel_body_m_s2[2] == pytest.approx(-G / math.cos(phi), rel=0.01)
    # ground track curves the same way
    v = t.vel_ned_m_s
    assert math.atan2(v[1], v[0]) == pytest.approx(p._chi - 2 * math.pi * round(p._chi / (2 * math.pi)), abs=1e-6)


def test_gyro_integrates_to_the_truth_attitude():
    _, rec = _banked_turn(seconds=15.0)
    q = tuple(rec[0].quat_wxyz)
    for a, b in zip(rec[:-1], rec[1:]):
        w = 0.5 * (a.rate_body_rad_s + b.rate_body_rad_s)
        q = quat_multiply_rate(*q, *w, (b.timestamp_us - a.timestamp_us) * 1e-6)
    err = np.angle(np.exp(1j * (np.array(quat_to_euler(*q)) - rec[-1].euler_rad)))
    assert np.degrees(np.abs(err)).max() < 1.0


def test_roll_in_gives_adverse_yaw_then_turn():
    _, rec = _banked_turn(seconds=6.0)
    yaw = np.degrees([r.euler_rad[2] for r in rec])
    assert yaw[:15].min() < -1.0   # nose swings away first (non-minimum phase, eq (26)'s zero)
    assert yaw[-1] > 10.0


def test_identified_yaw_model_heads_along_psi_id_and_holds_no_turn():
    """yaw_model "identified": heading and course are (13)'s psi_id, so a held bank gives
    a heading offset of about (26)'s DC gain per degree of bank, not a turn."""
    p, rec = _banked_turn(seconds=30.0, yaw_model="identified")
    yaw = np.degrees([r.euler_rad[2] for r in rec])
    assert yaw[-1] == pytest.approx(p.outputs["psi_id_deg"], abs=1e-6)
    assert abs(yaw[-1] - yaw[-31]) < 0.2  # 20 deg of bank, heading still
    z26 = WING.tf("psi_phi")
    dc26 = np.polyval(z26.num, 1.0) / np.polyval(z26.den, 1.0)
    assert yaw[-1] / math.degrees(rec[-1].euler_rad[0]) == pytest.approx(dc26, rel=0.05)
    v = rec[-1].vel_ned_m_s
    assert math.degrees(math.atan2(v[1], v[0])) == pytest.approx(yaw[-1], abs=1e-6)
    # the yaw gyro is the Euler rate of psi_id
    t = rec[-1]
    psd = math.radians(p._y[8])
    assert t.rate_body_rad_s[2] == pytest.approx(psd * math.cos(t.euler_rad[0]) * math.cos(t.euler_rad[1]), abs=1e-9)
    with pytest.raises(ValueError, match="yaw_model"):
        ElevonPlant(WING, yaw_model="magic")


def test_headwind_gust_raises_airspeed_then_decays_with_eq19_time_constant():
    p = ElevonPlant(WING, alt_m=100.0)
    p.step([0, 0, TRIM_THR], True, 0.02)
    vg0 = p.truth.vel_ned_m_s[0]
    p.step([0, 0, TRIM_THR], True, 0.02, (-2.0, 0.0, 0.0))  # 2 m/s from ahead
    t = p.truth
    tau = p.tau_speed_s
    assert tau == pytest.approx(-0.2 / math.log(0.92))
    assert t.airspeed_m_s == pytest.approx(20.7 + 2.0 * math.exp(-0.02 / tau), abs=1e-6)
    assert t.vel_ned_m_s[0] == pytest.approx(vg0, abs=0.05)   # inertia: ground speed continuous
    n = int(round(tau / 0.02))
    for _ in range(n - 1):
        p.step([0, 0, TRIM_THR], True, 0.02, (-2.0, 0.0, 0.0))
    assert p.truth.airspeed_m_s - 20.7 == pytest.approx(2.0 * math.exp(-n * 0.02 / tau), abs=1e-6)


@pytest.mark.parametrize("throttle, alt_m, crash", [(0.3, 10.0, False), (0.0, 10.0, True)])
def test_landing_glide_touches_down_and_hard_sink_crashes(throttle, alt_m, crash):
    p = ElevonPlant(WING, alt_m=alt_m)
    for _ in range(3000):
        p.step([0, 0, throttle], True, 0.02)
        assert p.truth.pos_ned_m[2] <= 1e-12
        if p.on_ground:
            break
    t = p.truth
    assert t.on_ground and t.crashed is crash
    assert np.all(t.vel_ned_m_s == 0.0)
    pos = t.pos_ned_m.copy()
    p.step([0, 0, 1.0], True, 0.02)
    assert np.array_equal(p.truth.pos_ned_m, pos)


def test_starts_at_the_engage_altitude_at_trim():
    t = ElevonPlant(WING).truth
    assert -t.pos_ned_m[2] == pytest.approx(60.0)
    assert t.airspeed_m_s == pytest.approx(20.7) and not t.on_ground


def test_bad_inputs_raise():
    p = ElevonPlant(WING)
    with pytest.raises(ValueError, match="controls"):
        p.step([0, math.nan, 0.5], True, 0.02)
    with pytest.raises(ValueError, match="dt_s"):
        p.step([0, 0, 0.5], True, 0.0)
    with pytest.raises(ValueError, match="airborne"):
        ElevonPlant(WING, airborne=False)


@pytest.mark.parametrize("model", ["energy", "path"])
def test_held_pitch_zooms_with_energy_model_but_climbs_for_ever_with_path(model):
    # GIVEN constant trim throttle and a small held nose-up elevon
    p = ElevonPlant(WING, alt_m=100.0, pitch_altitude=model)
    for _ in range(int(120 / 0.05)):
        p.step([-0.004, -0.004, TRIM_THR], True, 0.05)
    theta, dv = p.outputs["theta_deg"], p.outputs["dv_m_s"]
    gain = p.altitude_m - 100.0
    if model == "energy":
        # THEN the height gained is the kinetic energy (19) took out: -(V/g) dv
        assert gain == pytest.approx(-20.7 / G * dv, rel=0.03)
        assert 0.3 < gain / theta < 0.8            # ~0.71 m per degree held
    else:
        assert gain > 10.0 * abs(-20.7 / G * dv)   # V sin(theta) integrated: keeps climbing
    with pytest.raises(ValueError, match="pitch_altitude"):
        ElevonPlant(WING, pitch_altitude="lift")


# -- the real in-process flight (sitl.fly) of the waypoints mission, both Table II sets --


def _series(r):
    rec, n = r.recorder, r.recorder.n
    return (rec.t_s[:n], -rec.pos_true[:n, 2], rec.airspeed_true[:n],
            np.degrees(rec.euler_true[:n, :2]), rec.controls[:n])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_field_set_flies_the_turns_without_the_pitch_airspeed_limit_cycle(seed):
    # GIVEN engage at 60 m, climb to 120 m, the first three legs (two turns), noise on
    r = sitl_fly("elevon", "field", "waypoints", duration_s=200.0, seed=seed)
    t, alt, v, att, u = _series(r)
    after = t > 30.0
    assert not r.crashed
    assert {1, 2, 3} <= set(r.reached)                          # turns flown
    assert np.abs(att[after, 0]).max() > 8.0                    # really banked
    # THEN airspeed held at 20.7 m/s, pitch near 0, elevons off their stops
    assert np.abs(v[after] - 20.7).max() < 1.0
    assert abs(np.mean(v[after]) - 20.7) < 0.35
    assert np.abs(att[after, 1]).max() < 5.0
    assert np.abs(u[after, :2].mean(axis=1)).max() < 0.4       # pitch channel dA (limit cycle: 1.0)
    assert np.abs(u[:, :2]).max() < 0.999                       # never on the stops
    # and the climb is steady: no sag below engage, no overshoot (C_a field: tau ~170 s on (30))
    assert alt[after].min() > 59.0 and alt.max() < 127.5
    assert alt[-1] > alt[np.searchsorted(t, 100.0)] > alt[np.searchsorted(t, 40.0)] + 5.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_designed_set_stable_and_holds_120m_after_the_climb(seed):
    r = sitl_fly("elevon", "designed", "waypoints", duration_s=240.0, seed=seed)
    t, alt, v, att, u = _series(r)
    assert not r.crashed and {1, 2, 3, 4} <= set(r.reached)
    held = t > 150.0
    assert np.abs(alt[held] - 120.0).max() < 7.5
    assert np.abs(v[t > 30.0] - 20.7).max() < 5.5              # weak C_v: estimator pitch error shows
    assert np.abs(u[:, :2]).max() < 0.999
