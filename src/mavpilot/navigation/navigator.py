"""The navigator: turns the commander's NavMode, guided targets and the mission into setpoints.

Called once per control tick after the commander. On each *mode entry*
(``CommanderStatus.mode_entry_count`` changes, or the vehicle is armed) it
captures what the mode holds (hold point = stop point, circle centre ahead,
landing point, RTL start, mission resume); on a change of ``nav_mode``
alone (GPS-loss fall-back and resume) it keeps those targets and restarts
the reference from the vehicle, so LOITER flies back to its point when GPS
returns. While disarmed the reference follows the vehicle (bumpless arm).

Guided API (the MAVLink layer calls these; mode changes stay the
commander's): :meth:`set_guided_target` (SET_POSITION_TARGET_*, MISSION_ITEM
current=2, DO_REPOSITION via :meth:`reposition`), :meth:`set_attitude_target`,
:meth:`takeoff`, :meth:`land` (landing point for LAND), :meth:`change_speed`,
:meth:`start_mission` (then request AUTO), :meth:`set_home`. RTL is a mode:
request it from the commander. GUIDED's targets are a flight task of
their own (:class:`~mavpilot.navigation.guided.GuidedTask`), as take-off,
landing and RTL are (:mod:`~mavpilot.navigation.flight_tasks`). Velocity and
attitude targets time out after NAV_GUID_TMO_S of simulation time
(ArduCopter's GUID_TIMEOUT): velocity goes to a hold at the current
position, attitude to level.

Wing: whenever the flyer guides on position, ``NavOutput.attitude.roll_rad``
carries its bank feed-forward (:attr:`WingFlyer.roll_ff_rad`, atan(a_lat / g)),
which the elevon law adds to its heading loop's roll command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mavpilot.commander import status as st
from mavpilot.commander.status import CommanderStatus, NavMode, NavStatus
from mavpilot.navigation.geodesy import GeoOrigin
from mavpilot.navigation.guidance import HeliFlyer, param_defs, speed_range_m_s
from mavpilot.navigation.wing_guidance import WingFlyer
from mavpilot.navigation.mission import Mission
from mavpilot.navigation.flight_tasks import Climber, Lander, Returner
from mavpilot.navigation.guided import GuidedTask
from mavpilot.navigation.mission_exec import MissionExecutor
from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, TrajectorySetpoint, VehicleState

_MAX_DT_S = 0.5


_THRUST_DEADBAND = 0.05  # around mid-stick, like ArduCopter's THR_DZ: hold the altitude


def _thrust_to_climb(thrust: float, climb_max_m_s: float) -> float:
    """A throttle-stick thrust in 0..1 as an up rate (m/s): 0 / 1 sink / climb at the max;
    NaN (hold the altitude) within the deadband around 0.5. Outside it the rate starts
    from zero at the deadband's edge (ArduCopter rescales so), with no step."""
    stick = 2.0 * min(max(thrust, 0.0), 1.0) - 1.0
    dz = 2.0 * _THRUST_DEADBAND
    if abs(stick) <= dz:
        return math.nan
    return math.copysign(abs(stick) - dz, stick) / (1.0 - dz) * climb_max_m_s


@dataclass(frozen=True, slots=True)
class NavOutput:
    """Navigator output for one tick.

    ``reached`` lists the mission seqs completed this tick (MISSION_ITEM_REACHED);
    ``mission_state`` is a MISSION_STATE value; ``landed`` is a detected
    touchdown (the commander disarms on it); ``takeoff_complete`` is True on
    the one tick a takeoff climb (guided, TAKEOFF mode or NAV_TAKEOFF) ends;
    ``mode_request`` is a custom mode number on the one tick a mission's
    DO_SET_MODE is reached (None otherwise): the autopilot hands it to the
    commander's ``request_mode``, which alone decides.
    """

    trajectory: TrajectorySetpoint
    attitude: AttitudeSetpoint
    mission_seq: int
    mission_state: int
    reached: tuple[int, ...]
    landed: bool
    landing: bool
    taking_off: bool
    takeoff_complete: bool
    mode_request: int | None = None
    attitude_control: bool = False

    @property
    def status(self) -> NavStatus:
        """The part the commander reads next tick."""
        return NavStatus(self.landed, self.landing, self.taking_off, self.attitude_control)


class Navigator:
    """Setpoints per NavMode for one vehicle (see the module docstring)."""

    def __init__(self, kind: str, params: ParamStore, mission: Mission, origin: GeoOrigin) -> None:
        if kind not in ("helicopter", "fixed_wing"):
            raise ValueError(f"vehicle kind {kind!r} is not helicopter or fixed_wing")
        self.kind = kind
        self.heli = kind == "helicopter"
        params.declare(param_defs(kind))
        self.p = params
        self.mission = mission
        self.origin = origin
        self.f = HeliFlyer(params) if self.heli else WingFlyer(params)
        self.lander = Lander(self.f, params, self.heli)
        self.climber = Climber(self.f, params, self.heli)
        self.returner = Returner(self.f, self.lander, params, self.heli)
        self.exec = MissionExecutor(mission, origin, self.f, self.lander, self.climber,
                                    self.returner, params, self.heli)
        self._t_us: int | None = None
        self._entry = -1
        self._mode = -1
        self._nav: NavMode | None = None
        self._armed = False
        self._status: CommanderStatus | None = None
        self._state: VehicleState | None = None
        self._hold_pt: np.ndarray | None = None
        self._alt_down = 0.0
        self._heading = 0.0
        self._land_pt: np.ndarray | None = None
        self._land_approach: np.ndarray | None = None  # NAV_LAND's point, flown to before the descent
        self._att: AttitudeSetpoint | None = None
        self._att_us = 0
        self.guided = GuidedTask(self.f, self.climber, params, self.heli)
        self._speed = math.nan  # change_speed / DO_CHANGE_SPEED (NaN: default)
        self._takeoff_alt: float | None = None

    @classmethod
    def param_defs(cls, kind: str):
        return param_defs(kind)

    # -- guided API ----------------------------------------------------------
    def set_guided_target(self, pos_ned_m=None, vel_ned_m_s=None, yaw_rad: float = math.nan,
                          yaw_rate_rad_s: float = math.nan, t_us: int = 0) -> tuple[bool, str]:
        """New guided target (:meth:`GuidedTask.set_target`); NaN components (or None) are not commanded."""
        return self.guided.set_target(pos_ned_m, vel_ned_m_s, yaw_rad, yaw_rate_rad_s, t_us, self._ref_point())

    def reposition(self, pos_ned_m, yaw_rad: float = math.nan, t_us: int = 0) -> tuple[bool, str]:
        """DO_REPOSITION / guided goto: fly to ``pos_ned_m`` (NaN components: keep current),
        the helicopter turning to ``yaw_rad`` (NaN: its heading logic as before)."""
        pos = np.array(pos_ned_m, dtype=float).reshape(3)
        pos = np.where(np.isfinite(pos), pos, self._ref_point())
        return self.set_guided_target(pos, None, yaw_rad, math.nan, t_us)

    def set_attitude_target(self, sp: AttitudeSetpoint) -> tuple[bool, str]:
        """SET_ATTITUDE_TARGET: the stick of the attitude modes (helicopter STABILIZE and
        ALT_HOLD, wing MANUAL), and in the helicopter's GUIDED ArduCopter's guided angle
        control (``thrust`` about 0.5 holds the altitude, 0 / 1 sink / climb at NAV_CLIMB_M_S)
        until NAV_GUID_TMO_S passes without a new target; then it holds position."""
        vals = (sp.roll_rad, sp.pitch_rad)
        if not all(math.isfinite(v) for v in vals):
            return False, "attitude target roll/pitch must be finite"
        if abs(sp.roll_rad) > math.pi / 2 or abs(sp.pitch_rad) > math.pi / 2:
            return False, "attitude target beyond +/-90 deg"
        if self._nav == NavMode.GUIDED:
            if not self.heli:
                return False, "the wing takes attitude targets in MANUAL only"
            self.guided.start_attitude()
        self._att, self._att_us = sp, sp.timestamp_us
        return True, ""

    def takeoff(self, alt_above_home_m: float, t_us: int = 0) -> tuple[bool, str]:
        """NAV_TAKEOFF command: heli in GUIDED; wing in GUIDED or TAKEOFF."""
        s = self._status
        if not math.isfinite(alt_above_home_m) or alt_above_home_m <= 0:
            return False, f"takeoff altitude {alt_above_home_m} m must be positive"
        if s is None or not s.armed:
            return False, "takeoff needs the vehicle armed"
        allowed = (NavMode.GUIDED,) if self.heli else (NavMode.GUIDED, NavMode.TAKEOFF)
        if s.nav_mode not in allowed:
            return False, f"takeoff not possible in {s.mode_name}"
        if self.heli and s.landed_state not in (st.LANDED_ON_GROUND, st.LANDED_TAKEOFF):
            return False, "already flying"
        self._takeoff_alt = float(alt_above_home_m)
        if self._state is not None:
            self.climber.start(self._state, self._takeoff_alt)
        self.guided.start_takeoff()
        return True, ""

    def land(self, pos_ned_m=None) -> tuple[bool, str]:
        """Landing point (NAV_LAND's lat/lon; down ignored) for the LAND entry that follows, or
        at once when LAND is flying; None: where LAND starts. The helicopter flies there at its
        altitude first, then descends. A point not used by the next entry (another mode, a
        disarm) is forgotten."""
        if pos_ned_m is None:
            self._land_pt = None
            return True, ""
        pt = np.array(pos_ned_m, dtype=float).reshape(3)
        if not np.all(np.isfinite(pt[:2])):
            return False, "landing point needs a finite north and east"
        if math.hypot(pt[0], pt[1]) > self.p["NAV_GUID_MAX_M"]:
            return False, f"landing point {math.hypot(pt[0], pt[1]):.0f} m from home > NAV_GUID_MAX_M"
        self._land_pt = pt
        if self._armed and self._nav == NavMode.LAND and self._state is not None:
            self._plan_land(self._state)  # already landing: go to the new point
        return True, ""

    def _plan_land(self, state: VehicleState) -> None:
        """Start LAND on the stored point: over it first when it is away (helicopter), else descend."""
        pt, self._land_pt, self._land_approach = self._land_pt, None, None
        if self.heli and pt is not None and math.hypot(*(pt[:2] - state.pos_ned_m[:2])) > self.p["NAV_WP_RAD_M"]:
            self._land_approach = np.array([pt[0], pt[1], state.pos_ned_m[2]])
            self.lander.reset()  # an earlier landing's touchdown must not count during the approach
            self.f.reset(state)
        else:
            self.lander.start(state, pt)

    def speed_range_m_s(self) -> tuple[float, float]:
        """(lo, hi) of :meth:`change_speed`: horizontal m/s (heli), airspeed m/s (wing)."""
        return speed_range_m_s(self.p, self.heli)

    def change_speed(self, speed_m_s: float, t_us: int = 0) -> tuple[bool, str]:
        """DO_CHANGE_SPEED: horizontal speed (heli) or airspeed (wing); 0 or below: the default."""
        if not math.isfinite(speed_m_s):
            return False, "speed is not finite"
        if speed_m_s <= 0:
            self._speed = self.exec.speed = math.nan
            return True, ""
        lo, hi = self.speed_range_m_s()
        if not lo <= speed_m_s <= hi:
            return False, f"speed {speed_m_s:g} m/s outside [{lo:g}, {hi:g}]"
        self._speed = self.exec.speed = float(speed_m_s)
        return True, ""

    def start_mission(self, seq: int | None = None) -> tuple[bool, str]:
        """MISSION_START: restart at ``seq`` (default the first flown item); then request AUTO."""
        if len(self.mission) == 0:
            return False, "no mission loaded"
        if seq is not None and not 0 <= int(seq) < len(self.mission):
            return False, f"mission has no seq {seq}"
        self.exec.restart(seq)
        return True, ""

    def set_home(self, origin: GeoOrigin) -> None:
        """New home for converting mission items (the estimator's NED origin must follow)."""
        self.origin = origin
        self.exec.origin = origin

    # -- the tick --------------------------------------------------------------
    def update(self, t_us: int, state: VehicleState, status: CommanderStatus) -> NavOutput:
        """One navigator step after the commander's; returns the setpoints and mission events."""
        if not isinstance(state, VehicleState) or not isinstance(status, CommanderStatus):
            raise TypeError("Navigator.update needs a VehicleState and a CommanderStatus, got "
                            f"{type(state).__name__} and {type(status).__name__}")
        dt = 0.0 if self._t_us is None else (int(t_us) - self._t_us) * 1e-6
        dt = min(max(dt, 0.0), _MAX_DT_S)  # time jumps must not fling the reference
        last_tick_us = self._t_us
        self._t_us = int(t_us)
        self._status, self._state = status, state
        pos_ok = status.control_mode.position and bool(np.all(np.isfinite(state.pos_ned_m)))
        if not status.armed:
            self._armed = False
            self._land_pt = self._land_approach = None  # a landing point is for this flight only
            self.f.reset(state)
            self._capture_alt_heading(state)
            if status.custom_mode != self._mode or status.nav_mode == NavMode.MISSION:
                self._leave_mission_if(status)
            self._mode = status.custom_mode
            return self._output(t_us, self._disarmed(t_us, state), status)
        entered = (not self._armed or status.mode_entry_count != self._entry
                   or status.custom_mode != self._mode)
        if entered:
            self._leave_mission_if(status)
            self._armed, self._entry, self._mode = True, status.mode_entry_count, status.custom_mode
            if self._att is not None and last_tick_us is not None and self._att_us < last_tick_us:
                self._att = None  # sent for the previous mode: it does not carry over
            self._enter(t_us, state, status)
        if entered or status.nav_mode != self._nav:
            self._nav = status.nav_mode
            self.f.reset(state)
            self._capture_alt_heading(state)
        if not self.heli:
            self.f.roll_ff_rad = math.nan  # set by the flyer when it guides on position
        sp, att = self._run(t_us, dt, state, status, pos_ok)
        if not self.heli and math.isfinite(self.f.roll_ff_rad):
            # The wing's bank feed-forward rides on the attitude setpoint (see guidance).
            att = replace(att, roll_rad=self.f.roll_ff_rad)
        return self._output(t_us, (sp, att), status)

    # -- internals -------------------------------------------------------------
    def _ref_point(self) -> np.ndarray:
        if self.heli:
            return np.array(self.f.ref.pos)
        return np.array(self._state.pos_ned_m if self._state is not None else np.zeros(3), dtype=float)

    def _capture_alt_heading(self, state: VehicleState) -> None:
        if math.isfinite(float(state.pos_ned_m[2])):
            self._alt_down = float(state.pos_ned_m[2])
        if math.isfinite(float(state.euler_rad[2])):
            self._heading = float(state.euler_rad[2])

    def _leave_mission_if(self, status: CommanderStatus) -> None:
        if self._nav == NavMode.MISSION or self.exec.state == st.MISSION_ACTIVE:
            self.exec.pause()

    def _enter(self, t_us: int, state: VehicleState, status: CommanderStatus) -> None:
        spec_nav = status.nav_mode
        pos = np.array(state.pos_ned_m, dtype=float)
        self._hold_pt = self.f.stop_point(state) if np.all(np.isfinite(pos)) else None
        self.guided.enter(self._hold_pt)
        if status.mode_name != "LAND":
            self._land_pt = self._land_approach = None  # NAV_LAND's point was for a LAND entry
        if status.mode_name == "CIRCLE":
            r = self.p["NAV_CIRC_RAD_M"]
            d = self.p["NAV_CIRC_DIR"]
            yaw = float(state.euler_rad[2])
            # Heli: centre one radius ahead (ArduCopter); wing: beside, so it starts on the circle.
            ang = yaw if self.heli else yaw + (math.pi / 2 if d >= 0 else -math.pi / 2)
            self._hold_pt = pos + np.array([r * math.cos(ang), r * math.sin(ang), 0.0])
            self.f.reset(state)
            self.f.orbit_start(state, self._hold_pt, r, d)
        elif status.mode_name == "LAND":
            self._plan_land(state)
        elif status.mode_name == "RTL":
            self.returner.start(state)
        elif status.mode_name == "TAKEOFF":
            self.climber.start(state, self._takeoff_alt or self.p["NAV_TKOFF_ALT_M"])
            self._takeoff_alt = None
        elif spec_nav == NavMode.MISSION or status.mode_name == "AUTO":
            self.exec.enter(state)

    def _disarmed(self, t_us: int, state: VehicleState):
        if not self.heli:  # the wing glides on: hold heading and altitude at cruise airspeed
            return self.f.heading_alt(t_us, self._heading, self._alt_down), AttitudeSetpoint(t_us)
        sp = TrajectorySetpoint(t_us, np.array(state.pos_ned_m, dtype=float), np.zeros(3),
                                float(state.euler_rad[2]))
        return sp, AttitudeSetpoint(t_us)

    def _attitude_fresh(self, t_us: int) -> bool:
        """An attitude target came within NAV_GUID_TMO_S."""
        return self._att is not None and (t_us - self._att_us) * 1e-6 <= self.p["NAV_GUID_TMO_S"]

    def _attitude_sp(self, t_us: int) -> AttitudeSetpoint:
        return self._att if self._attitude_fresh(t_us) else AttitudeSetpoint(t_us)

    def _run(self, t_us: int, dt: float, state: VehicleState, status: CommanderStatus, pos_ok: bool):
        nav = status.nav_mode
        if nav == NavMode.ATTITUDE:
            return TrajectorySetpoint(t_us), self._attitude_sp(t_us)
        if nav in (NavMode.ALT_HOLD, NavMode.HEADING_ALT):
            att = self._attitude_sp(t_us)
            climb = att.climb_rate_m_s
            if not math.isfinite(climb) and math.isfinite(att.thrust) and self.heli:
                climb = _thrust_to_climb(att.thrust, self.p["NAV_CLIMB_M_S"])  # the ALT_HOLD stick
            if math.isfinite(climb):
                self._alt_down -= climb * dt
            if self.heli:
                sp = TrajectorySetpoint(t_us, np.array([math.nan, math.nan, self._alt_down]),
                                        np.array([math.nan, math.nan, 0.0]), self._heading)
                # The law flies ALT_HOLD attitude-only: it takes the stick's climb rate (0: hold).
                return sp, AttitudeSetpoint(t_us, att.roll_rad, att.pitch_rad, self._heading,
                                            climb_rate_m_s=climb if math.isfinite(climb) else 0.0)
            return self.f.heading_alt(t_us, self._heading, self._alt_down), AttitudeSetpoint(t_us)
        if nav == NavMode.GUIDED and self.guided.kind == "attitude":  # closes no position loop
            sp = self._guided(t_us, dt, state)  # (or, timed out, becomes a hold)
            if self.guided.kind == "attitude":
                return sp, self._guided_attitude(t_us)
        if not pos_ok and nav != NavMode.LAND:
            return self.f.heading_alt(t_us, self._heading, self._alt_down) if not self.heli else \
                TrajectorySetpoint(t_us, np.array([math.nan, math.nan, self._alt_down])), AttitudeSetpoint(t_us)
        if self._hold_pt is None and pos_ok:
            self._hold_pt = self.f.stop_point(state)  # position became valid after entry
        if self.guided.hold_pt is None:
            self.guided.hold_pt = self._hold_pt
        if nav == NavMode.HOLD:
            return self.f.hold(t_us, dt, state, self._hold_pt, self._speed), AttitudeSetpoint(t_us)
        if nav == NavMode.GUIDED:
            return self._guided(t_us, dt, state), AttitudeSetpoint(t_us)
        if nav == NavMode.CIRCLE:
            speed = self.p["NAV_CIRC_M_S"] if self.heli else self._speed
            return self.f.orbit(t_us, dt, state, speed), AttitudeSetpoint(t_us)
        if nav == NavMode.LAND:
            if self._land_approach is not None and not pos_ok:  # position lost on the way: land here
                self._land_approach = None
                self.lander.start(state, None)
            if self._land_approach is not None:
                if not self.f.reached(state, self._land_approach, self.p["NAV_WP_RAD_M"]):
                    return self.f.goto(t_us, dt, state, self._land_approach, self._speed), AttitudeSetpoint(t_us)
                pt, self._land_approach = self._land_approach, None
                self.lander.start(state, pt)
            return self.lander.step(t_us, dt, state, pos_ok)
        if nav == NavMode.RTL:
            return self.returner.step(t_us, dt, state, pos_ok)
        if nav == NavMode.TAKEOFF:
            return self.climber.step(t_us, dt, state), AttitudeSetpoint(t_us)
        return self.exec.step(t_us, dt, state, pos_ok)

    def _guided_attitude(self, t_us: int) -> AttitudeSetpoint:
        """The guided attitude target, its thrust as a climb rate (about 0.5 or NaN: hold the altitude)."""
        a = self._att
        climb = _thrust_to_climb(a.thrust, self.p["NAV_CLIMB_M_S"]) if math.isfinite(a.thrust) else math.nan
        return AttitudeSetpoint(t_us, a.roll_rad, a.pitch_rad, a.yaw_rad, a.yaw_rate_rad_s,
                                climb_rate_m_s=climb)

    def _guided(self, t_us: int, dt: float, state: VehicleState) -> TrajectorySetpoint:
        return self.guided.step(t_us, dt, state, self._attitude_fresh(t_us), self._speed)

    def _output(self, t_us: int, sp_att, status: CommanderStatus) -> NavOutput:
        sp, att = sp_att
        nav = status.nav_mode if status.armed else None
        mission = nav == NavMode.MISSION
        landing = status.armed and (
            nav == NavMode.LAND
            or (nav == NavMode.RTL and self.returner.phase == Returner.LAND)
            or (mission and self.exec.landing))
        landed = landing and self.lander.landed and self._land_approach is None
        climbing = (nav == NavMode.TAKEOFF or (nav == NavMode.GUIDED and self.guided.kind == "takeoff")
                    or (mission and self.exec.taking_off))
        taking_off = bool(status.armed and climbing and not self.climber.complete)
        done, self.climber.just_completed = self.climber.just_completed, False
        mode_req, self.exec.mode_request = (self.exec.mode_request if mission else None), None
        return NavOutput(
            trajectory=sp, attitude=att, mission_seq=self.exec.current_seq,
            mission_state=self.exec.mission_state(), reached=tuple(self.exec.reached) if mission else (),
            landed=bool(landed), landing=bool(landing and not landed), taking_off=taking_off,
            takeoff_complete=done, mode_request=mode_req,
            attitude_control=bool(nav == NavMode.GUIDED and self.guided.kind == "attitude"))
