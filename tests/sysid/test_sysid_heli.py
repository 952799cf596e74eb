"""Helicopter: closed-loop sweeps on the 11-state model recover the cascaded law's reduced model."""

import numpy as np
import pytest

from mavpilot.sysid import heli as sh
from mavpilot.sysid.excitation import Doublet, Sweep

OUT = ("p", "q", "r", "w")


@pytest.fixture(scope="module")
def sweeps(heli_sim):
    sets = []
    for ch in range(4):  # d_lat, d_lon, d_col, d_ped: one sweep each, own noise seed
        plan = [(ch, Sweep(0.05, 0.2, 2.0, 60.0, lead_s=2.0)), (ch, Doublet(0.0, 0.1, 0.0, 5.0))]  # 5 s rest tail
        t, U, Y, _ = heli_sim.run(plan, noise=0.005, seed=10 + ch)
        sets.append((U, Y[:, [heli_sim.si[k] for k in OUT]]))
    return sets


def test_reduced_roll_pitch_and_yaw_within_10_percent(heli_sim, sweeps):
    s = heli_sim
    res = sh.fit_full(sweeps, s.rate_hz, s.A, s.B, s.si, s.ii)
    Ar0, Br0 = sh.reduced_attitude(s.A, s.B, s.si, s.ii)
    Ar, Br = sh.reduced_attitude(res.A, res.B, s.si, s.ii)
    # the reduced second-order roll (p row, d_lat) and pitch (q row, d_lon) models
    for got, ref in ((Ar[2, 2], Ar0[2, 2]), (Br[2, 0], Br0[2, 0]), (Ar[3, 3], Ar0[3, 3]), (Br[3, 1], Br0[3, 1])):
        assert got == pytest.approx(ref, rel=0.10)
    assert res.fit.params["heave.Zcol"] == pytest.approx(s.B[s.si["w"], s.ii["d_col"]], rel=0.10)
    # yaw: the law's [r, r_fb] subsystem entries
    for k, (m, r, c) in sh.AXES["yaw"][3].items():
        if f"yaw.{k}" in res.fit.free:
            ref = s.A[s.si[r], s.si[c]] if m == "A" else s.B[s.si[r], s.ii[c]]
            assert res.fit.params[f"yaw.{k}"] == pytest.approx(ref, rel=0.10), k
    # the Cramer-Rao bounds are small where the truth is close
    assert res.fit.cr_percent("roll.Llat") < 10.0 and res.fit.cr_percent("heave.Zcol") < 5.0
    assert "A[p,p]" in res.changed and "B[w,d_col]" in res.changed
    # only the table's entries moved
    moved = np.argwhere(~np.isclose(res.A, s.A))
    allowed = {(s.si[r], s.si[c]) for _, (m, r, c) in
               [(k, v) for ax in ("roll", "pitch", "yaw", "heave") for k, v in sh.AXES[ax][3].items()] if m == "A"}
    assert {tuple(x) for x in moved} <= allowed


def test_siso_axis_fit_reports_cramer_rao(heli_sim, sweeps):
    s = heli_sim
    U, Y = sweeps[2]
    f = sh.fit_axis("heave", U[:, 2], Y[:, 3], s.rate_hz, s.A, s.B, s.si, s.ii)
    assert set(f.fit.free) == {"Zw", "Zcol"}
    assert all(np.isfinite(v) and v > 0 for v in f.fit.cr.values())
    assert f.as_dict()["axis"] == "heave"
