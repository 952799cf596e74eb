"""Root loci and step responses like the P15035 paper's Figures 5-10 (PNG, Agg)."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np

from mavpilot.control.transfer import cascade, close_unity
from mavpilot.models import VehicleConfig


def _root_locus(ax, sys, title: str, gain_sign: float = 1.0) -> None:
    """Locus of 1 + k*sys = 0 for k of ``gain_sign`` (python-control root_locus_map)."""
    data = control.root_locus_map(gain_sign * sys, gains=np.concatenate(
        [[0.0], np.logspace(-4, 3, 600)]))
    loci = np.asarray(data.loci)
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, lw=1.2)
    ax.plot(np.real(data.poles), np.imag(data.poles), "kx", ms=7)
    ax.plot(np.real(data.zeros), np.imag(data.zeros), "ko", mfc="none", ms=7)
    if sys.dt:
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(np.cos(th), np.sin(th), "k:", lw=0.8)
        ax.set_xlim(-1.6, 1.6)
        ax.set_ylim(-1.3, 1.3)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("Real axis")
    ax.set_ylabel("Imaginary axis")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)


def _steps(ax, systems: list, labels: list[str], t_end_s: float, title: str) -> None:
    for sys, label in zip(systems, labels):
        resp = control.step_response(sys, T=np.arange(0.0, t_end_s, float(sys.dt)))
        ax.step(resp.time, np.squeeze(resp.outputs), where="post", label=label)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Amplitude")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def write_plots(vehicle: VehicleConfig, derived: dict, out_dir: str | Path) -> list[Path]:
    """Write fig5.png ... fig10.png to ``out_dir``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctl = lambda loop, gs="designed": vehicle.controller(loop, gs).as_control()  # noqa: E731
    g15, g20, g22, g27 = derived["eq15"], derived["eq20"], derived["eq22"], derived["eq27"]
    c_theta, c_v, c_h, c_a = ctl("pitch"), ctl("airspeed"), ctl("heading"), ctl("altitude")
    ga = vehicle.tf("alt_throttle").as_control()
    k_v = abs(float(vehicle.section("controllers", "airspeed", "designed", "gain")))
    figs = {
        "fig5": (lambda a: _root_locus(a, g15, "(15) open pitch loop, 30 Hz (negative gain)", -1.0),
                 lambda a: _steps(a, [close_unity(k * cascade(c_theta, g15)) for k in (0.6, 0.8, 1.0)],
                                  ["loop gain 0.6", "0.8", "1"], 25, "closed pitch loop (17)")),
        "fig6": (lambda a: _root_locus(a, derived["eq18"], "(18) closed pitch loop at 5 Hz"),
                 lambda a: _root_locus(a, g20, "(20) open airspeed loop (negative gain)", -1.0)),
        "fig7": (lambda a: _root_locus(a, cascade(c_v / k_v, g20), "C_v zero 0.8 x (20)"),
                 lambda a: _steps(a, [close_unity(cascade(c_v * (k / k_v), g20)) for k in (0.2, 0.3, 0.5)],
                                  ["k_v 0.2", "0.3", "0.5"], 60, "closed airspeed loop (21)")),
        "fig8": (lambda a: _root_locus(a, g22, "(22) open roll loop, 30 Hz"),
                 lambda a: _steps(a, [derived["eq24"]], ["C_phi = 0.65"], 30, "closed roll loop (24)")),
        "fig9": (lambda a: _root_locus(a, g27, "(27) open heading loop, 5 Hz (negative gain)", -1.0),
                 lambda a: _steps(a, [close_unity(cascade(c_h, g27))], ["C_h (28), Table II sign"], 30,
                                  "closed heading loop (29)")),
        "fig10": (lambda a: _root_locus(a, ga, "(30) open altitude loop, 5 Hz"),
                  lambda a: _steps(a, [close_unity(cascade(c_a, ga))], ["k_a = 40"], 150,
                                   "closed altitude loop (31)")),
    }
    paths = []
    for name, (left, right) in figs.items():
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
        left(axes[0])
        right(axes[1])
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths
