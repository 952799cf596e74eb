"""The P15035 wing's identified transfer functions chained into one discrete state-space plant.

The vehicle file's 5 Hz models (outputs in degrees, m/s and m as
identified) are realised and connected as :mod:`sitl.elevon_plant` uses
them: pitch from aileron-sum through (7) and the q-to-theta map, the
airspeed increment from pitch through (19), roll from elevon difference
through (8) and the p-to-phi map, the identified yaw through (9), and the
altitude increment from throttle through (30).
"""

from __future__ import annotations

import numpy as np
import scipy.signal as sig

from mavpilot.models.vehicle_file import VehicleConfig

OUTPUTS = ("theta_deg", "dv_m_s", "phi_deg", "psi_id_deg", "dh_m")
INPUTS = ("dA_deg", "dD_deg", "throttle_units")


def _tf_ss(tf):
    A, B, C, D = sig.tf2ss(tf.num, tf.den)
    return [np.atleast_2d(m).astype(float) for m in (A, B, C, D)]


def _series(first, second):
    """Chain two SISO blocks (second driven by first); outputs [y1, y2]."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.vstack([np.hstack([C1, np.zeros((1, n2))]), np.hstack([D2 @ C1, C2])])
    D = np.vstack([D1, D2 @ D1])
    return A, B, C, D


def assemble_discrete(vehicle: VehicleConfig):
    """The 5 Hz discrete plant (Ad, Bd, C, D, T): inputs INPUTS, outputs OUTPUTS."""
    names = ("q_dA", "theta_q", "v_theta", "p_dD", "phi_p", "r_dD", "psi_r", "alt_throttle")
    tfs = {n: vehicle.tf(n) for n in names}
    T = tfs["q_dA"].dt_s
    for n, t in tfs.items():
        if t.dt_s is None or abs(t.dt_s - T) > 1e-12:
            raise ValueError(f"{vehicle.path}: [models.{n}] must be discrete at the same dt as q_dA ({T} s)")
    ss = {n: _tf_ss(t) for n, t in tfs.items()}

    def pick(sys, rows):
        A, B, C, D = sys
        return A, B, C[rows], D[rows]

    theta = pick(_series(ss["q_dA"], ss["theta_q"]), [1])
    lon = _series(theta, ss["v_theta"])                      # outputs theta, dv
    phi = pick(_series(ss["p_dD"], ss["phi_p"]), [1])
    psi = pick(_series(ss["r_dD"], ss["psi_r"]), [1])
    blocks = [(lon, 0), (phi, 1), (psi, 1), (ss["alt_throttle"], 2)]
    n = sum(b[0][0].shape[0] for b in blocks)
    Ad, Bd = np.zeros((n, n)), np.zeros((n, 3))
    C, D = np.zeros((5, n)), np.zeros((5, 3))
    i, row = 0, 0
    for (A, B, Cb, Db), inp in blocks:
        k, r = A.shape[0], Cb.shape[0]
        Ad[i:i + k, i:i + k], Bd[i:i + k, inp] = A, B[:, 0]
        C[row:row + r, i:i + k], D[row:row + r, inp] = Cb, Db[:, 0]
        i, row = i + k, row + r
    return Ad, Bd, C, D, T
