"""Vehicle files: the plant models, trims, limits and gains, as data.

A vehicle is named (``heli``, ``elevon``: the files shipped in
``models/vehicles/``) or given as a path to a TOML file of the same form,
such as one written by ``mavpilot sysid``. Loading validates the structure
and raises :class:`VehicleFileError` naming the file and the key at fault.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

VEHICLE_DIR = Path(__file__).with_name("vehicles")
KINDS = ("helicopter", "fixed_wing")


class VehicleFileError(ValueError):
    """A vehicle file is missing, unreadable or structurally wrong."""


@dataclass(frozen=True)
class TransferFunction:
    """A SISO transfer function as printed: ``gain * prod(num) / prod(den)``.

    ``num`` and ``den`` are the expanded polynomials (descending powers of z,
    or of s when ``dt_s`` is None). Value object; see
    :func:`mavpilot.models.vehicle_file.VehicleConfig.tf`.
    """

    num: np.ndarray
    den: np.ndarray
    dt_s: float | None
    doc: str = ""
    eq: str = ""

    def as_control(self):
        """The python-control ``TransferFunction`` (discrete when dt_s is set)."""
        import control

        return control.tf(self.num, self.den, self.dt_s if self.dt_s else 0)


def _poly_from_factors(gain: float, factors: list, where: str) -> np.ndarray:
    poly = np.array([1.0])
    for f in factors:
        try:
            coeffs = np.asarray(f, dtype=float)
        except (TypeError, ValueError):
            raise VehicleFileError(f"{where}: factor {f!r} is not a list of numbers") from None
        if coeffs.ndim != 1 or coeffs.size < 1:
            raise VehicleFileError(f"{where}: factor {f!r} must be a non-empty list")
        poly = np.polymul(poly, coeffs)
    return float(gain) * poly


def tf_from_table(table: dict, where: str, dt_default: float | None = None) -> TransferFunction:
    """Build a :class:`TransferFunction` from a ``{gain, num, den, dt_s}`` table."""
    for key in ("gain", "num", "den"):
        if key not in table:
            raise VehicleFileError(f"{where}: missing key {key!r}")
    dt = table.get("dt_s", dt_default)
    num = _poly_from_factors(table["gain"], table["num"], f"{where}.num")
    den = _poly_from_factors(1.0, table["den"], f"{where}.den")
    if len(num) > len(den):
        raise VehicleFileError(f"{where}: improper transfer function (num order > den order)")
    return TransferFunction(num, den, float(dt) if dt else None,
                            str(table.get("doc", "")), str(table.get("eq", "")))


@dataclass(frozen=True)
class VehicleConfig:
    """A loaded, validated vehicle file. ``data`` is the raw TOML tree."""

    name: str
    kind: str
    path: Path
    data: dict[str, Any]

    def section(self, *keys: str) -> Any:
        node: Any = self.data
        for i, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                raise VehicleFileError(f"{self.path}: missing [{'.'.join(keys[: i + 1])}]")
            node = node[k]
        return node

    def get(self, *keys: str, default: Any = None) -> Any:
        try:
            return self.section(*keys)
        except VehicleFileError:
            return default

    # -- typed accessors ------------------------------------------------
    def state_space(self) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
        """(A, B, state names, input names) of a state-space ``[model]``."""
        m = self.section("model")
        return (np.asarray(m["A"], float), np.asarray(m["B"], float),
                list(m["states"]), list(m["inputs"]))

    def tf(self, name: str) -> TransferFunction:
        """The transfer function ``[models.<name>]``."""
        return tf_from_table(self.section("models", name), f"{self.path}: [models.{name}]")

    def controller(self, loop: str, gain_set: str) -> TransferFunction:
        """Controller ``[controllers.<loop>].<gain_set>`` in z at the loop's rate."""
        table = self.section("controllers", loop)
        if gain_set not in table:
            raise VehicleFileError(
                f"{self.path}: [controllers.{loop}] has no gain set {gain_set!r}")
        return tf_from_table(table[gain_set], f"{self.path}: [controllers.{loop}.{gain_set}]",
                             dt_default=1.0 / float(table["rate_hz"]))

    def actuator_limits(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.section("actuators")
        return np.asarray(a["min"], float), np.asarray(a["max"], float)


def _validate(cfg: VehicleConfig) -> None:
    p = cfg.path
    act = cfg.section("actuators")
    n = len(act.get("names", []))
    if n == 0:
        raise VehicleFileError(f"{p}: [actuators].names is empty")
    for key in ("min", "max", "trim"):
        if key in act and len(act[key]) != n:
            raise VehicleFileError(f"{p}: [actuators].{key} has {len(act[key])} entries, names has {n}")
    if cfg.kind == "helicopter":
        A, B, states, inputs = cfg.state_space()
        ns, ni = len(states), len(inputs)
        if A.shape != (ns, ns):
            raise VehicleFileError(f"{p}: [model].A is {A.shape}, expected {(ns, ns)} for {ns} states")
        if B.shape != (ns, ni):
            raise VehicleFileError(f"{p}: [model].B is {B.shape}, expected {(ns, ni)}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise VehicleFileError(f"{p}: [model] A/B contain non-finite values")
    else:
        for name in cfg.section("models"):
            cfg.tf(name)
        for loop, table in cfg.section("controllers").items():
            if "rate_hz" not in table:
                raise VehicleFileError(f"{p}: [controllers.{loop}] has no rate_hz")
            for gs in ("designed", "field"):
                cfg.controller(loop, gs)


def load_vehicle(name_or_path: str | Path) -> VehicleConfig:
    """Load a shipped vehicle by name, or a vehicle file by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        candidate = VEHICLE_DIR / f"{name_or_path}.toml"
        if candidate.exists():
            path = candidate
        elif not path.exists():
            shipped = ", ".join(sorted(q.stem for q in VEHICLE_DIR.glob("*.toml")))
            raise VehicleFileError(f"unknown vehicle {str(name_or_path)!r}: shipped vehicles are {shipped}, or give a .toml path")
    if not path.exists():
        raise VehicleFileError(f"vehicle file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise VehicleFileError(f"{path}: not valid TOML: {exc}") from None
    veh = data.get("vehicle")
    if not isinstance(veh, dict) or "name" not in veh or "kind" not in veh:
        raise VehicleFileError(f"{path}: needs a [vehicle] table with name and kind")
    if veh["kind"] not in KINDS:
        raise VehicleFileError(f"{path}: [vehicle].kind {veh['kind']!r} is not one of {KINDS}")
    cfg = VehicleConfig(str(veh["name"]), str(veh["kind"]), path, data)
    try:
        _validate(cfg)
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, VehicleFileError):
            raise
        raise VehicleFileError(f"{path}: invalid structure: {exc!r}") from None
    return cfg
