"""A linear closed-loop harness for the helicopter laws (no dependency on sitl/).

The 11-state hover model from the vehicle file is stepped exactly (ZOH) at
``substeps`` per law period, plus kinematics: Euler-angle yaw rate and the
body-to-NED rotation of (u, v, w) into position. Sensing is perfect unless
``noise`` (rate and position sigmas) is given with a seed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavpilot.control.statespace import discretize
from mavpilot.laws import make_law
from mavpilot.models import load_vehicle
from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, ControlMode, TrajectorySetpoint, VehicleState


def body_to_ned(phi, theta, psi):
    cr, sr, cp, sp, cy, sy = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


class LinearHeliSim:
    """Fly ``law`` on the linear hover model; returns histories as arrays."""

    def __init__(self, law_name: str, substeps: int = 4):
        self.vehicle = load_vehicle("heli")
        self.params = ParamStore()
        self.law = make_law(self.vehicle, law_name, self.params)
        A, B, states, _ = self.vehicle.state_space()
        self.idx = {n: i for i, n in enumerate(states)}
        self.substeps = substeps
        self.A, self.B = A, B
        self.t0_s = 0.0  # runs continue in time: a law refuses time going backwards

    def run(self, duration_s, x0=None, setpoint=None, mode=None, attitude_sp=None,
            noise=None, seed=0):
        law, ix = self.law, self.idx
        dt = 1.0 / law.base_rate_hz
        h = dt / self.substeps
        Ad, Bd = discretize(self.A, self.B, h)
        x = np.zeros(11) if x0 is None else np.asarray(x0, float).copy()
        psi, pos = 0.0, np.zeros(3)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        n = int(round(duration_s / dt))
        out = {k: np.zeros((n, d)) for k, d in (("x", 11), ("u", 4), ("pos", 3), ("euler", 3),
                                                ("sp", 3))}
        out["t"] = np.arange(n) * dt
        att_sp = attitude_sp or AttitudeSetpoint(0)
        for k in range(n):
            t = k * dt
            t_us = int(round((self.t0_s + t) * 1e6))
            phi, theta = x[ix["phi"]], x[ix["theta"]]
            R = body_to_ned(phi, theta, psi)
            vel = R @ x[[ix["u"], ix["v"], ix["w"]]]
            rates = x[[ix["p"], ix["q"], ix["r"]]].copy()
            p_meas = pos.copy()
            if noise:
                rates += rng.normal(0, noise.get("gyro", 0.0), 3)
                p_meas += rng.normal(0, noise.get("pos", 0.0), 3)
            md = mode(t) if callable(mode) else (mode or ControlMode(0, armed=True))
            st = VehicleState(t_us, np.array([phi, theta, psi]), rates, vel, p_meas,
                              velocity_valid=md.velocity, position_valid=md.position)
            sp = setpoint(t) if callable(setpoint) else (setpoint or TrajectorySetpoint(
                0, pos_ned_m=np.zeros(3), yaw_rad=0.0))
            u = law.update(t_us, st, sp, att_sp, md).controls
            out["x"][k], out["u"][k], out["pos"][k] = x, u, pos
            out["euler"][k] = (phi, theta, psi)
            out["sp"][k] = sp.pos_ned_m
            for _ in range(self.substeps):
                phi, theta = x[ix["phi"]], x[ix["theta"]]
                q, r = x[ix["q"]], x[ix["r"]]
                psi += h * (q * math.sin(phi) + r * math.cos(phi)) / math.cos(theta)
                pos += h * (body_to_ned(phi, theta, psi) @ x[[ix["u"], ix["v"], ix["w"]]])
                x = Ad @ x + Bd @ u
        self.t0_s += n * dt + 1.0
        return out


@pytest.fixture
def heli_sim():
    """Factory: ``heli_sim("cascaded")`` -> LinearHeliSim."""
    return LinearHeliSim


def skid_lift_off_s(law_name, tilt_deg, mode=None, climb_after_s=2.0, duration_s=10.0, **params):
    """Seconds from a commanded 0.8 m/s climb to lift-off on skids (None: never), and the last controls.

    Ground contact as the SITL plant's: while the heave velocity after a
    substep is not upward the vehicle is pinned (attitude, rates and velocity
    zero) and only the rotor's flapping and the yaw gyro state persist. The
    estimator reports a constant tilt ``tilt_deg`` (roll, pitch) that the
    skids do not let the law correct, as a ~1 deg accel-bias tilt error does.
    The climb is the trajectory setpoint (the climber's reference waiting
    3 m up, NAV_LEASH_M) and, for attitude-only modes, the attitude
    setpoint's climb rate. ``params`` are set on the law's parameters.
    """
    mode = mode or ControlMode(0, True, True, True, True, True)
    vehicle = load_vehicle("heli")
    store = ParamStore()
    law = make_law(vehicle, law_name, store)
    for name, value in params.items():
        store.set(name, value)
    A, B, states, _ = vehicle.state_space()
    ix = {n: i for i, n in enumerate(states)}
    keep = [ix[n] for n in ("a_s", "b_s", "r_fb")]
    dt = 1.0 / law.base_rate_hz
    Ad, Bd = discretize(A, B, dt / 4)
    hold = TrajectorySetpoint(0, np.zeros(3), np.zeros(3), 0.0)
    climb = TrajectorySetpoint(0, np.array([0.0, 0.0, -3.0]), np.array([0.0, 0.0, -0.8]), 0.0)
    euler = np.radians([tilt_deg[0], tilt_deg[1], 0.0])
    x = np.zeros(11)
    u = np.zeros(4)
    for k in range(int(round((climb_after_s + duration_s) / dt))):
        t_us = int(round(k * dt * 1e6))
        state = VehicleState(t_us, euler, np.zeros(3), np.zeros(3), np.zeros(3), attitude_valid=True,
                             velocity_valid=mode.velocity, position_valid=mode.position,
                             altitude_valid=True)
        climbing = k * dt >= climb_after_s  # armed and holding first: the flapping settles
        att_sp = AttitudeSetpoint(t_us, climb_rate_m_s=0.8 if climbing else 0.0)
        u = law.update(t_us, state, climb if climbing else hold, att_sp, mode).controls
        for _ in range(4):
            x = Ad @ x + Bd @ u
            if climbing and x[ix["w"]] < 0.0:
                return k * dt - climb_after_s, u
            pinned = np.zeros(11)
            pinned[keep] = x[keep]
            x = pinned
    return None, u


@pytest.fixture
def skid_take_off():
    """:func:`skid_lift_off_s`: ``skid_take_off("cascaded", (roll_deg, pitch_deg), mode, ...)``."""
    return skid_lift_off_s
