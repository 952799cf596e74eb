"""Formation acceptance flight in SITL: a 5-helicopter wedge on a circle and a square, one link cut.

    python tools/formation_acceptance.py [--speedup 10] [--json]

Starts ``mavpilot sitl --team formation5.toml`` (five helicopters in a row, 8 m apart) through :func:`mavpilot.sitl_harness.start_team`
(free ports, sysids 1..5, all on one UDP port), flies the leader (sysid 1)
through its own TCP port with ``tools/formation_leader.py`` and runs the
:class:`~mavpilot.formation.controller.FormationController` on the team's UDP
port, in one thread. Phases (every one scored from where the last ended, so
together they cover the whole flight after take-off):

1. assembly: followers 2-5 take off from the launch line (8 m apart, east
   of the leader) to their form-up layers (:mod:`mavpilot.formation.formup`:
   paths that cross are flown 6 m apart in height), wait for each other,
   translate, descend into a 6 m wedge (NED frame; the leader faces north,
   so it trails it), until every one has been within 1 m of its slot for
   5 s of vehicle time;
2. circle: the wedge switches to the leader's heading frame and the leader
   flies CIRCLE (10 m radius, yaw along track) for 40 s at the speed that
   keeps the outermost slot at FOLLOWER_TRACK_M_S
   (:func:`~mavpilot.formation.formup.max_leader_speed_m_s`: the outer slot
   circles at 25 m radius, so 2 m/s there is 0.8 m/s for the leader; at
   2 m/s it would need 5 m/s, beyond the helicopters' 3 m/s HCAS_VEL_MAX).
   The leader's speed is set by PARAM_SET NAV_CIRC_M_S, as its ground station would;
3. square: a 30 m square mission at 1 m/s, wedge still in the heading frame;
4. after the cut: follower 5's link is cut at the second corner; the others
   keep formation to the end of the square while 5 fails safe by itself
   (its GCS-link failsafe: RTL or LAND), watched receive-only on its TCP port;
5. landing: followers 2-4 and the leader to LAND, until all five are disarmed.

Minimum separation is also recorded over the whole flight, among all five
vehicles whatever their state (on the ground, climbing, cut, in RTL,
landing), on truth (SIM_STATE; a cut vehicle's truth still reaches the
record, never the control), from the first report to the last landing.

Wall-clock timeouts are a client's backstops; every decision runs on vehicle time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from formation_leader import Leader  # noqa: E402

from mavpilot.formation.controller import FormationController  # noqa: E402
from mavpilot.formation.formup import max_leader_speed_m_s  # noqa: E402
from mavpilot.formation.metrics import format_table  # noqa: E402
from mavpilot.sitl_harness import start_team  # noqa: E402

LEADER, FOLLOWERS, CUT = 1, [2, 3, 4, 5], 5
TEAM_FILE = Path(__file__).resolve().parents[1] / "src/mavpilot/models/teams/formation5.toml"  # 8 m launch row
SPACING_M, MIN_SEP_M, ALT_M = 6.0, 4.0, 10.0
FOLLOWER_SPD_MAX_M_S = 3.0  # the heli's HCAS_VEL_MAX: commanding more is not flown
SQUARE_SIDE_M, SQUARE_SPEED_M_S = 30.0, 1.0
CIRCLE_S, CIRCLE_RADIUS_M = 40.0, 10.0
FOLLOWER_TRACK_M_S = 2.0  # outer slot speed on the circle: 1 m/s under HCAS_VEL_MAX left to correct errors
SETTLE_M, SETTLE_S = 1.0, 5.0
# The helicopter's velocity loop is slow (kv_xy 0.06 rad per m/s: about 1.7 s), so it
# lags a moving slot and coasts past a planned stop.
TUNING: dict[str, float] = {}
# Forming up, the followers cross each other's paths: slower, and looking further ahead, so a
# vehicle told to give way stops within the separation buffer (at 3 m/s it coasts ~5 m).
ASSEMBLY_TUNING = {"FORM_SPD_MAX": 1.5, "FORM_SEP_HORZ_S": 3.0}
FLIGHT_DEFAULTS = {"FORM_SPD_MAX": FOLLOWER_SPD_MAX_M_S, "FORM_SEP_HORZ_S": 2.0}
FAILSAFE_MODES = {6: "RTL", 9: "LAND"}


class _Settled:
    """True once every follower has been within ``tol_m`` of its slot for ``hold_s`` vehicle seconds."""

    def __init__(self, n: int, tol_m: float, hold_s: float) -> None:
        self.n, self.tol_m, self.hold_s, self.since_s = n, tol_m, hold_s, math.nan

    def __call__(self, ctl: FormationController) -> bool:
        err = ctl.core.slot_errors_m()
        if len(err) < self.n or max(err.values()) > self.tol_m:
            self.since_s = math.nan
            return False
        if math.isnan(self.since_s):
            self.since_s = ctl.now_s
        return ctl.now_s - self.since_s >= self.hold_s


def fly(team_url: str, leader_url: str, watch_url: str, log=print) -> dict:
    """Fly the four phases (module docstring); returns their summaries and the outcome."""
    wall0 = time.monotonic()
    ctl = FormationController(team_url, LEADER, FOLLOWERS, shape="wedge", frame="ned", spacing_m=SPACING_M,
                              min_sep_m=MIN_SEP_M, log=log)
    ctl.p.set("FORM_TKOFF_ALT", ALT_M)
    ctl.p.set("FORM_SPD_MAX", FOLLOWER_SPD_MAX_M_S)
    for name, value in TUNING.items():
        ctl.p.set(name, value)
    out: dict = {}
    watch = None
    try:
        leader = Leader(leader_url, LEADER, pump=lambda: ctl.poll(0.0), connect_timeout_s=60)
        leader.takeoff(ALT_M, timeout_s=120)
        ctl.run(wall_timeout_s=120, until=lambda c: len(c.in_formation()) == len(FOLLOWERS), pump=leader.drain)
        out["in_formation"] = ctl.in_formation()
        out["phases_after_start"] = ctl.phases()
        if out["in_formation"] != FOLLOWERS:
            return out
        t0 = ctl.now_s
        for name, value in ASSEMBLY_TUNING.items():
            ctl.p.set(name, value)
        out["assembly"] = ctl.run(duration_s=180.0, wall_timeout_s=120, until=_Settled(4, SETTLE_M, SETTLE_S),
                                  pump=leader.drain)
        out["assembly_s"] = round(ctl.now_s - t0, 1)
        for name in ASSEMBLY_TUNING:
            ctl.p.set(name, TUNING.get(name, FLIGHT_DEFAULTS[name]))
        ctl.reset_metrics()

        circle_m_s = max_leader_speed_m_s(ctl.core.goal_offsets, CIRCLE_RADIUS_M, FOLLOWER_TRACK_M_S)
        out["circle_leader_m_s"] = round(circle_m_s, 3)
        leader.set_param("NAV_CIRC_YAW", 1.0)  # yaw along track
        leader.set_param("NAV_CIRC_RAD_M", CIRCLE_RADIUS_M)
        leader.set_param("NAV_CIRC_M_S", circle_m_s)
        ctl.set_formation(frame="heading")
        leader.set_mode("CIRCLE")
        out["circle"] = ctl.run(duration_s=CIRCLE_S, wall_timeout_s=120, pump=leader.drain)
        ctl.reset_metrics()

        leader.set_param("NAV_SPEED_M_S", SQUARE_SPEED_M_S)
        last = leader.upload_square(SQUARE_SIDE_M, ALT_M)
        leader.start_mission()
        out["square"] = ctl.run(wall_timeout_s=120, until=lambda c: 2 in leader.reached, pump=leader.drain)
        ctl.reset_metrics()

        # Its waits pump the controller: heartbeats stop otherwise, and every follower's GCS failsafe fires.
        watch = Leader(watch_url, CUT, pump=lambda: ctl.poll(0.0), connect_timeout_s=10)
        ctl.cut_link(CUT)
        t_cut = ctl.now_s

        def pump() -> None:
            leader.drain()
            watch.drain()

        out["after_cut"] = ctl.run(wall_timeout_s=180, pump=pump,
                                   until=lambda c: last in leader.reached and CUT in c.core.lost)
        out["mission_done"] = last in leader.reached
        try:
            watch.wait(lambda: watch.custom_mode in FAILSAFE_MODES, 60.0, "GCS-loss failsafe (RTL or LAND)",
                       resend=None)
        except RuntimeError as exc:
            log(str(exc))
        out["cut_failsafe_mode"] = FAILSAFE_MODES.get(watch.custom_mode, str(watch.custom_mode))
        out["cut_at_s"] = round(t_cut, 1)

        ctl.land()
        leader.set_mode("LAND")
        out["landing"] = ctl.run(wall_timeout_s=120, pump=pump, until=lambda c: not leader.armed and not watch.armed
                                 and all(s in c.landed() for s in FOLLOWERS if s != CUT))
        out["all_landed"] = not leader.armed and not watch.armed and len(ctl.landed()) >= len(FOLLOWERS)
    finally:
        if watch is not None:
            watch.close()
        ctl.close()
        out["vehicle_s"] = round(ctl.now_s, 1)
        out["wall_s"] = round(time.monotonic() - wall0, 1)
        whole = ctl.summary()  # the whole-flight record is never reset
        out["min_separation_m"] = whole["flight_min_separation_m"]
        out["min_separation_pair"] = whole["flight_min_separation_pair"]
        out["min_separation_t_s"] = whole["flight_min_separation_t_s"]
        out["min_separation_source"] = whole["flight_min_separation_source"]
        out["layers"] = {str(k): v for k, v in ctl.core.layers.items()}
    return out


def report(out: dict) -> str:
    """Metrics tables of every phase, then the outcome lines."""
    lines = []
    for key, title in (("assembly", "assembly (take-off and forming up)"),
                       ("circle", f"circle, heading-frame wedge, leader at {out.get('circle_leader_m_s')} m/s"),
                       ("square", "square, heading-frame wedge, before the cut"),
                       ("after_cut", f"square after follower {CUT}'s link was cut"),
                       ("landing", "landing")):
        if key in out:
            lines += [f"--- {title} ---", format_table(out[key]), ""]
    lines.append(f"form-up layers: {out.get('layers')}")
    lines.append(f"minimum separation over the whole flight (all vehicles, {out.get('min_separation_source')}): "
                 f"{out.get('min_separation_m')} m between {out.get('min_separation_pair')} at "
                 f"t={out.get('min_separation_t_s')} s (limit {MIN_SEP_M:g} m); all landed: {out.get('all_landed')}")
    lines.append(f"follower {CUT} after the cut: lost={CUT in out.get('after_cut', {}).get('lost', [])}, "
                 f"mode {out.get('cut_failsafe_mode')}")
    lines.append(f"flight: {out.get('vehicle_s')} s vehicle time in {out.get('wall_s')} s wall")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speedup", type=float, default=10.0, help="SITL speed-up (0: as fast as possible)")
    ap.add_argument("--json", action="store_true", help="print the summaries as JSON")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        team = start_team(Path(tmp), team=TEAM_FILE, speedup=args.speedup)
        try:
            out = fly(team.url(), team.tcp_url(LEADER), team.tcp_url(CUT))
        finally:
            team.stop()
    print(json.dumps(out, indent=1) if args.json else report(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
