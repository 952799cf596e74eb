"""State-space design building blocks: LQR, placement, tracking, observers, margins.

Plain functions, numpy arrays in and out, vehicle-agnostic. They wrap
python-control and scipy rather than re-deriving what those do.

Conventions
-----------
* Plant ``x' = A x + B u`` (continuous) or ``x[k+1] = A x[k] + B u[k]``
  (discrete, ``dt`` given).
* State feedback is written ``u = F x + G r`` with ``F = -K``, where ``K``
  is what :func:`control.lqr` / :func:`control.place` return. So the closed
  loop is ``A + B F`` and ``F`` has the sign that is *applied*.
* Every function that can be asked for a discrete design takes ``dt``
  (seconds); ``dt=None`` means continuous time.

Errors are :class:`DesignError` (a ``ValueError``) naming the problem:
dimension mismatch, uncontrollable/unobservable pair, singular DC gain.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from mavpilot.control import matfun


class DesignError(ValueError):
    """A design input is inconsistent or the requested design does not exist."""


def _mat(x, name: str) -> np.ndarray:
    a = np.atleast_2d(np.asarray(x, dtype=float))
    if a.ndim != 2:
        raise DesignError(f"{name} must be a 2-D matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DesignError(f"{name} contains non-finite values")
    return a


def _check_ab(A, B) -> tuple[np.ndarray, np.ndarray]:
    A, B = _mat(A, "A"), _mat(B, "B")
    n = A.shape[0]
    if A.shape != (n, n):
        raise DesignError(f"A must be square, got {A.shape}")
    if B.shape[0] != n:
        raise DesignError(f"B has {B.shape[0]} rows, A has {n} states")
    return A, B


def _check_rank(M: np.ndarray, n: int, what: str) -> None:
    r = np.linalg.matrix_rank(M)
    if r < n:
        raise DesignError(f"{what}: rank {r} < {n} states")


def lqr(A, B, Q, R, dt: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear-quadratic regulator, continuous (``dt=None``) or discrete.

    Parameters
    ----------
    A, B : array_like
        Plant matrices (n x n, n x m).
    Q, R : array_like
        State (n x n) and input (m x m) weights.
    dt : float or None
        Sample time in s for a discrete design (``control.dlqr``).

    Returns
    -------
    F : ndarray (m x n)
        Applied feedback, ``u = F x`` (``F = -K``).
    S : ndarray (n x n)
        Riccati solution.
    poles : ndarray
        Closed-loop eigenvalues of ``A + B F`` (s-plane or z-plane).
    """
    A, B = _check_ab(A, B)
    Q, R = _mat(Q, "Q"), _mat(R, "R")
    n, m = B.shape
    if Q.shape != (n, n) or R.shape != (m, m):
        raise DesignError(f"Q must be {(n, n)} and R {(m, m)}, got {Q.shape} and {R.shape}")
    _check_rank(control.ctrb(A, B), n, "LQR: (A, B) is not controllable")
    try:
        if dt is None:
            K, S, E = control.lqr(A, B, Q, R)
        else:
            K, S, E = control.dlqr(A, B, Q, R)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"LQR failed: {exc}") from None
    return -np.asarray(K), np.asarray(S), np.asarray(E)


def place(A, B, poles) -> np.ndarray:
    """Pole placement (``control.place``); returns applied ``F`` (``A + B F`` has ``poles``)."""
    A, B = _check_ab(A, B)
    poles = np.asarray(poles, dtype=complex).ravel()
    if poles.size != A.shape[0]:
        raise DesignError(f"place: {poles.size} poles requested for {A.shape[0]} states")
    _check_rank(control.ctrb(A, B), A.shape[0], "place: (A, B) is not controllable")
    return -np.asarray(control.place(A, B, poles))


def tracking_matrix(A, B, C, F, dt: float | None = None) -> np.ndarray:
    """Reference gain ``G`` giving unit DC gain from ``r`` to ``y = C x`` under ``u = F x + G r``.

    Continuous: ``G = -[C (A + B F)^-1 B]^-1``. Discrete (``dt`` given):
    ``G = [C (I - A - B F)^-1 B]^-1``. The number of tracked outputs must
    equal the number of inputs.
    """
    A, B = _check_ab(A, B)
    C, F = _mat(C, "C"), _mat(F, "F")
    n, m = B.shape
    if C.shape[1] != n or F.shape != (m, n):
        raise DesignError(f"C must have {n} columns and F be {(m, n)}, got {C.shape}, {F.shape}")
    if C.shape[0] != m:
        raise DesignError(f"tracking needs as many outputs as inputs: C has {C.shape[0]}, B has {m}")
    Acl = A + B @ F
    M = (np.eye(n) - Acl) if dt is not None else -Acl
    try:
        dc = C @ np.linalg.solve(M, B)
        return np.linalg.inv(dc)
    except np.linalg.LinAlgError:
        raise DesignError("tracking matrix: closed loop has a pole at DC or the outputs "
                          "have a transmission zero at DC (singular DC gain)") from None


def discretize(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ``(A, B)`` at ``dt`` s (``control.sample_system``)."""
    A, B = _check_ab(A, B)
    if not (dt > 0 and np.isfinite(dt)):
        raise DesignError(f"dt must be positive and finite, got {dt}")
    sysd = control.sample_system(control.ss(A, B, np.eye(A.shape[0]), 0), dt, method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def undiscretize(Ad, Bd, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(A, B)`` whose zero-order-hold discretisation at ``dt`` s is ``(Ad, Bd)``.

    The inverse of :func:`discretize` (python-control has no d2c): the
    matrix logarithm of ``[[Ad, Bd], [0, I]]`` divided by ``dt``. Raises
    DesignError when ``Ad`` has an eigenvalue on the non-positive real axis,
    which no real continuous system samples to.
    """
    Ad, Bd = _check_ab(Ad, Bd)
    if not (dt > 0 and np.isfinite(dt)):
        raise DesignError(f"dt must be positive and finite, got {dt}")
    n, m = Bd.shape
    eig = np.linalg.eigvals(Ad) if n else np.zeros(0)
    bad = eig[(np.abs(eig.imag) < 1e-12) & (eig.real <= 1e-12)]
    if bad.size:
        raise DesignError(
            f"pole(s) at z = {', '.join(f'{p.real:.4g}' for p in bad)} on the non-positive real axis "
            "have no continuous zero-order-hold equivalent")
    aug = np.eye(n + m)
    aug[:n, :n], aug[:n, n:] = Ad, Bd
    try:
        L = matfun.logm(aug) / dt  # real by the eigenvalue check; the same bits in every process
    except ValueError as exc:  # e.g. poles next to the negative real axis: no convergence
        raise DesignError(f"no continuous zero-order-hold equivalent: {exc}") from None
    return L[:n, :n], L[:n, n:]


def residualize(A, B, slow, fast) -> tuple[np.ndarray, np.ndarray]:
    """Singular-perturbation reduction: set the ``fast`` states' derivatives to zero.

    ``x_f = -A_ff^-1 (A_fs x_s + B_f u)`` substituted into the slow rows
    gives ``A_r = A_ss - A_sf A_ff^-1 A_fs``, ``B_r = B_s - A_sf A_ff^-1 B_f``.
    States not in ``slow`` or ``fast`` are dropped (taken as zero).
    """
    A, B = _check_ab(A, B)
    slow, fast = list(slow), list(fast)
    Aff = A[np.ix_(fast, fast)]
    if np.linalg.matrix_rank(Aff) < len(fast):
        raise DesignError("residualize: A_ff is singular (fast states have an integrator)")
    Asf = A[np.ix_(slow, fast)]
    Ar = A[np.ix_(slow, slow)] - Asf @ np.linalg.solve(Aff, A[np.ix_(fast, slow)])
    Br = B[slow, :] - Asf @ np.linalg.solve(Aff, B[fast, :])
    return Ar, Br


@dataclass(frozen=True)
class ReducedObserver:
    """Reduced-order (Luenberger) observer for the unmeasured states ``x_u``.

    With ``z`` the observer state: ``z' = Az z + Bzm x_m + Bzu u`` (or
    ``z[k+1] = ...`` in discrete time) and ``x_u_hat = z + L x_m``.
    ``measured``/``unmeasured`` are index lists into the plant state.
    """

    measured: tuple[int, ...]
    unmeasured: tuple[int, ...]
    L: np.ndarray
    Az: np.ndarray
    Bzm: np.ndarray
    Bzu: np.ndarray
    dt: float | None

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.Az)

    def init_z(self, x_m, x_u_guess=None) -> np.ndarray:
        """Observer state that makes ``x_u_hat`` equal ``x_u_guess`` (default zero)."""
        xu = np.zeros(len(self.unmeasured)) if x_u_guess is None else np.asarray(x_u_guess, float)
        return xu - self.L @ np.asarray(x_m, float)


def reduced_observer(A, B, measured, poles=None, qn=None, rn=None,
                     dt: float | None = None) -> ReducedObserver:
    """Design a reduced-order observer for the states not in ``measured``.

    Partition ``x = [x_m; x_u]``. The unmeasured states are seen through
    ``x_m' - A11 x_m - B1 u = A12 x_u``; the error ``e = x_u - x_u_hat``
    obeys ``e' = (A22 - L A12) e``. ``L`` comes from placing the poles of
    ``A22 - L A12`` at ``poles`` (s- or z-plane to match ``dt``), or from a
    Kalman design (``control.lqe`` / ``control.dlqe``) with process noise
    ``qn`` on ``x_u`` and measurement noise ``rn`` on the derived output.
    ``A, B`` are the plant in the same time domain as ``dt``.
    """
    A, B = _check_ab(A, B)
    n = A.shape[0]
    m_idx = [int(i) for i in measured]
    if len(set(m_idx)) != len(m_idx) or not all(0 <= i < n for i in m_idx):
        raise DesignError(f"measured indices {m_idx} must be distinct and in 0..{n - 1}")
    u_idx = [i for i in range(n) if i not in m_idx]
    if not u_idx:
        raise DesignError("reduced_observer: every state is measured; nothing to observe")
    A11, A12 = A[np.ix_(m_idx, m_idx)], A[np.ix_(m_idx, u_idx)]
    A21, A22 = A[np.ix_(u_idx, m_idx)], A[np.ix_(u_idx, u_idx)]
    B1, B2 = B[m_idx, :], B[u_idx, :]
    nu = len(u_idx)
    _check_rank(control.obsv(A22, A12), nu, "reduced_observer: (A22, A12) is not observable")
    if poles is not None:
        poles = np.asarray(poles, complex).ravel()
        if poles.size != nu:
            raise DesignError(f"reduced_observer: {poles.size} poles for {nu} unmeasured states")
        L = np.asarray(control.place(A22.T, A12.T, poles)).T
    elif qn is not None and rn is not None:
        qn, rn = _mat(qn, "qn"), _mat(rn, "rn")
        if qn.shape != (nu, nu) or rn.shape != (len(m_idx), len(m_idx)):
            raise DesignError(f"qn must be {(nu, nu)} and rn {(len(m_idx),) * 2}")
        fn = control.lqe if dt is None else control.dlqe
        L = np.asarray(fn(A22, np.eye(nu), A12, qn, rn)[0])
    else:
        raise DesignError("reduced_observer: give poles, or both qn and rn")
    Az = A22 - L @ A12
    Bzm = Az @ L + A21 - L @ A11
    Bzu = B2 - L @ B1
    return ReducedObserver(tuple(m_idx), tuple(u_idx), L, Az, Bzm, Bzu, dt)


def input_margins(plant: control.StateSpace, controller: control.StateSpace) -> list[dict]:
    """Gain/phase margins with the loop broken at each plant input in turn.

    ``plant`` maps inputs ``u`` to measurements ``y``; ``controller`` maps
    ``y`` to ``u`` and is *applied* as ``u = controller(y)`` (positive
    feedback, the ``u = F x`` convention). For channel ``i`` the other
    channels stay closed and ``L_i = -T_ii`` (negative-feedback loop gain)
    goes to :func:`control.stability_margins`. Both systems must share a
    time base. Returns one dict per input: ``gm`` (upper gain margin, ratio),
    ``gm_low`` (lower gain margin, > 0 when L_i is open-loop unstable),
    ``pm_deg`` (smallest phase margin), ``sm`` (min |1 + L| on the grid) and the
    crossover frequencies ``wpc``/``wgc`` (lists, rad/s).
    """
    if plant.ninputs != controller.noutputs or plant.noutputs != controller.ninputs:
        raise DesignError(f"plant is {plant.noutputs}x{plant.ninputs}, controller is "
                          f"{controller.noutputs}x{controller.ninputs}: they do not close a loop")
    loop = control.series(plant, controller)  # u_in -> u_out
    m = plant.ninputs
    out = []
    for i in range(m):
        others = np.eye(m)
        others[i, i] = 0.0
        closed = control.feedback(loop, control.ss([], [], [], others, loop.dt), sign=1)
        Li = -control.ss(closed.A, closed.B[:, [i]], closed.C[[i], :], closed.D[[i], [i]], loop.dt)
        # A dense frequency grid: the polynomial method is ill-conditioned on
        # high-order discrete loops. For an open-loop-unstable L_i, gm < 1 is a
        # gain-reduction margin (the loop goes unstable below that gain).
        w_hi = np.pi / loop.dt if loop.dt else 1e3
        omega = np.logspace(-3, np.log10(w_hi) - 1e-3, 4000)
        fr = control.frd(Li, omega)
        gms, pms, _, wpcs, wgcs, _ = control.stability_margins(fr, returnall=True)
        gms, pms = np.atleast_1d(gms), np.atleast_1d(pms)
        up = [g for g in gms if g > 1.0]
        low = [g for g in gms if g < 1.0]
        pm = float(np.min(np.abs(pms))) if pms.size else float("inf")
        sm = float(np.min(np.abs(1.0 + np.squeeze(fr.complex))))
        out.append({"gm": float(min(up)) if up else float("inf"),
                    "gm_low": float(max(low)) if low else 0.0,
                    "pm_deg": pm, "sm": sm,
                    "wpc": [float(w) for w in np.atleast_1d(wpcs)],
                    "wgc": [float(w) for w in np.atleast_1d(wgcs)]})
    return out


def modes(eigs, dt: float | None = None) -> list[dict]:
    """Natural frequency (rad/s) and damping of each eigenvalue (z-plane mapped with ``log(z)/dt``)."""
    out = []
    for e in np.asarray(eigs, complex).ravel():
        s = np.log(e) / dt if dt is not None else e
        wn = float(abs(s))
        zeta = float(-s.real / wn) if wn > 0 else 1.0
        out.append({"re": float(s.real), "im": float(s.imag), "wn_rad_s": wn, "zeta": zeta})
    out.sort(key=lambda d: (d["wn_rad_s"], d["im"]))
    return out


def place_pair_static_output(A, b, C, pole: complex) -> np.ndarray:
    """Static output feedback ``u = k y`` (one input, two outputs) placing a complex pair.

    The closed-loop characteristic polynomial ``det(sI - A - b k C)`` is
    affine in the two gains, so requiring it to vanish at ``pole`` (real and
    imaginary parts) gives two linear equations. The remaining poles fall
    where they fall; check them. Returns ``k`` (1 x 2).
    """
    A, b = _check_ab(A, b)
    C = _mat(C, "C")
    if b.shape[1] != 1 or C.shape != (2, A.shape[0]):
        raise DesignError(f"need one input and two outputs, got B {b.shape}, C {C.shape}")
    pole = complex(pole)
    if pole.imag == 0:
        raise DesignError("place_pair_static_output needs a complex pole")
    n = A.shape[0]

    def charpoly(k):
        return np.linalg.det(pole * np.eye(n) - A - b @ np.atleast_2d(k) @ C)

    c0 = charpoly([0.0, 0.0])
    c1, c2 = charpoly([1.0, 0.0]) - c0, charpoly([0.0, 1.0]) - c0
    M = np.array([[c1.real, c2.real], [c1.imag, c2.imag]])
    if abs(np.linalg.det(M)) < 1e-12 * max(1.0, np.abs(M).max() ** 2):
        raise DesignError("place_pair_static_output: the pair cannot be placed with these outputs")
    k = np.linalg.solve(M, [-c0.real, -c0.imag])
    return k.reshape(1, 2)
