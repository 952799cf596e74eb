"""End to end in SITL, wing: fly the SYSTEMID sweeps, identify (7)-(9) by prediction error.

The plant is the P15035 (7)-(9) realised in continuous time with the paper's
rate-to-angle maps (sitl/elevon_plant.py); the flight log carries the raw gyro
(HIGHRES_IMU) and the estimator's attitude, turned into Euler rates; the fit
whitens the residual with an AR(4) noise model (``pipeline.fit_wing_oe``'s
default). Seeds 1 and 2. Accepted: (7)'s and (8)'s poles and DC gains within
10 %. (8)'s real pole (0.912) nearly cancels its zero (0.9044), so the data
place only their difference: the fit says so and fixes the base file's zero,
which leaves the pole to the DC gain. (9): the default plant's yaw is
coordinated-turn kinematics, which (9) does not describe, so the default fit
keeps the base file's; scenario ``sysid_yaw`` flies the plant with its
``yaw_model="identified"`` (the yaw gyro follows (9)) and a pure dD sweep, and
(9) is fitted there with the lateral pair taken from (8): poles and DC within 10 %.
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


def _fly_and_fit(d, scenario: str, seed: int, names=None):
    """Fly ``scenario`` with a flight log in ``d``, fit by pem, write the identified file:
    (flight result, base, identified vehicle, models, report, validation)."""
    r = fly("elevon", None, scenario, seed=seed, flight_log=str(d / "wing.tlog"))
    assert not r.crashed
    base = load_vehicle("elevon")
    data = pipeline.load(d / "wing.tlog", base, None)
    models, rep = pipeline.fit_wing_oe(pipeline.prepared(data, base, wing_outputs="euler"), base, names=names)
    new = vehicle_out.write_wing(base, models, d / "wing_id.toml", {"log": "wing.tlog", "method": "pem"})
    return r, base, new, models, rep, pipeline.validate(data, new, wing_outputs="euler")


@pytest.fixture(scope="module", params=[1, 2], ids=lambda s: f"seed{s}")
def wing_identified(tmp_path_factory, request):
    return _fly_and_fit(tmp_path_factory.mktemp("wsid"), "sysid", request.param)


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


def test_wing_roll_model_8_poles_and_dc_within_10_percent(wing_identified):
    _, base, new, models, rep, _ = wing_identified
    err, poles = _pole_errors(_ref(new, "p_dD"), _ref(base, "p_dD"))
    print("(8) pole errors", dict(zip(np.round(poles, 3).tolist(), np.round(err, 3).tolist())), rep["p_dD"])
    assert np.all(err < 0.10), err
    assert wo.model_dc(_ref(new, "p_dD")) == pytest.approx(wo.model_dc(_ref(base, "p_dD")), rel=0.10)
    # the free fit could not place the real pole; the report says why and what was fixed
    assert rep["p_dD"]["fixed_zeros_s"] == pytest.approx([wo.chain_zeros_s(base, "p_dD")[0].real])
    assert "the base file's zero" in rep["p_dD"]["refit_reason"]
    free_real = [complex(p) for p in rep["p_dD"]["free_fit"]["poles_s"] if complex(p).imag == 0]
    assert free_real


def test_wing_9_kept_from_the_base_file_by_default(wing_identified):
    _, base, new, _, rep, _ = wing_identified
    assert "r_dD" not in rep
    assert np.allclose(_ref(new, "r_dD")[1], _ref(base, "r_dD")[1])


@pytest.fixture(scope="module", params=[1, 2], ids=lambda s: f"seed{s}")
def wing_yaw_identified(tmp_path_factory, request):
    return _fly_and_fit(tmp_path_factory.mktemp("wsidyaw"), "sysid_yaw", request.param, names=["p_dD", "r_dD"])


def test_wing_yaw_model_9_poles_and_dc_within_10_percent(wing_yaw_identified):
    r, base, new, _, rep, val = wing_yaw_identified
    assert [m for m in r.messages if m.startswith("SYSID")] == ["SYSID start ch 0-1", "SYSID done"]
    err, poles = _pole_errors(_ref(new, "r_dD"), _ref(base, "r_dD"))
    print("(9) pole errors", dict(zip(np.round(poles, 3).tolist(), np.round(err, 3).tolist())), rep["r_dD"])
    assert np.all(err < 0.10), err
    assert wo.model_dc(_ref(new, "r_dD")) == pytest.approx(wo.model_dc(_ref(base, "r_dD")), rel=0.10)
    assert rep["r_dD"]["fixed_reason"] == "lateral pair from (8) p_dD"
    fits = [v["outputs"]["psi_dot"]["fit_percent"] for v in val]
    print("validation fit % psi_dot:", fits)
    assert fits and min(fits) > 50.0, fits


def test_wing_validation_on_held_out_doublets(wing_identified):
    val = wing_identified[5]
    fits = {v["segment"]["name"]: v["outputs"]["phi_dot"]["fit_percent"] for v in val}
    print("validation fit % phi_dot:", fits, [v["outputs"] for v in val])
    assert set(fits) == {"elevon_left", "elevon_right"}
    assert min(fits.values()) > 70.0, fits
