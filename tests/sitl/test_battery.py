"""Battery model: energy bookkeeping, sag under load, idle when disarmed."""

import numpy as np
import pytest

from mavpilot.models import load_vehicle
from sitl.battery import Battery, BatteryConfig
from sitl.world import World


def test_hover_draws_the_configured_power_until_empty():
    cfg = BatteryConfig(capacity_wh=10.0, idle_power_w=0.0, hover_power_w=100.0)
    b = Battery(cfg, "helicopter")
    for _ in range(180):  # 180 s at hover trim, 100 W
        b.step(np.zeros(4), True, 1.0)
    assert b.remaining_frac == pytest.approx(1.0 - 100.0 * 180 / 3600 / 10.0)
    for _ in range(1000):
        b.step(np.zeros(4), True, 1.0)
    assert b.remaining_frac == 0.0


def test_voltage_sags_with_load_and_with_discharge():
    b = Battery(BatteryConfig(), "fixed_wing")
    full_open = b.reading().voltage_v
    assert full_open == pytest.approx(12.6)
    b.step(np.array([0, 0, 1.0]), True, 0.1)
    loaded = b.reading()
    assert loaded.current_a > 10 and loaded.voltage_v < full_open - 0.5
    low = Battery(BatteryConfig(start_frac=0.1), "fixed_wing").reading().voltage_v
    assert low == pytest.approx(3 * 3.65)


def test_disarmed_draws_only_idle_power():
    b = Battery(BatteryConfig(idle_power_w=3.0), "helicopter")
    b.step(np.array([0, 0, 0.5, 0]), False, 3600.0)
    assert b.config.capacity_wh * (1 - b.remaining_frac) == pytest.approx(3.0)


def test_world_steps_the_battery_and_reads_the_vehicle_file():
    w = World(load_vehicle("heli"), start={"airborne": True}, seed=1, battery={"start_frac": 0.5})
    before = w.battery_reading().remaining_frac
    for _ in range(500):
        w.step(np.zeros(4), True, 0.02)
    assert w.battery_reading().remaining_frac < before == pytest.approx(0.5)
    with pytest.raises(ValueError, match="unknown keys"):
        BatteryConfig.from_vehicle(load_vehicle("heli"), volts=3)
