"""``mavpilot design heli``: the report is consistent with the laws and stable."""

import json
from types import SimpleNamespace

import numpy as np

from mavpilot.design import heli as dh
from mavpilot.models import load_vehicle


def test_report_closed_loops_stable_and_margins_positive():
    rep = dh.report(load_vehicle("heli"))
    for law in ("cascaded", "lqg"):
        poles = rep[law]["closed_loop_full_plant"]
        assert max(m["re"] for m in poles) < -0.01  # every mode decays on the full plant
        for ch, m in rep[law]["margins"].items():
            assert m["pm_deg"] > 30.0, (law, ch)
            assert m["sm"] > 0.5, (law, ch)
        dc = np.asarray(__import__("control").dcgain(rep["_systems"][law]))
        assert np.allclose(dc, np.eye(3), atol=1e-6)  # position steps settle on target
    yaw = np.array(rep["cascaded"]["yaw"]["file_gains_poles"])
    assert np.min(np.abs(yaw[:, 0] + 4.7765) + np.abs(np.abs(yaw[:, 1]) - 1.5482)) < 1e-3
    ol = rep["open_loop_modes"]
    assert any(m["re"] > 0.6 for m in ol)  # the unstable hover oscillation, 0.631 +/- 0.19j


def test_main_json_and_plots(tmp_path, capsys):
    rc = dh.main(SimpleNamespace(vehicle="heli", json=True, plots=str(tmp_path)))
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert {"open_loop_modes", "cascaded", "lqg"} <= set(data)
    assert len(data["lqg"]["F"]) == 4 and len(data["lqg"]["F"][0]) == 11
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "heli_cascaded_poles.png", "heli_cascaded_step_north.png",
        "heli_lqg_poles.png", "heli_lqg_step_north.png"]
