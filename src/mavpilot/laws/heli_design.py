"""Design functions of the two helicopter laws: pure functions of the vehicle model.

Everything a law computes when its parameters change lives here, so
``mavpilot design heli`` and the identification tools call exactly the
same code as the laws (the pieces the laws run every step are in
:mod:`mavpilot.laws.heli_common`). States and inputs are found by name in
the vehicle file (``u v p q phi theta a_s b_s w r r_fb``;
``d_lat d_lon d_col d_ped``).

Reduced attitude model (cascaded law)
------------------------------------
The seed identifies a second-order servo-to-attitude model "ignoring the
flapping angles a_s, b_s and using the servo inputs as the direct input".
From the 11-state model we get it by residualising the flapping: setting
``a_s' = b_s' = 0`` gives ``[a_s, b_s] = -A_ff^-1 (A_fs x + B_f u)``, which
substituted into the p, q rows yields ``x_att' = A_r x_att + B_r [d_lat, d_lon]``
with ``x_att = [phi, theta, p, q]``. The translational states u, v (and
their weak coupling into p, q) are dropped: they belong to the outer loop.
The inner LQR is designed on this model but always checked on the full
11-state plant, where the flapping lag is present (see
:func:`mavpilot.design.heli.cascaded_analysis`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavpilot.control import statespace as ss

STATES = ("u", "v", "p", "q", "phi", "theta", "a_s", "b_s", "w", "r", "r_fb")
INPUTS = ("d_lat", "d_lon", "d_col", "d_ped")


def model(vehicle) -> tuple[np.ndarray, np.ndarray, dict[str, int], dict[str, int]]:
    """(A, B, state index by name, input index by name) of a helicopter vehicle."""
    A, B, states, inputs = vehicle.state_space()
    si = {n: i for i, n in enumerate(states)}
    ii = {n: i for i, n in enumerate(inputs)}
    missing = [n for n in STATES if n not in si] + [n for n in INPUTS if n not in ii]
    if missing:
        raise ss.DesignError(f"{vehicle.path}: helicopter model lacks {missing}")
    return A, B, si, ii


# -- cascaded law: attitude and yaw ------------------------------------------
@dataclass(frozen=True)
class AttitudeDesign:
    """Inner roll/pitch LQR: ``[d_lat, d_lon] = F [phi, theta, p, q] + G [phi_ref, theta_ref]``."""

    Ar: np.ndarray
    Br: np.ndarray
    F: np.ndarray
    G: np.ndarray
    poles_z: np.ndarray
    dt: float


def design_attitude(A, B, si, ii, q_att: float, q_rate: float, r_cyc: float,
                    dt: float) -> AttitudeDesign:
    """Discrete LQR with tracking on the residualised [phi, theta, p, q] model."""
    slow = [si["phi"], si["theta"], si["p"], si["q"]]
    Ar, Br = ss.residualize(A, B[:, [ii["d_lat"], ii["d_lon"]]], slow, [si["a_s"], si["b_s"]])
    Ad, Bd = ss.discretize(Ar, Br, dt)
    F, _, poles = ss.lqr(Ad, Bd, np.diag([q_att, q_att, q_rate, q_rate]),
                         np.diag([r_cyc, r_cyc]), dt=dt)
    G = ss.tracking_matrix(Ad, Bd, np.eye(4)[:2], F, dt=dt)
    return AttitudeDesign(Ar, Br, F, G, poles, dt)


def yaw_subsystem(A, B, si, ii) -> tuple[np.ndarray, np.ndarray]:
    """Yaw model ``[psi, r, r_fb]`` with input d_ped (psi integrates r)."""
    r, fb = si["r"], si["r_fb"]
    Ay = np.zeros((3, 3))
    Ay[0, 1] = 1.0
    Ay[1:, 1:] = A[np.ix_([r, fb], [r, fb])]
    By = np.array([[0.0], [B[r, ii["d_ped"]]], [B[fb, ii["d_ped"]]]])
    return Ay, By


def design_yaw(A, B, si, ii, poles) -> np.ndarray:
    """Gains ``[k_psi, k_r, k_fb]`` on ``[psi - psi_ref, r, r_fb]`` placing ``poles`` (s-plane)."""
    Ay, By = yaw_subsystem(A, B, si, ii)
    return ss.place(Ay, By, poles).ravel()


def yaw_gyro_observer(A, B, si, ii, pole: float, dt: float,
                      dob_pole: float = 0.0) -> ss.ReducedObserver:
    """Discrete reduced observer of the gyro state r_fb (and a yaw disturbance) from measured r.

    The model is ``[r, r_fb]`` (heading does not enter it). With ``dob_pole``
    < 0 it is augmented by ``d``, a constant unknown yaw acceleration
    (rad/s^2) in the ``r`` row (``r' = ... + Nped d_ped + d``): the sideslip
    coupling ``Nv v`` of a gust (v is air-relative, so the velocity estimate
    does not give it), ``Np p``, ``Nw w``, ``Ncol d_col`` and model error.
    Unmeasured states are then ``[r_fb, d]`` with s-plane poles
    ``(pole, dob_pole)``.
    """
    r, fb = si["r"], si["r_fb"]
    n = 3 if dob_pole < 0.0 else 2
    Ay = np.zeros((n, n))
    Ay[:2, :2] = A[np.ix_([r, fb], [r, fb])]
    By = np.zeros((n, 1))
    By[:2, 0] = B[[r, fb], ii["d_ped"]]
    poles = [pole]
    if n == 3:
        Ay[0, 2] = 1.0
        # a single measured output cannot take a repeated pole: nudge an equal one
        poles.append(dob_pole * 1.01 if abs(dob_pole - pole) < 1e-9 * abs(pole) else dob_pole)
    Ad, Bd = ss.discretize(Ay, By, dt)
    return ss.reduced_observer(Ad, Bd, [0], poles=np.exp(np.asarray(poles) * dt), dt=dt)


# -- LQG law ---------------------------------------------------------------------
@dataclass(frozen=True)
class LqgDesign:
    """Discrete LQR ``u = F x + G ref`` on ``states`` with a reduced observer."""

    states: tuple[int, ...]  # plant indices of the design's state vector
    tracked: tuple[str, ...]
    F: np.ndarray
    G: np.ndarray
    observer: ss.ReducedObserver
    poles_z: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    dt: float


def design_lqg(A, B, si, weights: dict[str, float], r_weights: tuple[float, float, float],
               obs_poles_s, dt: float, tracked=("u", "v", "w", "r"),
               drop=()) -> LqgDesign:
    """LQR on the model without ``drop`` states, tracking ``tracked``, observer for a_s, b_s, r_fb.

    ``weights`` maps state name -> Q diagonal entry; ``r_weights`` are
    (cyclic, collective, pedal) input weights; ``obs_poles_s`` are three
    s-plane observer poles, mapped to z with ``exp(s dt)``.
    """
    keep = [si[n] for n in STATES if n not in drop]
    names = [n for n in STATES if n not in drop]
    Ad, Bd = ss.discretize(A[np.ix_(keep, keep)], B[keep, :], dt)
    Q = np.diag([float(weights[n]) for n in names])
    rc, rcol, rped = r_weights
    F, _, poles = ss.lqr(Ad, Bd, Q, np.diag([rc, rc, rcol, rped]), dt=dt)
    C = np.eye(len(keep))[[names.index(n) for n in tracked]]
    G = ss.tracking_matrix(Ad, Bd, C, F, dt=dt)
    measured = [j for j, n in enumerate(names) if n not in ("a_s", "b_s", "r_fb")]
    zp = np.exp(np.asarray(obs_poles_s, complex) * dt)
    obs = ss.reduced_observer(Ad, Bd, measured, poles=zp, dt=dt)
    return LqgDesign(tuple(keep), tuple(tracked), F, G, obs, poles, Ad, Bd, dt)
