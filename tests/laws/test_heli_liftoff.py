"""The take-off collective ramp both helicopter laws use."""

import pytest

from mavpilot.laws.heli_liftoff import LiftOffRamp, lift_rows


def test_lift_off_ramp_is_used_once_per_arming_and_released():
    ramp = LiftOffRamp()
    ramp.rate_per_s, ramp.max, ramp.lift_m = 0.05, 0.15, 0.5
    dt = 0.02
    extra = [ramp.update(0.0, 0.0, -1.0, dt) for _ in range(100)]  # 2 s on the skids
    assert extra[-1] == pytest.approx(0.1)
    assert max(ramp.update(0.0, 0.0, -1.0, dt) for _ in range(200)) == pytest.approx(0.15)  # clamped
    # climbing at half the command or more: released, not grown
    assert ramp.update(-0.1, -0.6, -1.0, dt) == pytest.approx(0.15 - 0.001)
    ramp.update(-0.6, -0.2, -1.0, dt)  # 0.6 m above the ramp's start: airborne
    assert ramp.airborne
    vals = [ramp.update(-1.0, 0.0, -1.0, dt) for _ in range(200)]  # slow climb in the air
    assert vals[-1] == 0.0 and all(b <= a for a, b in zip(vals, vals[1:]))  # the seed's loop alone
    ramp.reset()  # armed again
    assert not ramp.airborne and ramp.update(0.0, 0.0, -1.0, dt) == pytest.approx(0.001)
    assert ramp.update(0.0, 0.0, 0.5, dt) == 0.0  # descent or hold commanded: nothing added


def test_lift_rows_name_the_prefix_and_default_the_keys():
    rows = lift_rows("HXYZ")
    assert [r[0] for r in rows] == ["HXYZ_LIFT_RATE", "HXYZ_LIFT_MAX", "HXYZ_LIFT_ALT_M"]
    assert [r[1] for r in rows] == ["lift_rate", "lift_max", "lift_alt_m"]
    assert all(r[2] <= r[6] <= r[3] for r in rows)  # each default inside its bounds
