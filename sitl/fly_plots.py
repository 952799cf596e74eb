"""PNG time histories of a ``mavpilot fly`` flight (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_flight(result, out_dir: str | Path) -> list[Path]:
    """Write position, attitude and actuator plots; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec = result.recorder
    n = rec.n
    t = rec.t_s[:n]
    stem = f"{result.vehicle}_{result.law}_{result.scenario}"
    paths = []

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for k, name in enumerate(("north", "east", "down")):
        axes[k].plot(t, rec.pos_true[:n, k], label="truth")
        axes[k].plot(t, rec.pos_est[:n, k], label="estimate", alpha=0.7)
        axes[k].plot(t, rec.pos_sp[:n, k], "--", label="setpoint")
        axes[k].set_ylabel(f"{name} (m)")
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(stem)
    paths.append(out / f"{stem}_position.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    att = np.degrees(rec.euler_true[:n])
    for k, name in enumerate(("roll", "pitch", "yaw")):
        axes[0].plot(t, att[:, k], label=name)
    axes[0].set_ylabel("attitude (deg)")
    axes[0].legend(loc="best")
    for k in range(rec.controls.shape[1]):
        axes[1].plot(t, rec.controls[:n, k], label=f"u{k}")
    axes[1].set_ylabel("actuators (normalised)")
    axes[1].set_xlabel("time (s)")
    axes[1].legend(loc="best")
    paths.append(out / f"{stem}_attitude_inputs.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(rec.pos_true[:n, 1], rec.pos_true[:n, 0], label="truth")
    ax.plot(rec.pos_sp[:n, 1], rec.pos_sp[:n, 0], "--", label="setpoint")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.axis("equal")
    ax.legend(loc="best")
    paths.append(out / f"{stem}_track.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths
