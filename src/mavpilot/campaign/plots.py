"""Campaign summary plots (PNG): distributions per law and a law-vs-law comparison.

``hover_error.png``       histogram and box plot of horizontal hover error per law
``settle_time.png``       settle-time histograms (never-settled runs counted in the legend)
``failsafe_outcomes.png`` outcome counts per law
``law_comparison.png``    paired per-run scatter (first law vs each other) and box plots
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

_OUTCOMES = ("nominal", "no_fallback", "fallback_recovered", "fallback_held", "spurious_fallback",
             "disarmed", "crashed", "error")


def _values(rows, law: str, metric: str) -> np.ndarray:
    v = [r.get(metric, math.nan) for r in rows if r["law"] == law and r["status"] == "ok"]
    a = np.asarray(v, dtype=float)
    return a[np.isfinite(a)]


def _hist(ax, rows, laws, metric: str, xlabel: str) -> None:
    data = {law: _values(rows, law, metric) for law in laws}
    allv = np.concatenate([d for d in data.values() if d.size] or [np.zeros(1)])
    bins = np.histogram_bin_edges(allv, bins=min(30, max(5, allv.size // 4)))
    for law, d in data.items():
        n_all = sum(1 for r in rows if r["law"] == law and r["status"] == "ok")
        if d.size:
            ax.hist(d, bins=bins, alpha=0.5, label=f"{law} (n={d.size}, no value {n_all - d.size})")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)


def _box(ax, rows, laws, metric: str, ylabel: str) -> None:
    data = [_values(rows, law, metric) for law in laws]
    keep = [(law, d) for law, d in zip(laws, data) if d.size]
    if keep:
        ax.boxplot([d for _, d in keep], tick_labels=[law for law, _ in keep], whis=(5, 95))
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)


def plot_campaign(rows: list[dict[str, Any]], laws: list[str], out_dir: str | Path, title: str = "") -> list[Path]:
    """Write the four PNGs into ``out_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []

    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    _hist(axs[0], rows, laws, "hover_err_h_rms_m", "horizontal hover error, RMS (m, truth - setpoint)")
    _box(axs[1], rows, laws, "hover_err_h_max_m", "horizontal hover error, max (m)")
    fig.suptitle(f"{title}: hover error")
    paths.append(_save(fig, out_dir / "hover_error.png", plt))

    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    _hist(axs[0], rows, laws, "settle_time_pos_1m_s", "settle time, horizontal position within 1 m (s)")
    _hist(axs[1], rows, laws, "settle_time_vel_0p2_s", "settle time, speed error within 0.2 m/s (s)")
    fig.suptitle(f"{title}: settle times (from the start of the measurement window)")
    paths.append(_save(fig, out_dir / "settle_time.png", plt))

    fig, ax = plt.subplots(figsize=(9, 4))
    seen = [o for o in _OUTCOMES if any(r["failsafe_outcome"] == o for r in rows)]
    x = np.arange(len(seen))
    width = 0.8 / max(1, len(laws))
    for k, law in enumerate(laws):
        counts = [sum(1 for r in rows if r["law"] == law and r["failsafe_outcome"] == o) for o in seen]
        ax.bar(x + k * width, counts, width, label=law)
    ax.set_xticks(x + width * (len(laws) - 1) / 2, seen, rotation=20)
    ax.set_ylabel("runs")
    ax.legend()
    ax.set_title(f"{title}: failsafe outcomes")
    paths.append(_save(fig, out_dir / "failsafe_outcomes.png", plt))

    metrics = ("hover_err_h_rms_m", "hover_err_h_max_m", "settle_time_pos_1m_s", "att_deg_max_roll")
    n_pair = max(0, len(laws) - 1)
    fig, axs = plt.subplots(1, n_pair + len(metrics), figsize=(3.6 * (n_pair + len(metrics)), 4))
    axs = np.atleast_1d(axs)
    for k, other in enumerate(laws[1:]):
        ax = axs[k]
        ref = {r["index"]: r.get("hover_err_h_rms_m", math.nan) for r in rows
               if r["law"] == laws[0] and r["status"] == "ok"}
        pts = np.asarray([(ref[r["index"]], r.get("hover_err_h_rms_m", math.nan)) for r in rows
                          if r["law"] == other and r["status"] == "ok" and r["index"] in ref], dtype=float)
        pts = pts[np.all(np.isfinite(pts), axis=1)] if pts.size else np.zeros((0, 2))
        pts = pts[np.all(pts > 0, axis=1)] if pts.size else pts
        if pts.size:
            ax.scatter(pts[:, 0], pts[:, 1], s=10, alpha=0.6)
            lo, hi = float(np.min(pts)) / 1.2, float(np.max(pts)) * 1.2
            ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
            ax.set_xscale("log")  # a few diverged runs would otherwise squash the bulk into a corner
            ax.set_yscale("log")
            ax.set_title(f"below the line: {other} better in {100 * np.mean(pts[:, 1] < pts[:, 0]):.0f} %",
                         fontsize=9)
        ax.set_xlabel(f"{laws[0]} hover RMS (m)")
        ax.set_ylabel(f"{other} hover RMS (m), same run")
        ax.grid(True, alpha=0.3)
    for k, m in enumerate(metrics):
        _box(axs[n_pair + k], rows, laws, m, m)
    fig.suptitle(f"{title}: law comparison (paired runs: same seed and factors)")
    paths.append(_save(fig, out_dir / "law_comparison.png", plt))
    return paths


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
