"""The interface every vehicle control law implements.

A law is plain control maths with no messaging (PX4's AttitudeControl
habit): the autopilot calls :meth:`Law.update` at ``base_rate_hz`` of
simulation time with the latest typed inputs and gets normalised actuator
commands back. Slower loops inside a law run from
:class:`mavpilot.scheduler.RateDivider` on ``t_us``, never on call counts
or a wall clock. Gains come from the :class:`mavpilot.params.ParamStore`
(defaults from the vehicle file) and may change while flying.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from mavpilot.models import VehicleConfig
from mavpilot.params import ParamDef, ParamStore
from mavpilot.topics import (
    ActuatorControls,
    AttitudeSetpoint,
    ControlMode,
    TrajectorySetpoint,
    VehicleState,
)


class Law(ABC):
    """Base class of the helicopter and fixed-wing laws."""

    #: short name used by ``--law``
    name: str = ""

    def __init__(self, vehicle: VehicleConfig, params: ParamStore) -> None:
        self.vehicle = vehicle
        self.params = params

    @classmethod
    @abstractmethod
    def param_defs(cls, vehicle: VehicleConfig) -> list[ParamDef]:
        """Parameters this law reads, defaults taken from the vehicle file."""

    @property
    @abstractmethod
    def base_rate_hz(self) -> float:
        """Rate at which :meth:`update` must be called (the fastest loop)."""

    @abstractmethod
    def rates_hz(self) -> dict[str, float]:
        """Every loop of the law and its rate, for reports and the scheduler."""

    @abstractmethod
    def update(
        self,
        t_us: int,
        state: VehicleState,
        setpoint: TrajectorySetpoint,
        attitude_sp: AttitudeSetpoint,
        mode: ControlMode,
    ) -> ActuatorControls:
        """One control step. ``attitude_sp`` is used when ``mode.position`` and
        ``mode.velocity`` are off (attitude-only flight)."""

    @abstractmethod
    def reset(self, state: VehicleState) -> None:
        """Clear integrators and filter states for a bumpless (re)start from ``state``."""
