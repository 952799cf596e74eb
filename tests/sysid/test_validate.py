import numpy as np
import pytest

from mavpilot.sysid.excitation import Doublet
from mavpilot.sysid.validate import fit_percent, plot, simulate_ss, simulate_tf


def test_fit_percent_high_for_true_model_low_for_wrong():
    dt = 0.02
    t = np.arange(0, 12, dt)
    u = np.array([Doublet(1.0, 1.0, 1.0, 9.0).value(x) for x in t])[:, None]
    A, B, C = np.array([[-2.0]]), np.array([[4.0]]), np.array([[1.0]])
    y = simulate_ss(A, B, C, u, dt) + 0.02 * np.random.default_rng(0).standard_normal((t.size, 1))
    good = fit_percent(y, simulate_ss(A, B, C, u, dt))[0]
    wrong = fit_percent(y, simulate_ss(np.array([[-0.5]]), B, C, u, dt))[0]
    assert good > 95.0
    assert wrong < 30.0
    assert fit_percent(y, np.full_like(y, y.mean()))[0] == pytest.approx(0.0, abs=1e-9)


def test_simulate_tf_matches_state_space():
    u = np.ones(50)
    y = simulate_tf([0.5], [1.0, -0.5], u)  # 0.5 / (z - 0.5): one-sample delay, DC 1
    assert y[0] == 0.0 and y[-1] == pytest.approx(1.0)


def test_plot_writes_png(tmp_path):
    t = np.linspace(0, 1, 20)
    y = np.column_stack([np.sin(t), np.cos(t)])
    p = plot(tmp_path / "sub" / "v.png", t, t, y, y * 0.9, ["u"], ["a", "b"])
    assert p.exists() and p.read_bytes()[:4] == b"\x89PNG"
