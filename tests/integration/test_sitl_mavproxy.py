"""MAVProxy 1.8.75 headless flies ``mavpilot sitl``: both vehicles, scored on truth.

MAVProxy runs with no console or map and reads its commands from a stdin
pipe. Note: MAVProxy's ``--non-interactive`` does *not* read stdin (its
main thread then only sleeps; checked in 1.8.75's mavproxy.py), so the
pipe is used without it; ``input()`` reads a pipe without a terminal.
Its state (mav.tlog, mav.parm) goes to ``--state-basedir`` in tmp_path.

A pymavlink listener on a second out port records the plant's truth
(SIM_STATE degE7 + alt), MISSION_ITEM_REACHED and PARAM_VALUE, so every
assertion is independent of what MAVProxy prints. Speed-up 10 (MAVProxy
calls a link lost after 5 s of wall time and runs its own wall-clock
timers, e.g. the 4 Hz stream request); waits are in simulation time.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import threading
import time

import numpy as np
import pytest

from mavpilot.sitl_harness import TruthListener  # noqa: E402
from mavpilot.navigation.geodesy import GeoOrigin, ned_to_lla

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(shutil.which("mavproxy.py") is None, reason="MAVProxy not installed")]

SPEEDUP = 10.0
WALL_GUARD_S = 60.0
MODULES = "param,wp,mode,arm,cmdlong,misc"  # headless: no console, map or terrain


class MavProxy:
    """A headless MAVProxy on ``udpin`` ``port``; commands go to its stdin, output is collected."""

    def __init__(self, port: int, state_dir) -> None:
        state_dir.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            ["mavproxy.py", f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={state_dir}",
             f"--default-modules={MODULES}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def cmd(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def wait_output(self, text: str, wall_s: float = WALL_GUARD_S, start: int = 0) -> str:
        """The first output line (from index ``start``) containing ``text``."""
        t_end = time.monotonic() + wall_s
        while time.monotonic() < t_end:
            for line in self.lines[start:]:
                if text in line:
                    return line
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        pytest.fail(f"MAVProxy never printed {text!r}; output:\n" + "\n".join(self.lines[-40:]))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def session(sitl_factory, tmp_path):
    """``start(vehicle, *args, arm_at_once=False)`` -> (sitl, truth, mavproxy), parameters loaded."""
    made = []

    def start(vehicle: str, *extra: str, arm_at_once: bool = False):
        s = sitl_factory(vehicle, *extra, speedup=SPEEDUP, n_extra_outs=1)
        truth = TruthListener(s.extra_ports[0], source_system=202)
        mp = MavProxy(s.gcs_port, tmp_path / f"mavproxy_{vehicle}")
        made.append((truth, mp))
        if arm_at_once:  # the hand-launched wing glides disarmed: arm before the param download
            mp.wait_output("online system")
            mp.cmd("arm throttle")
        mp.wait_output("Received")  # "Received N parameters": the FTP NAK fell back to PARAM_REQUEST_LIST
        truth.wait(lambda: truth.home is not None and truth.heartbeat is not None, 20.0, "listener ready")
        return s, truth, mp

    yield start
    for truth, mp in made:
        mp.stop()
        truth.close()


def write_wpl(path, home: GeoOrigin, points_ne, alt_rel_m: float, radius_m: float) -> None:
    """A QGC WPL 110 file: seq 0 home (frame 0, MSL), then NAV_WAYPOINTs (frame 3, relative)."""
    rows = [f"0\t1\t0\t16\t0\t0\t0\t0\t{home.lat_deg:.8f}\t{home.lon_deg:.8f}\t{home.alt_m:.3f}\t1"]
    for i, (n, e) in enumerate(points_ne, start=1):
        lat, lon, _ = ned_to_lla((n, e, 0.0), home)
        rows.append(f"{i}\t0\t3\t16\t0\t{radius_m:g}\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt_rel_m:g}\t1")
    path.write_text("QGC WPL 110\n" + "\n".join(rows) + "\n")


def param_roundtrip(truth: TruthListener, mp: MavProxy, name: str, new: float) -> None:
    """``param set`` through MAVProxy, read back by ``param show`` and by the listener."""
    old = truth.read_param(name)
    assert old != pytest.approx(new)
    mark = len(mp.lines)
    mp.cmd(f"param set {name} {new:g}")
    truth.wait(lambda: abs(truth.read_param(name) - new) < 1e-4, 10.0, f"{name} set to {new:g}")
    mp.cmd(f"param show {name}")
    line = mp.wait_output(f"{name} ", start=mark)
    assert float(line.split()[-1]) == pytest.approx(new, abs=1e-4)


def test_heli_mavproxy_guided_mission_params(session, tmp_path):
    s, truth, mp = session("heli")
    assert truth.height_m < 1.0

    # Parameters: a gain live-set through MAVProxy, echoed and read back.
    param_roundtrip(truth, mp, "NAV_SPEED_M_S", 4.0)

    mp.cmd("mode GUIDED")
    truth.wait(lambda: truth.custom_mode == 4, 10.0, "GUIDED (4)")
    mp.cmd("arm throttle")
    truth.wait(lambda: truth.armed, 10.0, "armed")
    mp.cmd("takeoff 10")
    truth.wait(lambda: truth.height_m > 9.0, 40.0, "takeoff to 10 m")
    truth.wait(lambda: abs(truth.height_m - 10.0) < 0.7, 20.0, "hover at 10 m")
    hover = truth.pos_ned.copy()
    assert math.hypot(hover[0], hover[1]) < 2.0  # climbed over the start point

    # wp load of a QGC WPL 110 file (home at seq 0), then AUTO.
    points = [(20.0, 0.0), (20.0, 20.0), (0.0, 20.0)]
    wpl = tmp_path / "square.txt"
    write_wpl(wpl, truth.home, points, 12.0, 2.0)
    mark = len(mp.lines)
    mp.cmd(f"wp load {wpl}")
    mp.wait_output("Sent all 4 waypoints", start=mark)
    start_idx = len(truth.track)
    mp.cmd("mode AUTO")
    truth.wait(lambda: truth.custom_mode == 3, 10.0, "AUTO (3)")
    truth.wait(lambda: truth.reached[-1:] == [3], 120.0, "last waypoint reached")
    assert truth.reached[-3:] == [1, 2, 3]  # seq 0 (home) is not flown
    for p in points:
        assert truth.min_dist_h(p, start_idx) < 2.5, f"waypoint {p} not flown"
    assert abs(truth.height_m - 12.0) < 1.5

    # RTL lands at home and disarms.
    mp.cmd("mode RTL")
    truth.wait(lambda: not truth.armed, 120.0, "RTL landed and disarmed")
    assert truth.height_m < 0.5, f"disarmed at {truth.height_m:.1f} m: {truth.texts[-8:]}"
    assert math.hypot(truth.pos_ned[0], truth.pos_ned[1]) < 2.0


def test_wing_mavproxy_mission_params(session, tmp_path):
    s, truth, mp = session("elevon", "--alt", "150", arm_at_once=True)
    truth.wait(lambda: truth.armed, 10.0, "armed")
    assert truth.height_m > 30.0
    param_roundtrip(truth, mp, "NAV_WP_RAD_M", 40.0)

    points = [(800.0, 0.0), (800.0, 800.0)]
    wpl = tmp_path / "legs.txt"
    write_wpl(wpl, truth.home, points, 150.0, 40.0)  # the launch altitude: held, not changed
    mark = len(mp.lines)
    mp.cmd(f"wp load {wpl}")
    mp.wait_output("Sent all 3 waypoints", start=mark)
    start_idx = len(truth.track)
    mp.cmd("mode AUTO")
    truth.wait(lambda: truth.custom_mode == 10, 10.0, "AUTO (10)")
    truth.wait(lambda: truth.reached[-1:] == [2], 200.0, "last waypoint reached")
    assert truth.reached[-2:] == [1, 2]
    # The wing starts AUTO from its loiter circle, turns wide and converges on the
    # waypoint bearing slowly (lateral guidance: see the report), then counts the
    # waypoint on passing its finish line; hence the loose horizontal bounds.
    # Bound from the geometry, not from a few runs: AUTO may start anywhere on the 80 m loiter
    # circle, and a ~150 m-radius turn onto the leg can leave the first pass up to about the
    # loiter radius plus a turn diameter (~380 m) abeam when it crosses the finish line.
    assert truth.min_dist_h(points[0], start_idx) < 400.0
    assert truth.min_dist_h(points[1], start_idx) < 200.0
    pts = np.array(truth.track[start_idx:])
    assert pts[:, 0].max() > 760.0 and pts[:, 1].max() > 700.0  # flew out to both waypoints
    assert -pts[:, 2].min() > 30.0
    assert abs(truth.height_m - 150.0) < 20.0

    mp.cmd("mode RTL")
    truth.wait(lambda: truth.custom_mode == 11, 10.0, "RTL (11)")
    truth.wait(lambda: math.hypot(truth.pos_ned[0], truth.pos_ned[1]) < 250.0, 120.0, "RTL heading home")
