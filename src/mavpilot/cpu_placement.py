"""Where one SITL vehicle's plant and autopilot run: a CPU each, polling the simulator link.

In flat-out lockstep the two processes hand every step back and forth; a
blocking hand-over across CPUs costs a cross-CPU wake-up, which on a virtual
machine whose idle vCPUs halt costs more than the step's work, so
``mavpilot sitl --cpu auto`` pins each to a CPU of its own and has both poll
(:mod:`mavpilot.mavlink.spin_wait`). :func:`choose_placement` turns ``--cpu``
into a :class:`Placement`, :func:`pin` applies it.
"""

from __future__ import annotations

import os
import socket
import sys
from dataclasses import dataclass

SPIN_WAIT_TRIES = 1000  # polls (~1 us each) before a simulator read blocks; flat-out waits take ~50-150


@dataclass
class Placement:
    """Where one vehicle's two processes run: a CPU each (None = unpinned), and their spin-wait."""

    plant_cpu: int | None
    autopilot_cpu: int | None
    spin_wait: int = 0
    note: str = ""  # why auto left it unpinned

    def describe(self) -> str:
        if self.plant_cpu is None:
            return f", {self.note}" if self.note else ""
        if self.plant_cpu == self.autopilot_cpu:
            return f", both on CPU {self.plant_cpu}"
        return (f", plant on CPU {self.plant_cpu}, autopilot on CPU {self.autopilot_cpu}"
                f" (spin-wait {self.spin_wait})")


def running_instances(sim_port_base: int, span: int = 1001) -> set[int]:
    """Instances below ``span`` whose simulator port (``sim_port_base`` + N) is listening: SITLs running here."""
    out = set()
    for n in range(span):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            # As the plant binds: a port in TIME_WAIT after a SITL stopped is free, a listening one not.
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("127.0.0.1", sim_port_base + n))
            except OSError:
                out.add(n)
    return out


def choose_placement(choice: str, instance: int, allowed: list[int] | None = None,
                     running: set[int] | None = None, sim_port_base: int = 4560) -> Placement:
    """``--cpu`` ("auto", "none", "N" or "A,B") as a :class:`Placement` for ``instance``.

    auto: with two or more CPUs the plant and the autopilot each get one, the
    instance's pair counted down from the last of ``allowed`` (default this
    process's CPUs; instance N takes pair N modulo the number of pairs), and
    poll the simulator link before blocking (:mod:`mavpilot.mavlink.spin_wait`),
    so they overlap and no hand-over waits for a wake-up; with one CPU both
    share it. When another instance in ``running`` (default: the simulator
    ports listening now, :func:`running_instances`) has the same pair, this one
    runs unpinned and blocking instead: two SITLs pinned to one pair cannot be
    balanced (on 2 CPUs, with a reading ground station each: ~43x each with
    both pinned, 88x + 35x with the second unpinned, ~79x each with
    ``--cpu none`` for both).
    """
    if choice == "none" or not hasattr(os, "sched_setaffinity"):
        return Placement(None, None)
    allowed = sorted(os.sched_getaffinity(0) if allowed is None else allowed)
    n = len(allowed)
    if choice == "auto":
        if n == 1:
            return Placement(allowed[0], allowed[0])
        pairs = n // 2
        k = instance % pairs
        others = (running_instances(sim_port_base) if running is None else set(running)) - {instance}
        sharing = sorted(j for j in others if j % pairs == k)
        if sharing:
            return Placement(None, None, 0, note=(
                f"unpinned: the CPU pair {allowed[-1 - 2 * k]},{allowed[-2 - 2 * k]} is instance "
                f"{sharing[0]}'s (several SITLs on this machine run best with --cpu none for each)"))
        return Placement(allowed[-1 - 2 * k], allowed[-2 - 2 * k], SPIN_WAIT_TRIES)
    from mavpilot.cli import CliError

    try:
        cpus = [int(c) for c in choice.split(",")]
    except ValueError:
        cpus = []
    if len(cpus) not in (1, 2):
        raise CliError(f"--cpu must be auto, none, a CPU number or PLANT_CPU,AUTOPILOT_CPU, got {choice!r}")
    for cpu in cpus:
        if cpu not in allowed:
            raise CliError(f"--cpu {cpu}: not one of this process's CPUs {allowed}")
    plant_cpu, ap_cpu = cpus[0], cpus[-1]
    # Polling on a shared CPU would only keep the peer from running.
    return Placement(plant_cpu, ap_cpu, SPIN_WAIT_TRIES if plant_cpu != ap_cpu else 0)


def pin(placement: Placement, plant_pid: int, autopilot_pid: int) -> Placement:
    """Pin both processes as placed; returns ``placement``, or an unpinned one if refused."""
    if placement.plant_cpu is None:
        return placement
    try:
        os.sched_setaffinity(plant_pid, {placement.plant_cpu})
        os.sched_setaffinity(autopilot_pid, {placement.autopilot_cpu})
    except OSError as exc:  # e.g. a container that forbids it: run unpinned
        print(f"mavpilot sitl: could not pin to CPUs ({exc}); running unpinned", file=sys.stderr)
        return Placement(None, None, placement.spin_wait)
    return placement
