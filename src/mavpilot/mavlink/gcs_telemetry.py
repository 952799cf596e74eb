"""Telemetry a ground station shows, built on demand from the autopilot's topics.

:class:`Telemetry` turns a message name (as the stream tables schedule
them) into a pymavlink message from the autopilot's latest typed values:
the estimator's VehicleState, the commander's status, the navigator's
output, the last GPS fix, the actuator commands and, in SITL, the plant's
truth (HIL_STATE_QUATERNION relayed as SIM_STATE). It only reads those
values; it never changes the autopilot.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot import __version__
from mavpilot.mavlink import mission_service as ms_svc
from mavpilot.mavlink import telemetry as tm

_M = mavlink2
_SENSORS_COMMON = (tm.SENSOR_GYRO | tm.SENSOR_ACCEL | tm.SENSOR_MAG | tm.SENSOR_BARO | tm.SENSOR_GPS
                   | tm.SENSOR_RATE_CONTROL | tm.SENSOR_ATTITUDE_CONTROL | tm.SENSOR_YAW_CONTROL
                   | tm.SENSOR_ALT_CONTROL | tm.SENSOR_XY_CONTROL | tm.SENSOR_MOTORS | tm.SENSOR_AHRS)


def _version_word() -> int:
    major, minor, patch = (int(x) for x in (__version__.split(".") + ["0", "0"])[:3])
    return tm.sw_version(major, minor, patch)


class Telemetry:
    """Builds telemetry messages for one autopilot. ``truth`` is set by the SITL link."""

    def __init__(self, autopilot, sysid: int = 1) -> None:
        self.ap = autopilot
        self.sysid = sysid
        self.truth = None  # latest HIL_STATE_QUATERNION from the plant (SITL only)
        lo, hi = autopilot.vehicle.actuator_limits()
        self._ch_min, self._ch_max = lo.tolist(), hi.tolist()
        self._present = _SENSORS_COMMON | (tm.SENSOR_PITOT if autopilot.kind == "fixed_wing" else 0)
        self._throttle_ch = 2  # collective (heli) / throttle (wing)
        self._builders = {
            "HEARTBEAT": self.heartbeat,
            "SYS_STATUS": self._sys_status,
            "ATTITUDE": lambda: tm.attitude(self.ap.state),
            "ATTITUDE_QUATERNION": lambda: tm.attitude_quaternion(self.ap.state),
            "GLOBAL_POSITION_INT": lambda: tm.global_position_int(self.ap.state, self.ap.home),
            "LOCAL_POSITION_NED": lambda: tm.local_position_ned(self.ap.state),
            "GPS_RAW_INT": self._gps_raw,
            "VFR_HUD": self._vfr_hud,
            "EXTENDED_SYS_STATE": lambda: tm.extended_sys_state(self.ap.status.landed_state),
            "HOME_POSITION": lambda: tm.home_position(self.ap.home, self.ap.state.timestamp_us),
            "BATTERY_STATUS": self._battery,
            "SERVO_OUTPUT_RAW": lambda: tm.servo_output_raw(self.ap.controls, self._ch_min, self._ch_max),
            "MISSION_CURRENT": self.mission_current,
            "SIM_STATE": self._sim_state,
            "AUTOPILOT_VERSION": lambda: tm.autopilot_version(_version_word(), uid=self.sysid),
            "SYSTEM_TIME": self._system_time,
        }

    def build(self, name: str):
        """The message ``name`` now, or None if it cannot be produced yet (no data)."""
        fn = self._builders.get(name)
        if fn is None or self.ap.state is None or self.ap.status is None:
            return None
        return fn()

    # -- builders ------------------------------------------------------------
    def heartbeat(self):
        st = self.ap.status
        if st is None:
            return tm.heartbeat(self.ap.kind, 0, False, _M.MAV_STATE_BOOT)
        if st.failsafes:
            system_status = _M.MAV_STATE_CRITICAL
        else:
            system_status = _M.MAV_STATE_ACTIVE if st.armed else _M.MAV_STATE_STANDBY
        return tm.heartbeat(self.ap.kind, st.custom_mode, st.armed, system_status)

    def _sys_status(self):
        s, st = self.ap.state, self.ap.status
        health = self._present
        if not s.attitude_valid:
            health &= ~(tm.SENSOR_AHRS | tm.SENSOR_GYRO | tm.SENSOR_ACCEL)
        if not s.position_valid:
            health &= ~(tm.SENSOR_GPS | tm.SENSOR_XY_CONTROL)
        if not s.altitude_valid:
            health &= ~tm.SENSOR_BARO
        if "fence" in st.failsafes:
            health &= ~tm.SENSOR_GEOFENCE
        batt = getattr(self.ap, "battery", None)
        volts = batt.voltage_v if batt is not None else math.nan
        pct = batt.remaining_frac * 100.0 if batt is not None else math.nan
        amps = getattr(self.ap, "battery_current_a", math.nan) if batt is not None else math.nan
        present = self._present | (tm.SENSOR_BATTERY if batt is not None else 0)
        if batt is not None and "battery" not in st.failsafes:
            health |= tm.SENSOR_BATTERY
        if "fence" in st.failsafes or self._fence_on():
            present |= tm.SENSOR_GEOFENCE
            if "fence" not in st.failsafes:
                health |= tm.SENSOR_GEOFENCE
        return tm.sys_status(present, present, health, prearm_ok=st.prearm_ok,
                             voltage_v=volts, current_a=amps, remaining_pct=pct)

    def _fence_on(self) -> bool:
        params = getattr(self.ap, "params", None)
        try:
            return params is not None and params["FENCE_ENABLE"] >= 1
        except KeyError:
            return False

    def _gps_raw(self):
        gps = self.ap.last_gps
        return tm.gps_raw_int(gps) if gps is not None else None

    def _vfr_hud(self):
        c = self.ap.controls.controls
        thr = float(c[self._throttle_ch]) if c.size > self._throttle_ch else 0.0
        if self.ap.kind == "helicopter":
            thr = 0.5 * (thr + 1.0)  # collective -1..1 shown as 0..100 %
        return tm.vfr_hud(self.ap.state, self.ap.home, 100.0 * thr)

    def _battery(self):
        batt = getattr(self.ap, "battery", None)
        if batt is None:
            return None
        return tm.battery_status(batt.voltage_v, batt.remaining_frac * 100.0,
                                 current_a=getattr(self.ap, "battery_current_a", math.nan))

    def mission_current(self):
        nav = self.ap.nav
        mission = self.ap.mission
        n = len(mission)
        total = ms_svc.UINT16_MAX if n == 0 else n - mission.first_flown_seq()
        # mission_mode (common.xml MISSION_CURRENT): 1 flying it (AUTO), 2 suspended
        # (a mission is stored, another mode flies), 0 no mission.
        in_auto = self.ap.status is not None and self.ap.status.mode_name == "AUTO"
        seq = nav.mission_seq if nav is not None else mission.current_seq  # what AUTO flies next
        state = nav.mission_state if nav is not None else 0
        mode = 0 if n == 0 else (1 if in_auto else 2)
        return ms_svc.mission_current_msg(seq, total, state, mode)

    def _sim_state(self):
        t = self.truth
        if t is None:
            return None
        q = list(t.attitude_quaternion)
        w, x, y, z = q
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        accel = np.array((t.xacc, t.yacc, t.zacc)) * (9.80665 / 1000.0)
        return tm.sim_state(q, (roll, pitch, yaw), accel, (t.rollspeed, t.pitchspeed, t.yawspeed),
                            t.lat * 1e-7, t.lon * 1e-7, t.alt * 1e-3,
                            (t.vx * 0.01, t.vy * 0.01, t.vz * 0.01))

    def _system_time(self):
        t_us = self.ap.state.timestamp_us
        return _M.MAVLink_system_time_message(0, int(t_us // 1000) & 0xFFFFFFFF)
