"""End to end in SITL, wing: fly the SYSTEMID sweeps, identify (7) and (8) by prediction error.

The plant is the P15035 (7)-(9) realised in continuous time with the paper's
rate-to-angle maps (sitl/elevon_plant.py); the log carries the estimator's
body rates (gyro - estimated bias) and attitude, turned into Euler rates; the
fit whitens the residual with an AR(4) noise model (``pipeline.fit_wing_oe``'s
default). Seeds 1 and 2 (seed 2 failed plain output error). Accepted:
(7)'s poles and DC gain within 10 %, (8)'s oscillatory pair and DC gain within
10 %. (8)'s real pole (0.912, nearly cancelling its zero 0.9044) is not
identified by closed-loop data: its Cramer-Rao bound is > 10 % and the test
asserts that the fit says so (docs/sysid.md). (9) is not produced by any
sensed output of this plant and is kept from the base file.
"""

from __future__ import annotations

import numpy as np
import pytest

from mavpilot.models import load_vehicle
from mavpilot.sysid import compare, pipeline, vehicle_out
from mavpilot.sysid import wing_oe as wo
from sitl.fly import fly

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


_ref = compare.tf_tuple
_pole_errors = compare.pole_errors


@pytest.fixture(scope="module", params=[1, 2], ids=lambda s: f"seed{s}")
def wing_identified(tmp_path_factory, request):
    d = tmp_path_factory.mktemp("wsid")
    r = fly("elevon", None, "sysid", seed=request.param, flight_log=str(d / "wing.tlog"))
    assert not r.crashed
    base = load_vehicle("elevon")
    data = pipeline.load(d / "wing.tlog", base, None)
    models, rep = pipeline.fit_wing_oe(pipeline.prepared(data, base, wing_outputs="euler"), base)
    new = vehicle_out.write_wing(base, models, d / "wing_id.toml", {"log": "wing.tlog", "method": "pem"})
    return r, base, new, models, rep, pipeline.validate(data, new, wing_outputs="euler")


def test_wing_sysid_flight_announces_each_channel(wing_identified):
    r = wing_identified[0]
    assert [m for m in r.messages if m.startswith("SYSID")] == ["SYSID start ch 0", "SYSID done",
                                                               "SYSID start ch 1", "SYSID done"]
    assert r.metrics["att_deg_max_roll"] < 20.0 and r.metrics["att_deg_max_pitch"] < 10.0


def test_wing_pitch_model_7_poles_and_dc_within_10_percent(wing_identified):
    _, base, new, models, rep, _ = wing_identified
    err, poles = _pole_errors(_ref(new, "q_dA"), _ref(base, "q_dA"))
    print("(7) pole errors", dict(zip(np.round(poles, 3).tolist(), np.round(err, 3).tolist())))
    assert np.all(err < 0.10), err
    assert wo.model_dc(_ref(new, "q_dA")) == pytest.approx(wo.model_dc(_ref(base, "q_dA")), rel=0.10)
    assert rep["q_dA"]["dc_gain"] == pytest.approx(wo.model_dc(_ref(base, "q_dA")), rel=0.10)
    assert rep["q_dA"]["method"] == "pem" and len(rep["q_dA"]["noise_ar"]) == pipeline.WING_NOISE_ORDER


def test_wing_roll_model_8_pair_and_dc_within_10_percent(wing_identified):
    _, base, new, models, rep, _ = wing_identified
    err, poles = _pole_errors(_ref(new, "p_dD"), _ref(base, "p_dD"))
    print("(8) pole errors", dict(zip(np.round(poles, 3).tolist(), np.round(err, 3).tolist())))
    pair = np.abs(poles.imag) > 1e-9
    assert np.all(err[pair] < 0.10), err
    assert wo.model_dc(_ref(new, "p_dD")) == pytest.approx(wo.model_dc(_ref(base, "p_dD")), rel=0.10)
    # the real pole: the fit itself reports it as not identified (bound above 10 %)
    real = [cr for p, cr in zip(rep["p_dD"]["poles_s"], rep["p_dD"]["cr_poles_percent"]) if complex(p).imag == 0]
    assert real and real[0] > 10.0, rep["p_dD"]


def test_wing_9_kept_from_the_base_file(wing_identified):
    _, base, new, _, rep, _ = wing_identified
    assert "r_dD" not in rep
    assert np.allclose(_ref(new, "r_dD")[1], _ref(base, "r_dD")[1])


def test_wing_validation_on_held_out_doublets(wing_identified):
    val = wing_identified[5]
    fits = {v["segment"]["name"]: v["outputs"]["phi_dot"]["fit_percent"] for v in val}
    print("validation fit % phi_dot:", fits, [v["outputs"] for v in val])
    assert set(fits) == {"elevon_left", "elevon_right"}
    assert min(fits.values()) > 70.0, fits
