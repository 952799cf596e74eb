"""SITL acceptance: a 5-helicopter wedge follows a leader on a 10 m circle and a square mission.

Starts ``mavpilot sitl --vehicle heli --count 5 --speedup 20`` (sysids 1..5,
all sending to UDP 14550, instance i serving TCP 5760 + 10 i), flies the
leader through its own TCP port with tools/formation_leader.py, runs the
FormationController on UDP 14550 in the same thread, cuts follower 5's link
during the square and checks that the others keep formation while 5 fails
safe by itself (watched, receive-only, on its TCP port). Processes are
started and stopped by PID. Skipped until ``mavpilot sitl`` has ``--count``.
"""

import importlib.util
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mavpilot.formation.controller import FormationController
from mavpilot.formation.metrics import format_table

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
FOLLOWERS = [2, 3, 4, 5]
CUT = 5
MIN_SEP_M = 4.0
RMS_LIMIT_M, MAX_LIMIT_M = 2.0, 6.0


def _load_leader_tool():
    spec = importlib.util.spec_from_file_location("formation_leader", ROOT / "tools" / "formation_leader.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sitl_has_count() -> bool:
    out = subprocess.run([sys.executable, "-m", "mavpilot.cli", "sitl", "--help"],
                         capture_output=True, text=True, timeout=60)
    return "--count" in out.stdout


@pytest.fixture
def sitl():
    if not _sitl_has_count():
        pytest.skip("multi-vehicle SITL not built yet: `mavpilot sitl --help` lists no --count")
    proc = subprocess.Popen([sys.executable, "-m", "mavpilot.cli", "sitl", "--vehicle", "heli", "--count", "5",
                             "--speedup", "20"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    yield proc
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)  # the launcher stops its children by PID
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _phase(ctl, name, **kw):
    summary = ctl.run(**kw)
    print(f"\n--- {name} (vehicle time {ctl.now_s:.0f} s) ---\n{format_table(summary)}")
    return summary


def _check_followers(summary, ids, what):
    for sid in ids:
        row = summary["followers"].get(str(sid))
        assert row is not None and row["samples"] > 50, f"{what}: follower {sid} was not scored"
        assert row["rms_m"] < RMS_LIMIT_M, f"{what}: follower {sid} RMS error {row['rms_m']} m"
        assert row["max_m"] < MAX_LIMIT_M, f"{what}: follower {sid} max error {row['max_m']} m"
    assert summary["min_separation_m"] is not None and summary["min_separation_m"] >= MIN_SEP_M, \
        f"{what}: vehicles {summary['min_separation_pair']} came within {summary['min_separation_m']} m"


def test_wedge_follows_circle_and_square_and_survives_a_lost_link(sitl):
    tool = _load_leader_tool()
    ctl = FormationController("udpin:0.0.0.0:14550", 1, FOLLOWERS, shape="wedge", frame="heading",
                              spacing_m=6.0, min_sep_m=MIN_SEP_M, log=print)
    ctl.p.set("FORM_TKOFF_ALT", 10.0)
    watch = None
    try:
        leader = tool.Leader("tcp:127.0.0.1:5760", 1, pump=lambda: ctl.poll(0.0), connect_timeout_s=60)
        leader.takeoff(10.0, timeout_s=120)
        # Followers: GUIDED, arm, take off, then assemble on their slots.
        ctl.run(wall_timeout_s=180, until=lambda c: len(c.in_formation()) == len(FOLLOWERS))
        assert ctl.in_formation() == FOLLOWERS, f"followers not all in formation: {ctl.phases()}"
        assembly = _phase(ctl, "assembly", duration_s=40.0, wall_timeout_s=120)
        ctl.reset_metrics()

        # Leader on a 10 m CIRCLE (mode 7), about 1.3 laps at 2 m/s.
        leader.set_param("NAV_CIRC_YAW", 1.0)  # yaw along track: the wedge trails the direction of flight
        leader.set_mode("CIRCLE")
        circle = _phase(ctl, "circle", duration_s=40.0, wall_timeout_s=120)

        # Square mission; follower CUT loses its link after the second corner.
        ctl.reset_metrics()
        last = leader.upload_square(30.0, 10.0)
        leader.start_mission()
        ctl.run(wall_timeout_s=120, until=lambda c: 2 in leader.reached)
        square = ctl.summary()
        print(f"\n--- square, before the cut ---\n{format_table(square)}")
        watch = tool.Leader(f"tcp:127.0.0.1:{5760 + 10 * (CUT - 1)}", CUT, connect_timeout_s=10)
        ctl.reset_metrics()
        ctl.cut_link(CUT)
        after = _phase(ctl, "square, after the cut", wall_timeout_s=180,
                       until=lambda c: last in leader.reached and CUT in c.core.lost)
        failsafe_modes = {6, 9}  # RTL, LAND
        watch.wait(lambda: watch.custom_mode in failsafe_modes, 60.0, "GCS-loss failsafe (RTL or LAND)",
                   resend=None)
    finally:
        if watch is not None:
            watch.close()
        ctl.close()

    print(f"\nassembly min separation {assembly['min_separation_m']} m")
    _check_followers(circle, FOLLOWERS, "circle")
    _check_followers(square, FOLLOWERS, "square before the cut")
    assert CUT in after["lost"], f"follower {CUT} not reported lost: {after['events']}"
    assert any(e["event"] == "link_lost" and e["sysid"] == CUT for e in after["events"])
    _check_followers(after, [s for s in FOLLOWERS if s != CUT], "square after the cut")
    assert assembly["min_separation_m"] >= MIN_SEP_M
    assert math.isfinite(after["min_separation_m"])
