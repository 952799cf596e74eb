"""The wing's identified transfer functions chained into one discrete plant (sitl.elevon_model)."""

import dataclasses

import control
import numpy as np
import pytest

from mavpilot.models.vehicle_file import load_vehicle
from sitl.elevon_model import INPUTS, OUTPUTS, assemble_discrete

WING = load_vehicle("elevon")
CHAINS = {  # output -> (input, the vehicle file's models in series)
    "theta_deg": ("dA_deg", ("q_dA", "theta_q")),
    "dv_m_s": ("dA_deg", ("q_dA", "theta_q", "v_theta")),
    "phi_deg": ("dD_deg", ("p_dD", "phi_p")),
    "psi_id_deg": ("dD_deg", ("r_dD", "psi_r")),
    "dh_m": ("throttle_units", ("alt_throttle",)),
}


def _dc(Ad, Bd, C, D):
    """Discrete DC gain C (I - Ad)^-1 Bd + D."""
    return C @ np.linalg.solve(np.eye(Ad.shape[0]) - Ad, Bd) + D


@pytest.mark.parametrize("output", OUTPUTS)
def test_each_output_is_its_chain_and_deaf_to_the_other_inputs(output):
    # GIVEN the assembled 5 Hz plant
    Ad, Bd, C, D, T = assemble_discrete(WING)
    assert T == pytest.approx(0.2)
    assert Ad.shape == (15, 15) and Bd.shape == (15, 3) and C.shape == (5, 15)
    inp, names = CHAINS[output]
    chain = 1
    for n in names:
        chain = chain * WING.tf(n).as_control()
    # WHEN its DC gain is taken, THEN it is the chain's on that input and zero on the others
    row = _dc(Ad, Bd, C, D)[OUTPUTS.index(output)]
    for j, name in enumerate(INPUTS):
        want = control.dcgain(chain) if name == inp else 0.0
        assert row[j] == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_models_at_different_rates_are_refused():
    other = dataclasses.replace(WING.tf("alt_throttle"), dt_s=0.1)
    wing = type("W", (), {"path": WING.path, "tf": lambda self, n: other if n == "alt_throttle" else WING.tf(n)})()
    with pytest.raises(ValueError, match="alt_throttle"):
        assemble_discrete(wing)
