"""`mavpilot design elevon`: derived models vs the paper's printed numbers."""

import argparse
import json
import math

import numpy as np
import pytest

from mavpilot.design.elevon import PRINTED, derive, main, report
from mavpilot.models import load_vehicle

VEH = load_vehicle("elevon")
REP = report(VEH)


def _factors(roots):
    """Monic factors of a root list: real -> (c0,), complex pair -> (c1, c0)."""
    out = []
    for re, im in roots:
        if abs(im) < 1e-9:
            out.append((-re,))
        elif im > 0:
            out.append((-2 * re, re * re + im * im))
    return out


def _match(printed_factors, ours_roots, rel=0.005, skip=()):
    ours = _factors(ours_roots)
    for f in printed_factors:
        coeffs = tuple(float(c) for c in f[1:])
        if coeffs in skip or coeffs == (0.0,):
            continue
        cands = [o for o in ours if len(o) == len(coeffs)]
        best = min(cands, key=lambda o: sum(abs(a - b) for a, b in zip(o, coeffs)))
        for a, b in zip(best, coeffs):
            assert a == pytest.approx(b, rel=rel), (f, best)


def test_eq11_matches_printed_within_half_percent():
    gain, num, den, _ = PRINTED["eq11"]
    e = REP["eq11"]
    assert e["dt"] is None
    assert e["gain"] == pytest.approx(gain, rel=0.005)
    _match(num, e["zeros"])
    _match(den, e["poles"], skip={(0.463,)})
    # the one exception: printed s + 0.463 is the real pole of (9), z = 0.9115, not (7)'s 0.9125
    real = sorted(-r for r, i in e["poles"] if abs(i) < 1e-9)
    assert real[1] == pytest.approx(-math.log(0.9125) / 0.2, rel=1e-4)
    assert 0.463 == pytest.approx(-math.log(0.9115) / 0.2, rel=1e-3)


def test_eq15_matches_printed_within_half_percent():
    gain, num, den, dt = PRINTED["eq15"]
    e = REP["eq15"]
    assert e["dt"] == pytest.approx(dt)
    assert e["gain"] == pytest.approx(gain, rel=0.005)
    _match(num, e["zeros"])
    _match(den, e["poles"])


def test_modes_near_printed():
    m = REP["modes"]
    assert m["short_period"]["wn_rad_s"] == pytest.approx(9.12, rel=0.005)
    assert m["short_period"]["zeta"] == pytest.approx(0.268, rel=0.01)
    assert m["dutch_roll"]["wn_rad_s"] == pytest.approx(5.68, rel=0.005)
    assert m["dutch_roll"]["zeta"] == pytest.approx(0.85, rel=0.01)
    assert m["spiral"]["tau_s"] == pytest.approx(1 / 0.0095, rel=0.02)
    assert m["roll_subsidence"]["tau_s"] == pytest.approx(2.17, rel=0.01)
    assert m["phugoid"]["tau_s"][0] == pytest.approx(18.58, rel=0.005)
    assert m["phugoid"]["zeta"] > 1.0


@pytest.mark.parametrize("key", ["eq17", "eq24", "eq29", "airspeed_closed", "altitude_closed",
                                 "altitude_closed_field"])
def test_designed_closed_loops_stable(key):
    assert REP[key]["stable"], key


def test_closed_pitch_loop_is_not_integrating():
    # printed (17) has (z - 1)(z - 0.983): a 4-digit rounding of z^2 - 1.9829 z + 0.9832,
    # whose roots are the complex pair 0.9915 +- 0.0152j; the clean loop has DC gain 1
    e = REP["eq17"]
    assert e["dc_gain"] == pytest.approx(1.0, rel=1e-6)
    slow = [complex(r, i) for r, i in e["poles"] if abs(complex(r, i) - 0.99) < 0.02 and i > 0]
    assert len(slow) == 1 and abs(slow[0] - (0.99145 + 0.01515j)) < 1e-3
    # and that pair's quadratic rounds to the printed (z - 1)(z - 0.983) coefficients
    p = slow[0]
    assert round(2 * p.real, 3) == 1.983 and round(abs(p) ** 2, 3) == 0.983


def test_roll_and_heading_models():
    assert REP["eq22"]["gain"] == pytest.approx(PRINTED["eq22"][0], rel=0.005)
    _match(PRINTED["eq22"][1], REP["eq22_reduced"]["zeros"])
    assert REP["eq24"]["gain"] == pytest.approx(PRINTED["eq24"][0], rel=0.005)
    assert REP["eq26"]["gain"] == pytest.approx(-0.3688 * 0.1497 / (2.003 * 0.0885), rel=1e-4)
    assert REP["eq26"]["zeros"][0][0] == pytest.approx(1.25)
    # Table II sign on the identified (27): stable but the heading ends up opposite
    assert REP["eq29"]["dc_gain"] < 0


def test_field_set_airspeed_loop_unstable_on_identified_models():
    poles = np.array([complex(r, i) for r, i in REP["airspeed_closed_field"]["poles"]])
    assert np.max(np.abs(poles)) == pytest.approx(1.0114, abs=2e-3)


def test_cli_json_one_object(capsys, tmp_path):
    args = argparse.Namespace(vehicle="elevon", json=True, plots=str(tmp_path))
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("eq10", "eq11", "eq15", "eq17", "eq18", "eq20", "eq22", "eq24", "eq25", "eq26",
                "eq27", "eq29", "altitude_closed", "modes"):
        assert key in out
    for key in ("gain", "zeros", "poles", "num", "den", "dt"):
        assert key in out["eq18"]
    assert out["eq11"]["dt"] is None and out["eq15"]["dt"] == pytest.approx(1 / 30)
    assert sorted(p.name for p in tmp_path.glob("fig*.png")) == [f"fig{i}.png" for i in (10, 5, 6, 7, 8, 9)]


def test_derive_matches_report_keys():
    assert set(k for k in derive(VEH) if not k.startswith("_")) <= set(REP)
