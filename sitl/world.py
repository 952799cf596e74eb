"""The simulated world: one vehicle plant, the wind, and the sensors.

``World`` is what the in-process flight (``mavpilot fly``) and the HIL
server step: :meth:`World.step` advances wind and plant by ``dt_s`` of
simulation time; :meth:`World.sample_sensors` returns an IMU sample (one
per call: the caller calls it at its IMU rate) and a GPS fix when one is
due on the GPS rate. One seed feeds both through ``SeedSequence.spawn``.
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.models.vehicle_file import VehicleConfig
from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin
from mavpilot.topics import GpsSample, SensorSample
from sitl.battery import Battery, BatteryConfig, BatteryReading
from sitl.common import check_dt
from sitl.elevon_plant import ElevonPlant
from sitl.heli_plant import HeliPlant
from sitl.sensors import SensorConfig, SensorSuite
from sitl.truth import TruthState
from sitl.wind import WindConfig, WindModel

PLANTS = {"helicopter": HeliPlant, "fixed_wing": ElevonPlant}


class World:
    """Plant + wind + sensors on one simulation clock.

    Parameters
    ----------
    vehicle : VehicleConfig
        Selects the plant by ``vehicle.kind``.
    start : dict, optional
        Plant start options (``airborne``, ``alt_m``, ``yaw_rad``, ``pos_ne_m``,
        ``vel_body_m_s`` for the helicopter, ``substeps``...), passed to the plant.
    sensors : SensorConfig or dict, optional
        Sensor figures and faults (default: the documented MNAV100CA/u-blox set).
    wind : WindConfig or dict, optional
        Wind, gusts and turbulence (default: calm).
    seed : int
        Root seed; sensors and wind get independent child streams.
    home : GeoOrigin
        NED origin for GPS and baro.
    battery : BatteryConfig or dict, optional
        Overrides of the vehicle file's ``[battery]`` figures (e.g. ``start_frac``).
    """

    def __init__(self, vehicle: VehicleConfig, start: dict | None = None,
                 sensors: SensorConfig | dict | None = None, wind: WindConfig | dict | None = None,
                 seed: int = 0, home: GeoOrigin = DEFAULT_HOME,
                 battery: BatteryConfig | dict | None = None) -> None:
        if vehicle.kind not in PLANTS:
            raise ValueError(f"no plant for vehicle kind {vehicle.kind!r}")
        self.vehicle, self.home = vehicle, home
        self.plant = PLANTS[vehicle.kind](vehicle, **(start or {}))
        if isinstance(sensors, dict):
            sensors = SensorConfig.from_dict(sensors)
        if isinstance(wind, dict):
            wind = WindConfig.from_dict(wind)
        sensor_seed, wind_seed = np.random.SeedSequence(seed).spawn(2)
        self.sensors = SensorSuite(sensors, sensor_seed, home, has_pitot=vehicle.kind == "fixed_wing")
        self.wind = WindModel(wind, wind_seed)
        if not isinstance(battery, BatteryConfig):
            battery = BatteryConfig.from_vehicle(vehicle, **(battery or {}))
        self.battery = Battery(battery, vehicle.kind)
        self._battery_due: tuple | None = None  # (controls, armed, dt_s) of a step not yet applied
        self._prep: tuple | None = None  # (_wind_key, wind) of the prepared next step

    @property
    def t_us(self) -> int:
        """Simulation time (us)."""
        return self.plant.t_us

    @property
    def truth(self) -> TruthState:
        """The plant's current true state."""
        return self.plant.truth

    def step(self, controls, armed: bool, dt_s: float) -> None:
        """Advance wind and plant by ``dt_s`` (s) with normalised ``controls`` held.

        The wind is evaluated at the end of the step (time and position at
        its start) and held over it.
        """
        dt = check_dt(dt_s)
        p = self.plant
        prep = self._prep
        if prep is None:
            w = self._wind_over(dt)
        elif prep[0] == self._wind_key(dt):
            w = prep[1]
        else:  # its wind is drawn (and kept): stepping otherwise would change the flight
            raise ValueError(f"World.step: prepared for a {prep[0][1]} s step at {prep[0][0]} us from "
                             f"the state then; asked for {dt} s at {p.t_us} us (or the vehicle moved since)")
        self._prep = None
        p.step(controls, armed, dt, w)
        # Nothing in the next sensor sample depends on the battery: its step waits for
        # settle() (the HIL server runs it while the autopilot computes) or a reading.
        self.settle()
        self._battery_due = (tuple(controls), armed, dt)

    def _wind_over(self, dt: float) -> tuple[float, float, float]:
        p = self.plant
        t_s = (p.t_us + int(round(dt * 1e6))) * 1e-6
        return self.wind.wind_tuple(t_s, p.pos_ned_tuple, dt, p.airspeed_m_s)

    def _wind_key(self, dt: float) -> tuple:
        """What the wind over a step of ``dt`` depends on (a prepared one must match it)."""
        p = self.plant
        return p.t_us, dt, p.pos_ned_tuple, p.airspeed_m_s

    def settle(self) -> None:
        """Finish the last step's bookkeeping the next sensor sample does not need (the battery)."""
        due = self._battery_due
        if due is not None:
            self._battery_due = None
            self.battery.step(*due)

    def prepare(self, dt_s: float, next_sample_us: int) -> None:
        """Do now what the next :meth:`step` of ``dt_s`` and the IMU sample at
        ``next_sample_us`` after it need but not their controls: the wind over
        the step, the plant's control-free part, the sample's noise. The HIL
        server calls it while the autopilot computes; the flight is the same
        with or without it. The next call must then be that step."""
        dt = check_dt(dt_s)
        if self._prep is None:
            w = self._wind_over(dt)
            self._prep = (self._wind_key(dt), w)
            plant_prepare = getattr(self.plant, "prepare", None)
            if plant_prepare is not None:
                plant_prepare(dt, w)
        self.sensors.prepare_imu(next_sample_us)

    def coast(self, dt_s: float) -> None:
        """Carry the vehicle ``dt_s`` seconds (negative: back) along its ground velocity, dynamics,
        clock, wind and battery held.

        ``mavpilot fly`` boots the autopilot on a frozen plant; for a vehicle that starts
        moving (a wing launched in flight) a frozen position under a moving GPS velocity
        would mislead its estimator, so the boot coasts instead (see sitl.fly).
        """
        if self._prep is not None:
            raise RuntimeError("World.coast after prepare(): the prepared step's wind is already drawn")
        v = self.plant.truth.vel_ned_m_s
        dt = float(dt_s)
        if math.isfinite(dt) and dt != 0.0 and np.any(v != 0.0):
            self.plant.translate_ned(*(v * dt).tolist())

    def battery_reading(self) -> BatteryReading:
        """Terminal voltage, current and state of charge now."""
        self.settle()
        return self.battery.reading()

    def sample_sensors(self, t_us: int | None = None) -> tuple[SensorSample, GpsSample | None]:
        """(IMU sample, GPS fix or None when not due) at ``t_us`` (default: now)."""
        t = self.t_us if t_us is None else int(t_us)
        k = self.plant.kinematics
        return self.sensors.sample_imu(k, t), self.sensors.sample_gps(k, t)
