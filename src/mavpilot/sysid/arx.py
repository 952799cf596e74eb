"""MIMO ARX least squares (the P15035 identification: na = 3, nb = 2, nk = 1 at 5 Hz).

Structure, one multi-input single-output equation per output ``i`` (a
diagonal A polynomial matrix, as the paper's models show: every input of one
output shares its denominator)::

    y_i[k] + sum_{l=1}^{na} a_il y_i[k-l] = sum_j sum_{l=0}^{nb-1} b_ijl u_j[k-nk-l] + e_i[k]

so ``G_ij(z) = (b_ij0 z^-nk + ... ) / (1 + a_i1 z^-1 + ... + a_ina z^-na)``.
Several data sets (segments) are stacked without mixing their histories.
The parameter covariance is ``sigma_i^2 (Phi^T Phi)^-1`` with the residual
variance ``sigma_i^2`` (dof-corrected).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal


class ArxError(ValueError):
    """Bad orders, too little data, or a singular regression."""


def resample(u: np.ndarray, y: np.ndarray, rate_hz: float, fit_rate_hz: float,
             method: str = "pick") -> tuple[np.ndarray, np.ndarray]:
    """Bring ``u``, ``y`` (N, .) from ``rate_hz`` to ``fit_rate_hz`` (an integer divisor).

    ``pick`` takes every k-th sample (exact for inputs held at the fit rate;
    the 10 Hz pre-filter is the only anti-aliasing); ``decimate`` applies
    scipy's zero-phase FIR anti-alias filter to both, then picks.
    """
    k = rate_hz / fit_rate_hz
    if abs(k - round(k)) > 1e-6 or round(k) < 1:
        raise ArxError(f"fit rate {fit_rate_hz} Hz must divide the log rate {rate_hz} Hz")
    k = int(round(k))
    if k == 1:
        return np.asarray(u, float), np.asarray(y, float)
    if method == "pick":
        return np.asarray(u, float)[::k], np.asarray(y, float)[::k]
    if method == "decimate":
        return (signal.decimate(u, k, ftype="fir", axis=0, zero_phase=True),
                signal.decimate(y, k, ftype="fir", axis=0, zero_phase=True))
    raise ArxError(f"unknown resampling method {method!r} (pick | decimate)")


@dataclass
class ArxModel:
    """Fitted ARX model. ``a`` (p, na), ``b`` (p, m, nb); ``cov[i]`` over [a_i, b_i.ravel()]."""

    na: int
    nb: int
    nk: int
    dt_s: float
    a: np.ndarray
    b: np.ndarray
    cov: list[np.ndarray]
    sigma: np.ndarray
    input_names: list[str]
    output_names: list[str]

    @property
    def n_lag(self) -> int:
        return max(self.na, self.nk + self.nb - 1)

    def num_den(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of ``G_ij`` in descending powers of z (equal lengths n_lag + 1)."""
        n = self.n_lag
        num = np.zeros(n + 1)
        num[self.nk:self.nk + self.nb] = self.b[i, j]
        den = np.zeros(n + 1)
        den[0] = 1.0
        den[1:self.na + 1] = self.a[i]
        return num, den

    def tf(self, i: int | None = None, j: int | None = None):
        """python-control TransferFunction: the whole (p x m) matrix, or ``G_ij``."""
        import control

        if i is not None:
            num, den = self.num_den(i, j)
            return control.tf(num, den, self.dt_s)
        p, m = self.b.shape[:2]
        nums = [[self.num_den(r, c)[0] for c in range(m)] for r in range(p)]
        dens = [[self.num_den(r, c)[1] for c in range(m)] for r in range(p)]
        return control.tf(nums, dens, self.dt_s)

    def poles(self, i: int) -> np.ndarray:
        return np.roots(np.concatenate([[1.0], self.a[i]]))

    def dc_gain(self, i: int, j: int) -> float:
        return float(np.sum(self.b[i, j]) / (1.0 + np.sum(self.a[i])))

    def std(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Standard deviations of (a_i, b_i) from the covariance."""
        s = np.sqrt(np.diag(self.cov[i]))
        return s[:self.na], s[self.na:].reshape(self.b.shape[1], self.nb)

    def predict(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One-step-ahead prediction from measured ``y`` (first n_lag samples copied)."""
        u, y = np.atleast_2d(u), np.atleast_2d(y)
        yhat = y.copy()
        for i in range(y.shape[1]):
            phi, _ = _regressors(u, y[:, i], self.na, self.nb, self.nk)
            yhat[self.n_lag:, i] = phi @ np.concatenate([self.a[i], self.b[i].ravel()])
        return yhat

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Free-run simulation from zero initial conditions, (N, p)."""
        u = np.atleast_2d(u)
        out = np.zeros((u.shape[0], self.b.shape[0]))
        for i in range(self.b.shape[0]):
            acc = np.zeros(u.shape[0])
            for j in range(u.shape[1]):
                num, den = self.num_den(i, j)
                acc += signal.lfilter(num, den, u[:, j])
            out[:, i] = acc
        return out


def _regressors(u: np.ndarray, yi: np.ndarray, na: int, nb: int, nk: int):
    n_lag = max(na, nk + nb - 1)
    N = yi.size
    if N <= n_lag + 1:
        raise ArxError(f"data set of {N} samples is too short for na={na}, nb={nb}, nk={nk}")
    cols = [-yi[n_lag - l:N - l] for l in range(1, na + 1)]
    for j in range(u.shape[1]):
        for l in range(nb):
            d = nk + l
            cols.append(u[n_lag - d:N - d, j])
    return np.column_stack(cols), yi[n_lag:]


def fit_arx(datasets, na: int = 3, nb: int = 2, nk: int = 1, dt_s: float = 0.2,
            input_names=None, output_names=None) -> ArxModel:
    """Least-squares MIMO ARX fit.

    Parameters
    ----------
    datasets : list of (u, y)
        Each ``u`` (N, m) and ``y`` (N, p), trim removed, sampled at ``dt_s``.
    na, nb, nk : int
        Denominator order, numerator length, input delay (samples); na >= 1, nb >= 1, nk >= 0.
    dt_s : float
        Sample time of the data (s).

    Raises
    ------
    ArxError
        Orders out of range, data too short, or a rank-deficient regression
        (an input without excitation).
    """
    if na < 1 or nb < 1 or nk < 0:
        raise ArxError(f"orders na={na}, nb={nb}, nk={nk}: need na >= 1, nb >= 1, nk >= 0")
    if not (dt_s > 0 and np.isfinite(dt_s)):
        raise ArxError(f"dt_s = {dt_s} must be positive")
    sets = [(np.atleast_2d(np.asarray(u, float).T).T, np.atleast_2d(np.asarray(y, float).T).T)
            for u, y in datasets]
    if not sets:
        raise ArxError("no data sets to fit")
    m, p = sets[0][0].shape[1], sets[0][1].shape[1]
    a = np.zeros((p, na))
    b = np.zeros((p, m, nb))
    cov, sig = [], np.zeros(p)
    for i in range(p):
        blocks = [_regressors(u, y[:, i], na, nb, nk) for u, y in sets]
        Phi = np.vstack([bl[0] for bl in blocks])
        Y = np.concatenate([bl[1] for bl in blocks])
        if not np.all(np.isfinite(Phi)) or not np.all(np.isfinite(Y)):
            raise ArxError("data contain NaN or inf")
        n_par = Phi.shape[1]
        if np.linalg.matrix_rank(Phi) < n_par:
            raise ArxError(f"output {i}: regression is rank deficient ({n_par} parameters); "
                           "is every input excited?")
        theta, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
        res = Y - Phi @ theta
        s2 = float(res @ res) / max(1, Y.size - n_par)
        cov.append(s2 * np.linalg.inv(Phi.T @ Phi))
        sig[i] = np.sqrt(s2)
        a[i] = theta[:na]
        b[i] = theta[na:].reshape(m, nb)
    return ArxModel(na, nb, nk, float(dt_s), a, b, cov, sig,
                    list(input_names or [f"u{j}" for j in range(m)]),
                    list(output_names or [f"y{i}" for i in range(p)]))
