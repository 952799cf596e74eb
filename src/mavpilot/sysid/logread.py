"""Read a .tlog (ground-station telemetry or the flight log) into uniform arrays.

Both files are .tlog (see :mod:`mavpilot.flightlog`); pymavlink's
``mavutil`` parses them. Times come from the messages' own boot-time fields
(``time_boot_ms``, ``time_usec``); messages without one (VFR_HUD) use the
record timestamp shifted onto boot time. Everything is then linearly
interpolated onto one uniform grid at ``rate_hz`` covering the span where
attitude, position and actuator data all exist.

Inputs are ACTUATOR_OUTPUT_STATUS's normalised commands, or, when a log has
none (a ground-station tlog), SERVO_OUTPUT_RAW's PWM mapped back through
each channel's ``[min, max]`` range (1000..2000 us, the inverse of
:func:`mavpilot.mavlink.telemetry.servo_output_raw`).

Outputs (SI, body frame x forward, y right, z down): ``p q r`` (rad/s),
``phi theta psi`` (rad, psi unwrapped), ``u v w`` (m/s, body velocity from
LOCAL_POSITION_NED's NED velocity rotated by the attitude), ``airspeed``
(m/s), ``alt`` (m, up).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

OUTPUTS = ("p", "q", "r", "phi", "theta", "psi", "u", "v", "w", "airspeed", "alt",
           "gyro_p", "gyro_q", "gyro_r")


class LogError(ValueError):
    """A log file is missing, empty, or lacks the messages the tools need."""


@dataclass
class FlightData:
    """A log resampled on a uniform grid.

    Attributes
    ----------
    t_s : ndarray (N,)
        Time since boot, s, uniform at ``rate_hz``.
    inputs : ndarray (N, m)
        Normalised actuator commands, ``input_names`` order.
    outputs : dict[str, ndarray (N,)]
        :data:`OUTPUTS`, SI units (NaN when the log lacks the source message).
    injection : ndarray (N,)
        The logged excitation (SID_INJ), NaN where none was logged.
    injection_chan : ndarray (N,)
        The excited channel (SID_CHAN), -1 where none.
    source : str
        ``"actuator_output_status"`` or ``"servo_output_raw"``.
    """

    t_s: np.ndarray
    rate_hz: float
    inputs: np.ndarray
    input_names: list[str]
    outputs: dict[str, np.ndarray]
    injection: np.ndarray
    injection_chan: np.ndarray
    source: str
    path: str = ""
    meta: dict = field(default_factory=dict)

    def output_matrix(self, names) -> np.ndarray:
        """Outputs ``names`` stacked as columns (N, len(names))."""
        return np.column_stack([self.outputs[n] for n in names])


def _collect(path: Path) -> dict[str, list]:
    from pymavlink import mavutil

    want = {"ATTITUDE", "LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS", "SERVO_OUTPUT_RAW",
            "VFR_HUD", "NAMED_VALUE_FLOAT", "SIM_STATE", "HIGHRES_IMU"}
    rows: dict[str, list] = {k: [] for k in want}
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    try:
        while True:
            msg = conn.recv_match(type=list(want))
            if msg is None:
                break
            rows[msg.get_type()].append(msg)
    finally:
        conn.close()
    return rows


def _to_body(phi, theta, psi, vn, ve, vd):
    cr, sr, cp, sp, cy, sy = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    u = cp * cy * vn + cp * sy * ve - sp * vd
    v = (sr * sp * cy - cr * sy) * vn + (sr * sp * sy + cr * cy) * ve + sr * cp * vd
    w = (cr * sp * cy + sr * sy) * vn + (cr * sp * sy - sr * cy) * ve + cr * cp * vd
    return u, v, w


def _unique(t: np.ndarray, *cols):
    """Sort by time and drop repeated timestamps (keep the last)."""
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.append(t[1:] != t[:-1], True)
    return (t[keep],) + tuple(np.asarray(c)[order][keep] for c in cols)


def read_log(path: str | Path, rate_hz: float = 50.0, input_names=None, act_min=None,
             act_max=None, use_truth: bool = False) -> FlightData:
    """Read ``path`` and resample it at ``rate_hz``.

    Parameters
    ----------
    path : str or Path
        A .tlog file.
    rate_hz : float
        Output sample rate, Hz.
    input_names : list of str, optional
        Actuator names (vehicle file order); default ``ch0, ch1, ...``.
    act_min, act_max : sequence of float, optional
        Per-channel ranges for the SERVO_OUTPUT_RAW fallback (default -1..1).
    use_truth : bool
        Take attitude, rates and velocity from SIM_STATE (simulator truth)
        instead of the estimator's ATTITUDE / LOCAL_POSITION_NED.

    Raises
    ------
    LogError
        Missing or empty file, or no attitude / position / actuator messages.
    """
    path = Path(path)
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise LogError(f"rate_hz = {rate_hz} must be positive")
    if not path.exists():
        raise LogError(f"log {path} does not exist")
    if path.stat().st_size == 0:
        raise LogError(f"log {path} is empty")
    rows = _collect(path)
    if not any(rows.values()):
        raise LogError(f"log {path} holds no MAVLink messages the sysid tools read")
    att, lpn = rows["ATTITUDE"], rows["LOCAL_POSITION_NED"]
    if not att:
        raise LogError(f"log {path} has no ATTITUDE messages (attitude and body rates)")
    if not lpn:
        raise LogError(f"log {path} has no LOCAL_POSITION_NED messages (velocity)")
    # record time -> boot time offset, from the attitude messages (which carry both)
    lag = np.array([m._timestamp - m.time_boot_ms * 1e-3 for m in att])
    # the flight log stamps records with the exact tick time and time_boot_ms is that time
    # floored to 1 ms: the smallest difference is the true offset (the median is up to 1 ms late)
    off_s = float(lag.min() if rows["ACTUATOR_OUTPUT_STATUS"] else np.median(lag))

    t_att = np.array([m.time_boot_ms * 1e-3 for m in att])
    A = np.array([(m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed) for m in att])
    t_lpn = np.array([m.time_boot_ms * 1e-3 for m in lpn])
    L = np.array([(m.x, m.y, m.z, m.vx, m.vy, m.vz) for m in lpn])
    if rows["ACTUATOR_OUTPUT_STATUS"]:
        aos = rows["ACTUATOR_OUTPUT_STATUS"]
        n = max(int(m.active) for m in aos) or 1
        t_in = np.array([m.time_usec * 1e-6 for m in aos])
        U = np.array([list(m.actuator)[:n] for m in aos])
        source = "actuator_output_status"
    elif rows["SERVO_OUTPUT_RAW"]:
        sor = rows["SERVO_OUTPUT_RAW"]
        n = len(input_names) if input_names else 8
        lo = np.asarray(act_min if act_min is not None else [-1.0] * n, float)[:n]
        hi = np.asarray(act_max if act_max is not None else [1.0] * n, float)[:n]
        n = len(lo)
        pwm = np.array([[getattr(m, f"servo{i + 1}_raw") for i in range(n)] for m in sor], float)
        t_in = np.array([m._timestamp - off_s for m in sor])
        U = lo + (pwm - 1000.0) / 1000.0 * (hi - lo)
        source = "servo_output_raw"
    else:
        raise LogError(f"log {path} has neither ACTUATOR_OUTPUT_STATUS nor SERVO_OUTPUT_RAW (the inputs)")
    if use_truth:
        ss = rows["SIM_STATE"]
        if not ss:
            raise LogError(f"log {path} has no SIM_STATE (truth) messages")
        t_att = np.array([m._timestamp - off_s for m in ss])
        A = np.array([(m.roll, m.pitch, m.yaw, m.xgyro, m.ygyro, m.zgyro) for m in ss])
        t_lpn = t_att
        L = np.array([(0.0, 0.0, -m.alt, m.vn, m.ve, m.vd) for m in ss])

    t_att, A = _unique(t_att, A)
    t_lpn, L = _unique(t_lpn, L)
    t_in, U = _unique(t_in, U)
    t0, t1 = max(t_att[0], t_lpn[0], t_in[0]), min(t_att[-1], t_lpn[-1], t_in[-1])
    if not t1 > t0:
        raise LogError(f"log {path}: attitude, position and actuator data do not overlap in time")
    dt = 1.0 / rate_hz
    t = t0 + dt * np.arange(int(np.floor((t1 - t0) / dt + 1e-9)) + 1)
    if source == "actuator_output_status" and t_in.size > 1 and \
            abs(float(np.median(np.diff(t_in))) * rate_hz - 1.0) < 1e-3:
        # read at the tick rate: use the ticks' own times (a 30 Hz tick is 33333 us, so a
        # k/30 s grid drifts off the ticks and interpolation would blend neighbours)
        t = t_in[(t_in >= t0 - 1e-9) & (t_in <= t1 + 1e-9)]

    def interp(tt, col):
        return np.interp(t, tt, col)

    out = {"phi": interp(t_att, A[:, 0]), "theta": interp(t_att, A[:, 1]),
           "psi": interp(t_att, np.unwrap(A[:, 2])), "p": interp(t_att, A[:, 3]),
           "q": interp(t_att, A[:, 4]), "r": interp(t_att, A[:, 5])}
    vn, ve, vd = (interp(t_lpn, L[:, k]) for k in (3, 4, 5))
    out["u"], out["v"], out["w"] = _to_body(out["phi"], out["theta"], out["psi"], vn, ve, vd)
    out["alt"] = -interp(t_lpn, L[:, 2])
    imu = rows["HIGHRES_IMU"]  # the raw gyro (the flight log's), body rad/s; NaN without it
    if imu:
        ti, G = _unique(np.array([m.time_usec * 1e-6 for m in imu]),
                        np.array([(m.xgyro, m.ygyro, m.zgyro) for m in imu]))
        for k, name in enumerate(("gyro_p", "gyro_q", "gyro_r")):
            out[name] = interp(ti, G[:, k])
    else:
        for name in ("gyro_p", "gyro_q", "gyro_r"):
            out[name] = np.full(t.size, np.nan)
    hud = rows["VFR_HUD"]
    if hud:
        th, air, alt = _unique(np.array([m._timestamp - off_s for m in hud]),
                               np.array([m.airspeed for m in hud]), np.array([m.alt for m in hud]))
        out["airspeed"] = np.interp(t, th, air)
        out["alt_msl"] = np.interp(t, th, alt)
    else:
        out["airspeed"] = np.full(t.size, np.nan)
    if source == "actuator_output_status":
        # every tick's command, held until the next one (zero-order hold, as the plant sees it):
        # linear interpolation would blend two ticks' commands once the grid drifts off them
        k_in = np.clip(np.searchsorted(t_in, t + 1e-7, side="right") - 1, 0, t_in.size - 1)
        inputs = U[k_in]
    else:
        inputs = np.column_stack([interp(t_in, U[:, k]) for k in range(U.shape[1])])

    inj = np.full(t.size, np.nan)
    chan = np.full(t.size, -1.0)
    nvf = rows["NAMED_VALUE_FLOAT"]
    for name, arr in (("SID_INJ", inj), ("SID_CHAN", chan)):
        sel = [m for m in nvf if m.name == name]
        if sel:
            ts, vals = _unique(np.array([m.time_boot_ms * 1e-3 for m in sel]), np.array([m.value for m in sel]))
            # nearest logged value, only within half a log period: gaps mean "no injection"
            idx = np.clip(np.searchsorted(ts, t), 1, max(1, ts.size - 1))
            idx = np.where((idx >= ts.size) | (np.abs(ts[idx - 1] - t) <= np.abs(ts[np.minimum(idx, ts.size - 1)] - t)),
                           idx - 1, idx)
            idx = np.clip(idx, 0, ts.size - 1)
            step = float(np.median(np.diff(ts))) if ts.size > 1 else dt
            near = np.abs(ts[idx] - t) <= 0.5 * max(dt, step) + 1e-9
            arr[near] = vals[idx][near]
    names = list(input_names) if input_names else [f"ch{k}" for k in range(inputs.shape[1])]
    if len(names) < inputs.shape[1]:
        names += [f"ch{k}" for k in range(len(names), inputs.shape[1])]
    inputs = inputs[:, :len(names)] if inputs.shape[1] >= len(names) else inputs
    return FlightData(t, float(rate_hz), inputs, names[:inputs.shape[1]], out, inj, chan, source, str(path),
                      meta={"truth": bool(use_truth)})
