"""Failsafe scenarios in-process: the issue's acceptance numbers, against the plant's truth.

gps-glitch and geofence are flown by ``fly()`` (sitl.scenarios); GCS loss and
low battery need heartbeats and the plant's battery fed to the autopilot,
which ``fly()`` does not do, so they use the fault campaign's runner.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sitl.fly import fly
from sitl.scenarios import GLITCH_LEN_S, GLITCH_START_S, get_scenario, glitch_sequence

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import fault_campaign as fc  # noqa: E402


def test_glitch_sequence_is_arducopters_pattern_for_30_s():
    g = glitch_sequence()
    assert len(g) == 15 and g[0]["start_s"] == GLITCH_START_S
    assert g[-1]["start_s"] + g[-1]["duration_s"] == pytest.approx(GLITCH_START_S + GLITCH_LEN_S)
    jumps = [math.hypot(*x["offset_ned_m"][:2]) for x in g]
    assert 30.0 < min(jumps) and max(jumps) < 120.0


def test_gps_glitch_hold_within_10_m_and_2_deg_for_30_s_then_resumes():
    r = fly("heli", None, "gps-glitch", seed=1)
    rec = r.recorder
    # fly() applies glitch times on the autopilot clock (boot = 0): scenario time is 3 s less.
    t0 = GLITCH_START_S - 3.0
    w = rec.window(t0, t0 + GLITCH_LEN_S)
    err = np.hypot(*(rec.pos_true[w, :2] - rec.pos_sp[w, :2]).T)
    att = np.degrees(np.abs(rec.euler_true[w, :2]))
    assert err.max() < 10.0, err.max()  # the target (ArduPilot's autotest allows 20 m)
    assert att.max() < 2.0, att.max()
    after = rec.window(t0 + GLITCH_LEN_S + 5.0)
    assert np.hypot(*(rec.pos_true[after, :2] - rec.pos_sp[after, :2]).T).max() < 2.0
    assert rec.position_mode[w].all(), "a rejected glitch is not a GPS loss: position hold stays on"
    assert not r.crashed and not any("GPS lost" in m for m in r.messages)


def test_heli_geofence_breach_switches_to_rtl_and_lands_home():
    r = fly("heli", None, "geofence", seed=2)
    rec = r.recorder
    assert any(m.startswith("Fence failsafe") and m.endswith("RTL") for m in r.messages), r.messages
    dist = np.hypot(rec.pos_true[: rec.n, 0], rec.pos_true[: rec.n, 1])
    assert 15.0 < dist.max() < 19.0, dist.max()  # breached, then turned back before the circle's 20 m
    assert dist[-1] < 1.0 and -rec.pos_true[rec.n - 1, 2] < 8.0  # home, descending/landed


def test_gcs_loss_rtl_after_the_timeout_and_low_battery_after_its_delay():
    gcs = fc.row_gcs_loss(seed=1)
    assert gcs["passed"] and 5.0 <= gcs["time_to_act_s"] <= 5.5, gcs
    batt = fc.row_battery(seed=1)
    assert batt["passed"] and 5.0 <= batt["time_to_act_s"] <= 5.5, batt


def test_wing_geofence_and_gps_loss_resume():
    fence = fc.row_fence("fixed_wing", seed=1)
    assert fence["passed"] and fence["time_to_act_s"] < 0.5, fence
    loss = fc.row_gps_loss("fixed_wing", seed=1)
    assert loss["passed"] and "resumed AUTO" in loss["observed"], loss


def test_campaign_flight_reports_no_rtl_when_nothing_fails():
    s = replace(get_scenario("helicopter", "hover"), duration_s=12.0)
    tr = fc.fault_flight(s, seed=1)
    assert set(tr.mode) == {"LOITER"} and not any(tr.failsafes)
    row = fc._rtl_row("none", tr, 5.0, 1.0, "helicopter", "RTL")
    assert not row["passed"] and row["observed"].startswith("no RTL")
