"""Write an identified vehicle file that ``load_vehicle`` (and so ``mavpilot
fly``, ``sitl`` and ``design``) accepts.

* Helicopter: the base file with ``[model].A`` / ``B`` replaced by the
  identified matrices (:mod:`mavpilot.sysid.heli` lists which entries are
  identified and which stay fixed from the base file).
* Wing: the base file with the identified ``[models.q_dA]``, ``p_dD``,
  ``r_dD`` (the P15035 (7)-(9) replacements) as one expanded factor each:
  ``gain = 1``, ``num = [[b...]]``, ``den = [[1, a1, ...]]``.

Everything else is copied. A ``[sysid]`` table records the source log,
method and fit statistics (the loader ignores it). TOML is written by the
small serializer below (tomllib reads only; no extra dependency).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np

__all__ = ["dumps", "write_heli", "write_wing"]


def _scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    raise TypeError(f"cannot write {type(v).__name__} {v!r} to TOML")


def _value(v) -> str:
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, (list, tuple, np.ndarray)) for x in v):
            return "[\n" + ",\n".join(" " + _value(x) for x in v) + "]"
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    return _scalar(v)


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _scalar(k)


def dumps(data: dict) -> str:
    """TOML text of a nested dict (tables, arrays of numbers/strings, inline tables)."""
    lines: list[str] = []

    def table(node: dict, path: list[str]) -> None:
        simple = {k: v for k, v in node.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in node.items() if isinstance(v, dict)}
        if path and (simple or not subs):
            lines.append(f"\n[{'.'.join(_key(p) for p in path)}]")
        for k, v in simple.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs.items():
            table(v, path + [k])

    table(data, [])
    return "\n".join(lines).lstrip("\n") + "\n"


def _finish(data: dict, out: str | Path, header: str):
    from mavpilot.models import load_vehicle

    out = Path(out)
    out.write_text(header + dumps(data))
    return load_vehicle(out)  # validates what was written


def write_heli(base, A, B, out: str | Path, info: dict | None = None, name: str | None = None):
    """Write ``base`` (a helicopter VehicleConfig) with ``[model]`` A, B replaced; returns the loaded file."""
    if base.kind != "helicopter":
        raise ValueError(f"{base.path}: not a helicopter vehicle file")
    data = copy.deepcopy(base.data)
    A, B = np.asarray(A, float), np.asarray(B, float)
    if A.shape != np.asarray(data["model"]["A"]).shape or B.shape != np.asarray(data["model"]["B"]).shape:
        raise ValueError(f"identified A {A.shape} / B {B.shape} do not match the base model's shapes")
    data["model"]["A"] = [[float(f"{x:.6g}") for x in row] for row in A]
    data["model"]["B"] = [[float(f"{x:.6g}") for x in row] for row in B]
    data["vehicle"]["name"] = name or f"{base.name}-identified"
    data["vehicle"]["description"] = f"identified by mavpilot sysid from base {base.path.name}"
    data["sysid"] = _info(info, base)
    return _finish(data, out, "# Written by mavpilot sysid: [model] A, B identified; the rest from the base file.\n")


def write_wing(base, models: dict, out: str | Path, info: dict | None = None, name: str | None = None):
    """Write ``base`` (a fixed-wing file) with ``models`` replacing ``[models.<name>]``.

    ``models`` maps a name to ``(num, den, dt_s)``: expanded polynomials in
    descending powers of z (den monic).
    """
    if base.kind != "fixed_wing":
        raise ValueError(f"{base.path}: not a fixed-wing vehicle file")
    data = copy.deepcopy(base.data)
    for key, (num, den, dt) in models.items():
        old = data.get("models", {}).get(key, {})
        num, den = np.trim_zeros(np.asarray(num, float), "f"), np.asarray(den, float)
        data.setdefault("models", {})[key] = {
            "eq": str(old.get("eq", "")), "doc": f"identified: {old.get('doc', key)}", "dt_s": float(dt),
            "gain": 1.0, "num": [[float(f"{x:.7g}") for x in num]], "den": [[float(f"{x:.7g}") for x in den]]}
    data["vehicle"]["name"] = name or f"{base.name}-identified"
    data["vehicle"]["description"] = f"identified by mavpilot sysid from base {base.path.name}"
    data["sysid"] = _info(info, base)
    return _finish(data, out, "# Written by mavpilot sysid: identified [models.*] replace the base file's.\n")


def _info(info, base) -> dict:
    d = {"base": str(base.path)}
    for k, v in (info or {}).items():
        if isinstance(v, (str, int, float, bool)) or (isinstance(v, list) and all(isinstance(x, (str, int, float)) for x in v)):
            d[k] = v
    return d
