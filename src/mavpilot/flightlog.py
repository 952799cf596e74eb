"""The autopilot's flight log: every control tick, in .tlog format.

One file format for everything the offline tools read: the flight log is a
.tlog (8-byte big-endian microsecond timestamp + one raw MAVLink 2 packet
per record, see :mod:`mavpilot.mavlink.tlog`), so ``mavpilot sysid``,
pymavlink's ``mavutil`` and ``mavlogdump`` read it exactly as they read a
ground station's telemetry log. Unlike the ground-station log it holds
every tick at the control rate, not the decimated telemetry streams.

Per logged tick (messages packed by pymavlink, never by hand):

* ATTITUDE (time_boot_ms, roll/pitch/yaw rad, body rates rad/s),
* LOCAL_POSITION_NED (position m, velocity m/s, NED about home),
* ACTUATOR_OUTPUT_STATUS (time_usec, ``active`` = number of channels,
  ``actuator[32]`` = the normalised actuator commands, vehicle-file order),
* HIGHRES_IMU (the raw sensor sample the tick ran on: gyro rad/s, accel
  m/s^2, mag gauss, baro altitude m and its ISA pressure) when ``sensor`` is
  given: identification wants the gyro itself, not the estimator's
  bias-corrected rates (the bias estimate wanders with the manoeuvre),
* VFR_HUD (airspeed m/s, ground speed, heading deg, throttle %, alt m MSL,
  climb m/s), every ``slow_every`` logged ticks,
* NAMED_VALUE_FLOAT ``SID_INJ`` (the injected value, normalised) and
  ``SID_CHAN`` (its channel index) while an excitation runs,
* SIM_STATE (the simulator's truth) when ``truth`` is given (SITL only),
  every ``slow_every`` logged ticks.

Message times are the simulation time since boot (``t_us``); record
timestamps are simulation time plus :data:`~mavpilot.mavlink.tlog.TLOG_EPOCH_US`.

Durability: the writer flushes to the OS at least every ``flush_every_s``
of *simulation* time (default 1 s) so a SIGKILLed autopilot loses at most
the last second of simulated flight (10 ms of wall time at 100x). No fsync.

Cost, measured on the development machine (pymavlink packing in Python,
fastcrc present): about 32 us per tick for ATTITUDE, LOCAL_POSITION_NED,
ACTUATOR_OUTPUT_STATUS and VFR_HUD, about 46 us with the two SID values
(HIGHRES_IMU, when the sample is passed, adds one message more).
``decimation`` logs every n-th tick, ``slow_every`` thins VFR_HUD/SIM_STATE.
"""

from __future__ import annotations

import math
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.tlog import TLOG_EPOCH_US, TlogWriter

N_ACTUATORS = 32


class _Sink:
    """File-like object pymavlink's MAVLink(file=...) needs; we never call send()."""

    def write(self, _buf) -> None:  # pragma: no cover - never used
        pass


class FlightLogWriter:
    """Full-rate flight log writer (see module docstring).

    Parameters
    ----------
    path : str or Path
        .tlog file to create (truncated if it exists).
    source_system : int
        MAVLink system id stamped on every packet.
    flush_every_s : float
        Flush interval in simulation seconds (> 0).
    decimation : int
        Log every n-th call of :meth:`log_tick` (1 = every tick).
    slow_every : int
        VFR_HUD and SIM_STATE every n-th logged tick.
    throttle_channel : int or None
        Actuator index shown as VFR_HUD throttle; its ``throttle_range``
        (lo, hi) maps to 0..100 %. None logs 0.
    home : GeoOrigin or None
        Home, for MSL altitude and SIM_STATE lat/lon (None: altitude above
        home, lat/lon 0).
    """

    def __init__(self, path: str | Path, source_system: int = 1, flush_every_s: float = 1.0, *,
                 decimation: int = 1, slow_every: int = 1, throttle_channel: int | None = None,
                 throttle_range: tuple[float, float] = (0.0, 1.0), home=None) -> None:
        if not (flush_every_s > 0 and math.isfinite(flush_every_s)):
            raise ValueError(f"flush_every_s = {flush_every_s} must be positive")
        if int(decimation) < 1 or int(slow_every) < 1:
            raise ValueError("decimation and slow_every must be >= 1")
        if not 1 <= int(source_system) <= 255:
            raise ValueError(f"source_system = {source_system} outside 1..255")
        self._t_us = 0
        self._tlog = TlogWriter(path, lambda: self._t_us, epoch_us=TLOG_EPOCH_US,
                                flush_every_msgs=1 << 30, flush_bytes=1 << 30,
                                flush_interval_us=int(flush_every_s * 1e6))
        self.path = self._tlog.path
        self._mav = mavlink2.MAVLink(_Sink(), srcSystem=int(source_system), srcComponent=1)
        self._decim = int(decimation)
        self._slow = int(slow_every)
        self._n_calls = 0
        self._n_logged = 0
        self._thr_ch = throttle_channel
        self._thr_lo, self._thr_hi = (float(throttle_range[0]), float(throttle_range[1]))
        self._home = home
        self._alt0 = float(home.alt_m) if home is not None else 0.0
        self._last_t_us: int | None = None

    @property
    def n_ticks(self) -> int:
        """Ticks written so far."""
        return self._n_logged

    def _put(self, msg) -> None:
        self._tlog.write(msg.pack(self._mav))

    def log_tick(self, t_us: int, state, controls, injection: tuple[int, float] | None = None,
                 truth=None, sensor=None) -> None:
        """Log one control tick.

        Parameters
        ----------
        t_us : int
            Simulation time since boot, us (non-decreasing).
        state : VehicleState
            Estimator output (euler_rad, rate_body_rad_s, vel_ned_m_s, pos_ned_m, airspeed_m_s).
        controls : ActuatorControls
            Normalised actuator commands actually sent (after the injection).
        injection : (channel, value) or None
            The excitation added this tick, if any.
        truth : TruthState-like or None
            Simulator truth (euler_rad, quat_wxyz, rate_body_rad_s,
            accel_body_m_s2, vel_ned_m_s, pos_ned_m).
        sensor : SensorSample or None
            The sample the tick ran on (logged as HIGHRES_IMU).
        """
        t_us = int(t_us)
        if self._last_t_us is not None and t_us < self._last_t_us:
            raise ValueError(f"flight log time went backwards: {t_us} us after {self._last_t_us} us")
        self._last_t_us = t_us
        self._n_calls += 1
        if (self._n_calls - 1) % self._decim:
            return
        if self._tlog.closed:
            raise ValueError(f"flight log {self.path} is closed")
        self._t_us = t_us
        ms = (t_us // 1000) & 0xFFFFFFFF
        e = state.euler_rad.tolist()
        w = state.rate_body_rad_s.tolist()
        p = state.pos_ned_m.tolist()
        v = state.vel_ned_m_s.tolist()
        c = controls.controls.tolist()
        m = mavlink2
        self._put(m.MAVLink_attitude_message(ms, e[0], e[1], e[2], w[0], w[1], w[2]))
        self._put(m.MAVLink_local_position_ned_message(ms, p[0], p[1], p[2], v[0], v[1], v[2]))
        n = min(len(c), N_ACTUATORS)
        act = c[:n] + [0.0] * (N_ACTUATORS - n)
        self._put(m.MAVLink_actuator_output_status_message(t_us, n, act))
        if sensor is not None:
            self._put(_highres_imu(sensor))
        if injection is not None:
            ch, val = injection
            self._put(m.MAVLink_named_value_float_message(ms, b"SID_INJ", float(val)))
            self._put(m.MAVLink_named_value_float_message(ms, b"SID_CHAN", float(ch)))
        if self._n_logged % self._slow == 0:
            self._put_slow(ms, state, c, p, v, truth)
        self._n_logged += 1

    def _put_slow(self, ms, state, c, p, v, truth) -> None:
        m = mavlink2
        thr = 0
        if self._thr_ch is not None and self._thr_ch < len(c):
            span = self._thr_hi - self._thr_lo
            x = (c[self._thr_ch] - self._thr_lo) / span if span else 0.0
            thr = int(round(min(max(x, 0.0), 1.0) * 100.0))
        air = float(state.airspeed_m_s)
        gs = math.hypot(v[0], v[1]) if math.isfinite(v[0] + v[1]) else 0.0
        hdg = int(math.degrees(float(state.euler_rad[2]))) % 360 if math.isfinite(state.euler_rad[2]) else 0
        self._put(m.MAVLink_vfr_hud_message(air if math.isfinite(air) else 0.0, gs, hdg, thr,
                                            self._alt0 - p[2], -v[2]))
        if truth is not None:
            self._put(self._sim_state(truth))

    def _sim_state(self, truth):
        q = truth.quat_wxyz.tolist()
        e = truth.euler_rad.tolist()
        a = truth.accel_body_m_s2.tolist()
        g = truth.rate_body_rad_s.tolist()
        v = truth.vel_ned_m_s.tolist()
        pos = truth.pos_ned_m
        if self._home is not None:
            from mavpilot.navigation.geodesy import ned_to_lla

            lat, lon, alt = ned_to_lla(pos, self._home)
        else:
            lat, lon, alt = 0.0, 0.0, -float(pos[2])
        return mavlink2.MAVLink_sim_state_message(
            q[0], q[1], q[2], q[3], e[0], e[1], e[2], a[0], a[1], a[2], g[0], g[1], g[2],
            lat, lon, alt, 0.0, 0.0, v[0], v[1], v[2], int(lat * 1e7), int(lon * 1e7))

    def flush(self) -> None:
        self._tlog.flush()

    def close(self) -> None:
        self._tlog.close()

    def __enter__(self) -> "FlightLogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: HIGHRES_IMU fields_updated: accel, gyro, mag (bits 0-8), abs_pressure (9), pressure_alt (11)
_HIGHRES_FIELDS = 0x1FF | (1 << 9) | (1 << 11)


def _highres_imu(s):
    """HIGHRES_IMU of a SensorSample (time_usec is the sample's)."""
    from mavpilot.mavlink.hil import isa_pressure_hpa

    g, a, b = s.gyro_body_rad_s.tolist(), s.accel_body_m_s2.tolist(), s.mag_body_gauss.tolist()
    alt = float(s.baro_alt_m)
    p_hpa = isa_pressure_hpa(alt) if math.isfinite(alt) else 0.0
    return mavlink2.MAVLink_highres_imu_message(int(s.timestamp_us), a[0], a[1], a[2], g[0], g[1], g[2],
                                                b[0], b[1], b[2], p_hpa, 0.0, alt, 15.0, _HIGHRES_FIELDS, 0)


def for_vehicle(path: str | Path, vehicle, home, source_system: int = 1) -> FlightLogWriter:
    """A writer for ``vehicle``: its throttle channel (``throttle`` or ``d_col``) and range from the file."""
    names = list(vehicle.section("actuators", "names"))
    thr = next((names.index(n) for n in ("throttle", "d_col") if n in names), None)
    lo, hi = vehicle.actuator_limits()
    rng = (float(lo[thr]), float(hi[thr])) if thr is not None else (0.0, 1.0)
    return FlightLogWriter(path, source_system=source_system, throttle_channel=thr, throttle_range=rng,
                           home=home)
