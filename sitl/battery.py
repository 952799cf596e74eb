"""A simple battery for the plant: energy drawn by the motor, voltage sag, state of charge.

Electrical power is ``idle_power_w`` plus ``full_power_w`` times the motor
demand (0..1): for the helicopter the rotor power at hover trim is
``hover_power_w`` and rises with collective; for the wing it is the
throttle. Terminal voltage is the open-circuit voltage of ``cells`` LiPo
cells at the present state of charge (a piecewise-linear discharge curve)
minus ``internal_resistance_ohm`` times the current. Disarmed, only the
avionics' idle power is drawn. Figures are data in the vehicle file's
``[battery]`` table; the defaults are a 3S 2200 mAh pack.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# LiPo open-circuit voltage per cell against state of charge (0..1).
_SOC = np.array([0.0, 0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 0.90, 1.00])
_OCV_V = np.array([3.30, 3.55, 3.65, 3.72, 3.79, 3.86, 3.98, 4.07, 4.20])


@dataclass(frozen=True, slots=True)
class BatteryConfig:
    capacity_wh: float = 24.4  # 3S 2200 mAh
    cells: int = 3
    internal_resistance_ohm: float = 0.05
    idle_power_w: float = 3.0  # avionics, armed or not
    hover_power_w: float = 180.0  # helicopter rotor at hover trim; wing: power at full throttle
    start_frac: float = 1.0

    @classmethod
    def from_vehicle(cls, vehicle, **overrides) -> "BatteryConfig":
        table = dict(vehicle.get("battery", default={}) or {})
        table.update(overrides)
        unknown = set(table) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"{vehicle.path}: [battery] has unknown keys {sorted(unknown)}")
        return cls(**table)


@dataclass(frozen=True, slots=True)
class BatteryReading:
    voltage_v: float
    current_a: float
    remaining_frac: float


class Battery:
    """State of charge integrated over simulation time. See the module docstring."""

    def __init__(self, config: BatteryConfig, kind: str) -> None:
        if not (config.capacity_wh > 0 and config.cells >= 1 and 0.0 <= config.start_frac <= 1.0):
            raise ValueError(f"bad battery config {config}")
        self.config = config
        self.kind = kind
        self.energy_wh = config.capacity_wh * config.start_frac
        self.current_a = 0.0

    @property
    def remaining_frac(self) -> float:
        return max(0.0, self.energy_wh / self.config.capacity_wh)

    def demand(self, controls, armed: bool) -> float:
        """Motor demand 0..1 (and a little over 1 at full collective) from the actuator commands."""
        if not armed:
            return 0.0
        if self.kind == "helicopter":
            # Rotor power rises roughly linearly with collective about hover trim (0).
            return max(0.0, 1.0 + 1.5 * float(controls[2]))
        return min(max(float(controls[2]), 0.0), 1.0)

    def step(self, controls, armed: bool, dt_s: float) -> None:
        c = self.config
        power_w = c.idle_power_w + c.hover_power_w * self.demand(controls, armed)
        volts = self.open_circuit_v()
        self.current_a = power_w / max(volts, 1.0)
        self.energy_wh = max(0.0, self.energy_wh - power_w * dt_s / 3600.0)

    def open_circuit_v(self) -> float:
        return float(np.interp(self.remaining_frac, _SOC, _OCV_V)) * self.config.cells

    def reading(self) -> BatteryReading:
        v = self.open_circuit_v() - self.current_a * self.config.internal_resistance_ohm
        return BatteryReading(v, self.current_a, self.remaining_frac)
