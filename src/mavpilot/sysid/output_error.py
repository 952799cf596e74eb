"""Output-error / prediction-error fit of a continuous angle model from its measured rate (wing (7), (8)).

The model is an angle ``Y(s)/U(s) = N(s) / (P_fix(s) D(s))``, strictly
proper, with some poles known (``fixed_poles_s``, e.g. a vehicle file's
rate-to-angle map) and the monic ``D(s)`` free; the measurement is the
angle's time derivative sampled at ``rate_hz`` with the input held over each
sample (zero-order hold), the way a gyro (or an Euler-rate derived from it)
sees a ZOH-driven plant: with ``x`` the state of any realisation
``(A, B, C)`` of the angle model, ``y_k = C A x_k + C B u_(k-1)``.

Fit: variable projection. For given ``D`` the output is linear in the
numerator coefficients, in each record's initial state (the free response
spans the model's modes) and in a per-record offset; those are solved by
linear least squares and ``D``'s coefficients by
``scipy.optimize.least_squares`` on the projected residual. Cramer-Rao
bounds come from the full Jacobian at the solution (numerator, initial
states and offsets included), scaled by the residual variance, as
:func:`mavpilot.sysid.freqresp.fit_frf` does for its parameters.

With ``noise_order > 0`` the residual is whitened by a fitted AR noise
model before the projection (a prediction-error fit with
``H = 1 / C(q)``): output error is consistent in closed loop only for white
noise, because the loop feeds past noise into the input.

Everything here is plain numpy in / out; units are the caller's (the wing
pipeline uses degrees and deg/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, signal
from scipy.linalg import expm


class OeError(ValueError):
    """Bad input to the output-error fit (shapes, orders, non-finite data)."""


def euler_rates(p, q, r, phi, theta):
    """(phi_dot, theta_dot, psi_dot) from body rates p q r and roll, pitch (same angle units as rates per s).

    Angles in rad; rates in any unit per second (the result has the rates' unit).
    """
    p, q, r, phi, theta = (np.asarray(a, float) for a in (p, q, r, phi, theta))
    sph, cph, tth = np.sin(phi), np.cos(phi), np.tan(theta)
    return p + (q * sph + r * cph) * tth, q * cph - r * sph, (q * sph + r * cph) / np.cos(theta)


def _companion(den: np.ndarray):
    """Controllable-canonical (A, B) of ``1/den`` (den monic, descending); state x[0] is the highest derivative."""
    n = len(den) - 1
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    B[0] = 1.0
    return A, B


def forced_columns(den_s, u, rate_hz: float) -> np.ndarray:
    """(N, n) sampled rate responses to ``u`` (zero start) of numerator ``s^(n-1) .. s^0`` over ``den_s``.

    Column ``j`` is the measured rate when the angle model's numerator is the
    single coefficient of ``s^(n-1-j)``: the output is linear in the numerator.
    """
    den = np.asarray(den_s, float)
    A, B = _companion(den / den[0])
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = A, B
    E = expm(aug / rate_hz)
    Ad, Bd = E[:n, :n], E[:n, n:]
    u = np.asarray(u, float)
    # x_k driven by u_0 .. u_(k-1); ydot = C (A x_k + B u_(k-1)); C = numerator coefficients
    num, dd = signal.ss2tf(Ad, Bd, A, np.zeros((n, 1)))
    cols = np.column_stack([signal.lfilter(num[i], dd, u) for i in range(n)])
    u_prev = np.concatenate([[0.0], u[:-1]])
    cols += np.outer(u_prev, B)
    return cols


def free_columns(poles_s, n_samples: int, rate_hz: float, offset: bool = True) -> np.ndarray:
    """Real basis of the free responses (one column per pole, Re/Im for a pair) plus a constant."""
    cols, seen = [], []
    k = np.arange(n_samples)
    for p in np.asarray(poles_s, complex):
        if any(abs(p - np.conj(s)) < 1e-9 * max(1.0, abs(p)) for s in seen):
            continue
        seen.append(p)
        z = np.exp(p / rate_hz) ** k
        cols.append(z.real)
        if abs(p.imag) > 1e-12:
            cols.append(z.imag)
    if offset:
        cols.append(np.ones(n_samples))
    return np.column_stack(cols)


def rate_response(num_s, den_s, u, rate_hz: float) -> np.ndarray:
    """Sampled rate of the angle model ``num_s/den_s`` driven by ``u`` from rest."""
    den = np.asarray(den_s, float)
    num = np.asarray(num_s, float) / den[0]
    n = len(den) - 1
    num = np.concatenate([np.zeros(n - len(num)), num]) if len(num) < n else num[-n:]
    return forced_columns(den, u, rate_hz) @ num


@dataclass
class OeFit:
    """Result of :func:`fit_rate_oe`.

    Attributes
    ----------
    num_s, den_s : ndarray
        Angle model ``num_s / den_s`` in descending powers of s (den monic, fixed poles included).
    poles_s : ndarray
        The free poles (rad/s), sorted by magnitude.
    fixed_poles_s : ndarray
        The poles held at their given values.
    dc_gain : float
        Angle per input at s = 0 (inf if a fixed pole is at 0).
    cr_poles_percent : ndarray
        Cramer-Rao bound of each free pole, % of its magnitude.
    cr_dc_percent : float
        Cramer-Rao bound of ``dc_gain``, %.
    sigma : float
        Residual rms (output units; whitened residual when ``noise_ar`` is not empty).
    noise_ar : ndarray
        ``c_1 .. c_n`` of the AR noise model's ``C(q)`` (empty for output error).
    """

    num_s: np.ndarray
    den_s: np.ndarray
    poles_s: np.ndarray
    fixed_poles_s: np.ndarray
    dc_gain: float
    cr_poles_percent: np.ndarray
    cr_dc_percent: float
    sigma: float
    n_samples: int
    success: bool
    cost: float
    extra: dict = field(default_factory=dict)
    noise_ar: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def discrete(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """ZOH discretisation of the angle model at ``dt_s`` as (num, den) in z (descending)."""
        import control

        d = control.c2d(control.tf(self.num_s, self.den_s), dt_s, "zoh")
        return np.asarray(d.num[0][0], float), np.asarray(d.den[0][0], float)

    def as_dict(self) -> dict:
        return {"num_s": self.num_s.tolist(), "den_s": self.den_s.tolist(),
                "poles_s": [str(np.round(p, 4)) for p in self.poles_s],
                "fixed_poles_s": [str(np.round(p, 4)) for p in self.fixed_poles_s],
                "dc_gain": self.dc_gain, "cr_poles_percent": self.cr_poles_percent.tolist(),
                "cr_dc_percent": self.cr_dc_percent, "sigma": self.sigma, "success": self.success,
                "noise_ar": self.noise_ar.tolist()}


def _check(records, rate_hz):
    if not rate_hz > 0 or not np.isfinite(rate_hz):
        raise OeError(f"rate_hz must be a positive number, got {rate_hz!r}")
    out = []
    for k, (u, y) in enumerate(records):
        u, y = np.asarray(u, float).ravel(), np.asarray(y, float).ravel()
        if u.size != y.size or u.size < 10:
            raise OeError(f"record {k}: u and y must have the same length >= 10, got {u.size}, {y.size}")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
            raise OeError(f"record {k}: non-finite samples in u or y")
        out.append((u, y))
    if not out:
        raise OeError("no records to fit")
    return out


def _design(den, poles, recs, rate_hz):
    """Stacked regressor [numerator | per-record free responses + offsets] and the measured y."""
    n = len(den) - 1
    blocks = [(forced_columns(den, u, rate_hz), free_columns(poles, u.size, rate_hz)) for u, _ in recs]
    n_free = blocks[0][1].shape[1]
    tot = sum(u.size for u, _ in recs)
    Phi = np.zeros((tot, n + n_free * len(recs)))
    r0 = 0
    for i, (fc, fr) in enumerate(blocks):
        m = fc.shape[0]
        Phi[r0:r0 + m, :n] = fc
        Phi[r0:r0 + m, n + i * n_free:n + (i + 1) * n_free] = fr
        r0 += m
    return Phi


def _whiten(X, lengths, c: np.ndarray):
    """Each record's rows of ``X`` through the FIR ``1 + c_1 q^-1 + ...``, the first ``len(c)`` rows dropped.

    The dropped rows are where the filter would reach before the record's start.
    """
    C, skip, out, r0 = np.r_[1.0, c], len(c), [], 0
    for n in lengths:
        blk = X[r0:r0 + n]
        out.append((signal.lfilter(C, [1.0], blk, axis=0) if skip else blk)[skip:])
        r0 += n
    return np.concatenate(out, axis=0)


def fit_rate_oe(records, rate_hz: float, n_free_poles: int = 3, fixed_poles_s=(),
                start_poles_s=None, max_nfev: int = 400, noise_order: int = 0,
                fixed_zeros_s=()) -> OeFit:
    """Fit ``N(s) / (P_fix(s) D(s))`` to measured angle rates (module docstring).

    Parameters
    ----------
    records : sequence of (u, y)
        Input and measured rate samples per record (trim removed), same length each pair.
    rate_hz : float
        Sample rate (Hz); the input is held between samples.
    n_free_poles : int
        Order of the free monic ``D(s)``.
    fixed_poles_s : sequence of complex
        Known poles (rad/s; conjugate pairs both listed).
    start_poles_s : sequence of complex, optional
        Starting free poles; default a generic real pole at -1 and pairs at -3 +- 6j.
    noise_order : int
        0: output error (white output noise). ``n > 0``: prediction error with an
        AR(n) noise model, ``y = G u + e / C(q)``, ``C = 1 + c_1 q^-1 + .. + c_n q^-n``
        (Box-Jenkins with an all-pole noise filter): the residual is whitened by
        ``C`` and ``C`` is fitted jointly with ``D`` (after an output-error start).
        In closed loop coloured noise fed back into ``u`` biases output error;
        the whitened fit is consistent when ``C`` whitens the noise.
    fixed_zeros_s : sequence of complex
        Known zeros of ``N(s)`` (rad/s; conjugate pairs both listed): ``N = Z_fix M``
        and only ``M`` is fitted. For a zero the data cannot place, e.g. one that
        nearly cancels a pole: fixing it leaves that pole to the DC gain.
    """
    recs = _check(records, rate_hz)
    fixed = np.asarray(fixed_poles_s, complex)
    m, nc = int(n_free_poles), int(noise_order)
    if m < 1:
        raise OeError(f"n_free_poles must be >= 1, got {n_free_poles}")
    if nc < 0 or any(u.size <= 2 * nc + 10 for u, _ in recs):
        raise OeError(f"noise_order must be >= 0 and well below each record's length, got {noise_order}")
    if start_poles_s is None:
        start = [-1.0] * (m % 2) + [-3.0 + 6.0j, -3.0 - 6.0j] * (m // 2)
    else:
        start = list(start_poles_s)
    if len(start) != m:
        raise OeError(f"start_poles_s has {len(start)} poles, n_free_poles is {m}")
    p_fix = np.real(np.poly(fixed)) if fixed.size else np.array([1.0])
    zeros_fix = np.asarray(fixed_zeros_s, complex)
    n_num = len(fixed) + m - zeros_fix.size  # free numerator coefficients
    if n_num < 1:
        raise OeError(f"{zeros_fix.size} fixed zeros leave no numerator to fit (order {len(fixed) + m - 1})")
    # numerator coefficients (s^(n-1) .. s^0) = Tz @ free ones: N = Z_fix(s) M(s)
    z_poly = np.real(np.poly(zeros_fix)) if zeros_fix.size else np.array([1.0])
    Tz = np.column_stack([np.convolve(z_poly, np.eye(n_num)[j]) for j in range(n_num)])
    lengths = [u.size for u, _ in recs]
    y_all = np.concatenate([y for _, y in recs])

    def parts(a):
        den = np.polymul(p_fix, np.r_[1.0, a])
        poles = np.concatenate([fixed, np.roots(np.r_[1.0, a])])
        return den, poles

    def design(a):
        den, poles = parts(a)
        Phi = _design(den, poles, recs, rate_hz)
        n = len(den) - 1
        return np.hstack([Phi[:, :n] @ Tz, Phi[:, n:]]) if zeros_fix.size else Phi

    def solve(x):
        a, c = x[:m], x[m:]
        Phi = design(a)
        Pw, yw = _whiten(Phi, lengths, c), _whiten(y_all, lengths, c)
        scale = np.maximum(np.linalg.norm(Pw, axis=0), 1e-300)
        th = np.linalg.lstsq(Pw / scale, yw, rcond=1e-12)[0] / scale
        return th, yw - Pw @ th, Phi, Pw

    # diff_step: the simulated columns carry ~1e-10 relative round-off (polynomial
    # filters with poles near z = 1); scipy's default step (1.5e-8) turns that into
    # gradient noise that stops the solver early on the flat valley of the pair
    opts = dict(x_scale="jac", diff_step=1e-4, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)
    zeros = np.zeros(nc)
    sol = optimize.least_squares(lambda a: solve(np.r_[a, zeros])[1], np.real(np.poly(start))[1:], **opts)
    x, nfev = np.r_[sol.x, zeros], sol.nfev
    if nc:
        sol = optimize.least_squares(lambda v: solve(v)[1], x, **opts)
        x, nfev = sol.x, nfev + sol.nfev
    a, c = x[:m], x[m:]
    th, res, Phi, Pw = solve(x)
    den, _ = parts(a)
    num = Tz @ th[:n_num]
    # full Jacobian of the whitened residual over [a, c, linear parameters]
    raw = y_all - Phi @ th
    Ja = np.zeros((res.size, m))
    for i in range(m):
        h = 1e-4 * max(1.0, abs(a[i]))
        e = np.zeros(m)
        e[i] = h
        Ja[:, i] = -_whiten((design(a + e) - design(a - e)) @ th, lengths, c) / (2 * h)
    Jc = np.zeros((res.size, nc))
    for i in range(nc):  # d/dc_i of C(q) raw is raw delayed by i + 1 samples
        lag = np.zeros(nc)
        lag[i] = 1.0
        Jc[:, i] = _whiten(raw, lengths, lag) - _whiten(raw, lengths, np.zeros(nc))
    J = np.hstack([Ja, Jc, -Pw])
    dof = max(1, res.size - J.shape[1])
    s2 = float(res @ res) / dof
    sc = np.maximum(np.linalg.norm(J, axis=0), 1e-300)  # column scaling: J^T J spans many decades
    cov = s2 * np.linalg.pinv((J / sc).T @ (J / sc), rcond=1e-13) / np.outer(sc, sc)
    poles = np.roots(np.r_[1.0, a])
    order = np.argsort(np.abs(poles))
    poles = poles[order]

    def sorted_roots(x):
        r = np.roots(np.r_[1.0, x])
        return r[np.argsort(np.abs(r))]

    G = np.zeros((m, m))
    for i in range(m):
        h = 1e-7 * max(1.0, abs(a[i]))
        e = np.zeros(m)
        e[i] = h
        G[:, i] = (np.abs(sorted_roots(a + e)) - np.abs(sorted_roots(a - e))) / (2 * h)
    cr_p = 100.0 * np.sqrt(np.maximum(np.diag(G @ cov[:m, :m] @ G.T), 0.0)) / np.abs(poles)
    den0 = den[-1]
    if abs(den0) > 0:
        dc = float(num[-1] / den0)
        # dc = num_0 / den_0(a), num_0 = Tz[-1] . free numerator: gradient over [a, c, numerator]
        g = np.zeros(J.shape[1])
        g[m + nc:m + nc + n_num] = Tz[-1] / den0
        g[m - 1] = -num[-1] * p_fix[-1] / den0 ** 2
        cr_dc = 100.0 * float(np.sqrt(max(g @ cov @ g, 0.0))) / max(abs(dc), 1e-300)
    else:
        dc, cr_dc = float("inf"), float("nan")
    return OeFit(num_s=num, den_s=den, poles_s=poles, fixed_poles_s=fixed, dc_gain=dc,
                 cr_poles_percent=cr_p, cr_dc_percent=cr_dc, sigma=float(np.sqrt(s2)),
                 n_samples=int(res.size), success=bool(sol.success), cost=float(0.5 * res @ res),
                 extra={"nfev": int(nfev), "fixed_zeros_s": zeros_fix.tolist()}, noise_ar=np.asarray(c, float))
