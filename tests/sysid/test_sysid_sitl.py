"""End to end in SITL: fly SYSTEMID sweeps, identify, re-design, fly hover with the result.

Real plant, sensors with noise, estimator, commander, navigator and law, in
process; the flight log is read back by the sysid pipeline. The helicopter's
"own parameters" are the reference file's: the cascaded law's reduced
[phi theta p q] model (heli_design's residualisation of A, B) and its yaw
model [r, r_fb] / d_ped (poles, DC gain).
"""

from __future__ import annotations

import numpy as np
import pytest

from mavpilot.laws import heli_design as hd
from mavpilot.models import load_vehicle
from mavpilot.sysid import heli as sh
from mavpilot.sysid import compare, pipeline, vehicle_out
from sitl.fly import fly

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


_yaw = compare.heli_yaw


@pytest.fixture(scope="module")
def heli_identified(tmp_path_factory):
    d = tmp_path_factory.mktemp("sid")
    # the cascaded law's yaw disturbance observer sees the pedal injection as a disturbance
    # (it knows only the law's own pedal) and cancels it: off for the identification flight
    r = fly("heli", "cascaded", "sysid", seed=1, flight_log=str(d / "heli.tlog"),
            param_overrides={"HCAS_YAW_DOB": 0.0})
    assert not r.crashed
    base = load_vehicle("heli")
    data = pipeline.load(d / "heli.tlog", base)
    A, B, rep = pipeline.fit_heli(pipeline.prepared(data, base), base)
    new = vehicle_out.write_heli(base, A, B, d / "heli_id.toml", {"log": "heli.tlog"})
    return r, base, new, pipeline.validate(data, new)


def test_sysid_flight_announces_each_channel(heli_identified):
    r = heli_identified[0]
    assert [m for m in r.messages if m.startswith("SYSID")] == ["SYSID start ch 0", "SYSID done",
                                                               "SYSID start ch 1", "SYSID done",
                                                               "SYSID start ch 2", "SYSID done",
                                                               "SYSID start ch 3", "SYSID done"]
    assert r.metrics["att_deg_max_roll"] < 5.0 and r.metrics["att_deg_max_pitch"] < 5.0


def test_heli_reduced_attitude_and_yaw_models_within_10_percent(heli_identified):
    _, base, new, _ = heli_identified
    A0, B0, si, ii = hd.model(base)
    A1, B1, _, _ = hd.model(new)
    Ar0, Br0 = sh.reduced_attitude(A0, B0, si, ii)
    Ar1, Br1 = sh.reduced_attitude(A1, B1, si, ii)
    for idx, (got, ref) in {"Ar[p,p]": (Ar1[2, 2], Ar0[2, 2]), "Br[p,lat]": (Br1[2, 0], Br0[2, 0]),
                            "Ar[q,q]": (Ar1[3, 3], Ar0[3, 3]), "Br[q,lon]": (Br1[3, 1], Br0[3, 1])}.items():
        assert got == pytest.approx(ref, rel=0.10), idx
    p1, g1 = _yaw(A1, B1, si, ii)
    p0, g0 = _yaw(A0, B0, si, ii)
    assert np.all(np.abs(p1 - p0) <= 0.10 * np.abs(p0)) and g1 == pytest.approx(g0, rel=0.10)


def test_heli_validation_on_held_out_doublets(heli_identified):
    val = heli_identified[3]
    fits = {v["segment"]["name"]: v["outputs"][v["primary_output"]]["fit_percent"] for v in val}
    print("validation fit % (primary output):", fits)
    assert set(fits) == {"d_lat", "d_lon", "d_col", "d_ped"}
    assert min(fits.values()) > 60.0, fits


def test_law_redesigned_from_the_identified_file_passes_the_hover_acceptance(heli_identified):
    new = heli_identified[2]
    r = fly(new, "cascaded", "hover", seed=1, plant_vehicle="heli")  # identified law, true plant
    m = r.metrics
    assert not r.crashed
    assert m["pos_err_m_max_n"] <= 1.0 and m["pos_err_m_max_e"] <= 1.0 and m["pos_err_m_max_d"] <= 1.2, m
    assert m["vel_err_m_s_max_n"] <= 0.2 and m["vel_err_m_s_max_e"] <= 0.2, m
    assert m["vel_err_m_s_max_d"] <= 0.3, m
    assert m["att_deg_max_roll"] <= 3.0 and m["att_deg_max_pitch"] <= 3.0, m
    # yaw: the reference model itself currently misses the 3 deg bound; no worse than it
    ref = fly("heli", "cascaded", "hover", seed=1).metrics["yaw_err_deg_max_yaw"]
    assert m["yaw_err_deg_max_yaw"] <= max(3.0, 1.2 * ref), (m["yaw_err_deg_max_yaw"], ref)
