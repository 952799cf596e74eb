"""Time-domain validation on held-out data (seed 4.4 / Fig. 4.12 style).

``fit_percent = 100 (1 - ||y - yhat|| / ||y - mean(y)||)`` per output, for
the free-run simulation of the model driven by the measured inputs (the
honest test: errors accumulate) and for the one-step-ahead prediction
(``one_step_rms``, the equation-error view the ARX fit minimises).
Plots: measured (solid) against simulated (dashed), one panel per output,
written as PNG with matplotlib's Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal


def fit_percent(y, yhat) -> np.ndarray:
    """NRMSE fit in % per column (100 = perfect, 0 = as good as the mean, can be negative)."""
    y, yhat = np.atleast_2d(np.asarray(y, float).T).T, np.atleast_2d(np.asarray(yhat, float).T).T
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    num = np.linalg.norm(y - yhat, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, 100.0 * (1.0 - num / den), np.nan)


def simulate_ss(A, B, C, u, dt_s: float, x0=None) -> np.ndarray:
    """Free-run ZOH simulation of ``x' = A x + B u, y = C x`` on samples ``u`` (N, m)."""
    from mavpilot.control.statespace import discretize

    Ad, Bd = discretize(A, B, dt_s)
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, float)
    C = np.atleast_2d(C)
    out = np.empty((u.shape[0], C.shape[0]))
    for k in range(u.shape[0]):
        out[k] = C @ x
        x = Ad @ x + Bd @ u[k]
    return out


def simulate_tf(num, den, u) -> np.ndarray:
    """Discrete SISO transfer function (descending powers of z) driven by ``u`` (1-D)."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    return signal.lfilter(num, den, u)


def report(names, y, ysim, yone=None) -> dict:
    """Per-output fit % (simulation) and one-step-ahead RMS error."""
    fit = fit_percent(y, ysim)
    out = {}
    for k, n in enumerate(names):
        d = {"fit_percent": float(np.round(fit[k], 2))}
        if yone is not None:
            d["one_step_rms"] = float(np.sqrt(np.mean((y[:, k] - yone[:, k]) ** 2)))
            d["one_step_fit_percent"] = float(np.round(fit_percent(y[:, k], yone[:, k])[0], 2))
        out[n] = d
    return out


def plot(path: str | Path, t_s, u, y, ysim, input_names, output_names, title: str = "") -> Path:
    """PNG of inputs and measured (solid) vs simulated (dashed) outputs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = y.shape[1] + 1
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.8 * n), sharex=True)
    axes[0].plot(t_s, u)
    axes[0].set_ylabel("input")
    axes[0].legend(input_names, fontsize=7, loc="upper right")
    for k in range(y.shape[1]):
        ax = axes[k + 1]
        ax.plot(t_s, y[:, k], "k-", lw=1.0, label="measured")
        ax.plot(t_s, ysim[:, k], "r--", lw=1.0, label="simulated")
        ax.set_ylabel(output_names[k])
    axes[1].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title or "Solid: measured; dashed: simulation", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
