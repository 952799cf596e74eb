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
