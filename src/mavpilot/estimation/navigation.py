"""Navigation filter: position and velocity in local NED from GPS, baro and accel.

Three independent linear Kalman filters, one per NED axis. Down has the
state ``(position_m, velocity_m_s, accel_bias_m_s2)``; North and East add
the bias rate ``c`` (m/s^3). The NED acceleration (accelerometer rotated by
the attitude, gravity removed) drives the prediction::

    p += v dt + (a - b) dt^2/2 - c dt^3/6,   v += (a - b) dt - c dt^2/2,   b += c dt

with white acceleration noise (PSD ``q_acc``) on ``v``, random walks (PSD
``q_bias``, ``q_rate``) on ``b`` and ``c``. With GPS-aided tilt the
horizontal ``b`` is the tilt error times g and ``c`` its growth, a gyro
bias error; the estimator moves both into the attitude filter after every
GPS fix (an error-state reset, :meth:`NavFilter.take_bias_ne`). Without it
``c`` has zero variance and noise and stays 0. North and East see the same measurements with
the same noise, so they share one covariance; it is propagated lazily, in
one exact step ``F(T) P F(T)^T + Q(T)`` over the time since the last
measurement (the discretisation of an LTI model is exact over any interval),
so the IMU-rate cost is only the state update. Measurements are scalar
sequential updates; each returns its innovation test ratio so the caller
can gate.

All values are plain floats; the vertical ``P`` is stored as its six
upper-triangle entries ``(p00, p01, p02, p11, p12, p22)``, the horizontal
one as a 4x4 nested list (it is touched only at GPS rate).
"""

from __future__ import annotations

import math

_P_MIN = 1e-9  # floor on covariance diagonals against round-off


def _propagate(p: list[float], t: float, q_acc: float, q_bias: float) -> None:
    """In place: ``P <- F(t) P F(t)^T + Q(t)`` for the (p, v, b) model."""
    if t <= 0.0:
        return
    h = -0.5 * t * t
    c = -t
    p00, p01, p02, p11, p12, p22 = p
    # A = F P (rows), then A F^T; only the upper triangle is kept.
    a00 = p00 + t * p01 + h * p02
    a01 = p01 + t * p11 + h * p12
    a02 = p02 + t * p12 + h * p22
    a11 = p11 + c * p12
    a12 = p12 + c * p22
    t2 = t * t
    t3 = t2 * t
    p[0] = a00 + t * a01 + h * a02 + q_acc * t3 / 3.0 + q_bias * t3 * t2 / 20.0
    p[1] = a01 + c * a02 + q_acc * t2 / 2.0 + q_bias * t2 * t2 / 8.0
    p[2] = a02 - q_bias * t3 / 6.0
    p[3] = a11 + c * a12 + q_acc * t + q_bias * t3 / 3.0
    p[4] = a12 - q_bias * t2 / 2.0
    p[5] = p22 + q_bias * t


def _update(p: list[float], idx: int, r: float) -> tuple[float, float, float, float]:
    """Scalar update of state ``idx`` (0 position, 1 velocity) with variance ``r``.

    Updates ``P`` in place and returns the gains ``(k0, k1, k2)`` and ``S``.
    """
    if idx == 0:
        c0, c1, c2 = p[0], p[1], p[2]
    else:
        c0, c1, c2 = p[1], p[3], p[4]
    s = (c0 if idx == 0 else c1) + r
    inv = 1.0 / s
    k0, k1, k2 = c0 * inv, c1 * inv, c2 * inv
    p[0] = max(p[0] - k0 * c0, _P_MIN)
    p[1] -= k0 * c1
    p[2] -= k0 * c2
    p[3] = max(p[3] - k1 * c1, _P_MIN)
    p[4] -= k1 * c2
    p[5] = max(p[5] - k2 * c2, _P_MIN)
    return k0, k1, k2, s


def _propagate_h(p: list[list[float]], t: float, q_acc: float, q_bias: float, q_rate: float) -> None:
    """In place: ``P <- F(t) P F(t)^T + Q(t)`` for the (p, v, b, c) model."""
    if t <= 0.0:
        return
    t2, t3 = t * t, t * t * t
    f = ((1.0, t, -0.5 * t2, -t3 / 6.0), (0.0, 1.0, -t, -0.5 * t2), (0.0, 0.0, 1.0, t), (0.0, 0.0, 0.0, 1.0))
    fp = [[sum(f[i][k] * p[k][j] for k in range(i, 4)) for j in range(4)] for i in range(4)]
    # Q(t) = sum over noise inputs of the integral of phi_col(s) phi_col(s)^T: each column of
    # the transition (from v, b, c) has monomial entries coef * s^n, so the integrals are exact.
    cols = ((q_acc, ((1.0, 1), (1.0, 0), (0.0, 0), (0.0, 0))),
            (q_bias, ((-0.5, 2), (-1.0, 1), (1.0, 0), (0.0, 0))),
            (q_rate, ((-1.0 / 6.0, 3), (-0.5, 2), (1.0, 1), (1.0, 0))))
    for i in range(4):
        for j in range(i, 4):
            v = sum(fp[i][k] * f[j][k] for k in range(j, 4))
            for q, col in cols:
                (ci, ni), (cj, nj) = col[i], col[j]
                if q > 0.0 and ci != 0.0 and cj != 0.0:
                    n = ni + nj + 1
                    v += q * ci * cj * t ** n / n
            p[i][j] = p[j][i] = v


def _update_h(p: list[list[float]], idx: int, r: float) -> list[float]:
    """Scalar update of horizontal state ``idx`` with variance ``r``; returns the gains."""
    c = list(p[idx])
    inv = 1.0 / (c[idx] + r)
    k = [ci * inv for ci in c]
    for i in range(4):
        for j in range(i, 4):
            p[i][j] = p[j][i] = p[i][j] - k[i] * c[j]
        if k[i] != 0.0 and p[i][i] < _P_MIN:  # a state with no variance (no rate state) keeps none
            p[i][i] = _P_MIN
    return k


class NavFilter:
    """Per-axis (position, velocity, accel-bias) Kalman filters in local NED.

    Parameters
    ----------
    acc_psd : float
        Acceleration noise, m/s^2/sqrt(Hz) (covers accelerometer noise and
        the tilt error that leaks gravity into the horizontal axes).
    bias_psd : float
        Accel-bias random walk, m/s^3/sqrt(Hz).
    bias_psd_ne : float or None
        The same for North/East (None: ``bias_psd``). With GPS-aided tilt
        the horizontal "bias" is mostly the tilt error times g, which
        grows with the gyro noise and bias error, so it walks faster.
    rate_psd_ne : float
        Random walk of the North/East bias rate ``c``, m/s^4/sqrt(Hz)
        (g times the gyro bias walk). 0 with ``rate_sigma0`` 0: no ``c``.
    rate_sigma0 : float
        Initial standard deviation of ``c`` (m/s^3; g times the gyro bias).
    bias_sigma0_ne : float or None
        Initial standard deviation of the North/East ``b`` (None: ``SIGMA0``);
        g times the tilt uncertainty when ``b`` carries the tilt error.
    """

    __slots__ = (
        "q_acc", "q_bias", "q_bias_h", "q_rate", "rate_sigma0",
        "x_n", "x_e", "x_d", "p_h", "p_v", "_t_h", "_t_v",
    )

    #: initial standard deviations (m, m/s, m/s^2) after a reset
    SIGMA0 = (10.0, 2.0, 0.2)

    def __init__(self, acc_psd: float = 0.2, bias_psd: float = 0.005, bias_psd_ne: float | None = None,
                 rate_psd_ne: float = 0.0, rate_sigma0: float = 0.0,
                 bias_sigma0_ne: float | None = None) -> None:
        self.set_noise(acc_psd, bias_psd, bias_psd_ne, rate_psd_ne)
        self.rate_sigma0 = float(rate_sigma0)
        self.x_n = [0.0, 0.0, 0.0, 0.0]
        self.x_e = [0.0, 0.0, 0.0, 0.0]
        self.x_d = [0.0, 0.0, 0.0]
        s0, s1, s2 = self.SIGMA0
        self.p_v = [s0 * s0, 0.0, 0.0, s1 * s1, 0.0, s2 * s2]
        self.p_h = [[0.0] * 4 for _ in range(4)]
        s2h = s2 if bias_sigma0_ne is None else float(bias_sigma0_ne)
        for i, s in enumerate((s0, s1, s2h, self.rate_sigma0)):
            self.p_h[i][i] = s * s
        self._t_h = 0.0  # time since the horizontal covariance was last propagated
        self._t_v = 0.0

    def set_noise(self, acc_psd: float, bias_psd: float, bias_psd_ne: float | None = None,
                  rate_psd_ne: float = 0.0) -> None:
        """Set the process noise densities (see the class docstring)."""
        self.q_acc = float(acc_psd) ** 2
        self.q_bias = float(bias_psd) ** 2
        self.q_bias_h = self.q_bias if bias_psd_ne is None else float(bias_psd_ne) ** 2
        self.q_rate = float(rate_psd_ne) ** 2

    # -- prediction ------------------------------------------------------
    def predict(self, a_n: float, a_e: float, a_d: float, dt: float) -> None:
        """Propagate the states with NED acceleration (m/s^2, gravity removed) over dt (s)."""
        hdt = 0.5 * dt * dt
        for x, a in ((self.x_n, a_n), (self.x_e, a_e), (self.x_d, a_d)):
            acc = a - x[2]
            x[0] += x[1] * dt + acc * hdt
            x[1] += acc * dt
        for x in (self.x_n, self.x_e):
            c = x[3]
            if c != 0.0:  # zero after every aided-tilt hand-over: skip the cubic terms
                x[0] -= c * hdt * dt / 3.0
                x[1] -= c * hdt
                x[2] += c * dt
        self._t_h += dt
        self._t_v += dt

    def _sync_h(self) -> None:
        _propagate_h(self.p_h, self._t_h, self.q_acc, self.q_bias_h, self.q_rate)
        self._t_h = 0.0

    def _sync_v(self) -> None:
        _propagate(self.p_v, self._t_v, self.q_acc, self.q_bias)
        self._t_v = 0.0

    # -- horizontal measurements -----------------------------------------
    def ne_test(self, idx: int, z_n: float, z_e: float, r: float) -> float:
        """Test ratio of a North/East measurement of state ``idx`` (0 pos, 1 vel).

        ``sqrt(chi^2)`` with 2 degrees of freedom: the innovation length in
        units of its predicted standard deviation.
        """
        self._sync_h()
        s = self.p_h[idx][idx] + r
        i_n = z_n - self.x_n[idx]
        i_e = z_e - self.x_e[idx]
        return math.sqrt((i_n * i_n + i_e * i_e) / s)

    def fuse_ne(self, idx: int, z_n: float, z_e: float, r: float) -> None:
        """Fuse a North/East position (idx 0, m) or velocity (idx 1, m/s) with variance r."""
        self._sync_h()
        i_n = z_n - self.x_n[idx]
        i_e = z_e - self.x_e[idx]
        k = _update_h(self.p_h, idx, r)
        for x, i in ((self.x_n, i_n), (self.x_e, i_e)):
            for j in range(4):
                x[j] += k[j] * i

    # -- vertical measurements -------------------------------------------
    def d_test(self, idx: int, z: float, r: float) -> float:
        """Test ratio (innovation / its sigma) of a Down position or velocity measurement."""
        self._sync_v()
        s = (self.p_v[0] if idx == 0 else self.p_v[3]) + r
        return abs(z - self.x_d[idx]) / math.sqrt(s)

    def fuse_d(self, idx: int, z: float, r: float) -> None:
        """Fuse a Down position (idx 0, m) or velocity (idx 1, m/s) with variance r."""
        self._sync_v()
        i = z - self.x_d[idx]
        k0, k1, k2, _ = _update(self.p_v, idx, r)
        x = self.x_d
        x[0] += k0 * i
        x[1] += k1 * i
        x[2] += k2 * i

    # -- resets ------------------------------------------------------------
    def reset_ne(self, idx: int, z_n: float, z_e: float, var: float) -> None:
        """Set North/East position (idx 0) or velocity (idx 1) and its variance;
        cross-covariances of that state are cleared."""
        self._sync_h()
        self.x_n[idx] = float(z_n)
        self.x_e[idx] = float(z_e)
        p = self.p_h
        for j in range(4):
            p[idx][j] = p[j][idx] = 0.0
        p[idx][idx] = float(var)

    def reset_d(self, idx: int, z: float, var: float) -> None:
        """Set Down position (idx 0) or velocity (idx 1) and its variance."""
        self._sync_v()
        self.x_d[idx] = float(z)
        _reset_cov(self.p_v, idx, var)

    def take_bias_ne(self) -> tuple[float, float, float, float]:
        """Hand the North/East bias (m/s^2) and bias rate (m/s^3) over and zero them.

        Returns ``(b_n, b_e, c_n, c_e)``. An error-state reset: the caller
        removes their cause (tilt error, gyro bias error) from the attitude
        filter, so the acceleration no longer carries them. The covariance
        is kept (it is that of the error).
        """
        out = self.x_n[2], self.x_e[2], self.x_n[3], self.x_e[3]
        self.x_n[2] = self.x_e[2] = self.x_n[3] = self.x_e[3] = 0.0
        return out

    # -- read-out ------------------------------------------------------------
    def pos_ned(self) -> tuple[float, float, float]:
        return self.x_n[0], self.x_e[0], self.x_d[0]

    def vel_ned(self) -> tuple[float, float, float]:
        return self.x_n[1], self.x_e[1], self.x_d[1]

    def bias_ned(self) -> tuple[float, float, float]:
        return self.x_n[2], self.x_e[2], self.x_d[2]

    def bias_rate_ne(self) -> tuple[float, float]:
        return self.x_n[3], self.x_e[3]

    def sigmas(self) -> tuple[float, float, float, float]:
        """(horizontal pos, vertical pos, horizontal vel, vertical vel) 1-sigma, per axis."""
        self._sync_h()
        self._sync_v()
        return (math.sqrt(self.p_h[0][0]), math.sqrt(self.p_v[0]),
                math.sqrt(self.p_h[1][1]), math.sqrt(self.p_v[3]))


def _reset_cov(p: list[float], idx: int, var: float) -> None:
    if idx == 0:
        p[0] = var
        p[1] = p[2] = 0.0
    else:
        p[3] = var
        p[1] = p[4] = 0.0
