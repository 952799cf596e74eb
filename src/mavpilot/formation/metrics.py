"""Formation metrics: keeping error per follower, minimum separation, link events."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class _ErrAcc:
    sum_sq_m2: float = 0.0
    count: int = 0
    max_m: float = 0.0

    def add(self, err_m: float) -> None:
        self.sum_sq_m2 += err_m * err_m
        self.count += 1
        self.max_m = max(self.max_m, err_m)

    @property
    def rms_m(self) -> float:
        return math.sqrt(self.sum_sq_m2 / self.count) if self.count else math.nan


@dataclass
class FormationMetrics:
    """Accumulated over a flight; :meth:`summary` gives the report.

    Errors are 3-D distances (m) between a follower and its slot (leader
    position plus the rotated *nominal* offset, before any separation
    correction), sampled at each follower position report. ``source`` per
    follower says whether truth (SIM_STATE) or reported positions were used.
    Two minimum separations: ``min_sep_*`` among the formation (leader and
    engaged followers; reset by :meth:`reset_flight`) and :attr:`fleet` among
    every vehicle heard, from the first report on (the whole flight; never reset).
    """

    errors: dict[int, _ErrAcc] = field(default_factory=dict)
    sources: dict[int, str] = field(default_factory=dict)
    min_sep_m: float = math.inf
    min_sep_pair: tuple[int, int] | None = None
    min_sep_t_s: float = math.nan
    min_sep_source: str = ""
    events: list[dict] = field(default_factory=list)
    fleet: dict = field(default_factory=lambda: {"m": math.inf, "pair": None, "t_s": math.nan, "source": ""})

    def add_error(self, sysid: int, err_m: float, source: str) -> None:
        self.errors.setdefault(sysid, _ErrAcc()).add(float(err_m))
        self.sources[sysid] = source

    def add_separation(self, t_s: float, ids, pos_ned_m: np.ndarray, source: str, fleet: bool = False) -> None:
        """Record the closest pair among ``pos_ned_m`` (k, 3) of vehicles ``ids`` (``fleet``: in the
        whole-flight record of every vehicle rather than the formation's)."""
        k = len(ids)
        if k < 2:
            return
        d = np.linalg.norm(pos_ned_m[:, None, :] - pos_ned_m[None, :, :], axis=-1)
        d[np.arange(k), np.arange(k)] = np.inf
        flat = int(np.argmin(d))
        i, j = divmod(flat, k)
        if fleet:
            if d[i, j] < self.fleet["m"]:
                self.fleet = {"m": float(d[i, j]), "pair": (int(ids[i]), int(ids[j])), "t_s": float(t_s),
                              "source": source}
            return
        if d[i, j] < self.min_sep_m:
            self.min_sep_m = float(d[i, j])
            self.min_sep_pair = (int(ids[i]), int(ids[j]))
            self.min_sep_t_s = float(t_s)
            self.min_sep_source = source

    def record_formation_separation(self, t_s: float, tracks: dict, ids) -> None:
        """Closest pair of the formation ``ids`` (leader and engaged, live followers) at fleet time ``t_s``.

        ``tracks`` maps sysid to :class:`.tracks.Track`; truth when every one has it, else reports.
        """
        if len(ids) < 2:
            return
        truth = all(tracks[s].truth_pos_ned_m is not None for s in ids)
        pos = np.array([tracks[s].position_at(t_s, truth) for s in ids])
        self.add_separation(t_s, ids, pos, "truth" if truth else "reported")

    def record_fleet_separation(self, t_s: float, tracks: dict, timeout_s: float) -> None:
        """Closest pair of every vehicle heard, whatever its state, at fleet time ``t_s`` (:attr:`fleet`).

        Truth when any vehicle has it (fresh within ``timeout_s``, s), else
        fresh reports: a vehicle that stops sending drops out rather than freezing.
        """
        trs = [(s, tr) for s, tr in tracks.items() if tr.known]
        truth = [(s, tr) for s, tr in trs if tr.truth_pos_ned_m is not None and t_s - tr.truth_t_s <= timeout_s]
        use = truth if truth else [(s, tr) for s, tr in trs if t_s - tr.t_s <= timeout_s]
        if len(use) >= 2:
            pos = np.array([tr.position_at(t_s, bool(truth)) for _, tr in use])
            self.add_separation(t_s, [s for s, _ in use], pos, "truth" if truth else "reported", fleet=True)

    def add_event(self, t_s: float, sysid: int, kind: str, detail: str = "") -> None:
        self.events.append({"t_s": round(float(t_s), 3), "sysid": int(sysid), "event": kind, "detail": detail})

    def reset_flight(self) -> None:
        """Start scoring afresh (after assembly); events are kept."""
        self.errors.clear()
        self.sources.clear()
        self.min_sep_m, self.min_sep_pair, self.min_sep_t_s, self.min_sep_source = math.inf, None, math.nan, ""

    def summary(self) -> dict:
        """Plain-data report (JSON-serialisable)."""
        per = {str(s): {"rms_m": round(a.rms_m, 3), "max_m": round(a.max_m, 3), "samples": a.count,
                        "source": self.sources.get(s, "")}
               for s, a in sorted(self.errors.items())}
        return {"followers": per,
                "min_separation_m": None if math.isinf(self.min_sep_m) else round(self.min_sep_m, 3),
                "min_separation_pair": list(self.min_sep_pair) if self.min_sep_pair else None,
                "min_separation_t_s": None if math.isnan(self.min_sep_t_s) else round(self.min_sep_t_s, 2),
                "min_separation_source": self.min_sep_source,
                "flight_min_separation_m": None if math.isinf(self.fleet["m"]) else round(self.fleet["m"], 3),
                "flight_min_separation_pair": list(self.fleet["pair"]) if self.fleet["pair"] else None,
                "flight_min_separation_t_s": None if math.isnan(self.fleet["t_s"]) else round(self.fleet["t_s"], 2),
                "flight_min_separation_source": self.fleet["source"],
                "events": list(self.events)}


def format_table(summary: dict) -> str:
    """The end-of-flight table printed by ``mavpilot formation``."""
    lines = [f"{'follower':>8} {'rms_m':>8} {'max_m':>8} {'samples':>8}  source"]
    for sid, row in summary["followers"].items():
        lines.append(f"{sid:>8} {row['rms_m']:>8.2f} {row['max_m']:>8.2f} {row['samples']:>8d}  {row['source']}")
    ms = summary["min_separation_m"]
    pair = summary["min_separation_pair"]
    lines.append("minimum separation: " + ("n/a" if ms is None else
                 f"{ms:.2f} m between {pair[0]} and {pair[1]} at t={summary['min_separation_t_s']} s "
                 f"({summary['min_separation_source']})"))
    fm = summary.get("flight_min_separation_m")
    if fm is not None:
        fp = summary["flight_min_separation_pair"]
        lines.append(f"minimum separation since the first report, every vehicle: {fm:.2f} m between {fp[0]} and "
                     f"{fp[1]} at t={summary['flight_min_separation_t_s']} s ({summary['flight_min_separation_source']})")
    for ev in summary["events"]:
        lines.append(f"event t={ev['t_s']:.1f} s  vehicle {ev['sysid']}: {ev['event']} {ev['detail']}".rstrip())
    return "\n".join(lines)
