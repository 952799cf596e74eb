"""Small checks shared by the plants and the world's option records."""

from __future__ import annotations

import math
from dataclasses import fields


def check_dt(dt_s: float) -> float:
    """``dt_s`` as a float, or ValueError unless finite and in (0, 1] s."""
    dt = float(dt_s)
    if not (math.isfinite(dt) and 0.0 < dt <= 1.0):
        raise ValueError(f"dt_s must be finite and in (0, 1] s, got {dt_s!r}")
    return dt


def reject_unknown_options(cls, d: dict, what: str) -> None:
    """ValueError naming the keys of ``d`` that are not fields of the dataclass ``cls``."""
    known = {f.name for f in fields(cls)}
    bad = set(d) - known
    if bad:
        raise ValueError(f"unknown {what} option(s) {sorted(bad)}; known: {sorted(known)}")
