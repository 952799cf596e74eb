"""Take-off collective ramp shared by the helicopter laws (an addition to both seeds' laws).

Both the cascaded law's collective loop and the LQG law's attitude-only
fall-back are the seed's P-only vertical velocity loop, which cannot break
the skids' contact on its own (:class:`LiftOffRamp` says why); each law
owns one ramp with its own ``<prefix>_LIFT_*`` parameters.
"""

from __future__ import annotations

import math


def lift_rows(prefix: str) -> list:
    """Parameter rows ``<prefix>_LIFT_*`` of a :class:`LiftOffRamp` (for ``hc.param_table``).

    The toml keys are ``lift_rate``, ``lift_max``, ``lift_alt_m`` in the law's
    ``[laws.<section>]``; the seventh element is the default for vehicle files
    that predate the keys.
    """
    return [
        (f"{prefix}_LIFT_RATE", "lift_rate", 0.0, 1.0, "1/s",
         "take-off collective ramp rate until the vehicle climbs (addition; 0 = off)", 0.05),
        (f"{prefix}_LIFT_MAX", "lift_max", 0.0, 0.5, "",
         "largest extra collective of the take-off ramp", 0.15),
        (f"{prefix}_LIFT_ALT_M", "lift_alt_m", 0.1, 5.0, "m",
         "climb after which the take-off ramp is done", 0.5),
    ]


class LiftOffRamp:
    """Extra collective (normalised, >= 0) that breaks the skids' contact at take-off.

    On its skids the vehicle cannot move, so the velocity loop sees no
    velocity error grow: the seed's P-only collective is capped at
    ``|Kv_z| * v_z_max`` (0.04 with the seed's gains). The cyclic the law
    applies on the ground (chasing an estimated tilt of a degree that the
    skids do not let it correct) couples into heave through the model's
    ``Z_lat``/``Z_lon`` and flapping terms, and from about 1 deg of roll error
    that outweighs the 0.04: the vehicle stays down for good. So, once per
    arming, while a climb is commanded and the vehicle climbs at less than
    half of it, ``extra`` grows at ``rate_per_s`` up to ``max``; it is
    released at the same rate once the vehicle climbs at half the command or
    more, and never used again after the altitude rose ``lift_m`` above where
    the ramp began (airborne: the seed's loop alone from then on). Rate 0
    turns it off. The LQG law's attitude-only fall-back (the same collective
    loop) uses it too (``HLQG_LIFT_*``).
    """

    __slots__ = ("rate_per_s", "max", "lift_m", "extra", "_start_d", "airborne")

    def __init__(self) -> None:
        self.rate_per_s, self.max, self.lift_m = 0.0, 0.0, 0.5
        self.reset()

    def configure(self, params, prefix: str) -> None:
        """Take rate, limit and done-altitude from the ``<prefix>_LIFT_*`` parameters."""
        self.rate_per_s = params[f"{prefix}_LIFT_RATE"]
        self.max = params[f"{prefix}_LIFT_MAX"]
        self.lift_m = params[f"{prefix}_LIFT_ALT_M"]

    def reset(self) -> None:
        """Grounded again (at arming): the next commanded climb may ramp."""
        self.extra = 0.0
        self._start_d = math.nan
        self.airborne = False

    def update(self, down_m: float, vel_d_m_s: float, vref_d_m_s: float, dt: float) -> float:
        """Extra collective for this step; NED down position, velocity and velocity reference."""
        step = self.rate_per_s * dt
        if self.airborne or step <= 0.0:
            self.extra = max(self.extra - step, 0.0) if step > 0.0 else 0.0
            return self.extra
        if vref_d_m_s < 0.0 and -vel_d_m_s < -0.5 * vref_d_m_s:  # climb commanded, not following
            if not math.isfinite(self._start_d):
                self._start_d = down_m
            self.extra = min(self.extra + step, self.max)
        else:
            self.extra = max(self.extra - step, 0.0)
        if math.isfinite(self._start_d) and self._start_d - down_m > self.lift_m:
            self.airborne = True
        return self.extra
