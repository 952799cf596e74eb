"""Helicopter design functions (mavpilot.laws.heli_design) on the vehicle file's model."""

import numpy as np

from mavpilot.laws import heli_design as hd
from mavpilot.models import load_vehicle


def test_yaw_gains_in_file_place_the_seed_poles():
    veh = load_vehicle("heli")
    A, B, si, ii = hd.model(veh)
    c = veh.section("laws", "cascaded")
    Ay, By = hd.yaw_subsystem(A, B, si, ii)
    k = np.array([[c["yaw_kp"], c["yaw_kr"], c["yaw_kfb"]]])
    ev = np.linalg.eigvals(Ay + By @ k)
    for want in (-4.7765 + 1.5482j, -4.7765 - 1.5482j, c["yaw_pole3"]):
        assert np.min(np.abs(ev - want)) < 1e-3


def test_yaw_observer_poles_are_the_placed_ones():
    veh = load_vehicle("heli")
    A, B, si, ii = hd.model(veh)
    obs = hd.yaw_gyro_observer(A, B, si, ii, -30.0, 0.02, -20.0)
    s = np.sort(np.log(np.linalg.eigvals(obs.Az).real) / 0.02)
    np.testing.assert_allclose(s, [-30.0, -20.0], rtol=1e-6)
    same = hd.yaw_gyro_observer(A, B, si, ii, -30.0, 0.02, -30.0)  # nudged, not an error
    assert np.all(np.abs(np.linalg.eigvals(same.Az)) < 1.0)
