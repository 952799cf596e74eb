"""Pre-arm checks: the reasons arming is refused, as short texts.

Texts are what STATUSTEXT shows after ``PreArm: `` (ArduPilot's habit), and
the commander reports them in :attr:`CommanderStatus.prearm_failures` so the
MAVLink layer can clear SYS_STATUS's PREARM_CHECK health bit.
"""

from __future__ import annotations

import math

from mavpilot.commander.modes import ModeSpec
from mavpilot.topics import VehicleState


def state_is_finite(state: VehicleState) -> bool:
    """True when the estimator output has no NaN/inf in the fields the commander reads."""
    # One sum per vector: NaN/inf propagate, and it is far cheaper than np.all(np.isfinite()).
    return math.isfinite(float(state.euler_rad.sum()) + float(state.pos_ned_m.sum())
                         + float(state.vel_ned_m_s.sum()))


def prearm_failures(state: VehicleState | None, mode: ModeSpec, max_tilt_deg: float,
                    crashed: bool, battery_low: bool, fence_reason: str) -> tuple[str, ...]:
    """Every reason arming is refused now (empty tuple: ready to arm).

    Parameters
    ----------
    state : VehicleState or None
        Latest estimator output; None before the first one.
    mode : ModeSpec
        The selected mode.
    max_tilt_deg : float
        Largest roll or pitch (deg) at which arming is allowed; 0 disables.
    crashed : bool
        The crash detector has latched.
    battery_low : bool
        The low-battery failsafe has latched.
    fence_reason : str
        Non-empty when the enabled fence is breached.
    """
    if state is None:
        return ("no estimator output yet",)
    out: list[str] = []
    finite = state_is_finite(state)
    if not state.attitude_valid or not math.isfinite(float(state.euler_rad.sum())):
        out.append("attitude estimate not valid")
    if not state.altitude_valid or not math.isfinite(float(state.pos_ned_m[2])):
        out.append("altitude estimate not valid")
    if mode.needs_position and (not state.position_valid or not finite):
        out.append(f"{mode.name} needs a position estimate")
    if not mode.arming_allowed:
        out.append(f"arming not allowed in {mode.name}")
    if not mode.available:
        out.append(mode.unavailable_reason)
    if crashed:
        out.append("crash detected: disarm and reboot")
    roll, pitch = float(state.euler_rad[0]), float(state.euler_rad[1])
    if max_tilt_deg > 0 and math.isfinite(roll + pitch):
        tilt = math.degrees(max(abs(roll), abs(pitch)))
        if tilt > max_tilt_deg:
            out.append(f"tilted {tilt:.0f} deg, more than {max_tilt_deg:.0f} deg")
    if battery_low:
        out.append("battery low")
    if fence_reason:
        out.append(f"outside fence: {fence_reason}")
    return tuple(out)
