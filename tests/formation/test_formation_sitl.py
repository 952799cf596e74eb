"""SITL acceptance: a 5-helicopter wedge follows a leader on a 10 m circle and a square mission.

Flies ``tools/formation_acceptance.py`` (see its docstring for the phases) on
the team ``models/teams/formation5.toml`` (five helicopters 8 m apart) started by
:func:`mavpilot.sitl_harness.start_team` (free ports, stopped by PID), prints
every phase's metrics table and checks: each follower's RMS and max distance
to its slot on the heading-frame circle and on the square, before and after
follower 5's link is cut; minimum separation among every vehicle over the
whole flight (truth, from the ground to the last landing); that 5 is reported
lost and fails safe by itself (RTL or LAND) while the others keep formation
to the end of the square; that all five land. About 75 s of wall time at speed-up 10.

Limits are from the helicopter's measured tracking, not wishes: its velocity
loop (kv_xy 0.06 rad per m/s, about 1.7 s) and 3 m/s limit leave a follower
2-3 m RMS, up to ~7 m, behind a slot that starts to move (circle entry, square
start); on straight legs the error is under 1 m RMS.
"""

import importlib.util
from pathlib import Path

import pytest

from mavpilot.sitl_harness import start_team

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SPEEDUP = 10.0  # what 5 helicopters reach on 2 cores with the controller running alongside
RMS_LIMIT_M, MAX_LIMIT_M = 3.5, 8.0
STEADY_RMS_LIMIT_M, STEADY_MAX_LIMIT_M = 1.5, 3.0  # after the cut: straight legs and corners only
MIN_SEP_M = 4.0  # FORM_MIN_SEP_M, over the whole flight


def _load_tool():
    spec = importlib.util.spec_from_file_location("formation_acceptance", ROOT / "tools" / "formation_acceptance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _check_followers(summary, ids, what, rms_limit, max_limit):
    for sid in ids:
        row = summary["followers"].get(str(sid))
        assert row is not None and row["samples"] > 50, f"{what}: follower {sid} was not scored"
        assert row["rms_m"] < rms_limit, f"{what}: follower {sid} RMS error {row['rms_m']} m"
        assert row["max_m"] < max_limit, f"{what}: follower {sid} max error {row['max_m']} m"


def test_wedge_follows_circle_and_square_and_survives_a_lost_link(tmp_path):
    tool = _load_tool()
    team = start_team(tmp_path, team=tool.TEAM_FILE, speedup=SPEEDUP)
    try:
        out = tool.fly(team.url(), team.tcp_url(tool.LEADER), team.tcp_url(tool.CUT))
    finally:
        team.stop()
    print("\n" + tool.report(out))
    followers, cut = tool.FOLLOWERS, tool.CUT
    assert out["in_formation"] == followers, f"followers not all in formation: {out['phases_after_start']}"
    assert out["assembly_s"] < 180.0, "the wedge never settled"
    assert out["circle"]["frame"] == "heading"
    assert out["circle_leader_m_s"] == pytest.approx(0.8, abs=0.01)  # 2 m/s at the outer slot
    _check_followers(out["circle"], followers, "circle", RMS_LIMIT_M, MAX_LIMIT_M)
    _check_followers(out["square"], followers, "square before the cut", RMS_LIMIT_M, MAX_LIMIT_M)
    after = out["after_cut"]
    assert out["mission_done"], "the leader did not finish the square"
    assert cut in after["lost"], f"follower {cut} not reported lost: {after['events']}"
    assert any(e["event"] == "link_lost" and e["sysid"] == cut for e in after["events"])
    _check_followers(after, [s for s in followers if s != cut], "square after the cut",
                     STEADY_RMS_LIMIT_M, STEADY_MAX_LIMIT_M)
    assert out["cut_failsafe_mode"] in ("RTL", "LAND"), f"follower {cut} did not fail safe"
    assert out["all_landed"], "not every vehicle landed and disarmed"
    assert out["min_separation_source"] == "truth"
    assert out["min_separation_m"] >= MIN_SEP_M, \
        f"vehicles {out['min_separation_pair']} came within {out['min_separation_m']} m at t={out['min_separation_t_s']} s"
    for key in ("assembly", "circle", "square", "after_cut"):  # the formation's own record agrees
        assert out[key]["min_separation_m"] >= MIN_SEP_M
