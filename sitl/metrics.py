"""Flight recording and scoring against truth.

:class:`FlightRecorder` keeps preallocated arrays of one flight (truth,
estimate, setpoint, actuator commands) and :func:`score` turns them into
the metrics ``mavpilot fly`` prints: max and RMS errors per axis, max
|input| per channel, settle times. Errors are truth minus setpoint, NED
axes, over the scenario's measurement window; the same numbers against
the estimate are reported as ``est_*`` (what the seed's flight logs could
measure).
"""

from __future__ import annotations

import math

import numpy as np

_FIELDS_3 = ("pos_true", "vel_true", "euler_true", "pos_est", "vel_est", "euler_est", "pos_sp", "vel_sp")


class FlightRecorder:
    """Preallocated per-tick record of one flight."""

    def __init__(self, n_steps: int, n_controls: int) -> None:
        self.n = 0
        self.t_s = np.zeros(n_steps)
        for f in _FIELDS_3:
            setattr(self, f, np.full((n_steps, 3), np.nan))
        self.yaw_sp = np.full(n_steps, np.nan)
        self.airspeed_true = np.full(n_steps, np.nan)
        self.airspeed_sp = np.full(n_steps, np.nan)
        self.controls = np.zeros((n_steps, n_controls))
        self.position_mode = np.zeros(n_steps, dtype=bool)
        self.armed = np.zeros(n_steps, dtype=bool)

    def record(self, t_s, truth, state, nav, controls, mode) -> None:
        i = self.n
        if i >= len(self.t_s):
            return
        self.t_s[i] = t_s
        self.pos_true[i] = truth.pos_ned_m
        self.vel_true[i] = truth.vel_ned_m_s
        self.euler_true[i] = truth.euler_rad
        self.airspeed_true[i] = truth.airspeed_m_s
        self.pos_est[i] = state.pos_ned_m
        self.vel_est[i] = state.vel_ned_m_s
        self.euler_est[i] = state.euler_rad
        if nav is not None:
            self.pos_sp[i] = nav.trajectory.pos_ned_m
            self.vel_sp[i] = nav.trajectory.vel_ned_m_s
            self.yaw_sp[i] = nav.trajectory.yaw_rad
            self.airspeed_sp[i] = nav.trajectory.airspeed_m_s
        self.controls[i] = controls.controls
        self.position_mode[i] = mode.position if mode is not None else False
        self.armed[i] = controls.armed
        self.n = i + 1

    def window(self, t0_s: float, t1_s: float = math.inf) -> np.ndarray:
        t = self.t_s[: self.n]
        return np.flatnonzero((t >= t0_s) & (t <= t1_s))


def _axis_stats(err: np.ndarray, names: tuple[str, ...], prefix: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for k, name in enumerate(names):
        col = err[:, k]
        col = col[np.isfinite(col)]
        if col.size == 0:
            continue
        out[f"{prefix}_max_{name}"] = float(np.max(np.abs(col)))
        out[f"{prefix}_rms_{name}"] = float(np.sqrt(np.mean(col * col)))
    return out


def settle_time_s(t_s: np.ndarray, err: np.ndarray, band: float) -> float:
    """First time after which |err| stays within ``band`` (NaN if it never does)."""
    outside = np.flatnonzero(np.abs(err) > band)
    if outside.size == 0:
        return float(t_s[0]) if t_s.size else math.nan
    last = outside[-1]
    return float(t_s[last + 1]) if last + 1 < t_s.size else math.nan


def wrap_pi(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def score(rec: FlightRecorder, t0_s: float, control_names: list[str]) -> dict[str, float]:
    """Metrics over the window from ``t0_s`` to the end of the flight."""
    idx = rec.window(t0_s)
    if idx.size == 0:
        return {}
    t = rec.t_s[idx]
    ned = ("n", "e", "d")
    m: dict[str, float] = {}
    m.update(_axis_stats(rec.pos_true[idx] - rec.pos_sp[idx], ned, "pos_err_m"))
    m.update(_axis_stats(rec.pos_est[idx] - rec.pos_sp[idx], ned, "est_pos_err_m"))
    # Velocity error against the feed-forward where commanded, else against zero (hover).
    vel_ref = np.where(np.isfinite(rec.vel_sp[idx]), rec.vel_sp[idx], 0.0)
    m.update(_axis_stats(rec.vel_true[idx] - vel_ref, ned, "vel_err_m_s"))
    att = np.degrees(rec.euler_true[idx])
    m.update(_axis_stats(att[:, :2], ("roll", "pitch"), "att_deg"))
    yaw_err = np.degrees(wrap_pi(rec.euler_true[idx, 2] - rec.yaw_sp[idx]))
    m.update(_axis_stats(yaw_err[:, None], ("yaw",), "yaw_err_deg"))
    # The same against the estimate (what an onboard log sees), and the heading estimate's
    # own error, so control error and estimation error can be told apart.
    est_yaw_err = np.degrees(wrap_pi(rec.euler_est[idx, 2] - rec.yaw_sp[idx]))
    m.update(_axis_stats(est_yaw_err[:, None], ("yaw",), "est_yaw_err_deg"))
    heading_est_err = np.degrees(wrap_pi(rec.euler_est[idx, 2] - rec.euler_true[idx, 2]))
    m.update(_axis_stats(heading_est_err[:, None], ("yaw",), "heading_est_err_deg"))
    air_err = rec.airspeed_true[idx] - rec.airspeed_sp[idx]
    m.update(_axis_stats(air_err[:, None], ("airspeed",), "airspeed_err_m_s"))
    for k, name in enumerate(control_names):
        m[f"max_abs_{name}"] = float(np.max(np.abs(rec.controls[idx, k])))
    pos_err = rec.pos_true[idx] - rec.pos_sp[idx]
    horiz = np.hypot(pos_err[:, 0], pos_err[:, 1])
    if np.any(np.isfinite(horiz)):
        m["settle_time_pos_1m_s"] = settle_time_s(t, np.nan_to_num(horiz, nan=0.0), 1.0) - t0_s
    speed = np.linalg.norm(rec.vel_true[idx] - vel_ref, axis=1)
    m["settle_time_vel_0p2_s"] = settle_time_s(t, speed, 0.2) - t0_s
    return m
