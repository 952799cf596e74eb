"""The results table (CSV, Parquet when pyarrow is installed), per-run artefacts, summary.

One row per run: identity (``run_id, law, index, seed``), outcome
(``status, failure, failsafe_outcome, crashed, crash_reason, error``),
cost (``wall_time_s, worker``), the varied factors (``wind.*``,
``sensors.*``, ``sensor_noise_scale``, ``param.*``, ``failure_*``) and
every metric the flight reported. Missing numbers are NaN (``nan`` in the
CSV). ``results.jsonl`` gets one line per finished run as it finishes, so
an interrupted or killed campaign keeps its rows and can be resumed.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np

ID_COLUMNS = ("run_id", "law", "index", "seed", "status", "failure", "failsafe_outcome", "crashed",
              "crash_reason", "error", "params_clipped", "n_messages", "wall_time_s", "worker")
#: Metrics summarised per law (median / p95 / mean over finished runs).
SUMMARY_METRICS = ("hover_err_h_rms_m", "hover_err_h_max_m", "hover_err_3d_rms_m", "pos_err_m_max_d",
                   "vel_err_m_s_rms_n", "vel_err_m_s_rms_e", "att_deg_max_roll", "att_deg_max_pitch",
                   "settle_time_pos_1m_s", "settle_time_vel_0p2_s")
#: Metrics compared run by run between laws (lower is better).
PAIRED_METRICS = ("hover_err_h_rms_m", "hover_err_h_max_m", "settle_time_pos_1m_s")


def jsonable(v: Any) -> Any:
    """``v`` with NaN/inf as None and numpy scalars as Python numbers (strict JSON)."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def result_record(result: dict[str, Any]) -> dict[str, Any]:
    """A result without its binary record, JSON-safe (what metrics.json and results.jsonl hold)."""
    return jsonable({k: v for k, v in result.items() if k != "record"})


def write_run_artefacts(out_dir: Path, result: dict[str, Any]) -> Path:
    """``runs/<id>/metrics.json`` (and ``record.npz`` when the run kept one)."""
    run_dir = Path(out_dir) / "runs" / result["run_id"]
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "metrics.json").write_text(json.dumps(result_record(result), indent=1, allow_nan=False) + "\n")
    if result.get("record"):
        (run_dir / "record.npz").write_bytes(result["record"])
    return run_dir


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def flatten(result: dict[str, Any]) -> dict[str, Any]:
    """One table row from a result dict (or from its JSON record)."""
    row = {
        "run_id": result["run_id"], "law": result["law"], "index": int(result["index"]),
        "seed": int(result["seed"]), "status": result["status"], "failure": result["failure"],
        "failsafe_outcome": result["failsafe_outcome"], "crashed": bool(result["crashed"]),
        "crash_reason": result.get("crash_reason", ""), "error": result.get("error", ""),
        "params_clipped": ";".join(result.get("params_clipped", [])),
        "n_messages": len(result.get("messages", [])), "wall_time_s": _num(result.get("wall_time_s")),
        "worker": result.get("worker", ""),
    }
    for k, v in result.get("factors", {}).items():
        row[k] = v if isinstance(v, str) else _num(v)
    for k, v in result.get("metrics", {}).items():
        row[k] = _num(v)
    return row


def columns(rows: Iterable[dict[str, Any]]) -> list[str]:
    """ID columns, then factor columns (first-seen order), then metric columns (sorted)."""
    rows = list(rows)
    factors: dict[str, None] = {}
    metrics: set[str] = set()
    for r in rows:
        for k in r:
            if k in ID_COLUMNS:
                continue
            if k.startswith(("wind.", "sensors.", "param.", "failure_")) or k == "sensor_noise_scale":
                factors.setdefault(k)
            else:
                metrics.add(k)
    return list(ID_COLUMNS) + list(factors) + sorted(metrics)


def write_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    cols = columns(rows)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="nan")
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a results.csv as strings (for tests and quick looks; use pandas for analysis)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def write_parquet(rows: list[dict[str, Any]], path: Path) -> Path | None:
    """``results.parquet`` if pyarrow is importable, else None (pyarrow is optional)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    cols = columns(rows)
    data = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        if all(v is None or isinstance(v, float) for v in vals):
            vals = [math.nan if v is None else v for v in vals]
        data[c] = vals
    pq.write_table(pa.table(data), path)
    return path


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray([v for v in values if isinstance(v, float) and math.isfinite(v)])
    if a.size == 0:
        return {"n": 0, "n_nan": len(values), "median": math.nan, "p95": math.nan, "mean": math.nan}
    return {"n": int(a.size), "n_nan": len(values) - int(a.size), "median": float(np.median(a)),
            "p95": float(np.percentile(a, 95)), "mean": float(np.mean(a))}


def summarize(rows: list[dict[str, Any]], laws: list[str]) -> dict[str, Any]:
    """Per law: counts, crash rate, failsafe outcomes, median/p95 of key metrics; paired law deltas.

    ``crash_rate`` is over finished (``status == "ok"``) runs; NaN settle
    times (never settled) are counted in ``n_nan``, not in the statistics.
    """
    out: dict[str, Any] = {"laws": {}, "paired": {}}
    by_law = {law: [r for r in rows if r["law"] == law] for law in laws}
    for law, rs in by_law.items():
        ok = [r for r in rs if r["status"] == "ok"]
        outcomes: dict[str, int] = {}
        for r in rs:
            outcomes[r["failsafe_outcome"]] = outcomes.get(r["failsafe_outcome"], 0) + 1
        walls = [r["wall_time_s"] for r in rs if math.isfinite(r["wall_time_s"])]
        out["laws"][law] = {
            "n_runs": len(rs), "n_ok": len(ok), "n_failed": len(rs) - len(ok),
            "crash_rate": (sum(r["crashed"] for r in ok) / len(ok)) if ok else math.nan,
            "failsafe_outcomes": dict(sorted(outcomes.items())),
            "wall_time_s_mean": float(np.mean(walls)) if walls else math.nan,
            "metrics": {m: _stats([r.get(m, math.nan) for r in ok]) for m in SUMMARY_METRICS
                        if any(m in r for r in ok)},
        }
    if len(laws) >= 2:
        ref = laws[0]
        ref_rows = {r["index"]: r for r in by_law[ref] if r["status"] == "ok"}
        for other in laws[1:]:
            pair: dict[str, Any] = {}
            for m in PAIRED_METRICS:
                d = [r[m] - ref_rows[r["index"]][m] for r in by_law[other]
                     if r["status"] == "ok" and r["index"] in ref_rows
                     and math.isfinite(r.get(m, math.nan)) and math.isfinite(ref_rows[r["index"]].get(m, math.nan))]
                if d:
                    a = np.asarray(d)
                    pair[m] = {"n_pairs": int(a.size), "median_delta": float(np.median(a)),
                               "mean_delta": float(np.mean(a)), "frac_better": float(np.mean(a < 0))}
            out["paired"][f"{other}_vs_{ref}"] = pair
    return out


def format_summary(summary: dict[str, Any]) -> str:
    """A few human-readable lines of a :func:`summarize` result."""
    lines = []
    for law, s in summary["laws"].items():
        m = s["metrics"]
        parts = [f"{law:10s} runs {s['n_runs']:4d} ok {s['n_ok']:4d} failed {s['n_failed']:3d}",
                 f"crash rate {s['crash_rate']:.3f}"]
        for key, label in (("hover_err_h_rms_m", "hover rms"), ("hover_err_h_max_m", "hover max"),
                           ("settle_time_pos_1m_s", "settle 1 m")):
            if key in m:
                parts.append(f"{label} med {m[key]['median']:.3g} p95 {m[key]['p95']:.3g}")
        lines.append(" | ".join(parts))
        lines.append(f"{'':10s} outcomes {s['failsafe_outcomes']}")
    for name, pair in summary.get("paired", {}).items():
        for m, p in pair.items():
            lines.append(f"{name}: {m} median delta {p['median_delta']:+.3g} "
                         f"(better in {100 * p['frac_better']:.0f} % of {p['n_pairs']} paired runs)")
    return "\n".join(lines)
