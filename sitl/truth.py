"""The simulated vehicle's true state, and the rotation helpers the plants share.

Frames as in :mod:`mavpilot.topics`: NED about home, body x forward, y
right, z down. ``quat_wxyz`` rotates body vectors into NED. The helpers
work on plain floats because the plants call them every step, and for
3-vectors Python float arithmetic beats numpy's per-call overhead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Kinematics",
    "TruthCache",
    "TruthState",
    "euler_to_quat",
    "quat_to_dcm",
    "quat_to_euler",
    "quat_multiply_rate",
]


@dataclass(frozen=True, slots=True)
class TruthState:
    """Everything the simulator knows about the vehicle at ``timestamp_us``.

    Attributes
    ----------
    timestamp_us : int
        Simulation time, microseconds.
    pos_ned_m, vel_ned_m_s : ndarray (3,)
        Position of the vehicle reference point (the IMU) about home, and
        its velocity over the ground, NED.
    euler_rad : ndarray (3,)
        (roll, pitch, yaw) of body with respect to NED, 3-2-1, yaw in (-pi, pi].
    quat_wxyz : ndarray (4,)
        The same attitude as a unit quaternion (body -> NED).
    rate_body_rad_s : ndarray (3,)
        Body angular rate (p, q, r): what an ideal gyro reads.
    accel_body_m_s2 : ndarray (3,)
        Specific force in body axes: what an ideal accelerometer reads
        (at rest, level: (0, 0, -g)).
    airspeed_m_s : float
        Magnitude of the velocity relative to the air mass.
    wind_ned_m_s : ndarray (3,)
        Wind (air-mass velocity over the ground) at the vehicle, NED.
    on_ground, crashed : bool
        Ground contact; ``crashed`` latches and freezes the vehicle.
    crash_reason : str
        Why it crashed ("" while not crashed).
    """

    timestamp_us: int
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    euler_rad: np.ndarray
    quat_wxyz: np.ndarray
    rate_body_rad_s: np.ndarray
    accel_body_m_s2: np.ndarray
    airspeed_m_s: float
    wind_ned_m_s: np.ndarray
    on_ground: bool
    crashed: bool
    crash_reason: str = ""

    @classmethod
    def from_kinematics(cls, k: "Kinematics", wind_ned_m_s, on_ground: bool, crashed: bool,
                        crash_reason: str = "") -> "TruthState":
        return cls(k.timestamp_us, np.array(k.pos_ned_m), np.array(k.vel_ned_m_s), np.array(k.euler_rad),
                   np.array(k.quat_wxyz), np.array(k.rate_body_rad_s), np.array(k.accel_body_m_s2),
                   k.airspeed_m_s, np.array(wind_ned_m_s), on_ground, crashed, crash_reason)


@dataclass(frozen=True, slots=True)
class Kinematics:
    """The motion part of a :class:`TruthState` as tuples of floats (same names, frames, units).

    The sensors read this every plant step; building it costs no numpy
    arrays, so the plant's lockstep answer does not wait for a TruthState
    that only the 10 Hz truth message and the in-process tools need.
    """

    timestamp_us: int
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    rate_body_rad_s: tuple[float, float, float]
    accel_body_m_s2: tuple[float, float, float]
    airspeed_m_s: float


class TruthCache:
    """What a plant shares: ``truth`` and ``kinematics`` built on demand and cached per step.

    The plant sets ``_truth`` and ``_kin`` to None whenever its state changes
    and provides ``_build_kinematics()``, ``_wind``, ``on_ground``, ``crashed``
    and ``crash_reason``.
    """

    @property
    def truth(self) -> TruthState:
        """The current :class:`TruthState` (built on demand, cached per step)."""
        if self._truth is None:
            self._truth = TruthState.from_kinematics(self.kinematics, self._wind, self.on_ground,
                                                     self.crashed, self.crash_reason)
        return self._truth

    @property
    def kinematics(self) -> Kinematics:
        """The current :class:`Kinematics` (what the sensors read; cached per step)."""
        if self._kin is None:
            self._kin = self._build_kinematics()
        return self._kin


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a 3-2-1 Euler attitude (rad)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def quat_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """3-2-1 Euler angles (roll, pitch, yaw) in rad of a unit quaternion."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_to_dcm(w: float, x: float, y: float, z: float) -> tuple[float, ...]:
    """Row-major 3x3 rotation body -> NED (9 floats) of a unit quaternion."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))


def quat_multiply_rate(w: float, x: float, y: float, z: float,
                       p: float, q: float, r: float, dt_s: float) -> tuple[float, float, float, float]:
    """Propagate a body -> NED quaternion by body rates (rad/s) held for ``dt_s``.

    Uses the exact rotation for a constant rate (q <- q * exp(omega dt / 2)),
    then renormalises, so attitude never drifts off the unit sphere.
    """
    wn = math.sqrt(p * p + q * q + r * r)
    half = 0.5 * wn * dt_s
    if wn > 1e-12:
        c, s = math.cos(half), math.sin(half) / wn
    else:
        c, s = 1.0, 0.5 * dt_s
    dw, dx, dy, dz = c, s * p, s * q, s * r
    nw = w * dw - x * dx - y * dy - z * dz
    nx = w * dx + x * dw + y * dz - z * dy
    ny = w * dy - x * dz + y * dw + z * dx
    nz = w * dz + x * dy - y * dx + z * dw
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    return nw * n, nx * n, ny * n, nz * n
