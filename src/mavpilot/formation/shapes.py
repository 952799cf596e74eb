"""Formation shapes, frames and the formation parameter table.

Offsets are metres in one of two frames:

- ``"heading"``: x forward along the leader's heading, y to its right, z down
  (the leader's yaw-rotated NED frame; roll and pitch are ignored, so the
  formation stays level while the leader manoeuvres);
- ``"ned"``: x north, y east, z down, fixed while the leader turns.

Shapes for ``n`` followers with spacing ``s`` (follower k = 1..n, rank
r = ceil(k/2), odd k on the right, even k on the left):

- ``line`` (line abreast): (0, +-r*s, 0)
- ``wedge`` (a V behind the leader at its apex): (-r*s, +-r*s, 0)
- ``column`` (trail): (-k*s, 0, 0)

A custom shape is any (n, 3) array of offsets.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.params import ParamDef, ParamStore

SHAPES = ("line", "wedge", "column")
FRAMES = ("heading", "ned")


class FormationError(ValueError):
    """A formation shape, frame, vehicle list or parameter is invalid; the message says which."""


def shape_offsets(shape: str, n_followers: int, spacing_m: float) -> np.ndarray:
    """Offsets (n, 3) in metres of ``n_followers`` slots of a named shape.

    Parameters
    ----------
    shape : str
        ``"line"``, ``"wedge"`` or ``"column"`` (see the module docstring).
    n_followers : int
        Number of slots, >= 1.
    spacing_m : float
        Step between ranks in metres, > 0.

    Returns
    -------
    numpy.ndarray
        Slot k-1 in row k-1, frame-agnostic (x, y, z) with z down.
    """
    if shape not in SHAPES:
        raise FormationError(f"unknown formation shape {shape!r}: use one of {', '.join(SHAPES)} "
                             "or pass an offset list")
    if int(n_followers) != n_followers or n_followers < 1:
        raise FormationError(f"number of followers must be a positive integer, got {n_followers!r}")
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise FormationError(f"formation spacing must be a positive number of metres, got {spacing_m!r}")
    k = np.arange(1, int(n_followers) + 1)
    rank = np.ceil(k / 2.0)
    side = np.where(k % 2 == 1, 1.0, -1.0)  # odd followers right, even left
    out = np.zeros((int(n_followers), 3))
    if shape == "line":
        out[:, 1] = side * rank * spacing_m
    elif shape == "wedge":
        out[:, 0] = -rank * spacing_m
        out[:, 1] = side * rank * spacing_m
    else:  # column
        out[:, 0] = -k * spacing_m
    return out


def check_offsets(offsets, n_followers: int | None = None) -> np.ndarray:
    """Validate a custom offset list: finite, shape (n, 3) (or (n, 2), z = 0)."""
    try:
        rows = [list(r) for r in offsets]
        arr = np.array([r + [0.0] * (3 - len(r)) if len(r) == 2 else r for r in rows], dtype=float)
    except (TypeError, ValueError):
        raise FormationError(f"offsets must be a list of (x, y[, z]) metres, got {offsets!r}") from None
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or arr.shape[0] < 1:
        raise FormationError(f"offsets must be a list of (x, y[, z]) metres, got shape {arr.shape}")
    if arr.shape[1] == 2:
        arr = np.hstack([arr, np.zeros((arr.shape[0], 1))])
    if not np.all(np.isfinite(arr)):
        raise FormationError("offsets contain NaN or infinite values")
    if n_followers is not None and arr.shape[0] != n_followers:
        raise FormationError(f"{arr.shape[0]} offsets given for {n_followers} followers")
    return arr


def check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise FormationError(f"unknown offset frame {frame!r}: use 'heading' or 'ned'")
    return frame


def yaw_matrix(yaw_rad: float) -> np.ndarray:
    """Rotation (3, 3) from the heading frame to NED for a yaw in radians (z untouched)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def offsets_to_ned(offsets: np.ndarray, frame: str, yaw_rad: float) -> np.ndarray:
    """Offsets (n, 3) in ``frame`` expressed in NED for a leader heading ``yaw_rad``."""
    if frame == "ned":
        return np.array(offsets, dtype=float)
    return np.asarray(offsets, dtype=float) @ yaw_matrix(yaw_rad).T


def ned_to_frame(offsets_ned: np.ndarray, frame: str, yaw_rad: float) -> np.ndarray:
    """Inverse of :func:`offsets_to_ned`."""
    if frame == "ned":
        return np.array(offsets_ned, dtype=float)
    return np.asarray(offsets_ned, dtype=float) @ yaw_matrix(yaw_rad)


def param_defs() -> list[ParamDef]:
    """The formation tool's parameters (client side, not an autopilot's)."""
    P = ParamDef
    return [
        P("FORM_SPACING_M", 8.0, 0.5, 500, "m", "spacing between formation ranks"),
        P("FORM_MIN_SEP_M", 4.0, 0.5, 100, "m", "minimum separation between any two vehicles"),
        P("FORM_SEP_BUF_M", 1.0, 0.0, 50, "m", "margin added to FORM_MIN_SEP_M when planning (tracking lag)"),
        P("FORM_CAPTURE_M", 2.0, 0.1, 50, "m", "closer than this to its slot a follower is sent the slot itself"),
        P("FORM_SEP_HORZ_S", 2.0, 0.1, 20, "s", "look-ahead of the separation check"),
        P("FORM_RECFG_M_S", 2.0, 0.1, 50, "m/s", "rate at which slot offsets move on a reconfiguration"),
        P("FORM_RATE_HZ", 10.0, 1, 50, "Hz", "setpoint rate in vehicle time"),
        P("FORM_SPD_MAX", 8.0, 0.5, 50, "m/s", "largest commanded follower speed"),
        P("FORM_LEAD_S", 0.0, 0.0, 5, "s", "a follower on its slot is sent the slot this far ahead "
          "along its motion (covers the vehicle's tracking lag)"),
        P("FORM_KP", 0.5, 0.0, 5, "1/s", "position-error gain of the planned motion (separation check)"),
        P("FORM_YAW_RATE_DS", 20.0, 1, 360, "deg/s", "fastest turn of the formation heading (outer slots "
          "move at this rate times their distance from the leader)"),
        P("FORM_YAW_TC_S", 1.0, 0.05, 30, "s", "time constant of the formation heading toward the leader's"),
        P("FORM_LDR_TMO_S", 3.0, 0.2, 60, "s", "leader silent this long (vehicle time): followers hold"),
        P("FORM_FOL_TMO_S", 3.0, 0.2, 60, "s", "follower silent this long (vehicle time): dropped"),
        P("FORM_TKOFF_ALT", 10.0, 1, 500, "m", "follower takeoff altitude above its home"),
        P("FORM_LAYER_M", 6.0, 0.0, 100, "m", "form-up layer height: followers whose paths from launch "
          "to slot conflict climb to different layers (0: off, all fly at the slot height)"),
        P("FORM_TKOFF_TMO_S", 5.0, 1, 120, "s", "follower still on the ground this long (vehicle time) "
          "after its take-off was accepted: take-off sent again"),
        P("FORM_CLOSE_UP", 0.0, 0, 1, "", "1: remaining followers move up into a lost one's slot"),
    ]


def default_params() -> ParamStore:
    """A :class:`ParamStore` holding :func:`param_defs` at their defaults."""
    return ParamStore(param_defs())
