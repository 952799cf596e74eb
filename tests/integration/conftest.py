"""Start real ``mavpilot sitl`` processes on loopback for client tests.

Each SITL gets its own instance number (so its simulator and TCP ports do
not collide with another run's) and sends its ground-station stream to a
free UDP port that the test's client listens on. The fixture stops the
launcher by PID (SIGTERM; it stops its children by PID too) and checks
that every process it started is gone.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from mavpilot.sitl_harness import Sitl, start_sitl

REPO = Path(__file__).resolve().parents[2]
__all__ = ["Sitl", "start_sitl", "REPO"]


@pytest.fixture
def sitl_factory(tmp_path):
    """``start(vehicle, *extra_args, speedup=0)`` -> Sitl; every SITL is stopped afterwards."""
    started: list[Sitl] = []

    def start(vehicle: str, *extra: str, **kw) -> Sitl:
        s = start_sitl(vehicle, tmp_path, *extra, **kw)
        started.append(s)
        return s

    yield start
    for s in started:
        children = s.child_pids()
        s.stop()
        deadline = time.monotonic() + 10
        for pid in children:
            while time.monotonic() < deadline:
                try:
                    os.kill(pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.05)
            else:
                os.kill(pid, signal.SIGKILL)
                pytest.fail(f"SITL child {pid} outlived its launcher")
