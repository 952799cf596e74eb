"""Run a campaign: plan, execute (pool or Ray), keep artefacts, write table, summary, plots.

Output directory layout::

    out_dir/plan.json           the spec as resolved, the executor, the run ids
    out_dir/results.jsonl       one line per finished run, appended as runs finish
    out_dir/results.csv         the table (plan order); results.parquet with pyarrow
    out_dir/summary.json        per-law statistics and paired law deltas
    out_dir/runs/<id>/metrics.json   (and record.npz with save_records)
    out_dir/*.png               summary plots

Ctrl-C stops submitting, keeps every finished row and still writes the
table, summary and plots (``interrupted: true`` in the summary). With
``resume`` the finished ``ok`` rows of a previous, identical plan are kept
and only the rest are flown.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from mavpilot.campaign import executors, results
from mavpilot.campaign.plan import RunTask, plan_runs, resolve
from mavpilot.campaign.spec import CampaignSpec


@dataclass
class CampaignOutcome:
    """What :func:`run_campaign` did."""

    out_dir: Path
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    interrupted: bool = False
    wall_time_s: float = 0.0

    @property
    def n_failed(self) -> int:
        return sum(1 for r in self.rows if r["status"] != "ok")


def _spec_dict(spec: CampaignSpec) -> dict[str, Any]:
    return results.jsonable(dataclasses.asdict(spec))


def _task_key(t: RunTask) -> str:
    return json.dumps(results.jsonable({"seed": t.seed, "factors": t.factors, "params": t.params,
                                        "wind": t.wind, "sensors": t.sensors}), sort_keys=True)


def _previous(out_dir: Path, tasks: list[RunTask]) -> dict[str, dict[str, Any]]:
    """Finished ok results of an earlier run of the same plan (by run id and identical inputs)."""
    path = out_dir / "results.jsonl"
    if not path.exists():
        return {}
    plan = {t.run_id: _task_key(t) for t in tasks}
    keys = json.loads((out_dir / "plan.json").read_text()).get("task_keys", {}) \
        if (out_dir / "plan.json").exists() else {}
    kept = {}
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a kill
        rid = rec.get("run_id")
        if rec.get("status") == "ok" and rid in plan and keys.get(rid) == plan[rid]:
            kept[rid] = rec
    return kept


def run_campaign(
    spec: CampaignSpec,
    out_dir: str | Path,
    *,
    ray_address: str | None = None,
    workers: int | None = None,
    flight: Callable | None = None,
    resume: bool = False,
    plots: bool = True,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> CampaignOutcome:
    """Fly every run of ``spec`` and write the outputs into ``out_dir``.

    Parameters
    ----------
    spec : CampaignSpec
        The validated spec.
    out_dir : path
        Output directory (created).
    ray_address : str, optional
        Run on Ray (``local``, ``auto`` or a cluster address); default: a local process pool.
    workers : int, optional
        Pool processes, or CPUs of a Ray instance this call starts (default: all cores).
    flight : callable, optional
        Replacement for :func:`sitl.fly.fly` with the same signature (tests, other simulators).
    resume : bool
        Keep finished ok runs of an identical earlier plan in ``out_dir``.
    plots : bool
        Write the PNG plots.
    progress : callable, optional
        ``progress(n_done, n_total, result)`` after each run.
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    _, laws, _ = resolve(spec)
    tasks = plan_runs(spec)
    done = _previous(out_dir, tasks) if resume else {}
    executor = f"ray:{ray_address}" if ray_address else f"pool:{workers or 'all'}"
    (out_dir / "plan.json").write_text(json.dumps(
        {"spec": _spec_dict(spec), "laws": laws, "executor": executor, "n_runs": len(tasks),
         "task_keys": {t.run_id: _task_key(t) for t in tasks}}, indent=1) + "\n")
    by_id: dict[str, dict[str, Any]] = {rid: results.flatten(rec) for rid, rec in done.items()}
    todo = [t for t in tasks if t.run_id not in done]

    jsonl_mode = "a" if resume else "w"
    interrupted = False
    n_flown = 0
    with open(out_dir / "results.jsonl", jsonl_mode) as log:
        if not resume:
            log.truncate(0)
        if ray_address:
            it = executors.iter_ray(todo, ray_address, num_cpus=workers, flight=flight)
        else:
            it = executors.iter_pool(todo, workers=workers, flight=flight)
        try:
            for res in it:
                results.write_run_artefacts(out_dir, res)
                log.write(json.dumps(results.result_record(res), allow_nan=False) + "\n")
                log.flush()
                by_id[res["run_id"]] = results.flatten(res)
                n_flown += 1
                if progress is not None:
                    progress(len(by_id), len(tasks), res)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    rows = [by_id[t.run_id] for t in tasks if t.run_id in by_id]
    files = {"csv": results.write_csv(rows, out_dir / "results.csv")}
    pq = results.write_parquet(rows, out_dir / "results.parquet") if rows else None
    if pq is not None:
        files["parquet"] = pq
    wall = time.perf_counter() - t_start
    summary = results.summarize(rows, laws)
    summary.update(name=spec.name, scenario=spec.scenario, vehicle=spec.vehicle, executor=executor,
                   n_planned=len(tasks), n_finished=len(rows), interrupted=interrupted,
                   wall_time_s=wall, runs_per_min=60.0 * n_flown / wall if wall > 0 else 0.0)
    (out_dir / "summary.json").write_text(json.dumps(results.jsonable(summary), indent=1) + "\n")
    files["summary"] = out_dir / "summary.json"
    if plots and rows:
        from mavpilot.campaign.plots import plot_campaign

        for p in plot_campaign(rows, laws, out_dir, title=spec.name):
            files[p.stem] = p
    return CampaignOutcome(out_dir, rows, summary, files, interrupted, wall)
