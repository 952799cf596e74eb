"""``mavpilot fly``: plant, sensors, estimator, commander, navigator and law in one process.

The same :class:`mavpilot.autopilot.Autopilot` that the MAVLink process
runs is fed sensor samples from :class:`sitl.world.World` in lockstep on
simulation time; truth is used only for scoring. Before the scenario
starts the autopilot runs for ``PRIME_S`` seconds with the plant frozen,
as a real autopilot boots and aligns before take-off, so its estimator has
converged and has a GPS fix when the scenario's first request arrives. A
vehicle that starts moving (a wing launched in flight) coasts through the
boot along its velocity instead, from where it would have been ``PRIME_S``
earlier, so it reaches the scenario's start point at t = 0 and its GPS
position moves as its GPS velocity says.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from mavpilot.autopilot import Autopilot
from mavpilot.laws import law_class
from mavpilot.models import VehicleConfig, load_vehicle
from sitl.metrics import FlightRecorder, score
from sitl.scenarios import Scenario, get_scenario, mission_items
from sitl.sensors import SensorConfig
from sitl.world import World

PRIME_S = 3.0


@dataclass
class FlightResult:
    """Metrics of one flight and its full record."""

    vehicle: str
    law: str
    scenario: str
    seed: int
    metrics: dict[str, float]
    recorder: FlightRecorder
    reached: list[int] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    crashed: bool = False
    crash_reason: str = ""


def fly(
    vehicle: VehicleConfig | str,
    law: str | None,
    scenario: Scenario | str,
    duration_s: float | None = None,
    seed: int = 1,
    noise: bool = True,
    param_overrides: dict[str, float] | None = None,
    flight_log: str | None = None,
    plant_vehicle: VehicleConfig | str | None = None,
) -> FlightResult:
    """Fly one scenario and score it. See the module docstring.

    ``flight_log``: path of a full-rate flight log (.tlog, see
    :mod:`mavpilot.flightlog`) to write, boot included, with the simulator's
    truth as SIM_STATE; what ``mavpilot sysid`` reads.
    ``plant_vehicle``: fly the autopilot (laws designed from ``vehicle``) on
    this vehicle's plant instead, e.g. a law re-designed from an identified
    file on the true model (same kind and actuators).
    """
    vehicle = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    if isinstance(scenario, str):
        scenario = get_scenario(vehicle.kind, scenario)
    _, law_name = law_class(vehicle, law)
    duration_s = scenario.duration_s if duration_s is None else float(duration_s)

    start = dict(scenario.start)
    kick_body_m_s = start.pop("vel_body_m_s", None)  # applied at scenario t = 0, after boot
    plant_v = vehicle if plant_vehicle is None else (
        load_vehicle(plant_vehicle) if isinstance(plant_vehicle, str) else plant_vehicle)
    if plant_v.kind != vehicle.kind or list(plant_v.section("actuators", "names")) != list(
            vehicle.section("actuators", "names")):
        raise ValueError(f"plant vehicle {plant_v.name!r} differs from {vehicle.name!r} in kind or actuators")
    world = World(plant_v, start=start, sensors=_sensor_config(scenario, noise),
                  wind=scenario.wind if noise else None, seed=seed)
    ap = Autopilot(vehicle, law_name, home=world.home)
    for name, value in (param_overrides or {}).items():
        ap.params.set(name, value)
    if scenario.mission:
        ap.mission.replace_all(mission_items(scenario, world.home))

    dt_s = 1.0 / ap.base_rate_hz
    dt_us = int(round(dt_s * 1e6))
    prime_steps = int(round(PRIME_S / dt_s))
    n_steps = int(round(duration_s / dt_s))
    names = list(vehicle.section("actuators", "names"))
    rec = FlightRecorder(n_steps, len(names))
    script = sorted(scenario.script, key=lambda e: e[0])
    reached: list[int] = []
    messages: list[str] = []

    log = _open_flight_log(flight_log, vehicle, world.home)
    ap.attach_flight_log(log)

    def tick(k: int, step_plant: bool) -> None:
        t_us = k * dt_us  # autopilot time: boot (prime) + scenario time
        imu, gps = world.sample_sensors(t_us)
        if gps is not None:
            ap.on_gps(gps)
        controls = ap.on_sensor(imu, world.truth if log is not None else None)
        ap.post_tick()
        if step_plant:
            world.step(controls.controls, controls.armed, dt_s)

    try:
        _run(tick, world, ap, rec, script, prime_steps, n_steps, dt_s, kick_body_m_s, reached, messages)
    finally:
        if log is not None:
            log.close()
    metrics = score(rec, scenario.measure_from_s, names)
    metrics.update(_scenario_metrics(scenario, rec, reached, ap))
    truth = world.truth
    metrics["crashed"] = float(truth.crashed)
    return FlightResult(vehicle.name, law_name, scenario.name, seed, metrics, rec, reached,
                        messages, bool(truth.crashed), truth.crash_reason)


def _run(tick, world, ap, rec, script, prime_steps, n_steps, dt_s, kick_body_m_s, reached, messages) -> None:
    next_action = 0
    world.coast(-prime_steps * dt_s)
    for k in range(prime_steps):
        tick(k, step_plant=False)
        world.coast(dt_s)
    if kick_body_m_s is not None:
        world.plant.kick_velocity_body(kick_body_m_s)
    for k in range(n_steps):
        t_s = k * dt_s
        while next_action < len(script) and script[next_action][0] <= t_s + 1e-9:
            _, action, kwargs = script[next_action]
            _run_action(ap, action, kwargs, messages)
            next_action += 1
        tick(prime_steps + k, step_plant=True)
        ev = ap.pop_events()
        reached.extend(ev.reached)
        messages.extend(text for _, text in ev.messages)
        rec.record(t_s, world.truth, ap.state, ap.nav, ap.controls, ap.status.control_mode)
        if world.truth.crashed:
            break


def _open_flight_log(path, vehicle: VehicleConfig, home):
    if path is None:
        return None
    from mavpilot.flightlog import for_vehicle

    return for_vehicle(path, vehicle, home)


def _sensor_config(scenario: Scenario, noise: bool) -> SensorConfig:
    """Scenario sensor faults, with outage times moved onto the autopilot's clock (boot = 0)."""
    opts = dict(scenario.sensors)
    if "gps_outages_s" in opts:
        opts["gps_outages_s"] = tuple((t0 + PRIME_S, t1 + PRIME_S) for t0, t1 in opts["gps_outages_s"])
    return SensorConfig.from_dict(opts) if noise else SensorConfig.noise_free(**opts)


def _run_action(ap: Autopilot, action: str, kwargs: dict, messages: list[str]) -> None:
    if action == "arm":
        result, reason = ap.arm(True, force=kwargs.get("force", False))
    elif action == "mode":
        result, reason = ap.set_mode(kwargs["mode"])
    elif action == "params":  # as a GCS's PARAM_SET: e.g. the SID_* before a SYSTEMID entry
        for name, value in kwargs.items():
            ap.params.set(name, value)
        result, reason = 0, ""
    elif action == "calibrate":  # MAV_CMD_PREFLIGHT_CALIBRATION: level and still, on the ground
        result, reason = ap.start_accel_cal(kwargs.get("kind", "simple"))  # outcome: a STATUSTEXT event
    else:
        raise ValueError(f"unknown scenario action {action!r}")
    if result != 0:
        messages.append(f"{action} {kwargs} refused: {reason}")


def _scenario_metrics(s: Scenario, rec: FlightRecorder, reached: list[int], ap: Autopilot) -> dict:
    idx = rec.window(s.measure_from_s)
    out: dict[str, float] = {}
    if idx.size == 0:
        return out
    if s.name == "circle" and s.kind == "helicopter":
        centre, radius = fit_circle(rec.pos_sp[idx, :2])
        dist = np.linalg.norm(rec.pos_true[idx, :2] - centre, axis=1)
        out["circle_radius_m"] = float(radius)
        out["cross_track_max_m"] = float(np.max(np.abs(dist - radius)))
        out["cross_track_rms_m"] = float(np.sqrt(np.mean((dist - radius) ** 2)))
    if s.kind == "fixed_wing":
        alt = -rec.pos_true[idx, 2]
        alt_sp = -rec.pos_sp[idx, 2]
        ok = np.isfinite(alt_sp)
        if ok.any():
            out["alt_err_max_m"] = float(np.max(np.abs(alt[ok] - alt_sp[ok])))
        out["alt_min_m"] = float(np.min(alt))
        out["airspeed_mean_m_s"] = float(np.nanmean(rec.airspeed_true[idx]))
        first = ap.mission.first_flown_seq()
        nav_seqs = {it.seq for it in ap.mission.items if it.is_nav and it.seq >= first}
        out["waypoints_total"] = float(len(nav_seqs))
        out["waypoints_reached"] = float(len(nav_seqs & set(reached)))
        alt_all, sp_all = -rec.pos_true[: rec.n, 2], -rec.pos_sp[: rec.n, 2]
        inside = np.flatnonzero(np.isfinite(sp_all) & (np.abs(alt_all - sp_all) <= 7.5))
        out["alt_capture_7p5m_s"] = float(rec.t_s[inside[0]]) if inside.size else math.nan
    if s.sensors.get("gps_outages_s"):
        t0, t1 = s.sensors["gps_outages_s"][0]
        w = rec.window(t0, min(t1, t0 + 30.0))
        att = np.degrees(np.abs(rec.euler_true[w, :2]))
        out["outage_att_max_deg"] = float(att.max()) if w.size else math.nan
        out["outage_alt_change_m"] = float(np.ptp(rec.pos_true[w, 2])) if w.size else math.nan
    return out


def fit_circle(points_ne_m: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares (Kasa) circle through the finite rows: (centre, radius), metres.

    Unlike the mean of the points it is unbiased on a partial lap.
    """
    p = points_ne_m[np.all(np.isfinite(points_ne_m), axis=1)]
    A = np.column_stack([2.0 * p, np.ones(len(p))])
    b = (p * p).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    return np.array([cx, cy]), float(np.sqrt(c + cx * cx + cy * cy))


# -- CLI ---------------------------------------------------------------------
def main(args) -> int:
    from mavpilot.cli import CliError

    vehicle = load_vehicle(args.vehicle)
    scenario = args.scenario or ("hover" if vehicle.kind == "helicopter" else "waypoints")
    try:
        result = fly(vehicle, args.law, scenario, args.duration, args.seed, noise=not args.no_noise,
                     flight_log=getattr(args, "flight_log", None))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.plots:
        from sitl.fly_plots import plot_flight

        for path in plot_flight(result, args.plots):
            print(f"wrote {path}", file=sys.stderr)
    if args.json:
        print(json.dumps({"vehicle": result.vehicle, "law": result.law, "scenario": result.scenario,
                          "seed": result.seed, "crashed": result.crashed,
                          "crash_reason": result.crash_reason, "reached": result.reached,
                          "messages": result.messages, "metrics": result.metrics}, indent=2))
    else:
        print(f"{result.vehicle} / {result.law} / {result.scenario} (seed {result.seed})")
        for key, value in result.metrics.items():
            print(f"  {key:28s} {value:10.4g}")
        for text in result.messages:
            print(f"  message: {text}")
        if result.crashed:
            print(f"  CRASHED: {result.crash_reason}")
    return 1 if result.crashed else 0
