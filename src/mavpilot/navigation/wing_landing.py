"""A wing's landing plan: the straight final on the glide path, and the altitude target that leads it.

:class:`Approach` is the geometry :meth:`mavpilot.navigation.wing_guidance.WingFlyer.descend`
flies (out to the start of the final when too high, the final, the flare);
:func:`glide_alt_target_m` the altitude target it hands the law. NED metres
about home, heights in metres above home.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.params import ParamStore
from mavpilot.topics import VehicleState

#: the led altitude target stays within this of the vehicle (m): a sane setpoint to report.
GLIDE_LEAD_MAX_M = 500.0


def clip_lead_m(lead_m: float) -> float:
    """A lead (m) kept within :data:`GLIDE_LEAD_MAX_M`."""
    return max(-GLIDE_LEAD_MAX_M, min(GLIDE_LEAD_MAX_M, lead_m))


def glide_alt_target_m(path_alt_m: float, alt_m: float, gain: float, integral_m: float = 0.0) -> float:
    """Altitude target (m above home) leading the glide path: ``path + gain (path - alt) + integral``.

    The lead is kept within 500 m; without an altitude (NaN) the path itself.
    """
    if not math.isfinite(alt_m):
        return path_alt_m
    return path_alt_m + clip_lead_m(gain * (path_alt_m - alt_m) + integral_m)


class Approach:
    """A wing's landing plan: the final's line, where it starts, the phase flown.

    The final is the line through the land point ``land_ned`` along
    ``dir_ne`` (unit north/east): from the vehicle toward the land point, or
    along the ground track when the vehicle is within NAV_WP_RAD_M of it or
    no point is given (then the land point is where the glide path from here
    meets the ground, straight ahead). The glide path reaches the ground at
    the land point at NAV_LAND_SLOPE. A vehicle higher than the path at its
    distance first flies OUTBOUND, back along the line to ``fix_ned`` where
    the path is at its height, and turns in from there (FINAL); below the
    flare height it FLAREs. All positions NED m about home, heights m above home.
    """

    OUTBOUND, FINAL, FLARE = range(3)

    def __init__(self, land_ned, dir_ne, fix_ned, start_ned, top_alt_m: float, phase: int) -> None:
        self.land_ned = np.asarray(land_ned, dtype=float)
        self.dir_ne = np.asarray(dir_ne, dtype=float)
        self.fix_ned = np.asarray(fix_ned, dtype=float)
        self.start_ned = np.asarray(start_ned, dtype=float)
        self.top_alt_m = float(top_alt_m)
        self.phase = phase
        self.flare_t_s = math.nan
        self.flare_alt_m = math.nan
        self.lead_int_m = 0.0  # integral part of the altitude target's lead (m)

    @classmethod
    def plan(cls, state: VehicleState, point: np.ndarray | None, track_ne: np.ndarray,
             params: ParamStore) -> Approach:
        pos = np.array(state.pos_ned_m, dtype=float)
        slope = params["NAV_LAND_SLOPE"]
        alt_m = -float(pos[2]) if math.isfinite(float(pos[2])) else 0.0
        if point is None:
            ground_alt_m = 0.0
            height_m = max(alt_m - ground_alt_m, 0.0)
            land = np.array([*(pos[:2] + track_ne * height_m / slope), -ground_alt_m])
        else:
            land = np.array(point, dtype=float)
            ground_alt_m = -float(land[2]) if math.isfinite(float(land[2])) else 0.0
            land[2] = -ground_alt_m
            height_m = max(alt_m - ground_alt_m, 0.0)
        rel = land[:2] - pos[:2]
        dist_m = float(np.hypot(*rel))
        u = rel / dist_m if dist_m > params["NAV_WP_RAD_M"] else np.asarray(track_ne, dtype=float)
        glide_m = height_m / slope  # length of the final from this height
        if dist_m >= glide_m - params["NAV_WP_RAD_M"]:
            # Straight in from here: the final starts at the vehicle.
            return cls(land, u, pos, pos, alt_m, cls.FINAL)
        fix = np.array([*(land[:2] - u * glide_m), pos[2]])
        return cls(land, u, fix, pos, alt_m, cls.OUTBOUND)
