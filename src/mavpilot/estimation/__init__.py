"""State estimation: attitude and navigation filters behind one facade.

:class:`Estimator` turns :class:`~mavpilot.topics.SensorSample` and
:class:`~mavpilot.topics.GpsSample` streams into
:class:`~mavpilot.topics.VehicleState`; see docs/estimator.md.
"""

from .attitude import (
    GRAVITY_M_S2,
    AttitudeFilter,
    euler_to_quat,
    quat_to_dcm,
    quat_to_euler,
    tilt_from_accel,
)
from .calibration import AccelCalibration, AccelCalResult, calibration_offsets
from .estimator import Estimator, EstimatorHealth
from .navigation import NavFilter

__all__ = [
    "GRAVITY_M_S2",
    "AccelCalResult",
    "AccelCalibration",
    "AttitudeFilter",
    "Estimator",
    "EstimatorHealth",
    "NavFilter",
    "calibration_offsets",
    "euler_to_quat",
    "quat_to_dcm",
    "quat_to_euler",
    "tilt_from_accel",
]
