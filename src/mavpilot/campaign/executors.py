"""Where runs execute: a local process pool (default) or a Ray cluster.

Both yield result dicts (see :func:`mavpilot.campaign.worker.execute`) in
completion order; the driver orders the table by the plan. Closing the
iterator early (Ctrl-C in the driver) cancels the runs not yet started.

Ray addresses: ``local`` starts a private local instance (``num_cpus``
workers, no dashboard) and shuts it down afterwards; ``auto`` joins a
running local cluster or starts one if there is none; anything else
(``HOST:6379``, ``ray://HOST:10001``) is passed to ``ray.init(address=...)``.
If Ray is already initialised in this process it is used as it is. The
workers of a remote cluster must have mavpilot installed (or a
``runtime_env`` set up by the cluster's operator).
"""

from __future__ import annotations

import logging
import signal
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Callable, Iterable, Iterator

from mavpilot.campaign.plan import RunTask
from mavpilot.campaign.worker import execute


def _failed(task: RunTask, exc: BaseException) -> dict[str, Any]:
    """A result for a run whose worker died or could not be reached."""
    return {"run_id": task.run_id, "law": task.law, "index": task.index, "seed": task.seed,
            "failure": task.failure, "factors": dict(task.factors), "params_clipped": list(task.params_clipped),
            "status": "failed", "error": f"worker: {type(exc).__name__}: {exc}", "traceback": "",
            "metrics": {}, "crashed": False, "crash_reason": "", "failsafe_outcome": "error",
            "messages": [], "record": None, "worker": "", "wall_time_s": float("nan")}


def _ignore_sigint() -> None:
    # Ctrl-C goes to the driver only: it cancels queued runs and keeps finished rows.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def iter_pool(tasks: Iterable[RunTask], workers: int | None = None,
              flight: Callable | None = None) -> Iterator[dict[str, Any]]:
    """Run ``tasks`` on a :class:`ProcessPoolExecutor` of ``workers`` processes."""
    tasks = list(tasks)
    if not tasks:
        return
    if flight is None:
        # Import the flight stack once here so forked workers share it instead of each importing it.
        try:
            import sitl.fly  # noqa: F401
        except Exception:  # noqa: BLE001 -- the worker reports the import error per run
            pass
    ex = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
    try:
        futures = {ex.submit(execute, t, flight): t for t in tasks}
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except Exception as exc:  # noqa: BLE001 -- a dead worker fails its run, not the campaign
                yield _failed(futures[fut], exc)
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def connect_ray(address: str, num_cpus: int | None = None) -> bool:
    """Initialise Ray for ``address`` (see the module docstring); True if this call started it."""
    import ray

    if ray.is_initialized():
        return False
    opts = dict(include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    if address == "local":
        ray.init(num_cpus=num_cpus, **opts)
    elif address == "auto":
        try:
            ray.init(address="auto", **opts)
        except (ConnectionError, RuntimeError):
            ray.init(num_cpus=num_cpus, **opts)
    else:
        ray.init(address=address, **opts)
    return True


def _ship_by_value(flight: Callable | None) -> None:
    """Let Ray pickle a flight function defined outside the installed packages (tests, scripts)."""
    if flight is None:
        return
    name = getattr(flight, "__module__", "") or ""
    if name.split(".")[0] in ("mavpilot", "sitl") or name not in sys.modules:
        return
    from ray import cloudpickle

    try:
        cloudpickle.register_pickle_by_value(sys.modules[name])
    except ValueError:
        pass  # already registered, or a package cloudpickle refuses: pickled by reference


def _ray_execute(task: RunTask, flight: Callable | None) -> dict[str, Any]:
    return execute(task, flight)


def iter_ray(tasks: Iterable[RunTask], address: str = "local", num_cpus: int | None = None,
             flight: Callable | None = None) -> Iterator[dict[str, Any]]:
    """Run ``tasks`` as Ray tasks (one CPU each) on the cluster at ``address``."""
    tasks = list(tasks)
    if not tasks:
        return
    import ray

    started = connect_ray(address, num_cpus)
    pending: list = []
    try:
        _ship_by_value(flight)
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_execute)
        flight_ref = ray.put(flight)
        by_ref = {}
        for t in tasks:
            ref = remote.remote(t, flight_ref)
            by_ref[ref] = t
            pending.append(ref)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    yield ray.get(ref)
                except Exception as exc:  # noqa: BLE001 -- worker crash, lost node
                    yield _failed(by_ref[ref], exc)
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 -- best effort on the way out
                pass
        if started:
            ray.shutdown()
