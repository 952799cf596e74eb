"""Expand a campaign spec into independent, fully specified run tasks.

Seeding. Run index ``i`` uses the ``i``-th child of ``SeedSequence(base_seed)``
(``SeedSequence(base_seed).spawn(n)[i]``, built directly with
``spawn_key=(i,)``): its first state word is the flight seed passed to
``fly()``, and each factor draws from its own grandchild keyed by the CRC-32
of the factor's name. So run ``i``'s factors depend neither on how many runs
the campaign has nor on which factors come before it in the file, nor on the
executor. Every law flies run ``i`` with the same seed and factors (a paired
design: law differences are not masked by different weather).

Parameter perturbations are drawn, then clipped to the ParamStore bounds
(``ParamDef.min``/``max``); a clipped run lists the names in ``params_clipped``.
A parameter that one law does not declare (``HCAS_*`` for the LQG law) is
left out of that law's runs.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field, fields
from typing import Any, Callable

import numpy as np

from mavpilot.campaign.spec import CampaignSpec, SpecError

Bounds = dict[str, tuple[float, float]]


@dataclass(frozen=True)
class RunTask:
    """Everything one worker needs to fly one run (picklable; no live objects)."""

    run_id: str
    law: str
    index: int
    seed: int
    vehicle: str
    scenario: str
    duration_s: float | None
    measure_from_s: float | None
    noise: bool
    save_record: bool
    wind: dict[str, Any] = field(default_factory=dict)
    sensors: dict[str, Any] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)
    factors: dict[str, Any] = field(default_factory=dict)  # flat, for the table
    failure: str = "none"
    params_clipped: tuple[str, ...] = ()


def _factor_rng(base_seed: int, index: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(base_seed, spawn_key=(index, zlib.crc32(name.encode()))))


def flight_seed(base_seed: int, index: int) -> int:
    """The ``fly()`` seed of run ``index`` (a 31-bit int from the run's SeedSequence child)."""
    ss = np.random.SeedSequence(base_seed, spawn_key=(index,))
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


def noise_fields() -> tuple[str, ...]:
    """SensorConfig fields that ``sensor_noise_scale`` multiplies (those zeroed by ``noise_free()``)."""
    from sitl.sensors import SensorConfig

    base, free = SensorConfig(), SensorConfig.noise_free()
    return tuple(f.name for f in fields(SensorConfig)
                 if isinstance(getattr(base, f.name), float) and getattr(free, f.name) == 0.0
                 and getattr(base, f.name) != 0.0)


def param_bounds(vehicle: str, law: str) -> Bounds:
    """``{name: (min, max)}`` of every parameter an autopilot with ``law`` declares."""
    from mavpilot.autopilot import Autopilot
    from mavpilot.models import load_vehicle

    store = Autopilot(load_vehicle(vehicle), law).params
    return {n: (store.definition(n).min, store.definition(n).max) for n in store.names()}


def resolve(spec: CampaignSpec):
    """(vehicle kind, law names, base Scenario) for a spec, or SpecError naming the key."""
    from mavpilot.laws import LAWS, default_law
    from mavpilot.models import load_vehicle
    from sitl.scenarios import get_scenario

    try:
        vehicle = load_vehicle(spec.vehicle)
    except Exception as exc:  # noqa: BLE001 -- any load failure is a spec problem here
        raise SpecError(f"vehicle: cannot load {spec.vehicle!r}: {exc}") from None
    laws = []
    for name in spec.laws:
        name = name or default_law(vehicle.kind)
        if name not in LAWS[vehicle.kind]:
            raise SpecError(f"laws: {name!r} is not a {vehicle.kind} law; choose from {list(LAWS[vehicle.kind])}")
        laws.append(name)
    try:
        scenario = get_scenario(vehicle.kind, spec.scenario)
    except ValueError as exc:
        raise SpecError(f"scenario: {exc}") from None
    return vehicle.kind, laws, scenario


def _failure(spec: CampaignSpec, index: int, t_end_s: float, t0_s: float, base_sensors: dict):
    """(kind, sensor overrides, table factors) of run ``index``'s injected failure."""
    f = spec.failures
    rng = _factor_rng(spec.base_seed, index, "failures")
    u, pick, start_u, len_u, mag_u, dir_u = (float(x) for x in rng.random(6))  # fixed count: kinds never shift other draws
    if f.probability <= 0.0:
        return "none", {}, {}
    cols = {"failure_start_s": math.nan, "failure_length_s": math.nan, "failure_size_m": math.nan}
    if u >= f.probability:
        return "none", {}, cols
    kind = f.kinds[int(pick * len(f.kinds))]
    lo, hi = f.start_s if f.start_s is not None else (t0_s, t0_s + 0.5 * max(0.0, t_end_s - t0_s))
    start = lo + (hi - lo) * start_u
    cols["failure_start_s"] = start
    if kind == "gps_loss":
        length = f.length_s[0] + (f.length_s[1] - f.length_s[0]) * len_u
        cols["failure_length_s"] = length
        windows = tuple(base_sensors.get("gps_outages_s", ())) + ((start, start + length),)
        return kind, {"gps_outages_s": windows}, cols
    if kind == "gps_glitch":
        size = f.glitch_m[0] + (f.glitch_m[1] - f.glitch_m[0]) * mag_u
        ang = 2.0 * math.pi * dir_u
        cols["failure_size_m"] = size
        glitch = {"start_s": start, "offset_ned_m": (size * math.cos(ang), size * math.sin(ang), 0.0)}
        return kind, {"gps_glitches": tuple(base_sensors.get("gps_glitches", ())) + (glitch,)}, cols
    cols["failure_start_s"] = math.nan
    return kind, {"gps_dropout_prob": f.dropout_prob}, cols


def plan_runs(spec: CampaignSpec, bounds: Callable[[str], Bounds] | None = None) -> list[RunTask]:
    """All run tasks of a campaign, run-major (run 0 of every law, then run 1 ...).

    Run-major order keeps an interrupted campaign paired: the finished rows
    cover the same run indices for every law.

    ``bounds(law)`` gives the parameter bounds (default :func:`param_bounds`).
    """
    _, laws, scenario = resolve(spec)
    t_end = spec.duration_s if spec.duration_s is not None else scenario.duration_s
    t0 = spec.measure_from_s if spec.measure_from_s is not None else scenario.measure_from_s
    base_sensors = dict(scenario.sensors)
    law_bounds: dict[str, Bounds] = {}
    if spec.params:
        get = bounds or (lambda law: param_bounds(spec.vehicle, law))
        law_bounds = {law: get(law) for law in laws}
        for name in spec.params:
            if not any(name in b for b in law_bounds.values()):
                raise SpecError(f"vary.params.{name}: no law in {laws} declares this parameter")
    scale_fields = noise_fields() if spec.sensor_noise_scale is not None else ()
    if scale_fields:
        from sitl.sensors import SensorConfig

        sensor_base = SensorConfig.from_dict(base_sensors)

    tasks: list[RunTask] = []
    for i in range(spec.runs):
        seed = flight_seed(spec.base_seed, i)
        wind = {k: d.draw(_factor_rng(spec.base_seed, i, f"wind.{k}")) for k, d in spec.wind.items()}
        sensors: dict[str, Any] = {}
        factors: dict[str, Any] = {f"wind.{k}": v for k, v in wind.items()}
        if scale_fields:
            s = spec.sensor_noise_scale.draw(_factor_rng(spec.base_seed, i, "sensor_noise_scale"))
            if not (isinstance(s, (int, float)) and s >= 0):
                raise SpecError(f"vary.sensor_noise_scale: drew {s!r}; the scale must be a number >= 0")
            sensors.update({n: getattr(sensor_base, n) * float(s) for n in scale_fields})
            factors["sensor_noise_scale"] = float(s)
        for k, d in spec.sensors.items():
            sensors[k] = d.draw(_factor_rng(spec.base_seed, i, f"sensors.{k}"))
            factors[f"sensors.{k}"] = sensors[k]
        drawn = {k: float(d.draw(_factor_rng(spec.base_seed, i, f"param.{k}"))) for k, d in spec.params.items()}
        kind, fail_sensors, fail_cols = _failure(spec, i, t_end, t0, base_sensors)
        sensors.update(fail_sensors)
        for law in laws:
            params, clipped, cols = {}, [], {}
            for name, value in drawn.items():
                b = law_bounds[law].get(name)
                if b is None:
                    cols[f"param.{name}"] = math.nan
                    continue
                v = min(max(value, b[0]), b[1])
                if v != value:
                    clipped.append(name)
                params[name] = cols[f"param.{name}"] = v
            tasks.append(RunTask(
                run_id=f"{law}-{i:04d}", law=law, index=i, seed=seed, vehicle=spec.vehicle,
                scenario=spec.scenario, duration_s=spec.duration_s, measure_from_s=spec.measure_from_s,
                noise=spec.noise, save_record=spec.save_records, wind=dict(wind), sensors=dict(sensors),
                params=params, factors={**factors, **cols, **fail_cols}, failure=kind,
                params_clipped=tuple(clipped)))
    return tasks
