"""Health reporting of the estimator: what the commander reads, and gate bookkeeping."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class EstimatorHealth:
    """Read-only health summary for the commander (counts since construction/reset).

    Times are simulation time in microseconds, -1 when the event never happened.
    """

    timestamp_us: int
    gps_lost: bool  # no usable 3D fix for longer than EST_GPS_TOUT (or never had one)
    gps_glitching: bool  # the latest GPS position was rejected by the gate
    dead_reckoning: bool  # GPS lost, horizontal velocity from airspeed + wind estimate
    gps_rejections: int  # GPS position samples rejected
    gps_vel_rejections: int
    gps_alt_rejections: int
    baro_rejections: int
    gps_resets: int  # filter reset to GPS after persistent rejection
    gps_recoveries: int  # filter reset to GPS after a loss
    last_glitch_us: int
    last_reset_us: int
    bad_imu_samples: int  # non-finite or non-increasing timestamps, dropped
    accel_weight: float  # 0..1, how much the tilt correction is trusted now
    pos_sigma_m: float  # 1-sigma per horizontal axis
    alt_sigma_m: float
    vel_sigma_m_s: float


class RejectionGate:
    """Rejection bookkeeping of one measurement stream."""

    __slots__ = ("count", "streak_start_us", "last_us")

    def __init__(self) -> None:
        self.count = 0
        self.streak_start_us = -1
        self.last_us = -1

    def accept(self) -> None:
        self.streak_start_us = -1

    def reject(self, t_us: int, persist_us: int) -> bool:
        """Count a rejection; True when rejections have persisted > persist_us (then re-arm)."""
        self.count += 1
        self.last_us = t_us
        if self.streak_start_us < 0:
            self.streak_start_us = t_us
        elif t_us - self.streak_start_us > persist_us:
            self.streak_start_us = -1
            return True
        return False

    @property
    def active(self) -> bool:
        return self.streak_start_us >= 0
