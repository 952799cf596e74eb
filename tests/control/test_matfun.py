"""matfun: expm and logm in plain floats agree with scipy and give the same bits in every process."""

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from mavpilot.control import matfun


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expm_and_logm_agree_with_scipy(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(7, 7))
    np.testing.assert_allclose(matfun.expm(A), scipy.linalg.expm(A), rtol=1e-12, atol=1e-12)
    X = scipy.linalg.expm(0.3 * A)  # has a real principal logarithm
    np.testing.assert_allclose(matfun.logm(X), np.real(scipy.linalg.logm(X)), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(matfun.expm(matfun.logm(X)), X, rtol=1e-11, atol=1e-11)


def test_closed_forms():
    t = 0.7
    rot = matfun.expm([[0.0, -t], [t, 0.0]])
    np.testing.assert_allclose(rot, [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]], atol=1e-15)
    np.testing.assert_allclose(matfun.logm(np.diag([0.38, 1.0, 2.5])), np.diag(np.log([0.38, 1.0, 2.5])),
                               atol=1e-14)
    np.testing.assert_array_equal(matfun.expm(np.zeros((3, 3))), np.eye(3))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="square"):
        matfun.expm(np.ones((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        matfun.logm([[np.nan]])


_HASH = """
import hashlib, numpy as np
from mavpilot.models import load_vehicle
from sitl.elevon_plant import ElevonPlant
p = ElevonPlant(load_vehicle("elevon"), airborne=True, alt_m=100.0)
print(hashlib.sha256(p.Ac.tobytes() + p.Bc.tobytes() + p.discrete(1 / 30).tobytes()).hexdigest())
"""


def test_the_wing_plants_continuous_model_is_the_same_bits_in_every_process():
    # With scipy's logm/expm about one process in three got other last digits.
    hashes = {subprocess.run([sys.executable, "-c", _HASH], capture_output=True, text=True, check=True).stdout
              for _ in range(4)}
    assert len(hashes) == 1, hashes


def test_a_matrix_too_large_is_refused_not_looped_on():
    with pytest.raises(ValueError, match="too large"):
        matfun.expm([[1e308, 1e308], [0.0, 0.0]])


def test_a_logm_that_does_not_converge_is_a_design_error_of_undiscretize():
    from mavpilot.control.statespace import DesignError, undiscretize

    # Complex poles right next to the negative real axis: the square roots never approach I.
    a = np.poly([-0.3 + 1e-6j, -0.3 - 1e-6j]).real
    Ad = np.array([[-a[1], -a[2]], [1.0, 0.0]])
    with pytest.raises(DesignError, match="zero-order-hold"):
        undiscretize(Ad, np.array([[1.0], [0.0]]), 0.02)
