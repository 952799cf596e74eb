"""Typed messages between the autopilot's modules (PX4 uORB style).

Every value that crosses a module boundary is one of these frozen
dataclasses. Units and frames are in the field names; SI inside the
autopilot, MAVLink's centidegrees and degE7 only at the MAVLink edge.
Frames: ``ned`` is the local North-East-Down frame whose origin is home;
``body`` is x forward, y right, z down. Angles are radians unless a name
says ``deg``. Times are simulation time in microseconds.

A NaN in a setpoint field means "not commanded" (as MAVLink type_mask
ignore bits do), so a law can tell position, velocity and yaw targets apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NAN3 = np.full(3, np.nan)
NAN3.setflags(write=False)


def _vec3(value) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(3)
    return arr


@dataclass(frozen=True, slots=True)
class SensorSample:
    """One IMU/mag/baro sample (what HIL_SENSOR carries).

    ``accel_body_m_s2`` is specific force (what an accelerometer measures):
    at rest, level, it reads (0, 0, -9.81).
    """

    timestamp_us: int
    gyro_body_rad_s: np.ndarray
    accel_body_m_s2: np.ndarray
    mag_body_gauss: np.ndarray
    baro_alt_m: float  # pressure altitude above mean sea level
    airspeed_m_s: float = float("nan")  # pitot; NaN when the vehicle has none


@dataclass(frozen=True, slots=True)
class GpsSample:
    """One GPS fix (what HIL_GPS carries). ``fix_type`` follows GPS_FIX_TYPE."""

    timestamp_us: int
    fix_type: int  # 0/1 no fix, 2 2D, 3 3D
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level
    vel_ned_m_s: np.ndarray
    eph_m: float = 1.0
    epv_m: float = 1.5
    satellites: int = 10


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Estimator output: the autopilot's belief about the vehicle.

    ``euler_rad`` is (roll, pitch, yaw) of body with respect to NED, 3-2-1.
    ``pos_ned_m`` is relative to the estimator origin (home).
    The ``*_valid`` flags are the estimator's health; laws and the commander
    must not use a quantity whose flag is False.
    """

    timestamp_us: int
    euler_rad: np.ndarray
    rate_body_rad_s: np.ndarray
    vel_ned_m_s: np.ndarray
    pos_ned_m: np.ndarray
    airspeed_m_s: float = float("nan")
    attitude_valid: bool = True
    velocity_valid: bool = True
    position_valid: bool = True
    altitude_valid: bool = True
    on_ground: bool = False


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """Navigator output: what the vehicle should do next (PX4 trajectory_setpoint).

    NaN components are not commanded. A law closes the position loop on
    the finite components of ``pos_ned_m`` and feeds ``vel_ned_m_s`` forward
    (or tracks it alone when position is NaN).
    """

    timestamp_us: int
    pos_ned_m: np.ndarray = field(default_factory=lambda: NAN3)
    vel_ned_m_s: np.ndarray = field(default_factory=lambda: NAN3)
    yaw_rad: float = float("nan")
    yaw_rate_rad_s: float = float("nan")
    airspeed_m_s: float = float("nan")  # fixed wing; NaN = vehicle cruise speed


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """Attitude-level target (attitude-only flight, SET_ATTITUDE_TARGET, manual sticks).

    ``climb_rate_m_s`` is used by vehicles that hold altitude from the
    barometer in attitude-only flight; NaN means hold the current altitude.
    ``thrust`` in 0..1 is used only when ``climb_rate_m_s`` is NaN and the
    mode is not altitude-controlled.
    """

    timestamp_us: int
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = float("nan")
    yaw_rate_rad_s: float = float("nan")
    climb_rate_m_s: float = float("nan")
    thrust: float = float("nan")


@dataclass(frozen=True, slots=True)
class ControlMode:
    """Commander output: which loops are closed (PX4 vehicle_control_mode).

    A law must honour these flags; e.g. with ``position`` False and
    ``attitude`` True the helicopter flies attitude-only (the seed's GPS-loss
    fall-back) from the AttitudeSetpoint.
    """

    timestamp_us: int
    armed: bool = False
    attitude: bool = True
    velocity: bool = True
    position: bool = True
    altitude: bool = True


@dataclass(frozen=True, slots=True)
class ActuatorControls:
    """Law/mixer output, normalised, in the vehicle file's actuator order.

    Helicopter: (d_lat, d_lon, d_col, d_ped) in -1..1, 0 = hover trim.
    Elevon wing: (elevon_left, elevon_right) in -1..1, throttle in 0..1.
    """

    timestamp_us: int
    controls: np.ndarray
    armed: bool = False
