"""Elevon mixing, priority saturation and throttle units."""

import pytest

from mavpilot.control.mixer import ElevonMixer, mix, unmix
from mavpilot.models import load_vehicle


@pytest.mark.parametrize("d_a, d_d", [(3.0, 4.0), (-5.0, 10.0), (0.0, -7.0)])
def test_mix_unmix_round_trip(d_a, d_d):
    d_l, d_r = mix(d_a, d_d)
    assert d_l - d_r == pytest.approx(d_d)
    assert unmix(d_l, d_r) == pytest.approx((d_a, d_d))


def test_from_vehicle_and_normalisation():
    m = ElevonMixer.from_vehicle(load_vehicle("elevon"))
    assert m.limit_deg == pytest.approx(20.0)
    left, right, d_a, d_d = m.surfaces(4.0, 8.0)
    assert (left, right) == pytest.approx((8.0 / 20.0, 0.0))
    assert m.throttle_norm(16384) == pytest.approx(0.5, abs=1e-4)
    assert m.throttle_units(1.0) == pytest.approx(32767)
    assert m.throttle_norm(-5) == 0.0 and m.throttle_norm(1e6) == 1.0


def test_saturation_keeps_priority_channel():
    roll_first = ElevonMixer(20.0, roll_priority=True)
    pitch_first = ElevonMixer(20.0, roll_priority=False)
    # GIVEN dA 15 and dD 20: |dA| + |dD|/2 = 25 > 20
    d_a, d_d = roll_first.saturate(15.0, 20.0)
    assert (d_a, d_d) == pytest.approx((10.0, 20.0))   # roll kept, pitch gets the rest
    d_a, d_d = pitch_first.saturate(15.0, 20.0)
    assert (d_a, d_d) == pytest.approx((15.0, 10.0))   # pitch kept
    left, right, _, _ = roll_first.surfaces(15.0, 20.0)
    assert max(abs(left), abs(right)) == pytest.approx(1.0)
    # a huge roll command alone is limited to full differential
    assert roll_first.saturate(0.0, 100.0) == pytest.approx((0.0, 40.0))


def test_bad_config_raises():
    with pytest.raises(ValueError, match="elevon_max_deg"):
        ElevonMixer(0.0)
