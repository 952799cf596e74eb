"""One vehicle's autopilot: estimator -> commander -> navigator -> law.

This is the vehicle code on top of the libraries (ArduPilot's layering):
it owns one of each module, passes the typed topics between them on a
simulation-time schedule, and exposes typed requests (arm, set mode,
guided target, ...) that the MAVLink layer or an in-process scenario calls.
No module reads another's internals; each only sees the topics handed to
it here.

Tick structure, at the law's base rate, driven by the sensor sample's
timestamp. :meth:`Autopilot.on_sensor` is the part the plant waits for in
lockstep and returns the actuator commands as soon as they exist:

1. estimator.update_imu(sample) -> VehicleState
2. law.update (with the setpoints of the last navigator run) -> ActuatorControls
3. excitation (SYSTEMID only): the ``SID_*`` signal added to one actuator
   after the law, clipped to the actuator limits (:class:`ExcitationStage`)

:meth:`Autopilot.post_tick` then does what the next tick needs but this
tick's answer does not, while the plant steps (PX4 runs these as separate
modules for the same reason):

4. estimator.fuse_deferred (this sample's baro) and update_gps for the
   fixes that came with it
5. commander.update (at ``AP_NAV_RATE_HZ``) -> CommanderStatus
6. navigator.update (same rate) -> NavOutput (setpoints, mission events)
7. flight log (if attached): state, the controls sent, the injection, truth

So a baro sample, a GPS fix or a navigator output of tick k first acts on the controls of
tick k + 1 (one base period later), in SITL, in ``mavpilot fly`` and on a
board alike. A caller that skips :meth:`post_tick` gets it run at the start
of the next :meth:`on_sensor`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mavpilot.commander.commander import Commander
from mavpilot.commander.modes import ModeTable
from mavpilot.commander.status import (MAV_RESULT_ACCEPTED, SEV_INFO, SEV_WARNING, BatteryStatus, CommanderStatus,
                                       GcsLinkStatus)
from mavpilot.estimation import Estimator
from mavpilot.laws import make_law
from mavpilot.models import VehicleConfig
from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin
from mavpilot.navigation.mission import Mission
from mavpilot.navigation.navigator import Navigator, NavOutput
from mavpilot.params import ParamDef, ParamStore
from mavpilot.scheduler import RateDivider
from mavpilot.sysid import excitation
from mavpilot.sysid.injection import ExcitationStage
from mavpilot.topics import (ActuatorControls, AttitudeSetpoint, ControlMode, GpsSample, SensorSample,
                             VehicleState)

AUTOPILOT_PARAMS = [
    ParamDef("AP_NAV_RATE_HZ", 10.0, 1.0, 50.0, "Hz",
             "Rate of the commander and navigator (mode logic, mission, guidance)."),
]


@dataclass
class AutopilotEvents:
    """What happened since the last :meth:`Autopilot.pop_events` call."""

    reached: list[int] = field(default_factory=list)  # mission seqs reached
    messages: list[tuple[int, str]] = field(default_factory=list)  # (MAV_SEVERITY, text)


class Autopilot:
    """Wires one vehicle together. See the module docstring for the tick.

    ``flight_log`` (a :class:`mavpilot.flightlog.FlightLogWriter`, or
    attached later with :meth:`attach_flight_log`) receives every tick.
    """

    def __init__(
        self,
        vehicle: VehicleConfig,
        law: str | None = None,
        params: ParamStore | None = None,
        home: GeoOrigin = DEFAULT_HOME,
        flight_log=None,
    ) -> None:
        self.vehicle = vehicle
        self.kind = vehicle.kind
        self.home = home
        self.params = params if params is not None else ParamStore()
        self.params.declare(AUTOPILOT_PARAMS)
        self.params.declare(Estimator.param_defs())
        self.params.declare(Commander.param_defs(self.kind))
        self.params.declare(Navigator.param_defs(self.kind))
        self.params.declare(excitation.param_defs())
        self.mission = Mission()
        self.estimator = Estimator(self.params, origin=home)
        self.commander = Commander(self.kind, self.params)
        self.navigator = Navigator(self.kind, self.params, self.mission, home)
        self.law = make_law(vehicle, law, self.params)
        self.law_name = law or self.law.name
        self._nav_div = RateDivider(self.params["AP_NAV_RATE_HZ"])
        self.params.subscribe(self._on_rate_change, "AP_NAV_RATE_HZ")
        self._n_act = len(vehicle.section("actuators", "names"))
        self.gcs_link: GcsLinkStatus | None = None
        self.state: VehicleState | None = None
        self.status: CommanderStatus | None = None
        self.nav: NavOutput | None = None
        self.controls = ActuatorControls(0, np.zeros(self._n_act), False)
        self.last_gps: GpsSample | None = None
        self._last_mode: ControlMode | None = None
        self._events = AutopilotEvents()
        self.sysid_mode = ModeTable(self.kind).number("SYSTEMID")  # the excitation runs in this mode
        self.excitation = ExcitationStage(self.params, *vehicle.actuator_limits())
        self.injection: tuple[int, float] | None = None
        self.flight_log = flight_log
        self.battery: BatteryStatus | None = None  # latest reading (telemetry and the commander)
        self.battery_current_a = float("nan")
        self._gps_pending: list[GpsSample] = []
        self._post: tuple | None = None  # (t_us, state, controls, injection, truth, sample) of the last on_sensor

    def attach_flight_log(self, flight_log) -> None:
        """Log every following tick to ``flight_log`` (None detaches)."""
        self.flight_log = flight_log

    # -- sensor inputs ----------------------------------------------------
    def on_gps(self, sample: GpsSample) -> None:
        """A GPS fix; fused by the next :meth:`post_tick` (after that tick's controls)."""
        if not isinstance(sample, GpsSample):
            raise TypeError(f"on_gps needs a GpsSample, got {type(sample).__name__}")
        self.last_gps = sample
        self._gps_pending.append(sample)

    def on_battery(self, battery: BatteryStatus, current_a: float = float("nan")) -> None:
        """A battery reading (plant BATTERY_STATUS, or a board's): feeds the low-battery failsafe."""
        if not isinstance(battery, BatteryStatus):
            raise TypeError(f"on_battery needs a BatteryStatus, got {type(battery).__name__}")
        self.battery = battery
        self.battery_current_a = float(current_a)
        self.commander.set_battery(battery)

    def on_sensor(self, sample: SensorSample, truth=None) -> ActuatorControls:
        """The time-critical part of one control tick: the actuator commands to send now.

        ``truth`` (SITL only: the simulator's TruthState) goes to the flight
        log. Call :meth:`post_tick` after sending the commands.
        """
        if self._post is not None:
            self.post_tick()
        t_us = sample.timestamp_us
        self.estimator.update_imu(sample, defer_baro=True)
        state = self.estimator.state()
        self.state = state
        if self.status is None:  # the first tick: no setpoints yet
            self._fuse_gps()
            state = self.state = self.estimator.state()
            self._nav_div.due(t_us)  # this run is the divider's first release: post_tick must not repeat it
            self._update_modes(t_us, state)
        mode = self.status.control_mode
        if self._mode_changed(mode) or self.excitation.pop_law_reset():
            self.law.reset(state)  # an open-loop SYSTEMID run leaves the law's integrators wound up
        controls = self.law.update(t_us, state, self.nav.trajectory, self.nav.attitude, mode)
        controls, self.injection = self.excitation.update(t_us, self.status, controls, self.sysid_mode,
                                                          state=state)
        self._events.messages.extend(self.excitation.pop_messages())
        self.controls = controls
        self._post = (t_us, state, controls, self.injection, truth, sample)
        return controls

    def post_tick(self) -> None:
        """The rest of the tick: GPS fusion, commander and navigator (at their rate), flight log."""
        if self._post is None:
            return
        t_us, state, controls, injection, truth, sample = self._post
        self._post = None
        self.estimator.fuse_deferred()  # this tick's baro
        nav_due = self._nav_div.due(t_us)
        fixes = bool(self._gps_pending)
        if fixes:
            self._fuse_gps()
        if fixes or nav_due:  # else self.state stays what this tick's law flew on
            self.state = self.estimator.state()
        if nav_due:
            self._update_modes(t_us, self.state)
        if self.flight_log is not None:
            self.flight_log.log_tick(t_us, state, controls, injection, truth, sample)

    def _fuse_gps(self) -> None:
        for g in self._gps_pending:
            self.estimator.update_gps(g)
        self._gps_pending.clear()

    def _update_modes(self, t_us: int, state: VehicleState) -> None:
        nav_status = self.nav.status if self.nav is not None else None
        self.status = self.commander.update(t_us, state, nav_status, self.gcs_link)
        self.nav = self.navigator.update(t_us, state, self.status)
        if self.nav.mode_request is not None:  # a mission's DO_SET_MODE: the commander decides
            result, why = self.commander.request_mode(self.nav.mode_request, t_us)
            if result != MAV_RESULT_ACCEPTED:
                self._events.messages.append((SEV_WARNING, f"DO_SET_MODE: {why}"[:50]))
        if self.nav.reached:
            self._events.reached.extend(self.nav.reached)
        self._events.messages.extend(self.commander.pop_messages())

    def _mode_changed(self, mode: ControlMode) -> bool:
        last = self._last_mode
        self._last_mode = mode
        if last is None:
            return True
        return (last.armed, last.attitude, last.velocity, last.position, last.altitude) != (
            mode.armed, mode.attitude, mode.velocity, mode.position, mode.altitude)

    def _on_rate_change(self, _name: str, value: float) -> None:
        self._nav_div = RateDivider(value)

    # -- typed requests (MAVLink commands and scenarios call these) --------
    def arm(self, arm: bool, force: bool = False) -> tuple[int, str]:
        result = self.commander.request_arm(arm, force, self._now_us())
        self._refresh()
        return result

    def set_mode(self, custom_mode: int) -> tuple[int, str]:
        result = self.commander.request_mode(custom_mode, self._now_us())
        self._refresh()
        return result

    def takeoff(self, alt_above_home_m: float) -> tuple[bool, str]:
        return self._nav_request(self.navigator.takeoff, alt_above_home_m, t_us=self._now_us())

    def guided_target(self, pos_ned_m=None, vel_ned_m_s=None, yaw_rad: float = float("nan"),
                      yaw_rate_rad_s: float = float("nan")) -> tuple[bool, str]:
        return self._nav_request(self.navigator.set_guided_target, pos_ned_m, vel_ned_m_s,
                                 yaw_rad, yaw_rate_rad_s, t_us=self._now_us())

    def reposition(self, pos_ned_m, yaw_rad: float = float("nan")) -> tuple[bool, str]:
        return self._nav_request(self.navigator.reposition, pos_ned_m, yaw_rad, t_us=self._now_us())

    def attitude_target(self, sp: AttitudeSetpoint) -> tuple[bool, str]:
        return self._nav_request(self.navigator.set_attitude_target, sp)

    def speed_range_m_s(self) -> tuple[float, float]:
        """The speeds change_speed accepts (m/s: horizontal for the helicopter, air for the wing)."""
        return self.navigator.speed_range_m_s()

    def land_at(self, pos_ned_m=None) -> tuple[bool, str]:
        """Where the next LAND touches down (NAV_LAND's lat/lon as NED m); None: where it starts."""
        return self._nav_request(self.navigator.land, pos_ned_m)

    def change_speed(self, speed_m_s: float) -> tuple[bool, str]:
        return self._nav_request(self.navigator.change_speed, speed_m_s, t_us=self._now_us())

    def start_mission(self, seq: int | None = None) -> tuple[bool, str]:
        return self._nav_request(self.navigator.start_mission, seq)

    def start_accel_cal(self, kind: str, on_done=None) -> tuple[int, str]:
        """Level-and-still accelerometer calibration, ``"simple"`` or ``"level"``
        (:mod:`mavpilot.estimation.calibration`), averaged over the next ticks' IMU samples.

        (MAV_RESULT_ACCEPTED, "") = started: the outcome comes as a STATUSTEXT
        event and ``on_done(AccelCalResult)`` (called inside a tick). Refused
        (TEMPORARILY_REJECTED, why) while armed, running, or turning.
        """
        from mavpilot.commander.status import MAV_RESULT_TEMPORARILY_REJECTED as REJECTED

        if self.status is not None and self.status.armed:
            return REJECTED, "Accel calibration: disarm first"

        def done(res) -> None:
            self._events.messages.append((SEV_INFO if res.ok else SEV_WARNING, res.text))
            if on_done is not None:
                on_done(res)

        ok, why = self.estimator.start_accel_cal(kind, done)
        return (MAV_RESULT_ACCEPTED, "") if ok else (REJECTED, why)

    def _nav_request(self, fn, *args, **kwargs) -> tuple[bool, str]:
        ok, reason = fn(*args, **kwargs)
        if ok:
            self._refresh()
        return ok, reason

    def pop_events(self) -> AutopilotEvents:
        ev, self._events = self._events, AutopilotEvents()
        return ev

    @property
    def base_rate_hz(self) -> float:
        return self.law.base_rate_hz

    def _now_us(self) -> int:
        return self.state.timestamp_us if self.state is not None else 0

    def _refresh(self) -> None:
        """Re-run mode logic at once so a request takes effect this tick."""
        if self.state is not None:
            self._update_modes(self.state.timestamp_us, self.state)
