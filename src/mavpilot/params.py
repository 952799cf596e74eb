"""The parameter table: one record per parameter, live-settable, bounded.

Each module declares its parameters as :class:`ParamDef` records (name,
default, bounds, unit, description), in the manner of ArduPilot's ``@Param``
blocks or PX4's params YAML. The MAVLink parameter service, bounds checks,
saved files and documentation all come from these records. Names are at
most 16 characters (the MAVLink ``param_id`` width), upper case, and never
renumbered or reused once released.

Files use the ``NAME VALUE`` line format that MAVProxy's ``param save`` and
ArduPilot's ``.parm`` files use, so either can load the other's.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator

_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


class ParamError(ValueError):
    """A parameter name, value or file is invalid; the message says which."""


@dataclass(frozen=True, slots=True)
class ParamDef:
    """Declaration of one parameter. Values are floats (MAVLink REAL32)."""

    name: str
    default: float
    min: float
    max: float
    unit: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ParamError(f"bad parameter name {self.name!r}: use 1-16 of A-Z, 0-9, _")
        if not (self.min <= self.default <= self.max):
            raise ParamError(
                f"{self.name}: default {self.default} outside [{self.min}, {self.max}]"
            )


Listener = Callable[[str, float], None]


class ParamStore:
    """Ordered table of parameter values with bounds checks and change listeners.

    Index order is declaration order, which is what PARAM_VALUE's
    ``param_index`` reports.
    """

    def __init__(self, defs: Iterable[ParamDef] = ()) -> None:
        self._defs: dict[str, ParamDef] = {}
        self._values: dict[str, float] = {}
        self._listeners: list[tuple[str, Listener]] = []
        self.declare(defs)

    def declare(self, defs: Iterable[ParamDef]) -> None:
        """Add declarations; a name declared twice is an error unless identical."""
        for d in defs:
            old = self._defs.get(d.name)
            if old is not None:
                if old != d:
                    raise ParamError(f"parameter {d.name} declared twice with different records")
                continue
            self._defs[d.name] = d
            self._values[d.name] = float(d.default)

    # -- lookup ---------------------------------------------------------
    def __contains__(self, name: str) -> bool:
        return name in self._defs

    def __len__(self) -> int:
        return len(self._defs)

    def __iter__(self) -> Iterator[str]:
        return iter(self._defs)

    def __getitem__(self, name: str) -> float:
        try:
            return self._values[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def get(self, name: str, default: float | None = None) -> float | None:
        return self._values.get(name, default)

    def definition(self, name: str) -> ParamDef:
        try:
            return self._defs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def names(self) -> list[str]:
        return list(self._defs)

    def index(self, name: str) -> int:
        return self.names().index(name)

    def items(self) -> list[tuple[str, float]]:
        return list(self._values.items())

    # -- change ---------------------------------------------------------
    def check(self, name: str, value: float) -> str | None:
        """Return why ``value`` is not acceptable for ``name``, or None if it is."""
        d = self._defs.get(name)
        if d is None:
            return f"unknown parameter {name!r}"
        if not math.isfinite(value):
            return f"{name}: value {value} is not finite"
        if not (d.min <= value <= d.max):
            return f"{name}: {value:g} outside [{d.min:g}, {d.max:g}] {d.unit}".rstrip()
        return None

    def set(self, name: str, value: float) -> None:
        """Set a value, or raise ParamError (the old value is kept)."""
        value = float(value)
        why = self.check(name, value)
        if why is not None:
            raise ParamError(why)
        if self._values[name] == value:
            return
        self._values[name] = value
        for prefix, fn in self._listeners:
            if name.startswith(prefix):
                fn(name, value)

    def subscribe(self, fn: Listener, prefix: str = "") -> None:
        """Call ``fn(name, value)`` after every change of a name starting with ``prefix``."""
        self._listeners.append((prefix, fn))

    # -- files ----------------------------------------------------------
    def save(self, path: str | Path) -> None:
        lines = [f"{n} {v:.9g}" for n, v in self._values.items()]
        tmp = Path(str(path) + ".tmp")
        tmp.write_text("\n".join(lines) + "\n")
        tmp.replace(path)

    def load(self, path: str | Path, strict: bool = True) -> list[str]:
        """Apply a ``NAME VALUE`` file. Returns the names that were ignored.

        With ``strict`` an unknown name or bad value raises ParamError naming
        the file and line, and nothing is applied.
        """
        pending: list[tuple[str, float]] = []
        ignored: list[str] = []
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ParamError(f"cannot read parameter file {path}: {getattr(exc, 'strerror', None) or exc}") from None
        for lineno, raw in enumerate(text.splitlines(), 1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.replace(",", " ").split()
            if len(parts) < 2:
                raise ParamError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw!r}")
            name = parts[0]
            try:
                value = float(parts[1])
            except ValueError:
                raise ParamError(f"{path}:{lineno}: {parts[1]!r} is not a number") from None
            why = self.check(name, value)
            if why is not None:
                if strict:
                    raise ParamError(f"{path}:{lineno}: {why}")
                ignored.append(name)
                continue
            pending.append((name, value))
        for name, value in pending:
            self.set(name, value)
        return ignored
