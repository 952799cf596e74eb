"""Elevon mixing: pitch/roll channels <-> left/right elevons, and throttle units.

The P15035 wing has two elevons and no rudder. With left and right
deflections dL, dR (degrees, positive trailing edge down):

* average (pitch) channel  dA = (dL + dR) / 2
* difference (roll) channel dD = dL - dR
* inverse                   dL = dA + dD/2,  dR = dA - dD/2

Normalised servo commands are ``deflection / elevon_max_deg`` (vehicle file
``[mixing]``), clipped to the ``[actuators]`` limits (-1..1). Throttle is
carried in the paper's MP2028 fine-servo units (0..``throttle_full_units``,
``[trim]``) inside the altitude loop and normalised 0..1 at the output.

Saturation preserves priority
    Each elevon can move ``L`` (normalised limit times elevon_max_deg), so a
    pair (dA, dD) is feasible when ``|dA| + |dD|/2 <= L``. The priority
    channel is clipped to what one elevon can do alone, and the other channel
    gets what is left, so a saturated command keeps the priority channel's
    value exactly instead of clipping each elevon independently (which would
    change both). Roll has priority by default: the identified pitch dynamics
    (11) are open-loop stable and well damped, while roll is nearly neutral
    (spiral pole at s = -0.0095), so losing some pitch authority in a hard
    turn is the benign choice. The applied (dA, dD) are returned so the
    controllers can track them (anti-windup).
"""

from __future__ import annotations

import math

from mavpilot.models import VehicleConfig, VehicleFileError


def mix(d_a_deg: float, d_d_deg: float) -> tuple[float, float]:
    """(dA, dD) -> (dL, dR), degrees."""
    half = 0.5 * d_d_deg
    return d_a_deg + half, d_a_deg - half


def unmix(d_l_deg: float, d_r_deg: float) -> tuple[float, float]:
    """(dL, dR) -> (dA, dD), degrees."""
    return 0.5 * (d_l_deg + d_r_deg), d_l_deg - d_r_deg


class ElevonMixer:
    """Mixer with limits and throttle conversion, configured from a vehicle file.

    Parameters
    ----------
    elevon_max_deg : float
        Deflection that corresponds to a normalised servo command of 1.0.
    surface_limit : float
        Largest normalised elevon command (<= 1), from ``[actuators]``.
    throttle_full_units : float
        Fine-servo units of full throttle (MP2028: 32767).
    roll_priority : bool
        Which channel survives saturation (see module docstring).
    """

    __slots__ = ("elevon_max_deg", "surface_limit", "throttle_full_units", "roll_priority",
                 "_lim_deg")

    def __init__(self, elevon_max_deg: float, surface_limit: float = 1.0,
                 throttle_full_units: float = 32767.0, roll_priority: bool = True) -> None:
        if not (math.isfinite(elevon_max_deg) and elevon_max_deg > 0):
            raise ValueError(f"elevon_max_deg must be positive, got {elevon_max_deg}")
        if not (0 < surface_limit <= 1):
            raise ValueError(f"surface_limit must be in (0, 1], got {surface_limit}")
        if not (math.isfinite(throttle_full_units) and throttle_full_units > 0):
            raise ValueError(f"throttle_full_units must be positive, got {throttle_full_units}")
        self.elevon_max_deg = float(elevon_max_deg)
        self.surface_limit = float(surface_limit)
        self.throttle_full_units = float(throttle_full_units)
        self.roll_priority = bool(roll_priority)
        self._lim_deg = self.elevon_max_deg * self.surface_limit

    @classmethod
    def from_vehicle(cls, vehicle: VehicleConfig, roll_priority: bool = True) -> "ElevonMixer":
        """From ``[mixing].elevon_max_deg``, ``[actuators]`` and ``[trim].throttle_full_units``."""
        act = vehicle.section("actuators")
        names = list(act["names"])
        for needed in ("elevon_left", "elevon_right", "throttle"):
            if needed not in names:
                raise VehicleFileError(f"{vehicle.path}: [actuators].names lacks {needed!r}")
        lo, hi = vehicle.actuator_limits()
        i_l, i_r = names.index("elevon_left"), names.index("elevon_right")
        limit = float(min(hi[i_l], hi[i_r], -lo[i_l], -lo[i_r]))
        return cls(float(vehicle.section("mixing", "elevon_max_deg")), limit,
                   float(vehicle.section("trim", "throttle_full_units")), roll_priority)

    @property
    def limit_deg(self) -> float:
        """Largest deflection of one elevon, degrees."""
        return self._lim_deg

    def saturate(self, d_a_deg: float, d_d_deg: float) -> tuple[float, float]:
        """Feasible (dA, dD), degrees, keeping the priority channel (module docstring)."""
        lim = self._lim_deg
        if self.roll_priority:
            half = min(max(0.5 * d_d_deg, -lim), lim)
            room = lim - abs(half)
            d_a = min(max(d_a_deg, -room), room)
            return d_a, 2.0 * half
        d_a = min(max(d_a_deg, -lim), lim)
        room = lim - abs(d_a)
        half = min(max(0.5 * d_d_deg, -room), room)
        return d_a, 2.0 * half

    def surfaces(self, d_a_deg: float, d_d_deg: float) -> tuple[float, float, float, float]:
        """Saturate and mix: (left_norm, right_norm, dA_applied_deg, dD_applied_deg)."""
        d_a, d_d = self.saturate(d_a_deg, d_d_deg)
        k = 1.0 / self.elevon_max_deg
        half = 0.5 * d_d
        return (d_a + half) * k, (d_a - half) * k, d_a, d_d

    def throttle_norm(self, units: float) -> float:
        """Fine-servo units -> normalised 0..1 (clipped)."""
        x = units / self.throttle_full_units
        return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x

    def throttle_units(self, norm: float) -> float:
        """Normalised 0..1 -> fine-servo units."""
        return float(norm) * self.throttle_full_units
