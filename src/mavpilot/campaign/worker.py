"""Fly one campaign run and return its result as plain data.

:func:`execute` never raises for a flight problem: an exception inside the
flight is returned as ``status = "failed"`` with the error and traceback,
so one bad run cannot stop a campaign. The result carries everything the
driver writes (metrics, outcome, optional flight record as .npz bytes), so
workers on other machines need no shared file system.

Failsafe outcome (``failsafe_outcome``), from the flight record's
position-mode flag after the first second:

==================  ===========================================================
nominal             no failure injected, position control held throughout
spurious_fallback   no failure injected, but position control dropped
no_fallback         failure injected, position control never dropped
fallback_recovered  dropped to the fall-back and back in position control at the end
fallback_held       dropped to the fall-back and still there at the end
disarmed            ended disarmed (landed or killed by a failsafe)
crashed             the plant reported a crash (overrides the above)
error               the run raised (``status = "failed"``)
==================  ===========================================================
"""

from __future__ import annotations

import io
import os
import socket
import time
import traceback
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from mavpilot.campaign.plan import RunTask

#: Seconds at the start of a flight ignored by the outcome rule (mode being set up).
OUTCOME_IGNORE_S = 1.0


def build_scenario(task: RunTask):
    """The task's Scenario: the named one with wind, sensors and windows replaced."""
    from mavpilot.models import load_vehicle
    from sitl.scenarios import get_scenario

    base = get_scenario(load_vehicle(task.vehicle).kind, task.scenario)
    changes: dict[str, Any] = {}
    if task.wind:
        changes["wind"] = {**base.wind, **task.wind}
    if task.sensors:
        changes["sensors"] = {**base.sensors, **task.sensors}
    if task.duration_s is not None:
        changes["duration_s"] = task.duration_s
    if task.measure_from_s is not None:
        changes["measure_from_s"] = task.measure_from_s
    return replace(base, **changes) if changes else base


def hover_metrics(rec, t0_s: float) -> dict[str, float]:
    """Horizontal / 3-D position error (truth - setpoint, m) over ``t >= t0_s``."""
    idx = rec.window(t0_s)
    if idx.size == 0:
        return {}
    err = rec.pos_true[idx] - rec.pos_sp[idx]
    ok = np.all(np.isfinite(err), axis=1)
    if not ok.any():
        return {}
    err = err[ok]
    h = np.hypot(err[:, 0], err[:, 1])
    return {"hover_err_h_rms_m": float(np.sqrt(np.mean(h * h))),
            "hover_err_h_max_m": float(np.max(h)),
            "hover_err_h_p95_m": float(np.percentile(h, 95)),
            "hover_err_3d_rms_m": float(np.sqrt(np.mean(np.sum(err * err, axis=1))))}


def failsafe_outcome(rec, failure: str, crashed: bool) -> str:
    """Classify a flight (see the module docstring)."""
    if crashed:
        return "crashed"
    if rec is None or not hasattr(rec, "position_mode") or rec.n == 0:
        return "nominal" if failure == "none" else "no_fallback"
    t = rec.t_s[: rec.n]
    pm = rec.position_mode[: rec.n][t >= OUTCOME_IGNORE_S]
    if hasattr(rec, "armed") and not rec.armed[rec.n - 1]:
        return "disarmed"
    if pm.size == 0:
        return "nominal" if failure == "none" else "no_fallback"
    fell_back = not bool(np.all(pm))
    if failure == "none":
        return "spurious_fallback" if fell_back else "nominal"
    if not fell_back:
        return "no_fallback"
    return "fallback_recovered" if pm[-1] else "fallback_held"


def record_npz(rec) -> bytes:
    """The recorder's arrays (first ``n`` rows) as compressed .npz bytes."""
    arrays = {k: v[: rec.n] for k, v in vars(rec).items() if isinstance(v, np.ndarray)}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _default_flight() -> Callable:
    from sitl.fly import fly

    return fly


def execute(task: RunTask, flight: Callable | None = None) -> dict[str, Any]:
    """Fly ``task`` with ``flight`` (default :func:`sitl.fly.fly`) and return its result dict.

    Keys: ``run_id, law, index, seed, failure, factors, params_clipped,
    status, error, traceback, metrics, crashed, crash_reason,
    failsafe_outcome, messages, wall_time_s, worker, record`` (npz bytes or None).
    """
    out: dict[str, Any] = {
        "run_id": task.run_id, "law": task.law, "index": task.index, "seed": task.seed,
        "failure": task.failure, "factors": dict(task.factors), "params_clipped": list(task.params_clipped),
        "status": "ok", "error": "", "traceback": "", "metrics": {}, "crashed": False,
        "crash_reason": "", "failsafe_outcome": "error", "messages": [], "record": None,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    t_start = time.perf_counter()  # wall time of the tooling, not of the flight code
    try:
        fly = flight or _default_flight()
        scenario = build_scenario(task)
        result = fly(task.vehicle, task.law, scenario, duration_s=task.duration_s, seed=task.seed,
                     noise=task.noise, param_overrides=dict(task.params) or None)
        rec = getattr(result, "recorder", None)
        metrics = {k: float(v) for k, v in result.metrics.items()}
        if rec is not None:
            metrics.update(hover_metrics(rec, scenario.measure_from_s))
        out.update(metrics=metrics, crashed=bool(result.crashed), crash_reason=str(result.crash_reason or ""),
                   messages=[str(m) for m in result.messages],
                   failsafe_outcome=failsafe_outcome(rec, task.failure, bool(result.crashed)))
        if task.save_record and rec is not None:
            out["record"] = record_npz(rec)
    except Exception as exc:  # noqa: BLE001 -- a failing run is data, not a campaign abort
        out.update(status="failed", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
    out["wall_time_s"] = time.perf_counter() - t_start
    return out
