"""Leader-follower formation flight over MAVLink guided targets.

Light on import (``mavpilot --help`` imports the CLI part): the names below
load their modules on first use.

- :class:`FormationCore` (:mod:`.core`): geometry, slots, separation, staleness; no sockets
- :class:`FormationController` (:mod:`.controller`): the same over MAVLink (pymavlink)
- :func:`shape_offsets`, :func:`param_defs` (:mod:`.shapes`)
- :func:`plan_separated` (:mod:`.separation`)
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "FormationCore": "core", "FollowerCommand": "core",
    "FormationController": "controller",
    "FormationError": "shapes", "shape_offsets": "shapes", "param_defs": "shapes", "offsets_to_ned": "shapes",
    "plan_separated": "separation", "closest_approach_m": "separation",
    "FormationMetrics": "metrics", "format_table": "metrics",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
