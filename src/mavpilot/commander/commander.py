"""The commander: flight mode, arming, pre-arm checks, landed state and failsafes.

It reads the estimator's :class:`VehicleState`, the navigator's previous
:class:`NavStatus` and the ground-station link, and publishes one
:class:`CommanderStatus` per tick: the selected mode, the loops the law
must close (:class:`ControlMode`) and what the navigator must do
(:class:`NavMode`). No MAVLink here: the MAVLink layer turns
DO_SET_MODE / ARM_DISARM into :meth:`Commander.request_mode` /
:meth:`Commander.request_arm` and sends :meth:`pop_messages` as STATUSTEXT.

Result codes (MAV_RESULT), chosen and documented:

* unknown mode number, or a mode marked unavailable in the table: ``DENIED``
  (the value itself is invalid for this vehicle);
* a valid mode whose preconditions fail (no position estimate): ``FAILED``,
  as ArduPilot answers a refused mode change;
* arming refused by a pre-arm check, or disarming in the air without force:
  ``FAILED`` with the reasons as STATUSTEXT ``PreArm: ...``.

Failsafes (every action a parameter, every timer in simulation time):
GPS loss degrades the loops (heli: attitude + baro altitude; wing: heading +
altitude) and resumes the mode after ``FS_GPS_RESUME_S`` of valid position;
ground-station loss (rule in :mod:`mavpilot.commander.failsafe`), low battery
and geofence breach switch to RTL or LAND. Auto-disarm happens
``DISARM_DELAY_S`` after touchdown, only after the vehicle has flown since
arming, so a slow ground station (wall-clock delays at 100x) is not
disarmed between "arm" and "takeoff".
"""

from __future__ import annotations

import math

from mavpilot.commander import status as st
from mavpilot.commander.failsafe import BatteryMonitor, GcsLinkMonitor, fence_breach
from mavpilot.commander.modes import ModeSpec, ModeTable
from mavpilot.commander.prearm import prearm_failures, state_is_finite
from mavpilot.params import ParamDef, ParamStore
from mavpilot.topics import ControlMode, VehicleState

_ACT_RTL = 1
_ACT_LAND = 2


def param_defs(kind: str) -> list[ParamDef]:
    """The commander's parameters for ``kind`` ("helicopter" or "fixed_wing")."""
    heli = kind == "helicopter"
    if kind not in ("helicopter", "fixed_wing"):
        raise ValueError(f"vehicle kind {kind!r} is not helicopter or fixed_wing")
    act_max = 2.0 if heli else 1.0
    act_doc = "0 report only, 1 RTL" + (", 2 LAND" if heli else "")
    gcs_doc = "GCS link loss action: 0 off, 1 RTL" + (", 2 LAND" if heli else "")
    defs = [
        ParamDef("INIT_MODE", 5.0 if heli else 12.0, 0, 25, "",
                 "mode number selected at start (LOITER: safe when a GCS is slow at high speed-up)"),
        ParamDef("ARM_TILT_DEG", 30.0 if heli else 60.0, 0, 90, "deg",
                 "largest roll/pitch at which arming is allowed; 0 disables"),
        ParamDef("DISARM_DELAY_S", 2.0, 0, 60, "s", "auto-disarm this long after touchdown; 0 disables"),
        ParamDef("LANDED_ALT_M", 1.0, 0.1, 10, "m",
                 "below this height above home with little vertical speed a disarmed vehicle is on the ground"),
        ParamDef("CRASH_TILT_DEG", 60.0 if heli else 0.0, 0, 180, "deg",
                 "armed tilt beyond this for CRASH_TIME_S disarms (crash); 0 disables"),
        ParamDef("CRASH_TIME_S", 1.0, 0.1, 10, "s", "how long the crash tilt must last"),
        ParamDef("FS_GPS_RESUME_S", 1.0, 0, 60, "s", "position must be valid this long before a mode resumes"),
        ParamDef("FS_GCS_ENABLE", 1.0, 0, act_max, "", gcs_doc),
        ParamDef("FS_GCS_TIMEOUT_S", 5.0, 1, 120, "s", "GCS link-loss timeout at a 1 Hz sim-time heartbeat"),
        ParamDef("FS_GCS_MISSED", 5.0, 2, 50, "",
                 "heartbeat periods (measured in sim time) without GCS traffic that count as lost"),
        ParamDef("FS_BATT_ACT", 1.0, 0, act_max, "", "low battery action: " + act_doc),
        ParamDef("BATT_LOW_VOLT", 0.0, 0, 100, "V", "low-battery voltage; 0 disables"),
        ParamDef("BATT_LOW_PCT", 20.0, 0, 100, "%", "low-battery remaining capacity; 0 disables"),
        ParamDef("BATT_LOW_TIME_S", 5.0, 0, 60, "s", "battery must be low this long to trigger"),
        ParamDef("FENCE_ENABLE", 0.0, 0, 1, "", "cylinder geofence about home: 0 off, 1 on"),
        ParamDef("FENCE_ACTION", 1.0, 0, act_max, "", "fence breach action: " + act_doc),
        ParamDef("FENCE_RADIUS_M", 300.0 if heli else 2000.0, 0, 1e5, "m", "fence radius; 0 no limit"),
        ParamDef("FENCE_ALT_MAX_M", 100.0 if heli else 300.0, 0, 1e4, "m", "fence ceiling above home; 0 no limit"),
    ]
    if heli:
        defs.append(ParamDef("FS_GPS_ACT", 0.0, 0, 1, "",
                             "GPS loss: 0 attitude + baro hold and resume, 1 hold then LAND"))
    return defs


class Commander:
    """Modes, arming and failsafes for one vehicle.

    Parameters
    ----------
    kind : str
        "helicopter" or "fixed_wing".
    params : ParamStore
        Must hold :func:`param_defs` (declared here if missing).
    """

    def __init__(self, kind: str, params: ParamStore) -> None:
        self.modes = ModeTable(kind)
        self.kind = kind
        self.params = params
        params.declare(param_defs(kind))
        init = self.modes.get(int(params["INIT_MODE"]))
        if init is None or not init.available:
            raise ValueError(f"INIT_MODE {params['INIT_MODE']:g} is not a usable {kind} mode")
        self._spec: ModeSpec = init
        self._entry_count = 0
        self.armed = False
        self._state: VehicleState | None = None
        self._messages: list[tuple[int, str]] = []
        self._landed_state = st.LANDED_UNDEFINED
        self._has_flown = False
        self._landed_since_us: int | None = None
        self._gps_fallback = False
        self._nav = st.NavStatus()  # the navigator's previous tick
        self._gps_good_since_us: int | None = None
        self._gps_announced = False
        self._gcs = GcsLinkMonitor()
        self._gcs_acted = False
        self._battery = BatteryMonitor()
        self._battery_in: st.BatteryStatus | None = None
        self._batt_acted = False
        self._fence_reason = ""
        self._crash_since_us: int | None = None
        self._crashed = False
        self._prearm: tuple[str, ...] = ()
        self._t_us = 0
        self._finite = False

    @classmethod
    def param_defs(cls, kind: str) -> list[ParamDef]:
        return param_defs(kind)

    # -- requests from the MAVLink layer --------------------------------
    @property
    def mode(self) -> ModeSpec:
        return self._spec

    def request_mode(self, custom_mode: int, t_us: int) -> tuple[int, str]:
        """DO_SET_MODE / SET_MODE. Returns (MAV_RESULT, reason)."""
        try:
            number = int(custom_mode)
        except (TypeError, ValueError, OverflowError):
            return st.MAV_RESULT_DENIED, f"mode {custom_mode!r} is not a number"
        spec = self.modes.get(number)
        if spec is None:
            return st.MAV_RESULT_DENIED, f"{self.kind} has no mode {number}"
        if not spec.available:
            return st.MAV_RESULT_DENIED, spec.unavailable_reason
        if spec is self._spec:
            return st.MAV_RESULT_ACCEPTED, ""
        if spec.needs_position and not self._position_ok():
            return st.MAV_RESULT_FAILED, f"{spec.name} needs a position estimate"
        self._enter(spec)
        return st.MAV_RESULT_ACCEPTED, ""

    def request_named_mode(self, name: str, t_us: int) -> tuple[int, str]:
        """Convenience for NAV_LAND / NAV_RETURN_TO_LAUNCH commands: mode by name."""
        try:
            number = self.modes.number(name)
        except KeyError as exc:
            return st.MAV_RESULT_DENIED, str(exc)
        return self.request_mode(number, t_us)

    def request_arm(self, arm: bool, force: bool, t_us: int) -> tuple[int, str]:
        """ARM_DISARM. ``force`` (param2 21196) skips pre-arm and in-air checks."""
        if arm:
            if self.armed:
                return st.MAV_RESULT_ACCEPTED, ""
            failures = self._compute_prearm()
            if failures and not force:
                for why in failures:
                    self._say(st.SEV_CRITICAL, f"PreArm: {why}")
                return st.MAV_RESULT_FAILED, "; ".join(failures)
            self._arm(True, "forced" if force and failures else "")
            return st.MAV_RESULT_ACCEPTED, ""
        if not self.armed:
            return st.MAV_RESULT_ACCEPTED, ""
        if not force and self._landed_state not in (st.LANDED_ON_GROUND, st.LANDED_UNDEFINED):
            why = "disarm refused: in the air (force with 21196)"
            self._say(st.SEV_WARNING, why)
            return st.MAV_RESULT_FAILED, why
        self._arm(False, "")
        return st.MAV_RESULT_ACCEPTED, ""

    def set_battery(self, battery: st.BatteryStatus | None) -> None:
        """Latest battery reading (optional input; None = no monitor)."""
        self._battery_in = battery

    def pop_messages(self) -> list[tuple[int, str]]:
        """Announcements since the last call, as (MAV_SEVERITY, text)."""
        out, self._messages = self._messages, []
        return out

    # -- the tick --------------------------------------------------------
    def update(self, t_us: int, state: VehicleState, nav: st.NavStatus | None = None,
               link: st.GcsLinkStatus | None = None) -> st.CommanderStatus:
        """One commander step; ``nav`` is the navigator's previous tick."""
        if not isinstance(state, VehicleState):
            raise TypeError(f"state must be a VehicleState, got {type(state).__name__}")
        nav = nav or st.NavStatus()
        self._nav = nav
        self._t_us = int(t_us)
        self._state = state
        p = self.params
        finite = state_is_finite(state)
        self._update_landed(state, nav, finite)
        self._finite = finite
        self._update_crash(state)
        self._update_gps(state)
        # Ground-station link
        gcs_lost = self._gcs.update(t_us, link, p["FS_GCS_TIMEOUT_S"], p["FS_GCS_MISSED"])
        if gcs_lost and self.armed and not self._gcs_acted:
            self._gcs_acted = True
            tmo = self._gcs.timeout_s(p["FS_GCS_TIMEOUT_S"], p["FS_GCS_MISSED"])
            self._failsafe("GCS", int(p["FS_GCS_ENABLE"]), f"no GCS for {tmo:.0f} s")
        elif not gcs_lost and self._gcs_acted:
            self._gcs_acted = False
            self._say(st.SEV_NOTICE, "GCS link regained")
        # Battery
        low = self._battery.update(t_us, self._battery_in, p["BATT_LOW_VOLT"],
                                   p["BATT_LOW_PCT"] * 0.01, p["BATT_LOW_TIME_S"])
        if low and self.armed and not self._batt_acted:
            self._batt_acted = True
            self._failsafe("Battery", int(p["FS_BATT_ACT"]), self._battery.reason)
        # Geofence (needs a position to judge)
        reason = ""
        if p["FENCE_ENABLE"] >= 1 and state.position_valid and finite:
            reason = fence_breach(state.pos_ned_m, p["FENCE_RADIUS_M"], p["FENCE_ALT_MAX_M"])
        if reason and not self._fence_reason and self.armed:
            self._failsafe("Fence", int(p["FENCE_ACTION"]), reason)
        self._fence_reason = reason
        self._prearm = self._compute_prearm()
        return self._status(state)

    # -- internals ---------------------------------------------------------
    def _say(self, severity: int, text: str) -> None:
        self._messages.append((severity, text[:50]))  # STATUSTEXT holds 50 chars

    def _position_ok(self) -> bool:
        s = self._state
        return s is not None and s.position_valid and self._finite

    def _enter(self, spec: ModeSpec) -> None:
        self._spec = spec
        self._entry_count += 1

    def _arm(self, arm: bool, note: str) -> None:
        self.armed = arm
        self._has_flown = False
        self._landed_since_us = None
        if arm:
            self._gcs_acted = self._gcs.lost  # a link already lost does not fire at arming
            self._batt_acted = False
        self._say(st.SEV_INFO, ("Armed" if arm else "Disarmed") + (f" ({note})" if note else ""))

    def _failsafe(self, name: str, action: int, why: str) -> None:
        """Announce a failsafe and apply its action (0 report, 1 RTL, 2 LAND)."""
        if not self.armed:
            return
        on_ground = self._landed_state == st.LANDED_ON_GROUND
        if on_ground and action:
            self._say(st.SEV_CRITICAL, f"{name} failsafe: {why}: disarming")
            self._arm(False, "failsafe")
            return
        target = {_ACT_RTL: "RTL", _ACT_LAND: "LAND"}.get(action)
        if target == "RTL" and self.kind == "helicopter" and not self._position_ok():
            target = "LAND"  # cannot fly home without a position: land here
        if target is not None:
            current = self._spec.name
            if current == "LAND" or current == target:
                target = None  # never trade a landing for a return
        text = f"{name} failsafe: {why}"
        if target is not None:
            self._enter(self.modes.by_name(target))
            text += f": {target}"
        self._say(st.SEV_CRITICAL, text)

    def _update_landed(self, state: VehicleState, nav: st.NavStatus, finite: bool) -> None:
        p = self.params
        alt_m = -float(state.pos_ned_m[2]) if finite else math.nan
        slow = finite and abs(float(state.vel_ned_m_s[2])) < 0.5
        near_ground = state.on_ground or (slow and alt_m < p["LANDED_ALT_M"])
        touched = state.on_ground or nav.landed
        ls = self._landed_state
        # Baro drift moves a grounded vehicle's altitude estimate by a metre or so: leaving
        # ON_GROUND without a takeoff needs three times LANDED_ALT_M (hysteresis).
        lift_off_m = 3.0 * p["LANDED_ALT_M"]
        if not self.armed:
            if ls == st.LANDED_ON_GROUND:
                left = finite and (alt_m > lift_off_m or not slow)
                ls = st.LANDED_IN_AIR if left else st.LANDED_ON_GROUND
            else:
                ls = st.LANDED_ON_GROUND if near_ground else st.LANDED_IN_AIR
        elif ls in (st.LANDED_ON_GROUND, st.LANDED_UNDEFINED):
            if nav.taking_off:
                ls = st.LANDED_TAKEOFF
            elif not state.on_ground and not nav.landed and alt_m > lift_off_m:
                ls = st.LANDED_IN_AIR
            elif ls == st.LANDED_UNDEFINED:
                ls = st.LANDED_ON_GROUND if near_ground else st.LANDED_IN_AIR
        elif ls == st.LANDED_TAKEOFF:
            if not nav.taking_off:
                ls = st.LANDED_IN_AIR
        elif touched:
            ls = st.LANDED_ON_GROUND
        elif ls == st.LANDED_IN_AIR and nav.landing:
            ls = st.LANDED_LANDING
        elif ls == st.LANDED_LANDING and not nav.landing:
            ls = st.LANDED_IN_AIR
        self._landed_state = ls
        if not self.armed:
            return
        if ls in (st.LANDED_TAKEOFF, st.LANDED_IN_AIR, st.LANDED_LANDING):
            self._has_flown = True
            self._landed_since_us = None
        elif ls == st.LANDED_ON_GROUND and self._has_flown:
            if self._landed_since_us is None:
                self._landed_since_us = self._t_us
            delay = p["DISARM_DELAY_S"]
            if delay > 0 and (self._t_us - self._landed_since_us) * 1e-6 >= delay:
                self._arm(False, "landed")

    def _update_crash(self, state: VehicleState) -> None:
        p = self.params
        limit = p["CRASH_TILT_DEG"]
        e = state.euler_rad
        roll, pitch = float(e[0]), float(e[1])
        tilt = math.degrees(max(abs(roll), abs(pitch))) if math.isfinite(roll + pitch) else 0.0
        if self._crashed and not self.armed and tilt < max(p["ARM_TILT_DEG"], 1.0):
            self._crashed = False
        if limit <= 0 or not self.armed or tilt <= limit:
            self._crash_since_us = None
            return
        if self._crash_since_us is None:
            self._crash_since_us = self._t_us
        if (self._t_us - self._crash_since_us) * 1e-6 >= p["CRASH_TIME_S"]:
            self._crashed = True
            self._say(st.SEV_EMERGENCY, f"Crash: tilt {tilt:.0f} deg: disarming")
            self._arm(False, "crash")

    def _update_gps(self, state: VehicleState) -> None:
        spec = self._spec
        uses_position = spec.position or spec.velocity
        pos_ok = state.position_valid and self._finite
        if not uses_position:
            self._gps_fallback = False
            self._gps_good_since_us = None
            return
        if not pos_ok:
            self._gps_good_since_us = None
            if not self._gps_fallback:
                self._gps_fallback = True
                if self.armed:
                    self._gps_announced = True
                    self._say(st.SEV_CRITICAL, "GPS lost: " + (
                        "attitude + baro altitude hold" if self.kind == "helicopter"
                        else "heading + altitude hold"))
                    if self.kind == "helicopter" and self.params["FS_GPS_ACT"] >= 1 \
                            and spec.name != "LAND" and self._landed_state != st.LANDED_ON_GROUND:
                        self._enter(self.modes.by_name("LAND"))
                        self._say(st.SEV_CRITICAL, "GPS failsafe: LAND")
            return
        if not self._gps_fallback:
            return
        if self._gps_good_since_us is None:
            self._gps_good_since_us = self._t_us
        if (self._t_us - self._gps_good_since_us) * 1e-6 >= self.params["FS_GPS_RESUME_S"]:
            self._gps_fallback = False
            if self._gps_announced:
                self._gps_announced = False
                self._say(st.SEV_NOTICE, f"GPS restored: resuming {self._spec.name}")

    def _compute_prearm(self) -> tuple[str, ...]:
        failures = prearm_failures(self._state, self._spec, self.params["ARM_TILT_DEG"],
                                   self._crashed, self._battery.low, self._fence_reason)
        if self._gps_fallback and self._spec.needs_position and not failures:
            # Position is back but not yet steady for FS_GPS_RESUME_S (e.g. just after boot).
            failures = failures + (f"{self._spec.name}: waiting for a steady position estimate",)
        return failures

    def _status(self, state: VehicleState) -> st.CommanderStatus:
        spec = self._spec
        if self._gps_fallback:
            alt_ok = state.altitude_valid and math.isfinite(float(state.pos_ned_m[2]))
            nav = spec.gps_loss_nav or st.NavMode.ALT_HOLD
            if nav == st.NavMode.ALT_HOLD and not alt_ok:
                nav = st.NavMode.ATTITUDE
            cm = ControlMode(self._t_us, self.armed, True, False, False, alt_ok)
        elif self._nav.attitude_control and spec.nav == st.NavMode.GUIDED:
            # ArduCopter's guided angle control: the attitude loops fly the target, the
            # collective holds the climb rate it asks (baro altitude).
            nav = spec.nav
            alt_ok = state.altitude_valid and math.isfinite(float(state.pos_ned_m[2]))
            cm = ControlMode(self._t_us, self.armed, True, False, False, alt_ok)
        else:
            nav = spec.nav
            cm = ControlMode(self._t_us, self.armed, spec.attitude, spec.velocity,
                             spec.position, spec.altitude)
        fs = set()
        if self._gps_fallback:
            fs.add(st.FS_GPS)
        if self._gcs.lost and self.armed:
            fs.add(st.FS_GCS)
        if self._battery.low:
            fs.add(st.FS_BATTERY)
        if self._fence_reason:
            fs.add(st.FS_FENCE)
        if self._crashed:
            fs.add(st.FS_CRASH)
        return st.CommanderStatus(
            timestamp_us=self._t_us, armed=self.armed, custom_mode=spec.number,
            mode_name=spec.name, control_mode=cm, nav_mode=nav,
            landed_state=self._landed_state, failsafes=frozenset(fs),
            prearm_ok=not self._prearm, prearm_failures=self._prearm,
            mode_entry_count=self._entry_count)
