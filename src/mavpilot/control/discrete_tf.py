"""A discrete transfer-function controller run as a difference equation.

Any proper ``C(z) = (b0 z^n + ... + bn) / (a0 z^n + ... + an)`` runs as the
direct-form-I recursion

    y[k] = (b0 u[k] + ... + bn u[k-n] - a1 y[k-1] - ... - an y[k-n]) / a0

with its past inputs and outputs kept in preallocated state. PID, PI and
PD (:func:`pid`, :func:`pi`, :func:`pd`) are instances, and the papers'
controllers are loaded from the vehicle file (:meth:`DiscreteTF.from_tf`).

Output limits and anti-windup
    The output is clipped to ``[out_min, out_max]`` and the *clipped* value
    is what is stored as the past output. For a controller with an
    integrator pole (den has a factor ``z - 1``) the recursion
    ``y[k] = y[k-1] + ...`` then restarts from the limit instead of from an
    unbounded internal value: the standard anti-windup of TF-form
    controllers (it is the velocity-form PID's clamp). When a stage
    downstream saturates further (the elevon mixer), :meth:`track` replaces
    the stored last output by the value actually applied.

Bumpless transfer
    :meth:`initialize` sets the history to a constant past input ``u0`` and
    a constant past output chosen so that the next ``update(u0)`` returns
    exactly ``y0``. For an integrating controller that history is the ramp
    the integrator would have produced, so the output continues smoothly.
    A static gain has no state; its output is ``k u`` whatever was before.

Non-finite input
    ``update`` with a NaN or infinite input holds the last output, leaves
    the state untouched and counts the event in ``nan_count``
    (``nan_policy="hold"``, the default, because flight code must keep
    flying), or raises ``ValueError`` (``nan_policy="raise"``).

Speed: orders up to 3 run from plain float attributes (no numpy per step),
about 0.3 us a call measured; higher orders use lists.
"""

from __future__ import annotations

import math

import numpy as np

_INF = float("inf")


class DiscreteTF:
    """SISO discrete controller ``num(z)/den(z)`` with limits and bumpless init.

    Parameters
    ----------
    num, den : sequence of float
        Polynomial coefficients in descending powers of z; ``len(num) <= len(den)``.
    dt_s : float or None
        Sample period the controller was designed for (informational; the
        caller runs it at that rate).
    out_min, out_max : float
        Output limits (units of the output).
    nan_policy : {"hold", "raise"}
        What a non-finite input does (see module docstring).
    name : str
        For error messages.
    """

    __slots__ = ("name", "dt_s", "order", "out_min", "out_max", "nan_policy", "nan_count",
                 "y", "_num", "_den", "_b0", "_b1", "_b2", "_b3", "_a1", "_a2", "_a3",
                 "_u1", "_u2", "_u3", "_y1", "_y2", "_y3", "_bl", "_al", "_ul", "_yl")

    def __init__(self, num, den, dt_s: float | None = None, out_min: float = -_INF,
                 out_max: float = _INF, nan_policy: str = "hold", name: str = "") -> None:
        self.name = name or "controller"
        num_a = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
        den_a = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
        if num_a.size == 0:
            num_a = np.array([0.0])
        if den_a.size == 0 or not np.all(np.isfinite(den_a)) or not np.all(np.isfinite(num_a)):
            raise ValueError(f"{self.name}: num and den must be finite and den non-zero")
        if num_a.size > den_a.size:
            raise ValueError(f"{self.name}: improper transfer function (num order "
                             f"{num_a.size - 1} > den order {den_a.size - 1})")
        if nan_policy not in ("hold", "raise"):
            raise ValueError(f"{self.name}: nan_policy must be 'hold' or 'raise', got {nan_policy!r}")
        if dt_s is not None and not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"{self.name}: dt_s must be positive, got {dt_s}")
        a0 = float(den_a[0])
        b = np.concatenate([np.zeros(den_a.size - num_a.size), num_a]) / a0
        a = den_a / a0
        self._num, self._den = b.copy(), a.copy()
        self.order = int(a.size - 1)
        self.dt_s = dt_s
        self.nan_policy = nan_policy
        self.nan_count = 0
        self.out_min, self.out_max = -_INF, _INF
        self.set_limits(out_min, out_max)
        pad_b = list(b) + [0.0] * (4 - b.size) if b.size <= 4 else list(b)
        pad_a = list(a) + [0.0] * (4 - a.size) if a.size <= 4 else list(a)
        self._b0, self._b1, self._b2, self._b3 = (float(x) for x in pad_b[:4])
        self._a1, self._a2, self._a3 = (float(x) for x in pad_a[1:4])
        # Orders above 3 use lists; most recent sample first.
        self._bl = [float(x) for x in b]
        self._al = [float(x) for x in a[1:]]
        self._ul = [0.0] * self.order
        self._yl = [0.0] * self.order
        self.reset()

    # -- construction -----------------------------------------------------
    @classmethod
    def from_tf(cls, tf, **kwargs) -> "DiscreteTF":
        """From a :class:`mavpilot.models.TransferFunction` (e.g. ``VehicleConfig.controller``)."""
        if getattr(tf, "dt_s", None) is None:
            raise ValueError(f"{kwargs.get('name', 'controller')}: a continuous transfer "
                             "function cannot run as a difference equation; discretise it first")
        kwargs.setdefault("name", tf.eq and f"eq{tf.eq}" or "controller")
        return cls(tf.num, tf.den, dt_s=tf.dt_s, **kwargs)

    @property
    def num(self) -> np.ndarray:
        """Numerator, descending powers of z, normalised so den[0] = 1."""
        return self._num.copy()

    @property
    def den(self) -> np.ndarray:
        return self._den.copy()

    def dc_gain(self) -> float:
        """C(1); infinite for an integrating controller."""
        d = float(np.sum(self._den))
        n = float(np.sum(self._num))
        return n / d if d != 0.0 else math.copysign(_INF, n) if n else float("nan")

    def set_limits(self, out_min: float, out_max: float) -> None:
        """Change the output limits (also clips the held output)."""
        lo, hi = float(out_min), float(out_max)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"{self.name}: bad output limits [{out_min}, {out_max}]")
        self.out_min, self.out_max = lo, hi

    # -- running ----------------------------------------------------------
    def update(self, u: float) -> float:
        """One step: input ``u`` (a float) -> limited output."""
        if not (-_INF < u < _INF):  # False for NaN and +-inf
            if self.nan_policy == "raise":
                raise ValueError(f"{self.name}: non-finite input {u!r}")
            self.nan_count += 1
            return self.y
        if self.order <= 3:
            y = (self._b0 * u + self._b1 * self._u1 + self._b2 * self._u2 + self._b3 * self._u3
                 - self._a1 * self._y1 - self._a2 * self._y2 - self._a3 * self._y3)
            if y > self.out_max:
                y = self.out_max
            elif y < self.out_min:
                y = self.out_min
            self._u3 = self._u2
            self._u2 = self._u1
            self._u1 = u
            self._y3 = self._y2
            self._y2 = self._y1
            self._y1 = y
        else:
            bl, ul, yl = self._bl, self._ul, self._yl
            y = bl[0] * u
            for i in range(self.order):
                y += bl[i + 1] * ul[i] - self._al[i] * yl[i]
            y = min(max(y, self.out_min), self.out_max)
            ul.insert(0, u)
            ul.pop()
            yl.insert(0, y)
            yl.pop()
        self.y = y
        return y

    def track(self, y_applied: float) -> None:
        """Store ``y_applied`` as the last output (anti-windup for downstream limits)."""
        if not math.isfinite(y_applied):
            return
        self.y = float(y_applied)
        if self.order == 0:
            return
        if self.order <= 3:
            self._y1 = self.y
        else:
            self._yl[0] = self.y

    def reset(self) -> None:
        """Zero state: as if input and output had always been 0."""
        self.initialize(0.0, 0.0)

    def initialize(self, u0: float, y0: float) -> None:
        """Bumpless transfer: the next ``update(u0)`` returns ``y0`` (clipped to the limits).

        The past inputs are set to ``u0`` and the past outputs to the constant
        that makes the recursion give ``y0``. When the denominator tail sums to
        zero (an FIR controller, den = z^n) the past inputs are solved for
        instead; a static gain keeps ``y = k u``.
        """
        u0, y0 = float(u0), float(y0)
        if not (math.isfinite(u0) and math.isfinite(y0)):
            raise ValueError(f"{self.name}: initialize needs finite values, got u0={u0}, y0={y0}")
        n = self.order
        b, a = self._num, self._den
        b_tail, a_tail = float(np.sum(b[1:])), float(np.sum(a[1:]))
        u_hist, y_hist = u0, y0
        if n > 0:
            if abs(a_tail) > 1e-12:
                y_hist = (float(np.sum(b)) * u0 - y0) / a_tail
            elif abs(b_tail) > 1e-12:
                u_hist = (y0 - b[0] * u0) / b_tail
        self._u1 = self._u2 = self._u3 = u_hist if n >= 1 else 0.0
        self._y1 = self._y2 = self._y3 = y_hist if n >= 1 else 0.0
        if n < 3:  # unused slots must stay zero-weighted and finite
            for k in range(n + 1, 4):
                setattr(self, f"_u{k}", 0.0)
                setattr(self, f"_y{k}", 0.0)
        self._ul = [u_hist] * n
        self._yl = [y_hist] * n
        self.y = min(max(y0 if n > 0 else float(b[0]) * u0, self.out_min), self.out_max)


# -- classic forms, discretised --------------------------------------------------
def pid(kp: float, ki: float, kd: float, dt_s: float, method: str = "tustin",
        tf_filter_s: float = 0.0, **kwargs) -> DiscreteTF:
    """Parallel PID ``kp + ki/s + kd s/(tf s + 1)`` discretised at ``dt_s``.

    ``method`` is ``"tustin"`` (python-control ``sample_system``; needs
    ``tf_filter_s`` > 0 when ``kd`` is set, the continuous form being
    improper otherwise) or ``"backward"`` (backward Euler, s = (z-1)/(T z),
    where an unfiltered derivative is fine). Other keywords go to
    :class:`DiscreteTF` (limits, name, nan_policy).
    """
    import control

    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"pid: dt_s must be positive, got {dt_s}")
    if method not in ("tustin", "backward"):
        raise ValueError(f"pid: method must be 'tustin' or 'backward', got {method!r}")
    if tf_filter_s < 0:
        raise ValueError(f"pid: tf_filter_s must be >= 0, got {tf_filter_s}")
    if kd and tf_filter_s == 0 and method == "tustin":
        raise ValueError("pid: a Tustin PID with kd needs a derivative filter tf_filter_s > 0")
    s = control.tf("s")
    c = control.tf([float(kp)], [1.0])
    if ki:
        c = c + float(ki) / s
    if kd:
        c = c + float(kd) * s / (tf_filter_s * s + 1)
    if method == "tustin":
        cd = control.sample_system(c, dt_s, method="tustin")
        num, den = np.asarray(cd.num[0][0], float), np.asarray(cd.den[0][0], float)
    else:
        num, den = _backward_euler(np.asarray(c.num[0][0], float), np.asarray(c.den[0][0], float), dt_s)
    return DiscreteTF(num, den, dt_s=dt_s, **kwargs)


def pi(kp: float, ki: float, dt_s: float, method: str = "tustin", **kwargs) -> DiscreteTF:
    """PI ``kp + ki/s`` discretised at ``dt_s`` (see :func:`pid`)."""
    return pid(kp, ki, 0.0, dt_s, method=method, **kwargs)


def pd(kp: float, kd: float, dt_s: float, method: str = "tustin", tf_filter_s: float = 0.0,
       **kwargs) -> DiscreteTF:
    """PD ``kp + kd s/(tf s + 1)`` discretised at ``dt_s`` (see :func:`pid`)."""
    return pid(kp, 0.0, kd, dt_s, method=method, tf_filter_s=tf_filter_s, **kwargs)


def _backward_euler(num: np.ndarray, den: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Substitute s = (z - 1)/(T z) into ``num(s)/den(s)``; returns (num(z), den(z))."""
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    order = max(num.size, den.size) - 1
    # s^k -> (z-1)^k (T z)^(order-k) / (T z)^order; the common factor cancels.
    def subst(p: np.ndarray) -> np.ndarray:
        out = np.zeros(1)
        deg = p.size - 1
        for i, coef in enumerate(p):
            k = deg - i
            term = np.polymul(np.poly(np.ones(k)), np.poly(np.zeros(order - k)) * dt_s ** (order - k))
            out = np.polyadd(out, coef * term)
        return out

    return subst(num), subst(den)
