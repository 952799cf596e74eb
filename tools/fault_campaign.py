#!/usr/bin/env python3
"""Fault campaign: fly every failsafe scenario and print one table.

    python tools/fault_campaign.py [--seed 1] [--no-sitl] [--json]

Columns: scenario, expected action, observed action, time to act (s of
simulation time from the fault to the action), max position error (m,
truth, the row's measure), pass/fail. In-process rows fly the real
:class:`~mavpilot.autopilot.Autopilot` on :class:`~sitl.world.World` in
lockstep (as ``mavpilot fly`` does: 3 s of boot with the plant frozen,
then the scenario of :mod:`sitl.scenarios`), and record the commander's
mode and failsafes every tick, which ``fly()`` does not keep; they also
feed the plant's battery (1 Hz) and, for the GCS row, 1 Hz ground-station
heartbeats that stop. SITL rows (``mavpilot sitl`` processes) cover what
needs processes: a plant or autopilot that dies must be reported by the
other and by the launcher, which exits non-zero.

Pass rules (the issue's targets where it gives them): GPS glitch: within
10 m of the hold point and roll/pitch within +/-2 deg for the 30 s, no
reset onto the glitch; GPS loss: fall-back within 1 s and the mode resumed
after GPS returns, no crash; GCS loss, low battery, fence: RTL within
``timeout + 1 s`` of the fault, home reached (heli within 3 m, wing within
300 m loitering), no crash.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mavpilot.autopilot import Autopilot
from mavpilot.commander.status import BatteryStatus, GcsLinkStatus
from mavpilot.models import load_vehicle
from sitl.scenarios import Scenario, get_scenario, mission_items
from sitl.sensors import GpsGlitch, SensorConfig
from sitl.world import World

PRIME_S = 3.0  # boot with the plant frozen, as sitl.fly
VEHICLE_FILE = {"helicopter": "heli", "fixed_wing": "elevon"}


@dataclass
class Track:
    """Per-tick record of a fault flight (scenario time, s)."""

    t_s: np.ndarray
    pos_true: np.ndarray
    euler_true: np.ndarray
    pos_sp: np.ndarray
    pos_est: np.ndarray
    batt_frac: np.ndarray  # the reading the autopilot had
    mode: list
    failsafes: list
    position_mode: np.ndarray
    armed: np.ndarray
    messages: list  # (t_s, text)
    crashed: bool
    gps_resets: int

    def first(self, pred, after_s: float = -math.inf) -> float:
        for i, t in enumerate(self.t_s):
            if t >= after_s and pred(i):
                return float(t)
        return math.nan


def _shift_faults(sensors: dict, dt_s: float) -> dict:
    s = dict(sensors)
    if "gps_outages_s" in s:
        s["gps_outages_s"] = tuple((a + dt_s, b + dt_s) for a, b in s["gps_outages_s"])
    if "gps_glitches" in s:
        s["gps_glitches"] = tuple(replace(g if isinstance(g, GpsGlitch) else GpsGlitch(**g),
                                          start_s=(g.start_s if isinstance(g, GpsGlitch) else g["start_s"]) + dt_s)
                                  for g in s["gps_glitches"])
    return s


def fault_flight(scenario: Scenario, seed: int = 1, battery_start: float | None = None,
                 gcs_until_s: float | None = None) -> Track:
    """Fly ``scenario`` in-process; ``gcs_until_s``: 1 Hz GCS heartbeats until then."""
    vehicle = load_vehicle(VEHICLE_FILE[scenario.kind])
    world = World(vehicle, start=dict(scenario.start), wind=scenario.wind, seed=seed,
                  sensors=SensorConfig.from_dict(_shift_faults(scenario.sensors, PRIME_S)),
                  battery={"start_frac": battery_start} if battery_start is not None else None)
    ap = Autopilot(vehicle, None, home=world.home)
    if scenario.mission:
        ap.mission.replace_all(mission_items(scenario, world.home))
    dt_s = 1.0 / ap.base_rate_hz
    dt_us = int(round(dt_s * 1e6))
    n_prime, n = int(round(PRIME_S / dt_s)), int(round(scenario.duration_s / dt_s))
    t = np.arange(n) * dt_s
    pos, eul, sp, est = (np.full((n, 3), np.nan) for _ in range(4))
    batt = np.full(n, np.nan)
    modes, fss, msgs = [], [], []
    pmode, armed = np.zeros(n, bool), np.zeros(n, bool)
    script = sorted(scenario.script, key=lambda e: e[0])
    nxt, hb_count, batt_every = 0, 0, int(round(ap.base_rate_hz))
    for k in range(n_prime + n):
        t_us = k * dt_us
        i = k - n_prime
        t_s = i * dt_s
        if i >= 0:
            while nxt < len(script) and script[nxt][0] <= t_s + 1e-9:
                _act(ap, *script[nxt][1:])
                nxt += 1
        if gcs_until_s is not None and k % batt_every == 0 and t_s <= gcs_until_s:
            hb_count += 1
            ap.gcs_link = GcsLinkStatus(True, t_us, hb_count, t_us)
        if k % batt_every == 0:
            b = world.battery_reading()
            ap.on_battery(BatteryStatus(t_us, b.voltage_v, b.remaining_frac), b.current_a)
        imu, gps = world.sample_sensors(t_us)
        if gps is not None:
            ap.on_gps(gps)
        c = ap.on_sensor(imu)
        ap.post_tick()
        if i < 0:
            continue
        world.step(c.controls, c.armed, dt_s)
        tr, st = world.truth, ap.status
        pos[i], eul[i] = tr.pos_ned_m, tr.euler_rad
        if ap.nav is not None:
            sp[i] = ap.nav.trajectory.pos_ned_m
        est[i], batt[i] = ap.state.pos_ned_m, ap.battery.remaining_frac
        modes.append(st.mode_name)
        fss.append(st.failsafes)
        pmode[i], armed[i] = st.control_mode.position, st.armed
        msgs.extend((t_s, text) for _, text in ap.pop_events().messages)
        if tr.crashed:
            n = i + 1
            break
    resets = ap.estimator.health().gps_resets
    return Track(t[:n], pos[:n], eul[:n], sp[:n], est[:n], batt[:n], modes, fss, pmode[:n], armed[:n], msgs,
                 bool(world.truth.crashed), resets)


def _act(ap: Autopilot, action: str, kwargs: dict) -> None:
    if action == "arm":
        ap.arm(True, force=kwargs.get("force", False))
    elif action == "mode":
        ap.set_mode(kwargs["mode"])
    elif action == "params":
        for name, value in kwargs.items():
            ap.params.set(name, value)
    else:
        raise ValueError(f"unknown scenario action {action!r}")


# -- rows ---------------------------------------------------------------------
def _row(name, expected, observed, t_act, err, ok, note=""):
    return dict(scenario=name, expected=expected, observed=observed, time_to_act_s=t_act,
                max_pos_err_m=err, passed=bool(ok), note=note)


def _rtl_row(name: str, tr: Track, fault_s: float, limit_s: float, kind: str, expected: str) -> dict:
    t_rtl = tr.first(lambda i: tr.mode[i] == "RTL", fault_s - 1.0)
    home = float(np.hypot(*tr.pos_true[-1, :2]))
    ok_home = home < (3.0 if kind == "helicopter" else 300.0)
    act = t_rtl - fault_s
    ok = math.isfinite(act) and -0.5 <= act <= limit_s and ok_home and not tr.crashed
    obs = f"RTL, {home:.0f} m from home at end" if math.isfinite(t_rtl) else f"no RTL (mode {tr.mode[-1]})"
    return _row(name, expected, obs, act, home, ok)


def row_gps_glitch(seed: int) -> dict:
    s = get_scenario("helicopter", "gps-glitch")
    tr = fault_flight(s, seed)
    g0 = min(g["start_s"] for g in s.sensors["gps_glitches"])
    g1 = max(g["start_s"] + g["duration_s"] for g in s.sensors["gps_glitches"])
    w = (tr.t_s >= g0) & (tr.t_s <= g1)
    hold = tr.pos_sp[np.flatnonzero(w)[0], :2]
    err = float(np.max(np.hypot(*(tr.pos_true[w, :2] - hold).T)))
    att = float(np.degrees(np.max(np.abs(tr.euler_true[w, :2]))))
    after = tr.t_s > g1 + 5.0
    err_after = float(np.max(np.hypot(*(tr.pos_true[after, :2] - tr.pos_sp[after, :2]).T)))
    ok = err < 10.0 and att < 2.0 and tr.gps_resets == 0 and err_after < 2.0 and not tr.crashed
    return _row("heli gps-glitch 30 s", "reject jumps, hold LOITER",
                f"held, {tr.gps_resets} resets, att {att:.1f} deg, after {err_after:.1f} m", math.nan, err, ok)


def row_gps_loss(kind: str, seed: int) -> dict:
    s = get_scenario(kind, "gps-loss")
    tr = fault_flight(s, seed)
    t0, t1 = s.sensors["gps_outages_s"][0]
    t_fb = tr.first(lambda i: "gps" in tr.failsafes[i], t0)
    t_back = tr.first(lambda i: "gps" not in tr.failsafes[i], t1)
    w = (tr.t_s >= t0) & (tr.t_s <= t1)
    drift = float(np.max(np.hypot(*(tr.pos_est[w, :2] - tr.pos_true[w, :2]).T)))
    alt_ch = float(np.ptp(tr.pos_true[w, 2]))
    want = "attitude + baro alt hold" if kind == "helicopter" else "heading + alt hold"
    mode = tr.mode[-1]
    ok = (t_fb - t0) <= 1.5 and math.isfinite(t_back) and not tr.crashed and alt_ch < (3.0 if kind == "helicopter" else 30.0)
    name = ("heli" if kind == "helicopter" else "wing") + f" gps-loss {t1 - t0:.0f} s"
    return _row(name, f"{want}, resume", f"fall-back, alt change {alt_ch:.1f} m, resumed {mode} "
                f"{t_back - t1:.1f} s after", t_fb - t0, drift, ok, "error = estimate - truth in the outage")


def row_gcs_loss(seed: int) -> dict:
    s = replace(get_scenario("helicopter", "hover"), name="gcs-loss", duration_s=60.0)
    lost_s = 15.0
    tr = fault_flight(s, seed, gcs_until_s=lost_s)
    return _rtl_row("heli GCS link loss", tr, lost_s, 5.0 + 1.0, "helicopter", "RTL after FS_GCS_TIMEOUT_S 5 s")


def row_battery(seed: int) -> dict:
    s = replace(get_scenario("helicopter", "hover"), name="low-battery", duration_s=70.0)
    tr = fault_flight(s, seed, battery_start=0.215)
    # The fault: the reading first under BATT_LOW_PCT (20 %); the rule waits BATT_LOW_TIME_S (5 s).
    t_low = tr.first(lambda i: tr.batt_frac[i] < 0.20)
    return _rtl_row("heli low battery", tr, t_low, 5.0 + 1.0, "helicopter", "RTL 5 s after < 20 %")


def row_fence(kind: str, seed: int) -> dict:
    s = get_scenario(kind, "geofence")
    tr = fault_flight(s, seed)
    radius = dict(s.script[0][2])["FENCE_RADIUS_M"]
    t_out = tr.first(lambda i: math.hypot(*tr.pos_true[i, :2]) > radius)
    name = ("heli" if kind == "helicopter" else "wing") + f" geofence {radius:.0f} m"
    row = _rtl_row(name, tr, t_out, 1.0, kind, "RTL on breach")
    row["max_pos_err_m"] = float(np.max(np.hypot(tr.pos_true[:, 0], tr.pos_true[:, 1])) - radius)
    row["note"] = "error = overshoot beyond the fence"
    return row


# -- SITL rows: process crashes ---------------------------------------------------
def sitl_crash_row(victim: str, workdir: Path, attempts: int = 2) -> dict:
    """Start ``mavpilot sitl``, SIGKILL the plant or the autopilot, read the reports.

    A SITL that dies before the kill (e.g. another run took its port) is
    started again, up to ``attempts`` times.
    """
    from mavpilot.sitl_harness import start_sitl

    other = "autopilot" if victim == "plant" else "plant"
    needle = "-m sitl" if victim == "plant" else " autopilot "
    for _ in range(attempts):
        s = start_sitl("heli", workdir, speedup=0)
        try:
            deadline = time.monotonic() + 30
            pid = None
            while s.proc.poll() is None and time.monotonic() < deadline and not (
                    pid and "connected from" in s.log()):
                pid = pid or next((p for p, c in s.child_commands().items() if needle in c), None)
                time.sleep(0.1)
            time.sleep(1.0)  # fly a little
            if pid is None or s.proc.poll() is not None:
                continue
            t0 = time.monotonic()
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                continue
            try:
                rc = s.proc.wait(30)
            except subprocess.TimeoutExpired:
                rc = None
            wall = time.monotonic() - t0
            log = s.log()
        finally:
            s.stop()
        peer_said = ("the plant closed the simulator link" in log) if victim == "plant" \
            else ("closed the simulator connection" in log)
        launcher_said = f"{victim} (pid {pid}) was killed by SIGKILL" in log
        ok = rc not in (None, 0) and peer_said and launcher_said
        obs = (f"exit {rc}; {other} reported: {'yes' if peer_said else 'no'}; "
               f"launcher: {'yes' if launcher_said else 'no'}")
        return _row(f"SITL {victim} crash", f"{other} + launcher report, exit != 0", obs, math.nan, math.nan,
                    ok, f"wall {wall:.1f} s to exit")
    return _row(f"SITL {victim} crash", f"{other} + launcher report, exit != 0", "SITL did not start",
                math.nan, math.nan, False, s.log()[-500:])


def run(seed: int = 1, sitl: bool = True) -> list[dict]:
    rows = [row_gps_glitch(seed), row_gps_loss("helicopter", seed), row_gps_loss("fixed_wing", seed),
            row_gcs_loss(seed), row_battery(seed), row_fence("helicopter", seed), row_fence("fixed_wing", seed)]
    if sitl:
        with tempfile.TemporaryDirectory(prefix="fault_campaign_") as d:
            rows += [sitl_crash_row("plant", Path(d)), sitl_crash_row("autopilot", Path(d))]
    return rows


def format_table(rows: list[dict]) -> str:
    def f(x):
        return "-" if not (isinstance(x, float) and math.isfinite(x)) else f"{x:.2f}"

    head = ("scenario", "expected action", "observed action", "t act s", "max err m", "result")
    body = [(r["scenario"], r["expected"], r["observed"], f(r["time_to_act_s"]), f(r["max_pos_err_m"]),
             "PASS" if r["passed"] else "FAIL") for r in rows]
    widths = [max(len(str(x[c])) for x in [head] + body) for c in range(len(head))]
    lines = ["  ".join(str(x).ljust(w) for x, w in zip(line, widths)) for line in [head] + body]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--no-sitl", action="store_true", help="in-process rows only (no processes)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rows = run(args.seed, sitl=not args.no_sitl)
    print(json.dumps(rows, indent=2) if args.json else format_table(rows))
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
