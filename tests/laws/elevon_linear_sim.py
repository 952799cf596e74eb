"""Test-only linear elevon plant built from the identified models (not a test module).

Pitch (10), roll (12), airspeed (19) and altitude (30) are the paper's 5 Hz
identified models resampled (ZOH) to the law's 30 Hz, so stepping at 30 Hz
with held inputs is exact. Heading is either ``"kinematic"`` (coordinated
turn, heading rate = g tan(phi) / V, what a flying wing does) or
``"identified"`` (13), the paper's psi/dD. North/east from airspeed and
heading; optional seeded turbulence on altitude and airspeed.
Angles in the models are increments about trim, in degrees.
"""

from __future__ import annotations

import math

import control
import numpy as np

from mavpilot.control.transfer import cascade, resample_zoh
from mavpilot.topics import VehicleState

G_M_S2 = 9.80665


def _ss(tf, dt_s):
    ss = control.tf2ss(resample_zoh(tf, dt_s))
    return [np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D)]


class _Lti:
    def __init__(self, tf, dt_s):
        self.a, self.b, self.c, self.d = _ss(tf, dt_s)
        self.x = np.zeros(self.a.shape[0])
        self.y = 0.0

    def step(self, u: float) -> float:
        self.x = self.a @ self.x + self.b[:, 0] * u
        self.y = float(self.c[0] @ self.x + self.d[0, 0] * u)
        return self.y


class LinearElevonSim:
    """Steps at ``dt_s`` (1/30 s); ``step(controls)`` takes the law's normalised output."""

    def __init__(self, vehicle, dt_s: float = 1.0 / 30.0, heading_model: str = "kinematic",
                 alt0_m: float = 60.0, heading0_deg: float = 0.0, seed: int | None = None,
                 alt_gust_m_s: float = 0.0, baro_noise_m: float = 0.0) -> None:
        v = vehicle
        self.dt_s = dt_s
        self.pitch = _Lti(cascade(v.tf("q_dA").as_control(), v.tf("theta_q").as_control()), dt_s)
        self.roll = _Lti(cascade(v.tf("p_dD").as_control(), v.tf("phi_p").as_control()), dt_s)
        self.yaw = _Lti(cascade(v.tf("r_dD").as_control(), v.tf("psi_r").as_control()), dt_s)
        self.speed = _Lti(v.tf("v_theta").as_control(), dt_s)
        self.alt = _Lti(v.tf("alt_throttle").as_control(), dt_s)
        self.heading_model = heading_model
        self.emax = float(v.section("mixing", "elevon_max_deg"))
        self.full = float(v.section("trim", "throttle_full_units"))
        self.thr_trim = float(v.section("trim", "throttle_units"))
        self.v_trim = float(v.section("trim", "airspeed_m_s"))
        self.alt0 = alt0_m
        self.psi0 = heading0_deg
        self.psi_kin = heading0_deg
        self.ne = np.zeros(2)
        self.t_us = 0
        self.rng = np.random.default_rng(np.random.SeedSequence(seed)) if seed is not None else None
        self.alt_gust, self.baro_noise = alt_gust_m_s, baro_noise_m
        self.alt_dist = 0.0
        self.max_abs = {"d_a": 0.0, "d_d": 0.0}

    # -- plant outputs -----------------------------------------------------
    @property
    def theta_deg(self) -> float:
        return self.pitch.y

    @property
    def phi_deg(self) -> float:
        return self.roll.y

    @property
    def psi_deg(self) -> float:
        return self.psi_kin if self.heading_model == "kinematic" else self.psi0 + self.yaw.y

    @property
    def airspeed(self) -> float:
        return self.v_trim + self.speed.y

    @property
    def alt_m(self) -> float:
        return self.alt0 + self.alt.y + self.alt_dist

    def step(self, controls) -> None:
        left, right, thr = (float(x) for x in controls)
        d_l, d_r = left * self.emax, right * self.emax
        d_a, d_d = 0.5 * (d_l + d_r), d_l - d_r
        self.max_abs["d_a"] = max(self.max_abs["d_a"], abs(d_a))
        self.max_abs["d_d"] = max(self.max_abs["d_d"], abs(d_d))
        self.pitch.step(d_a)
        self.roll.step(d_d)
        self.yaw.step(d_d)
        self.speed.step(self.pitch.y)
        self.alt.step(thr * self.full - self.thr_trim)
        v = self.airspeed
        self.psi_kin += math.degrees(G_M_S2 * math.tan(math.radians(self.phi_deg)) / v) * self.dt_s
        psi = math.radians(self.psi_deg)
        self.ne += v * self.dt_s * np.array([math.cos(psi), math.sin(psi)])
        if self.rng is not None and self.alt_gust > 0:
            # first-order (tau 5 s) vertical gust integrated into altitude
            self.alt_dist += self.alt_gust * self.rng.standard_normal() * math.sqrt(self.dt_s) * 0.3
        self.t_us += int(round(self.dt_s * 1e6))

    def state(self) -> VehicleState:
        alt = self.alt_m
        if self.rng is not None and self.baro_noise > 0:
            alt += self.baro_noise * self.rng.standard_normal()
        euler = np.radians([self.phi_deg, self.theta_deg, self.psi_deg])
        euler[2] = (euler[2] + math.pi) % (2 * math.pi) - math.pi
        return VehicleState(self.t_us, euler, np.zeros(3), np.zeros(3),
                            np.array([self.ne[0], self.ne[1], -alt]), airspeed_m_s=self.airspeed)
