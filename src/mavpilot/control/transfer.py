"""Transfer-function helpers: factored (printed) form, ZOH c2d / d2c, resampling.

The papers print transfer functions as ``gain * prod(z - z_i) / prod(z - p_i)``
with monic factors; :func:`zpk` returns that form (``gain`` is the ratio of
the leading coefficients, not the DC gain). Conversions wrap python-control:

* :func:`c2d_zoh` is ``control.sample_system(sys, dt, 'zoh')``.
* :func:`d2c_zoh` inverts the zero-order hold, which python-control does not
  offer. For a discrete realisation (Ad, Bd) sampled with period T, the ZOH
  identity ``expm([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]]`` gives
  ``[[A, B], [0, 0]] = logm([[Ad, Bd], [0, I]]) / T`` (principal matrix log,
  :func:`mavpilot.control.statespace.undiscretize`). It needs no eigenvalue of Ad on the closed negative
  real axis (a pole at z = 0 or z < 0 has no continuous ZOH equivalent);
  such systems raise :class:`ConversionError`.
* :func:`resample_zoh` changes the sampling rate. A slower rate that is an
  integer multiple N of the present one is done exactly in discrete time
  (``Ad^N``, ``sum_k Ad^k Bd``: the input is held for N steps), which also
  works for poles at z = 0; any other ratio goes through d2c and c2d.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from mavpilot.control import statespace


class ConversionError(ValueError):
    """A system has no zero-order-hold equivalent at the requested rate."""


@dataclass(frozen=True)
class Zpk:
    """Printed form: ``gain * prod(x - zeros) / prod(x - poles)``, x = z or s."""

    gain: float
    zeros: np.ndarray
    poles: np.ndarray
    dt_s: float | None


def as_tf(sys) -> control.TransferFunction:
    """A SISO python-control TransferFunction from a tf, ss, or an object with ``as_control()``."""
    if hasattr(sys, "as_control"):
        sys = sys.as_control()
    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise TypeError(f"expected a transfer function or state space system, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"expected a SISO system, got {sys.noutputs}x{sys.ninputs}")
    return sys


def num_den(sys) -> tuple[np.ndarray, np.ndarray]:
    """Expanded (num, den), descending powers, leading zeros of num trimmed, den monic."""
    tf = as_tf(sys)
    num = np.atleast_1d(np.asarray(tf.num[0][0], float))
    den = np.atleast_1d(np.asarray(tf.den[0][0], float))
    num = np.trim_zeros(num, "f") if np.any(num) else np.array([0.0])
    scale = den[0]
    return num / scale, den / scale


def zpk(sys) -> Zpk:
    """The printed (gain, zeros, poles) form of a SISO system."""
    tf = as_tf(sys)
    num, den = num_den(tf)
    dt = None if not tf.dt else float(tf.dt)
    return Zpk(float(num[0]), np.roots(num), np.roots(den), dt)


def from_zpk(gain: float, zeros, poles, dt_s: float | None) -> control.TransferFunction:
    """``gain * prod(x - zeros) / prod(x - poles)`` as a python-control tf."""
    num = float(gain) * np.real(np.poly(np.asarray(zeros, complex))) if len(zeros) else np.array([float(gain)])
    den = np.real(np.poly(np.asarray(poles, complex))) if len(poles) else np.array([1.0])
    return control.tf(num, den, dt_s if dt_s else 0)


def _ss(sys) -> control.StateSpace:
    if isinstance(sys, control.StateSpace):
        return sys
    return control.tf2ss(as_tf(sys))


def _check_dt(dt_s: float) -> float:
    dt = float(dt_s)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"sample period must be positive and finite, got {dt_s}")
    return dt


def c2d_zoh(sys, dt_s: float) -> control.TransferFunction:
    """Zero-order-hold discretisation of a continuous SISO system."""
    tf = as_tf(sys)
    if tf.dt:
        raise ConversionError("c2d_zoh needs a continuous-time system")
    return as_tf(control.sample_system(tf, _check_dt(dt_s), method="zoh"))


def d2c_zoh(sys) -> control.TransferFunction:
    """Continuous system whose ZOH discretisation at the system's dt is ``sys``."""
    tf = as_tf(sys)
    if not tf.dt or tf.dt is True:
        raise ConversionError("d2c_zoh needs a discrete system with a numeric dt")
    dt = float(tf.dt)
    ss = _ss(tf)
    ad, bd, c, d = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
    if bd.shape[0] == 0:  # static gain: same in continuous time
        return control.tf(np.asarray(d).ravel()[:1], [1.0])
    try:
        a, b = statespace.undiscretize(ad, bd, dt)
    except statespace.DesignError as exc:
        raise ConversionError(str(exc)) from None
    return as_tf(control.ss(a, b, c, d))


def resample_zoh(sys, dt_new_s: float) -> control.TransferFunction:
    """The same ZOH-sampled plant at another sample period ``dt_new_s``."""
    tf = as_tf(sys)
    if not tf.dt or tf.dt is True:
        raise ConversionError("resample_zoh needs a discrete system with a numeric dt")
    dt_old = float(tf.dt)
    dt_new = _check_dt(dt_new_s)
    ratio = dt_new / dt_old
    n_steps = int(round(ratio))
    if n_steps >= 1 and abs(ratio - n_steps) < 1e-9:
        ss = _ss(tf)
        ad, bd = np.asarray(ss.A, float), np.asarray(ss.B, float)
        acc_b = np.zeros_like(bd)
        power = np.eye(ad.shape[0])
        for _ in range(n_steps):
            acc_b = acc_b + power @ bd
            power = power @ ad
        return as_tf(control.ss(power, acc_b, ss.C, ss.D, dt_new))
    return c2d_zoh(d2c_zoh(tf), dt_new)


def cascade(*systems) -> control.TransferFunction:
    """Series connection of SISO systems (same dt)."""
    out = as_tf(systems[0])
    for s in systems[1:]:
        out = out * as_tf(s)
    return out


def close_unity(forward) -> control.TransferFunction:
    """Unity negative feedback closed loop ``L / (1 + L)``."""
    return as_tf(control.feedback(as_tf(forward), 1))


def minreal_tf(sys, tol: float = 1e-6) -> control.TransferFunction:
    """Cancel coincident pole/zero pairs (python-control minreal)."""
    return as_tf(control.minreal(as_tf(sys), tol=tol, verbose=False))


def modes(sys) -> list[dict]:
    """Continuous poles as modes: one entry per real pole or complex pair.

    Each entry: ``wn_rad_s``, ``zeta``, ``tau_s`` (1/|re| for real poles,
    else None) and the pole(s). Sorted by natural frequency.
    """
    tf = as_tf(sys)
    if tf.dt:
        tf = d2c_zoh(tf)
    poles = np.roots(num_den(tf)[1])
    out = []
    for p in poles:
        if p.imag < -1e-9:
            continue
        wn = float(abs(p))
        zeta = float(-p.real / wn) if wn > 0 else 1.0
        real = abs(p.imag) <= 1e-9
        out.append({
            "kind": "real" if real else "complex",
            "wn_rad_s": wn,
            "zeta": zeta,
            "tau_s": (1.0 / abs(p.real)) if real and p.real != 0 else None,
            "poles": [complex(p)] if real else [complex(p), complex(p.conjugate())],
        })
    return sorted(out, key=lambda m: m["wn_rad_s"])


def cancel_pairs(sys, tol: float) -> control.TransferFunction:
    """Cancel each zero against its nearest pole when they are within ``tol``.

    Pairs are taken closest first, complex pairs together, and the printed
    (leading-coefficient) gain is kept, which is how the papers print a
    "reduced" model. Unlike ``control.minreal`` the pairing is by distance,
    so a zero is never cancelled against a farther pole when a nearer one
    exists.
    """
    z = zpk(sys)
    zeros, poles = list(z.zeros), list(z.poles)
    while zeros and poles:
        dist = np.abs(np.subtract.outer(np.asarray(zeros), np.asarray(poles)))
        i, j = np.unravel_index(np.argmin(dist), dist.shape)
        if dist[i, j] > tol:
            break
        zeros.pop(int(i))
        poles.pop(int(j))
    return from_zpk(z.gain, zeros, poles, z.dt_s)
