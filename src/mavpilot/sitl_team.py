"""Teams for multi-vehicle SITL: who flies, where each one starts, which ports it gets.

A team is a list of :class:`TeamMember`. Member ``i`` (0-based) has MAVLink
sysid ``i + 1`` and instance ``base_instance + i``, so its ports follow the
per-instance offsets ArduPilot and PX4 users expect (simulator TCP 4560 + n,
MAVLink TCP 5760 + 10 n, API UDP 14540 + n); every member also sends to the
one ground-station UDP port 14550.

Each member's home (its estimator origin, and the origin of its local NED
frame) is its own start point, as in ArduPilot multi-instance SITL: a
vehicle boots where it stands, so RTL brings each one back to its own
spot and take-offs stay separated. ``mavpilot sitl --count N`` lines the
team up east of the home at ``spacing_m``; a team file places each member.

Team file (TOML)::

    spacing_m = 5.0                 # optional: default line spacing (m)
    [[vehicle]]
    type = "heli"                   # heli, elevon, or a vehicle .toml path
    law = "lqg"                     # optional (default: the vehicle's)
    north_m = 0.0                   # optional start offset from home (m) ...
    east_m = 10.0
    [[vehicle]]
    type = "elevon"
    lat = -35.3630                  # ... or an absolute start (deg; alt_m optional)
    lon = 149.1660
    count = 1                       # optional: repeat this entry (line east of it)
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin, ned_to_lla

DEFAULT_SPACING_M = 5.0
MAX_TEAM = 250  # sysids are 1..255; leave room for ground stations

_VEHICLE_KEYS = {"type", "law", "north_m", "east_m", "lat", "lon", "alt_m", "count"}
_TOP_KEYS = {"spacing_m", "vehicle"}


class TeamError(ValueError):
    """A team file or team option is wrong; the message says which entry and why."""


@dataclass(frozen=True)
class TeamMember:
    """One vehicle of a team.

    Attributes
    ----------
    index : int
        0-based position in the team; sysid is ``index + 1``.
    vehicle : str
        Vehicle name (heli, elevon) or vehicle file path.
    law : str or None
        Control law name, None for the vehicle's default.
    home : GeoOrigin
        Start point and estimator origin (deg, deg, m MSL).
    """

    index: int
    vehicle: str
    law: str | None
    home: GeoOrigin

    @property
    def sysid(self) -> int:
        return self.index + 1

    def to_dict(self) -> dict:
        """JSON-ready form (the launcher hands members to its child processes this way)."""
        return {"index": self.index, "vehicle": self.vehicle, "law": self.law,
                "home": [self.home.lat_deg, self.home.lon_deg, self.home.alt_m]}

    @classmethod
    def from_dict(cls, d: dict) -> "TeamMember":
        lat, lon, alt = (float(v) for v in d["home"])
        return cls(int(d["index"]), str(d["vehicle"]), d.get("law"), GeoOrigin(lat, lon, alt))


def offset_home(home: GeoOrigin, north_m: float, east_m: float) -> GeoOrigin:
    """The point ``north_m``/``east_m`` (m) from ``home``, at home's altitude."""
    lat, lon, alt = ned_to_lla((north_m, east_m, 0.0), home)
    return GeoOrigin(lat, lon, alt)


def line_team(count: int, vehicle: str = "heli", law: str | None = None, home: GeoOrigin = DEFAULT_HOME,
              spacing_m: float = DEFAULT_SPACING_M) -> list[TeamMember]:
    """``count`` identical vehicles in a line east of ``home``, ``spacing_m`` apart."""
    if not isinstance(count, int) or not 1 <= count <= MAX_TEAM:
        raise TeamError(f"--count must be 1..{MAX_TEAM}, got {count!r}")
    if not (math.isfinite(spacing_m) and spacing_m >= 0):
        raise TeamError(f"spacing must be a finite number of metres >= 0, got {spacing_m!r}")
    return [TeamMember(i, vehicle, law, offset_home(home, 0.0, i * spacing_m)) for i in range(count)]


def _num(entry: dict, key: str, where: str) -> float:
    v = entry[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TeamError(f"{where}: {key} must be a finite number, got {v!r}")
    return float(v)


def parse_team(data: dict, home: GeoOrigin = DEFAULT_HOME, source: str = "team") -> list[TeamMember]:
    """Members from a parsed team file (see the module docstring)."""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise TeamError(f"{source}: unknown top-level keys {sorted(unknown)} (allowed: {sorted(_TOP_KEYS)})")
    spacing = float(data.get("spacing_m", DEFAULT_SPACING_M))
    entries = data.get("vehicle")
    if not isinstance(entries, list) or not entries:
        raise TeamError(f"{source}: needs at least one [[vehicle]] table")
    members: list[TeamMember] = []
    for n, entry in enumerate(entries):
        where = f"{source}: vehicle {n + 1}"
        if not isinstance(entry, dict):
            raise TeamError(f"{where}: must be a table")
        unknown = set(entry) - _VEHICLE_KEYS
        if unknown:
            raise TeamError(f"{where}: unknown keys {sorted(unknown)} (allowed: {sorted(_VEHICLE_KEYS)})")
        vtype = entry.get("type")
        if not isinstance(vtype, str) or not vtype:
            raise TeamError(f"{where}: needs type = \"heli\", \"elevon\" or a vehicle .toml path")
        law = entry.get("law")
        if law is not None and not isinstance(law, str):
            raise TeamError(f"{where}: law must be a string, got {law!r}")
        has_ll = "lat" in entry or "lon" in entry
        if has_ll and ("north_m" in entry or "east_m" in entry):
            raise TeamError(f"{where}: give lat/lon or north_m/east_m, not both")
        if has_ll:
            if not ("lat" in entry and "lon" in entry):
                raise TeamError(f"{where}: lat and lon go together")
            lat, lon = _num(entry, "lat", where), _num(entry, "lon", where)
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                raise TeamError(f"{where}: lat/lon {lat}, {lon} is not a position on Earth")
            alt = _num(entry, "alt_m", where) if "alt_m" in entry else home.alt_m
            start = GeoOrigin(lat, lon, alt)
        elif "north_m" in entry or "east_m" in entry:
            north = _num(entry, "north_m", where) if "north_m" in entry else 0.0
            east = _num(entry, "east_m", where) if "east_m" in entry else 0.0
            start = offset_home(home, north, east)
        else:  # no position: next slot of the default line east of home
            start = offset_home(home, 0.0, len(members) * spacing)
        count = entry.get("count", 1)
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise TeamError(f"{where}: count must be an integer >= 1, got {count!r}")
        for k in range(count):
            members.append(TeamMember(len(members), vtype, law, offset_home(start, 0.0, k * spacing)))
    if len(members) > MAX_TEAM:
        raise TeamError(f"{source}: {len(members)} vehicles, at most {MAX_TEAM}")
    return members


def load_team(path: str | Path, home: GeoOrigin = DEFAULT_HOME) -> list[TeamMember]:
    """Read a team file (TOML); errors name the file and the entry."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise TeamError(f"team file {p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise TeamError(f"{p}: not valid TOML: {exc}") from None
    return parse_team(data, home, str(p))


def split_hosts(n_members: int, n_hosts: int) -> list[list[int]]:
    """Member indices per autopilot host: contiguous, sizes differing by at most one."""
    n_hosts = max(1, min(n_hosts, n_members))
    base, extra = divmod(n_members, n_hosts)
    out, start = [], 0
    for h in range(n_hosts):
        size = base + (1 if h < extra else 0)
        out.append(list(range(start, start + size)))
        start += size
    return out
