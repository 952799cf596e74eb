"""Frequency-response identification (CIFER-style, seed 4.1 / 4.3.1).

1. :func:`estimate_frf`: H1 estimate ``H = G_uy / G_uu`` with Welch-averaged
   spectra (``scipy.signal.csd`` / ``welch``, Hann windows, 50 % overlap)
   and the coherence ``gamma^2 = |G_uy|^2 / (G_uu G_yy)``.
2. :func:`fit_frf`: weighted least squares of a parametric model's complex
   response to the estimate over the frequencies where the coherence is at
   least ``min_coherence`` (``scipy.optimize.least_squares``). Residuals are
   the relative complex errors ``(H_model - H) / |H|`` weighted with CIFER's
   coherence weight ``W = (1.58 (1 - exp(-gamma^2)))^2``.
3. Cramer-Rao bounds from the Jacobian at the solution:
   ``cov = s^2 (J^T J)^-1`` with ``s^2`` the residual variance
   (``2 cost / (n_res - n_par)``), ``CR_j = sqrt(cov_jj)``; the insensitivity
   bound ``s / sqrt((J^T J)_jj)`` (the parameter's effect alone) is given too.
   A large CR bound (or CR/|value| > ~20 %) flags a parameter that cannot be
   identified: fix it (the ``fixed`` dict) from first principles or the base
   model and fit again, as the seed does.

Models are callables ``model(params: dict, s: ndarray complex) -> ndarray``
returning the response ``(n_freq,)`` (SISO) or ``(n_freq, n_out)`` for several
responses fitted together; :func:`ss_response` builds one from ``(A, B, C, D)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal


class FitError(ValueError):
    """Too few coherent frequencies, or a parameter problem."""


@dataclass
class Frf:
    """A measured frequency response: ``freq_hz`` (n,), ``H`` (n,) complex, ``coherence`` (n,)."""

    freq_hz: np.ndarray
    H: np.ndarray
    coherence: np.ndarray

    def band(self, f_lo: float, f_hi: float, min_coherence: float = 0.0) -> np.ndarray:
        """Boolean mask of usable frequencies."""
        return (self.freq_hz >= f_lo) & (self.freq_hz <= f_hi) & (self.coherence >= min_coherence)


def estimate_frf(u, y, rate_hz: float, window_s: float = 20.0, overlap: float = 0.5) -> Frf:
    """H1 frequency response and coherence of ``y`` to ``u`` (1-D, same length)."""
    u, y = np.asarray(u, float).ravel(), np.asarray(y, float).ravel()
    if u.size != y.size:
        raise FitError(f"u has {u.size} samples, y has {y.size}")
    nper = min(u.size, int(round(window_s * rate_hz)))
    if nper < 16:
        raise FitError(f"segment of {u.size} samples too short for a frequency response")
    kw = dict(fs=rate_hz, nperseg=nper, noverlap=int(overlap * nper), window="hann", detrend="constant")
    f, Guu = signal.welch(u, **kw)
    _, Gyy = signal.welch(y, **kw)
    _, Guy = signal.csd(u, y, **kw)  # conj(U) Y
    with np.errstate(divide="ignore", invalid="ignore"):
        H = Guy / Guu
        coh = np.abs(Guy) ** 2 / (Guu * Gyy)
    ok = np.isfinite(H) & np.isfinite(coh)
    return Frf(f[ok], H[ok], np.clip(coh[ok], 0.0, 1.0))


def ss_response(build):
    """Model callable from ``build(params) -> (A, B, C, D)`` (single input, several outputs)."""

    def model(params: dict, s: np.ndarray) -> np.ndarray:
        A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in build(params))
        n = A.shape[0]
        out = np.empty((s.size, C.shape[0]), complex)
        for k, sk in enumerate(s):
            out[k] = (C @ np.linalg.solve(sk * np.eye(n) - A, B) + D)[:, 0]
        return out[:, 0] if out.shape[1] == 1 else out

    return model


@dataclass
class FrfFit:
    """Result of :func:`fit_frf`. ``cr`` and ``insens`` are per free parameter."""

    params: dict[str, float]
    free: list[str]
    cr: dict[str, float]
    insens: dict[str, float]
    cost: float
    n_freq: int
    success: bool
    message: str

    def cr_percent(self, name: str) -> float:
        v = abs(self.params[name])
        return 100.0 * self.cr[name] / v if v > 0 else float("inf")

    def as_dict(self) -> dict:
        return {"params": self.params, "free": self.free,
                "cramer_rao": self.cr, "insensitivity": self.insens,
                "cost": self.cost, "n_freq": self.n_freq, "success": self.success}


def fit_frf(model, p0: dict[str, float], frfs, masks=None, fixed: dict[str, float] | None = None,
            bounds: dict[str, tuple[float, float]] | None = None) -> FrfFit:
    """Fit ``model`` to one or several measured responses.

    Parameters
    ----------
    model : callable
        ``model(params, s)`` -> (n,) or (n, k) complex; column ``c`` is
        compared with ``frfs[c]``.
    p0 : dict
        Starting values of every parameter.
    frfs : Frf or list of Frf
        Measured responses (all on the same frequency grid).
    masks : bool array or list of them, optional
        Frequencies to use per response (default: coherence >= 0.6).
    fixed : dict, optional
        Parameters held at the given values (not identified).
    bounds : dict, optional
        (lo, hi) per free parameter.
    """
    frfs = [frfs] if isinstance(frfs, Frf) else list(frfs)
    if masks is None:
        masks = [f.coherence >= 0.6 for f in frfs]
    elif isinstance(masks, np.ndarray) and masks.dtype == bool and masks.ndim == 1:
        masks = [masks]
    fixed = dict(fixed or {})
    unknown = [k for k in fixed if k not in p0]
    if unknown:
        raise FitError(f"fixed parameters {unknown} are not model parameters {sorted(p0)}")
    free = [k for k in p0 if k not in fixed]
    if not free:
        raise FitError("every parameter is fixed: nothing to identify")
    n_used = sum(int(np.sum(m)) for m in masks)
    if n_used < len(free):
        raise FitError(f"{n_used} coherent frequencies for {len(free)} free parameters")
    s = 2j * np.pi * frfs[0].freq_hz
    w = [np.sqrt((1.58 * (1.0 - np.exp(-f.coherence[m]))) ** 2) for f, m in zip(frfs, masks)]
    meas = [f.H[m] for f, m in zip(frfs, masks)]
    scale = [np.maximum(np.abs(h), 1e-9 * max(np.max(np.abs(h)), 1e-30)) for h in meas]

    def params_of(x):
        p = dict(fixed)
        p.update(zip(free, x))
        return {k: p[k] for k in p0}

    def resid(x):
        H = model(params_of(x), s)
        H = H[:, None] if H.ndim == 1 else H
        r = []
        for c, m in enumerate(masks):
            e = w[c] * (H[m, c] - meas[c]) / scale[c]
            r.extend([e.real, e.imag])
        return np.concatenate(r)

    x0 = np.array([p0[k] for k in free], float)
    lo = np.array([(bounds or {}).get(k, (-np.inf, np.inf))[0] for k in free])
    hi = np.array([(bounds or {}).get(k, (-np.inf, np.inf))[1] for k in free])
    if np.any(x0 < lo) or np.any(x0 > hi):
        bad = [k for k, v, a, b in zip(free, x0, lo, hi) if not a <= v <= b]
        raise FitError(f"starting values of {bad} are outside their bounds")
    sol = optimize.least_squares(resid, x0, bounds=(lo, hi), x_scale="jac", method="trf",
                                 xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=100 * (len(free) + 1))
    J = sol.jac
    n_res = sol.fun.size
    s2 = 2.0 * sol.cost / max(1, n_res - len(free))
    JtJ = J.T @ J
    try:
        cov = s2 * np.linalg.inv(JtJ)
        cr = np.sqrt(np.abs(np.diag(cov)))
    except np.linalg.LinAlgError:
        cr = np.full(len(free), np.inf)
    ins = np.sqrt(s2) / np.sqrt(np.maximum(np.diag(JtJ), 1e-300))
    return FrfFit(params_of(sol.x), free, dict(zip(free, cr.tolist())), dict(zip(free, ins.tolist())),
                  float(sol.cost), n_used, bool(sol.success), str(sol.message))


def tf_response(num_names, den_names, delay_name: str | None = None):
    """Model callable of ``(sum n_k s^k) / (s^n + sum d_k s^k) * exp(-tau s)``.

    ``num_names`` / ``den_names`` list parameter names in descending powers
    (the denominator's leading 1 is implicit).
    """

    def model(params: dict, s: np.ndarray) -> np.ndarray:
        num = np.polyval([params[n] for n in num_names], s)
        den = np.polyval([1.0] + [params[n] for n in den_names], s)
        H = num / den
        if delay_name:
            H = H * np.exp(-params[delay_name] * s)
        return H

    return model


@dataclass
class MimoFrf:
    """Conditioned MIMO response ``H[f, out, in]`` and each output's multiple coherence ``coh[f, out]``."""

    freq_hz: np.ndarray
    H: np.ndarray
    coherence: np.ndarray

    def pair(self, out: int, inp: int) -> Frf:
        return Frf(self.freq_hz, self.H[:, out, inp], self.coherence[:, out])


def _fft_spectra(sets, rate_hz, smooth_bins):
    """Full-record spectra, summed over the sets, averaged over ``smooth_bins`` adjacent bins."""
    n = max(u.shape[0] for u, _ in sets)
    nfft = int(2 ** np.ceil(np.log2(n)))
    f = np.fft.rfftfreq(nfft, 1.0 / rate_hz)
    Guu = Guy = Gyy = 0
    for u, y in sets:
        U = np.fft.rfft(u - u.mean(axis=0), nfft, axis=0)
        Y = np.fft.rfft(y - y.mean(axis=0), nfft, axis=0)
        Guu = Guu + np.einsum("ka,kb->kab", np.conj(U), U)
        Guy = Guy + np.einsum("ka,kc->kac", np.conj(U), Y)
        Gyy = Gyy + np.abs(Y) ** 2
    k = max(1, int(smooth_bins))
    m = (f.size // k) * k

    def avg(G):
        return G[:m].reshape(m // k, k, *G.shape[1:]).mean(axis=1)

    return avg(f), avg(Guu), avg(Guy), avg(Gyy)


def estimate_frf_mimo(datasets, rate_hz: float, window_s: float = 20.0, overlap: float = 0.5,
                      method: str = "fft", smooth_bins: int = 5) -> MimoFrf:
    """MIMO H1 estimate from several experiments (e.g. one sweep per input channel).

    Spectral matrices ``G_uu`` (m x m) and ``G_uy`` (m x p) are Welch-averaged
    in each data set and summed over the sets, then ``H^T = G_uu^-1 G_uy``
    per frequency: the response to each input with the others held at zero,
    even when feedback correlates the inputs within one experiment, as long as
    the experiments together excite every input independently (CIFER's
    conditioned frequency responses).

    ``method="fft"`` (default) transforms each whole record (which should
    start and end near rest: a lead-in and a tail) and averages the
    spectral matrices over ``smooth_bins`` neighbouring bins: no window
    leakage, which biases Welch estimates of slowly decaying closed-loop
    responses (found about 25 % error on the helicopter's reduced roll
    model with noise-free data). ``method="welch"`` uses ``window_s``
    Hann windows with ``overlap``.
    """
    sets = [(np.atleast_2d(np.asarray(u, float).T).T, np.atleast_2d(np.asarray(y, float).T).T)
            for u, y in datasets]
    if method == "fft":
        f, Guu, Guy, Gyy = _fft_spectra(sets, rate_hz, smooth_bins)
        return _solve_mimo(f, Guu, Guy, Gyy)
    if method != "welch":
        raise FitError(f"unknown spectral method {method!r} (fft | welch)")
    nper = int(round(window_s * rate_hz))
    if any(u.shape[0] < nper for u, _ in sets):
        raise FitError(f"every data set must be at least window_s = {window_s} s long")
    kw = dict(fs=rate_hz, nperseg=nper, noverlap=int(overlap * nper), window="hann", detrend="constant")
    m, p = sets[0][0].shape[1], sets[0][1].shape[1]
    f = None
    Guu = Guy = Gyy = 0
    for u, y in sets:
        f, _ = signal.welch(u[:, 0], **kw)
        uu = np.empty((f.size, m, m), complex)
        uy = np.empty((f.size, m, p), complex)
        yy = np.empty((f.size, p))
        for a in range(m):
            for b in range(m):
                uu[:, a, b] = signal.csd(u[:, a], u[:, b], **kw)[1]
            for c in range(p):
                uy[:, a, c] = signal.csd(u[:, a], y[:, c], **kw)[1]
        for c in range(p):
            yy[:, c] = signal.welch(y[:, c], **kw)[1]
        Guu, Guy, Gyy = Guu + uu, Guy + uy, Gyy + yy
    return _solve_mimo(f, Guu, Guy, Gyy)


def _solve_mimo(f, Guu, Guy, Gyy) -> MimoFrf:
    keep = np.array([np.linalg.cond(Guu[k]) < 1e8 for k in range(f.size)])
    keep[0] = False  # DC: trim removal leaves nothing there
    f, Guu, Guy, Gyy = f[keep], Guu[keep], Guy[keep], Gyy[keep]
    Ht = np.linalg.solve(Guu, Guy)  # (n, m, p)
    coh = np.real(np.einsum("kap,kap->kp", np.conj(Guy), Ht)) / Gyy
    return MimoFrf(f, np.transpose(Ht, (0, 2, 1)), np.clip(coh, 0.0, 1.0))
