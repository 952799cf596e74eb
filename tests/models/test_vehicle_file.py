"""Vehicle files load, validate, and reproduce the reference numbers."""

import numpy as np
import pytest

from mavpilot.models import VehicleFileError, load_vehicle


def test_heli_reference_model_has_the_published_open_loop_modes():
    A, B, states, inputs = load_vehicle("heli").state_space()
    assert states[:2] == ["u", "v"] and inputs == ["d_lat", "d_lon", "d_col", "d_ped"]
    eig = np.linalg.eigvals(A)
    # unstable hover oscillation 0.631 +/- 0.190j (heli-babylion.md)
    unstable = eig[eig.real > 0]
    assert len(unstable) == 2
    np.testing.assert_allclose(sorted(abs(unstable.imag)), [0.190, 0.190], atol=2e-3)
    assert unstable.real[0] == pytest.approx(0.631, abs=2e-3)


def test_elevon_models_expand_printed_factors():
    e = load_vehicle("elevon")
    q = e.tf("q_dA")
    np.testing.assert_allclose(q.num, [-0.7804, -0.7804 * 0.110, 0.0])
    np.testing.assert_allclose(q.den, np.polymul([1, -0.9125], [1, 0.2267, 0.3763]))
    assert q.dt_s == 0.2 and q.eq == "7"
    c = e.controller("pitch", "field")
    assert c.dt_s == pytest.approx(1 / 30)
    np.testing.assert_allclose(c.den, [1, -1, 0])
    assert e.controller("roll", "designed").num.tolist() == [0.65]


def test_unknown_vehicle_lists_shipped_ones():
    with pytest.raises(VehicleFileError, match="elevon, heli"):
        load_vehicle("quadplane")


@pytest.mark.parametrize("text, match", [
    ("not toml = [", "not valid TOML"),                            # syntax
    ("[vehicle]\nname='x'\n", "name and kind"),                      # no kind
    ("[vehicle]\nname='x'\nkind='boat'\n", "is not one of"),          # bad kind
    ("[vehicle]\nname='x'\nkind='helicopter'\n[actuators]\nnames=['a']\n"
     "[model]\nstates=['u','v']\ninputs=['a']\nA=[[0]]\nB=[[0],[0]]\n", "expected \\(2, 2\\)"),
])
def test_bad_files_name_the_problem(tmp_path, text, match):
    path = tmp_path / "v.toml"
    path.write_text(text)
    with pytest.raises(VehicleFileError, match=match):
        load_vehicle(path)


def test_tf_as_control_is_discrete():
    sys = load_vehicle("elevon").tf("v_theta").as_control()
    assert sys.dt == 0.2
    assert float(sys.dcgain()) == pytest.approx(-0.027 / 0.08)
