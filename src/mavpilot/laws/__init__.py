"""Vehicle control laws: helicopter cascaded and LQG, elevon five loops.

:func:`make_law` picks one by vehicle kind and ``--law`` name.
"""

from __future__ import annotations

import importlib

from mavpilot.models import VehicleConfig
from mavpilot.params import ParamStore

#: kind -> law name -> "module:Class"; the first entry of a kind is its default.
LAWS: dict[str, dict[str, str]] = {
    "helicopter": {
        "cascaded": "mavpilot.laws.heli_cascaded:CascadedLaw",
        "lqg": "mavpilot.laws.heli_lqg:LqgLaw",
    },
    "fixed_wing": {
        "field": "mavpilot.laws.elevon_loops:ElevonLoops",
        "designed": "mavpilot.laws.elevon_loops:ElevonLoops",
    },
}


def law_names(kind: str) -> list[str]:
    return list(LAWS[kind])


def default_law(kind: str) -> str:
    return next(iter(LAWS[kind]))


def law_class(vehicle: VehicleConfig, name: str | None):
    """The Law class for ``name`` (None: the vehicle's default)."""
    table = LAWS[vehicle.kind]
    name = name or default_law(vehicle.kind)
    if name not in table:
        raise ValueError(f"law {name!r} is not available for a {vehicle.kind}: choose one of {', '.join(table)}")
    module, cls = table[name].split(":")
    return getattr(importlib.import_module(module), cls), name


def make_law(vehicle: VehicleConfig, name: str | None, params: ParamStore):
    """Declare the law's parameters in ``params`` and build it.

    Elevon laws take the gain set (``designed`` / ``field``) as ``name``.
    """
    cls, name = law_class(vehicle, name)
    params.declare(cls.param_defs(vehicle))
    if vehicle.kind == "fixed_wing":
        return cls(vehicle, params, gain_set=name)
    return cls(vehicle, params)
