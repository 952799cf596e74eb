"""Campaign spec files: what to fly, how many times, and what to vary.

A spec is TOML (read with :mod:`tomllib`)::

    name = "hover-gust"
    vehicle = "heli"              # name or vehicle .toml path
    laws = ["cascaded", "lqg"]    # each law flies the same runs (paired design)
    scenario = "hover"
    runs = 100                    # per law
    base_seed = 2024
    duration_s = 40.0             # optional: default the scenario's
    measure_from_s = 10.0         # optional: default the scenario's
    noise = true                  # sensor noise on (fly(noise=...))
    save_records = false          # also keep each flight record as .npz

    [vary]
    gusts_max_m_s = { uniform = [0.0, 1.5] }
    wind_speed_m_s = { uniform = [0.0, 3.0] }
    wind_from_deg = { uniform = [0.0, 360.0] }
    turbulence = { choice = ["none", "light"] }
    sensor_noise_scale = { uniform = [0.5, 2.0] }
    failures = { probability = 0.2, kinds = ["gps_loss"] }

    [vary.params]                 # ParamStore names; out-of-bounds draws are clipped
    HCAS_KV_XY = { normal = [-0.06, 0.01] }

    [vary.wind]                   # any other WindConfig field
    gust_interval_s = { uniform = [4.0, 12.0] }

    [vary.sensors]                # any other SensorConfig field
    baro_noise_m = { uniform = [0.2, 1.0] }

Distributions: ``{uniform = [lo, hi]}``, ``{normal = [mean, sd]}``,
``{loguniform = [lo, hi]}``, ``{choice = [a, b, ...]}``, ``{value = x}``
(constant) or a bare number/string (constant). Every mistake raises
:class:`SpecError` naming the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

#: [vary] shortcuts -> (target table, field name).
SHORTCUTS = {
    "gusts_max_m_s": ("wind", "gusts_max_m_s"),
    "wind_speed_m_s": ("wind", "speed_m_s"),
    "wind_from_deg": ("wind", "direction_from_deg"),
    "turbulence": ("wind", "turbulence"),
}
FAILURE_KINDS = ("gps_loss", "gps_glitch", "gps_dropout")
_TOP_KEYS = {"name", "vehicle", "laws", "scenario", "runs", "base_seed", "duration_s", "measure_from_s",
             "noise", "save_records", "vary", "description"}


class SpecError(ValueError):
    """A campaign spec is invalid; the message names the key."""


@dataclass(frozen=True)
class Distribution:
    """One factor's distribution: ``kind`` in uniform, normal, loguniform, choice, value."""

    kind: str
    args: tuple

    def draw(self, rng: np.random.Generator) -> Any:
        """One value from ``rng`` (always consumes the generator the same way per kind)."""
        if self.kind == "uniform":
            return float(rng.uniform(*self.args))
        if self.kind == "normal":
            return float(rng.normal(*self.args))
        if self.kind == "loguniform":
            lo, hi = self.args
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        if self.kind == "choice":
            return self.args[int(rng.integers(len(self.args)))]
        return self.args[0]

    @property
    def numeric(self) -> bool:
        return self.kind != "choice" or all(isinstance(a, (int, float)) for a in self.args)


@dataclass(frozen=True)
class FailureSpec:
    """Injected failures: with ``probability`` a run gets one failure of a kind drawn from ``kinds``.

    ``gps_loss``: a GPS outage starting uniformly in ``start_s`` lasting
    uniformly in ``length_s``; ``gps_glitch``: a position jump of
    ``glitch_m`` in a random horizontal direction at a time in ``start_s``;
    ``gps_dropout``: random missing fixes with probability ``dropout_prob``.
    """

    probability: float = 0.0
    kinds: tuple[str, ...] = ("gps_loss",)
    start_s: tuple[float, float] | None = None  # default: the first half of the measurement window
    length_s: tuple[float, float] = (5.0, 15.0)
    glitch_m: tuple[float, float] = (5.0, 20.0)
    dropout_prob: float = 0.3


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec (see the module docstring)."""

    name: str
    vehicle: str
    laws: tuple[str | None, ...]
    scenario: str
    runs: int
    base_seed: int
    duration_s: float | None = None
    measure_from_s: float | None = None
    noise: bool = True
    save_records: bool = False
    description: str = ""
    wind: dict[str, Distribution] = field(default_factory=dict)
    sensors: dict[str, Distribution] = field(default_factory=dict)
    sensor_noise_scale: Distribution | None = None
    params: dict[str, Distribution] = field(default_factory=dict)
    failures: FailureSpec = FailureSpec()
    source: str = ""  # the file it came from, for messages

    def factor_names(self) -> list[str]:
        """Column names of the varied factors, in table order."""
        names = [f"wind.{k}" for k in self.wind] + [f"sensors.{k}" for k in self.sensors]
        if self.sensor_noise_scale is not None:
            names.append("sensor_noise_scale")
        names += [f"param.{k}" for k in self.params]
        return names


def _dist(value: Any, key: str) -> Distribution:
    """Parse one distribution (see the module docstring)."""
    if isinstance(value, bool) or isinstance(value, (int, float, str)):
        return Distribution("value", (value,))
    if not isinstance(value, dict) or len(value) != 1:
        raise SpecError(f"{key}: expected a number, a string or one of "
                        "{uniform|normal|loguniform = [a, b]}, {choice = [...]}, {value = x}; got {value!r}")
    (kind, args), = value.items()
    if kind == "value":
        return Distribution("value", (args,))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise SpecError(f"{key}.choice: expected a non-empty list, got {args!r}")
        return Distribution("choice", tuple(args))
    if kind not in ("uniform", "normal", "loguniform"):
        raise SpecError(f"{key}: unknown distribution {kind!r} (uniform, normal, loguniform, choice, value)")
    if (not isinstance(args, list) or len(args) != 2
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in args)):
        raise SpecError(f"{key}.{kind}: expected two finite numbers [a, b], got {args!r}")
    a, b = float(args[0]), float(args[1])
    if kind in ("uniform", "loguniform") and not a <= b:
        raise SpecError(f"{key}.{kind}: lower bound {a} > upper bound {b}")
    if kind == "loguniform" and a <= 0:
        raise SpecError(f"{key}.loguniform: bounds must be > 0, got {args!r}")
    if kind == "normal" and b < 0:
        raise SpecError(f"{key}.normal: standard deviation must be >= 0, got {b}")
    return Distribution(kind, (a, b))


def _pair(value: Any, key: str) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            or not 0 <= value[0] <= value[1]):
        raise SpecError(f"{key}: expected [lo, hi] with 0 <= lo <= hi, got {value!r}")
    return float(value[0]), float(value[1])


def _failures(d: Any) -> FailureSpec:
    key = "vary.failures"
    if not isinstance(d, dict):
        raise SpecError(f"{key}: expected a table, got {d!r}")
    known = {f.name for f in fields(FailureSpec)}
    bad = set(d) - known
    if bad:
        raise SpecError(f"{key}: unknown key(s) {sorted(bad)}; known: {sorted(known)}")
    p = d.get("probability", 0.0)
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
        raise SpecError(f"{key}.probability: expected a number in [0, 1], got {p!r}")
    kinds = d.get("kinds", ["gps_loss"])
    if not isinstance(kinds, list) or not kinds or any(k not in FAILURE_KINDS for k in kinds):
        raise SpecError(f"{key}.kinds: expected a non-empty list of {list(FAILURE_KINDS)}, got {kinds!r}")
    out: dict[str, Any] = {"probability": float(p), "kinds": tuple(kinds)}
    for name in ("start_s", "length_s", "glitch_m"):
        if name in d:
            out[name] = _pair(d[name], f"{key}.{name}")
    if "dropout_prob" in d:
        q = d["dropout_prob"]
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not 0.0 <= q <= 1.0:
            raise SpecError(f"{key}.dropout_prob: expected a number in [0, 1], got {q!r}")
        out["dropout_prob"] = float(q)
    return FailureSpec(**out)


def _config_fields(table: str) -> set[str]:
    if table == "wind":
        from sitl.wind import WindConfig

        return {f.name for f in fields(WindConfig)} - {"gusts"}
    from sitl.sensors import SensorConfig

    return {f.name for f in fields(SensorConfig)} - {"gps_outages_s", "gps_glitches", "mag_field_ned_gauss"}


def _table(d: Any, key: str) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise SpecError(f"{key}: expected a table, got {d!r}")
    return d


def parse_spec(d: dict[str, Any], source: str = "<dict>") -> CampaignSpec:
    """Validate a spec given as a dict (what :func:`tomllib.load` returns)."""
    bad = set(d) - _TOP_KEYS
    if bad:
        raise SpecError(f"{source}: unknown key(s) {sorted(bad)}; known: {sorted(_TOP_KEYS)}")
    for key in ("name", "vehicle", "scenario"):
        if not isinstance(d.get(key), str) or not d[key]:
            raise SpecError(f"{source}: {key!r} is required and must be a non-empty string")
    laws = d.get("laws", [None])
    if isinstance(laws, str):
        laws = [laws]
    if not isinstance(laws, list) or not laws or not all(x is None or isinstance(x, str) for x in laws):
        raise SpecError(f"{source}: 'laws' must be a non-empty list of law names, got {laws!r}")
    if len(set(laws)) != len(laws):
        raise SpecError(f"{source}: 'laws' lists a law twice: {laws!r}")
    runs = d.get("runs")
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise SpecError(f"{source}: 'runs' must be an integer >= 1 (runs per law), got {runs!r}")
    seed = d.get("base_seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"{source}: 'base_seed' must be an integer >= 0, got {seed!r}")
    opt: dict[str, Any] = {}
    for key in ("duration_s", "measure_from_s"):
        if key in d:
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise SpecError(f"{source}: {key!r} must be a number >= 0, got {v!r}")
            opt[key] = float(v)
    if opt.get("duration_s") == 0.0:
        raise SpecError(f"{source}: 'duration_s' must be > 0")
    for key in ("noise", "save_records"):
        if key in d:
            if not isinstance(d[key], bool):
                raise SpecError(f"{source}: {key!r} must be true or false, got {d[key]!r}")
            opt[key] = d[key]

    vary = dict(_table(d.get("vary", {}), "vary"))
    wind: dict[str, Distribution] = {}
    sensors: dict[str, Distribution] = {}
    for short, (table, name) in SHORTCUTS.items():
        if short in vary:
            wind[name] = _dist(vary.pop(short), f"vary.{short}")
    for table, target in (("wind", wind), ("sensors", sensors)):
        sub = _table(vary.pop(table, {}), f"vary.{table}")
        known = _config_fields(table)
        for name, value in sub.items():
            if name not in known:
                raise SpecError(f"vary.{table}.{name}: not a {table} option; known: {sorted(known)}")
            if name in target:
                raise SpecError(f"vary.{table}.{name}: also set by a [vary] shortcut")
            target[name] = _dist(value, f"vary.{table}.{name}")
    noise_scale = None
    if "sensor_noise_scale" in vary:
        noise_scale = _dist(vary.pop("sensor_noise_scale"), "vary.sensor_noise_scale")
    params = {}
    for name, value in _table(vary.pop("params", {}), "vary.params").items():
        dist = _dist(value, f"vary.params.{name}")
        if not dist.numeric:
            raise SpecError(f"vary.params.{name}: parameter values must be numbers")
        params[name] = dist
    failures = _failures(vary.pop("failures")) if "failures" in vary else FailureSpec()
    if vary:
        raise SpecError(f"vary: unknown factor(s) {sorted(vary)}; known: {sorted(SHORTCUTS)} + "
                        "sensor_noise_scale, failures, [vary.params], [vary.wind], [vary.sensors]")
    return CampaignSpec(name=d["name"], vehicle=d["vehicle"], laws=tuple(laws), scenario=d["scenario"],
                        runs=runs, base_seed=seed, description=str(d.get("description", "")),
                        wind=wind, sensors=sensors, sensor_noise_scale=noise_scale, params=params,
                        failures=failures, source=source, **opt)


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and validate a TOML spec file."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise SpecError(f"campaign spec {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    return parse_spec(data, str(path))
