#!/usr/bin/env python3
"""Benchmark the in-process flight stack: per-step costs and scenario speed.

Prints, as medians of many repetitions (the machine is shared and noisy,
so medians and ratios, not single timings):

- microseconds per control step of each law (CascadedLaw, LqgLaw,
  ElevonLoops with both gain sets), per estimator IMU update, per plant
  step and per sensor sample;
- simulated seconds per wall second of each ``mavpilot fly`` scenario
  (median of ``--repeats`` runs), and the 50 Hz heli budget ratio
  (how many times faster than the 100x target's 200 us step the whole
  in-process tick is).

    python tools/bench_flight.py [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from mavpilot.estimation import Estimator
from mavpilot.laws import make_law
from mavpilot.models import load_vehicle
from mavpilot.navigation.geodesy import DEFAULT_HOME
from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, ControlMode, TrajectorySetpoint, VehicleState
from sitl.fly import fly
from sitl.scenarios import SCENARIOS
from sitl.world import World


def median_us(fn, n: int) -> float:
    """Median wall time of ``fn()`` in microseconds over ``n`` calls (after a warm-up)."""
    for _ in range(min(100, n)):
        fn()
    samples = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        fn()
        samples.append(time.perf_counter_ns() - t0)
    return statistics.median(samples) / 1000.0


def law_step_us(vehicle_name: str, law: str, n: int) -> float:
    vehicle = load_vehicle(vehicle_name)
    params = ParamStore()
    lw = make_law(vehicle, law, params)
    dt_us = int(round(1e6 / lw.base_rate_hz))
    rng = np.random.default_rng(0)
    state = VehicleState(0, rng.normal(0, 0.02, 3), rng.normal(0, 0.05, 3), rng.normal(0, 0.2, 3),
                         np.array([0.5, -0.3, -10.0]), 20.7)
    sp = TrajectorySetpoint(0, np.array([0.0, 0.0, -10.0]))
    att, mode = AttitudeSetpoint(0), ControlMode(0, armed=True)
    clock = {"t": 0}

    def step():
        clock["t"] += dt_us
        lw.update(clock["t"], state, sp, att, mode)

    return median_us(step, n)


def estimator_step_us(n: int) -> float:
    world = World(load_vehicle("heli"), start={"airborne": True}, seed=1)
    params = ParamStore(Estimator.param_defs())
    est = Estimator(params, origin=DEFAULT_HOME)
    samples = [world.sample_sensors(k * 20_000)[0] for k in range(n + 100)]
    it = iter(samples)
    return median_us(lambda: est.update_imu(next(it)), n)


def plant_step_us(vehicle_name: str, n: int) -> tuple[float, float]:
    world = World(load_vehicle(vehicle_name), start={"airborne": True}, seed=1)
    controls = np.array([0.0, 0.0, 0.5]) if vehicle_name == "elevon" else np.zeros(4)
    dt = 1 / 30 if vehicle_name == "elevon" else 0.02
    step = median_us(lambda: world.step(controls, True, dt), n)
    sense = median_us(lambda: world.sample_sensors(), n)
    return step, sense


def scenario_speed(kind: str, vehicle_name: str, name: str, law: str | None, repeats: int,
                   duration_s: float | None) -> float:
    ratios = []
    for r in range(repeats):
        t0 = time.perf_counter()
        result = fly(vehicle_name, law, name, duration_s=duration_s, seed=1 + r)
        wall = time.perf_counter() - t0
        ratios.append(result.recorder.t_s[result.recorder.n - 1] / wall)
    return statistics.median(ratios)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3, help="runs per scenario (median reported)")
    p.add_argument("--steps", type=int, default=5000, help="calls per micro-benchmark")
    p.add_argument("--quick", action="store_true", help="30 s scenarios instead of their full length")
    args = p.parse_args(argv)
    n = args.steps

    print("per-step cost, median microseconds")
    rows = [
        ("law heli cascaded (50 Hz)", law_step_us("heli", "cascaded", n)),
        ("law heli lqg (50 Hz)", law_step_us("heli", "lqg", n)),
        ("law elevon designed (30 Hz)", law_step_us("elevon", "designed", n)),
        ("law elevon field (30 Hz)", law_step_us("elevon", "field", n)),
        ("estimator update_imu", estimator_step_us(n)),
    ]
    for vehicle in ("heli", "elevon"):
        step, sense = plant_step_us(vehicle, n)
        rows += [(f"plant {vehicle} step (+wind)", step), (f"sensors {vehicle} sample", sense)]
    for label, us in rows:
        print(f"  {label:32s} {us:8.1f}")

    print(f"\nscenario speed, simulated s per wall s (median of {args.repeats})")
    duration = 30.0 if args.quick else None
    for (kind, name), scen in SCENARIOS.items():
        vehicle = "heli" if kind == "helicopter" else "elevon"
        laws = ("cascaded", "lqg") if kind == "helicopter" else ("field", "designed")
        for law in laws:
            ratio = scenario_speed(kind, vehicle, name, law, args.repeats, duration)
            print(f"  {vehicle:7s} {law:9s} {name:14s} {ratio:8.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
