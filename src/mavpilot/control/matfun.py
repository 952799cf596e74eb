"""Matrix exponential and logarithm in plain Python floats: the same bits in every process.

``scipy.linalg.expm`` and ``logm`` run on BLAS/LAPACK kernels whose rounding
follows the arrays' memory alignment, so one matrix gave one of two results
from run to run, and a seed two flights that parted in the last digits (the
wing plant's continuous model, found by hashing flights in fresh processes).
These are for the small matrices of a plant's (un)discretisation, computed
once per model and step size: Python's float arithmetic in a fixed order
is reproducible where the kernels are not. Both agree with scipy to ~1e-13
on well-conditioned matrices (the plants'); logm's square roots invert
explicitly, so an ill-conditioned matrix (condition ~1e10) loses digits
(~1e-7). Failures raise ValueError.

Lists of lists inside, numpy arrays in and out.
"""

from __future__ import annotations

import math

import numpy as np

_MAX_TERMS = 60


def _square(M, name: str) -> list[list[float]]:
    A = np.asarray(M, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.all(np.isfinite(A)):
        raise ValueError(f"{name} needs a finite square matrix, got shape {A.shape}")
    return A.tolist()


def _eye(n: int) -> list[list[float]]:
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def _mul(P, Q) -> list[list[float]]:
    cols = list(zip(*Q))
    return [[sum(a * b for a, b in zip(row, col)) for col in cols] for row in P]


def _norm1(P) -> float:
    """Max absolute row sum (the infinity norm)."""
    return max((sum(abs(v) for v in row) for row in P), default=0.0)


def _inv(P) -> list[list[float]]:
    """Gauss-Jordan with partial pivoting."""
    n = len(P)
    A = [row[:] + e for row, e in zip(P, _eye(n))]
    for c in range(n):
        piv = max(range(c, n), key=lambda r: abs(A[r][c]))
        if A[piv][c] == 0.0:
            raise ValueError("singular matrix")
        A[c], A[piv] = A[piv], A[c]
        inv_p = 1.0 / A[c][c]
        A[c] = [v * inv_p for v in A[c]]
        pivot_row = A[c]
        for r in range(n):
            if r != c:
                f = A[r][c]
                if f != 0.0:
                    A[r] = [a - f * b for a, b in zip(A[r], pivot_row)]
    return [row[n:] for row in A]


def expm(M) -> np.ndarray:
    """e^M by scaling and squaring a Taylor series."""
    rows = _square(M, "expm")
    n = len(rows)
    norm, squarings = _norm1(rows), 0
    if not math.isfinite(norm):
        raise ValueError("expm: the matrix is too large (its row sums overflow)")
    while norm > 0.5:  # the Taylor terms then shrink at least as 0.5^k / k!
        norm *= 0.5
        squarings += 1
    scale = 0.5 ** squarings
    X = [[v * scale for v in row] for row in rows]
    E, term = _eye(n), _eye(n)
    for k in range(1, _MAX_TERMS):
        term = [[v / k for v in row] for row in _mul(term, X)]
        E = [[e + t for e, t in zip(er, tr)] for er, tr in zip(E, term)]
        if _norm1(term) < 1e-18:
            break
    for _ in range(squarings):
        E = _mul(E, E)
    return np.array(E)


def _sqrtm(X) -> list[list[float]]:
    """Principal square root (product form of the Denman-Beavers iteration)."""
    n = len(X)
    I = _eye(n)
    Mk, Y = [row[:] for row in X], [row[:] for row in X]
    for _ in range(_MAX_TERMS):
        Mi = _inv(Mk)
        Y = _mul(Y, [[0.5 * (a + b) for a, b in zip(ir, mr)] for ir, mr in zip(I, Mi)])
        Mk = [[0.5 + 0.25 * (a + b) if i == j else 0.25 * (a + b) for j, (a, b) in enumerate(zip(mr, ir))]
              for i, (mr, ir) in enumerate(zip(Mk, Mi))]
        if _norm1([[v - e for v, e in zip(mr, er)] for mr, er in zip(Mk, I)]) < 1e-15:
            return Y
    raise ValueError("sqrtm: no convergence")


def logm(M) -> np.ndarray:
    """Principal logarithm of a real matrix with no eigenvalue on the closed negative real axis
    (inverse scaling and squaring: square roots until near I, then the Mercator series)."""
    X = _square(M, "logm")
    n = len(X)
    I = _eye(n)
    roots = 0
    while _norm1([[v - e for v, e in zip(xr, er)] for xr, er in zip(X, I)]) > 0.25:
        if roots == _MAX_TERMS:
            raise ValueError("logm: the square roots do not approach I")
        X = _sqrtm(X)
        roots += 1
    E = [[v - e for v, e in zip(xr, er)] for xr, er in zip(X, I)]
    L = [[0.0] * n for _ in range(n)]
    P = [row[:] for row in E]
    for k in range(1, 4 * _MAX_TERMS):
        c = (1.0 if k % 2 else -1.0) / k
        L = [[lv + c * pv for lv, pv in zip(lr, pr)] for lr, pr in zip(L, P)]
        if _norm1(P) / k < 1e-18:
            break
        P = _mul(P, E)
    scale = 2.0 ** roots
    return np.array([[v * scale for v in row] for row in L])
