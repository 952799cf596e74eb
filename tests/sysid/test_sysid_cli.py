"""``mavpilot sysid`` end to end on flight logs written by FlightLogWriter."""

import json

import numpy as np
import pytest

from mavpilot.cli import main
from mavpilot.flightlog import FlightLogWriter
from mavpilot.models import load_vehicle
from mavpilot.sysid.excitation import Doublet, Sequence, Sweep
from mavpilot.topics import ActuatorControls, VehicleState


@pytest.fixture(scope="module")
def heli_log(tmp_path_factory, heli_sim):
    plan = [x for ch in range(4) for x in ((ch, Sweep(0.05, 0.2, 2.0, 50.0, lead_s=2.0)),
                                          (ch, Doublet(0.0, 0.1, 0.0, 4.0)))]  # rest after each sweep
    plan += [(0, Doublet(0.05, 0.5, 2.0, 6.0)), (1, Doublet(0.05, 0.5, 2.0, 6.0))]
    t, U, Y, inj = heli_sim.run(plan, noise=0.005, seed=5)
    path = tmp_path_factory.mktemp("heli") / "flight.tlog"
    heli_sim.write_log(path, t, U, Y, inj)
    return path


def test_segments_fit_validate_heli(heli_log, tmp_path, capsys, heli_sim):
    assert main(["sysid", "segments", str(heli_log), "--json"]) == 0
    segs = json.loads(capsys.readouterr().out)["segments"]
    assert [(s["kind"], s["name"]) for s in segs] == [
        ("sweep", "d_lat"), ("sweep", "d_lon"), ("sweep", "d_col"), ("sweep", "d_ped"),
        ("doublet", "d_lat"), ("doublet", "d_lon")]
    out = tmp_path / "heli_id.toml"
    assert main(["sysid", "fit", str(heli_log), "--vehicle", "heli", "--out", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)["report"]
    v = load_vehicle(out)
    s = heli_sim
    from mavpilot.sysid.heli import reduced_attitude

    A, B, _, _ = v.state_space()
    Ar0, Br0 = reduced_attitude(s.A, s.B, s.si, s.ii)
    Ar, Br = reduced_attitude(A, B, s.si, s.ii)
    assert Ar[2, 2] == pytest.approx(Ar0[2, 2], rel=0.1) and Br[2, 0] == pytest.approx(Br0[2, 0], rel=0.1)
    assert "roll.Lp" in rep["free"]
    plots = tmp_path / "plots"
    assert main(["sysid", "validate", str(heli_log), "--vehicle", str(out), "--plots", str(plots), "--json"]) == 0
    val = json.loads(capsys.readouterr().out)["validation"]
    assert len(val) == 2
    assert val[0]["outputs"]["p"]["fit_percent"] > 60.0
    assert len(list(plots.glob("*.png"))) == 2


def test_no_excitation_exit_code_and_message(tmp_path, capsys):
    path = tmp_path / "quiet.tlog"
    with FlightLogWriter(path) as w:
        for k in range(500):
            st = VehicleState(k * 20000, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
            w.log_tick(k * 20000, st, ActuatorControls(k * 20000, np.zeros(4)))
    assert main(["sysid", "segments", str(path)]) == 2
    assert "no sweep or doublet found" in capsys.readouterr().err
    assert main(["sysid", "segments", str(tmp_path / "missing.tlog")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_wing_arx_fit_from_flight_log(tmp_path, capsys, wing, simulate_tf):
    """The (7)-(9) models driven through elevon commands at 5 Hz, logged, identified, written."""
    vehicle, tfs = wing
    emax = float(vehicle.section("mixing")["elevon_max_deg"])
    dt = 0.2
    rng = np.random.default_rng(7)
    # f0 = 0.1 Hz: (8)'s pole 0.912 nearly cancels its zero 0.9044 and shows only at low frequency
    # and a long doublet for the low frequencies (fitted with --use-doublets)
    sig = Sequence((Sweep(0.1, 0.1, 2.0, 120.0, lead_s=4.0, hold_s=dt), Doublet(0.1, 5.0, 4.0, 20.0, hold_s=dt)))
    n = int(sig.duration_s / dt)
    x = np.array([sig.value(k * dt) for k in range(n)])
    z = np.zeros(n)
    # first dA (both elevons together), then dD (opposite)
    dl = np.concatenate([x, x / 2]); dr = np.concatenate([x, -x / 2])
    dA, dD = (dl + dr) / 2 * emax, (dl - dr) * emax
    q = simulate_tf(tfs["q_dA"], dA); p = simulate_tf(tfs["p_dD"], dD); r = simulate_tf(tfs["r_dD"], dD)
    path = tmp_path / "wing.tlog"
    with FlightLogWriter(path) as w:
        for k in range(2 * n):
            rates = np.radians([p[k], q[k], r[k]]) + 1e-5 * rng.standard_normal(3)
            st = VehicleState(int(k * dt * 1e6), np.zeros(3), rates, np.array([20.7, 0, 0]), np.zeros(3))
            w.log_tick(int(k * dt * 1e6), st, ActuatorControls(0, np.array([dl[k], dr[k], 0.5])))
    out = tmp_path / "wing_id.toml"
    assert main(["sysid", "fit", str(path), "--vehicle", "elevon", "--out", str(out), "--log-rate", "5",
                 "--method", "arx", "--use-doublets", "--json"]) == 0
    capsys.readouterr()
    v = load_vehicle(out)
    for name in ("q_dA", "p_dD", "r_dD"):
        got, ref = v.tf(name), tfs[name]
        dc = lambda tf: np.polyval(tf.num, 1) / np.polyval(tf.den, 1)  # noqa: E731
        assert dc(got) == pytest.approx(dc(ref), rel=0.10), name
        gp, rp = np.sort_complex(np.roots(got.den)), np.sort_complex(np.roots(ref.den))
        assert np.max(np.abs(gp - rp) / np.abs(rp)) < 0.10, name


def test_wing_pem_fit_yaw_from_an_identified_yaw_flight(tmp_path, capsys):
    """``fit --fit-yaw`` on the sysid_yaw flight writes a fitted (9) and says what it fixed;
    without it (9) stays the base file's."""
    from sitl.fly import fly

    log = tmp_path / "wing.tlog"
    assert not fly("elevon", None, "sysid_yaw", seed=3, flight_log=str(log)).crashed
    base = load_vehicle("elevon")
    out = tmp_path / "yaw.toml"
    assert main(["sysid", "fit", str(log), "--vehicle", "elevon", "--out", str(out), "--fit-yaw"]) == 0
    text = capsys.readouterr().out
    assert "r_dD: poles" in text and "fixed poles" in text and "fixed zeros" in text
    got, ref = load_vehicle(out).tf("r_dD"), base.tf("r_dD")
    assert not np.allclose(got.den, ref.den)
    dc = lambda tf: np.polyval(tf.num, 1) / np.polyval(tf.den, 1)  # noqa: E731
    assert dc(got) == pytest.approx(dc(ref), rel=0.10)
    out2 = tmp_path / "noyaw.toml"
    assert main(["sysid", "fit", str(log), "--vehicle", "elevon", "--out", str(out2)]) == 0
    assert "r_dD" not in capsys.readouterr().out
    assert np.allclose(load_vehicle(out2).tf("r_dD").den, ref.den)
