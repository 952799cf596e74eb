"""Shared simulators for the sysid tests: closed-loop helicopter, P15035 wing, log writers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from mavpilot.flightlog import FlightLogWriter
from mavpilot.models import load_vehicle
from mavpilot.topics import ActuatorControls, VehicleState

HELI_MEAS = ("u", "v", "p", "q", "phi", "theta", "w", "r")


def body_to_ned(phi, theta, psi, vb):
    cr, sr, cp, sp, cy, sy = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    R = np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                  [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                  [-sp, sr * cp, cr * cp]])
    return R @ np.asarray(vb, float)


class HeliSim:
    """11-state hover model at 50 Hz under a full-state discrete LQR, sensor noise on the feedback."""

    def __init__(self, vehicle="heli", rate_hz=50.0):
        from mavpilot.control import statespace as ss
        from mavpilot.laws import heli_design as hd

        self.vehicle = load_vehicle(vehicle)
        self.A, self.B, self.si, self.ii = hd.model(self.vehicle)
        self.dt = 1.0 / rate_hz
        self.rate_hz = rate_hz
        self.Ad, self.Bd = ss.discretize(self.A, self.B, self.dt)
        Q = np.diag([1, 1, 1, 1, 10, 10, 0, 0, 1, 1, 0.0])
        self.F, _, _ = ss.lqr(self.Ad, self.Bd, Q, 10 * np.eye(4), dt=self.dt)
        self.meas = [self.si[k] for k in HELI_MEAS]

    def run(self, plan, noise=0.005, seed=0):
        """``plan`` = [(channel, signal)] flown one after the other; returns t, U (N,4), Y (N,11) measured."""
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        n = int(round(sum(s.duration_s for _, s in plan) / self.dt))
        x = np.zeros(11)
        U, Y, inj = np.zeros((n, 4)), np.zeros((n, 11)), np.zeros((n, 2))
        k0, t_start = 0, 0.0
        bounds = []
        for ch, sig in plan:
            bounds.append((ch, sig, t_start))
            t_start += sig.duration_s
        for k in range(n):
            t = k * self.dt
            ch, sig, ts = [b for b in bounds if b[2] <= t + 1e-9][-1]
            y = x.copy()
            y[self.meas] += noise * rng.standard_normal(len(self.meas))
            u = self.F @ y
            v = sig.value(t - ts)
            u[ch] += v
            U[k], Y[k], inj[k] = u, y, (ch, v)
            x = self.Ad @ x + self.Bd @ u
        return self.dt * np.arange(n), U, Y, inj

    def write_log(self, path, t, U, Y, inj):
        si = self.si
        with FlightLogWriter(path) as w:
            for k in range(t.size):
                y = Y[k]
                e = np.array([y[si["phi"]], y[si["theta"]], 0.0])
                vn = body_to_ned(e[0], e[1], 0.0, [y[si["u"]], y[si["v"]], y[si["w"]]])
                st = VehicleState(int(t[k] * 1e6), e, np.array([y[si["p"]], y[si["q"]], y[si["r"]]]),
                                  vn, np.zeros(3))
                w.log_tick(int(round(t[k] * 1e6)), st, ActuatorControls(int(t[k] * 1e6), U[k], True),
                           (int(inj[k, 0]), float(inj[k, 1])) if inj is not None else None)


def wing_models():
    v = load_vehicle("elevon")
    return v, {n: v.tf(n) for n in ("q_dA", "p_dD", "r_dD")}


def tf_sim(tf, u):
    num = np.concatenate([np.zeros(len(tf.den) - len(tf.num)), tf.num])
    return signal.lfilter(num, tf.den, u)


@pytest.fixture(scope="session")
def heli_sim():
    return HeliSim()


@pytest.fixture()
def wing():
    return wing_models()


@pytest.fixture()
def simulate_tf():
    return tf_sim
