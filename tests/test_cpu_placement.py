"""Where a SITL vehicle's two processes run (mavpilot.cpu_placement)."""

import pytest


def test_auto_placement_gives_plant_and_autopilot_a_cpu_each_the_instances_pair():
    import os

    from mavpilot.cpu_placement import SPIN_WAIT_TRIES, Placement, choose_placement

    allowed = sorted(os.sched_getaffinity(0))
    p0 = choose_placement("auto", 0, running=set())
    if len(allowed) == 1:
        assert p0 == Placement(allowed[0], allowed[0], 0)  # one CPU: shared, no polling
    else:
        assert p0 == Placement(allowed[-1], allowed[-2], SPIN_WAIT_TRIES)
        assert "spin-wait" in p0.describe()
    # On 8 CPUs instance N takes pair N counted down from the last, modulo the four pairs.
    eight = list(range(8))
    assert [(p.plant_cpu, p.autopilot_cpu) for p in (choose_placement("auto", i, eight, set()) for i in range(5))] \
        == [(7, 6), (5, 4), (3, 2), (1, 0), (7, 6)]
    # Alone on 2 CPUs any instance (the test harness's are 20 and up) has the pair.
    assert choose_placement("auto", 23, [0, 1], set()) == Placement(1, 0, SPIN_WAIT_TRIES)
    assert choose_placement("auto", 0, [3], {1}) == Placement(3, 3, 0)
    assert choose_placement("none", 0) == Placement(None, None, 0)
    assert choose_placement("none", 0).describe() == ""


def test_auto_runs_unpinned_when_another_running_sitl_has_the_pair_and_says_why():
    from mavpilot.cpu_placement import SPIN_WAIT_TRIES, Placement, choose_placement

    # GIVEN instance 0 running on a 2-CPU machine, WHEN instance 1 asks for auto
    p = choose_placement("auto", 1, [0, 1], {0, 1})  # its own entry is ignored
    # THEN it is unpinned and blocking (not polling on instance 0's pair), and says so
    assert (p.plant_cpu, p.autopilot_cpu, p.spin_wait) == (None, None, 0)
    assert "CPU pair 1,0 is instance 0's" in p.describe() and "--cpu none" in p.describe()
    # On 4 CPUs instance 1 has a pair of its own beside instance 0; instance 2 shares 0's.
    assert choose_placement("auto", 1, [0, 1, 2, 3], {0}) == Placement(1, 0, SPIN_WAIT_TRIES)
    assert choose_placement("auto", 2, [0, 1, 2, 3], {0}).plant_cpu is None


def test_running_instances_finds_a_bound_simulator_port():
    import socket

    from mavpilot.cpu_placement import running_instances
    from mavpilot.sitl_harness import free_instance, release_instance
    from mavpilot.sitl_launcher import SIM_PORT_BASE

    n = free_instance()
    try:
        assert n not in running_instances(SIM_PORT_BASE, n + 1)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", SIM_PORT_BASE + n))
            s.listen(1)
            assert n in running_instances(SIM_PORT_BASE, n + 1)
    finally:
        release_instance(n)


def test_explicit_cpus_and_bad_cpu_choices():
    import os

    from mavpilot.cli import CliError
    from mavpilot.cpu_placement import SPIN_WAIT_TRIES, Placement, choose_placement

    allowed = sorted(os.sched_getaffinity(0))
    a, b = allowed[0], allowed[-1]
    assert choose_placement(str(a), 5) == Placement(a, a, 0)  # one CPU: polling would starve the peer
    assert choose_placement(f"{a},{b}", 0) == Placement(a, b, SPIN_WAIT_TRIES if a != b else 0)
    with pytest.raises(CliError, match="not one of"):
        choose_placement("4096", 0)
    with pytest.raises(CliError, match="not one of"):
        choose_placement(f"{a},4096", 0)
    for bad in ("fast", "1,2,3", "1,", ""):
        with pytest.raises(CliError, match="auto, none, a CPU number or PLANT_CPU,AUTOPILOT_CPU"):
            choose_placement(bad, 0)


def test_pin_sets_each_process_affinity_and_reports_a_refusal():
    import os
    import subprocess
    import sys

    from mavpilot.cpu_placement import Placement, pin

    allowed = sorted(os.sched_getaffinity(0))
    place = Placement(allowed[0], allowed[-1], 0)
    kids = [subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"]) for _ in range(2)]
    try:
        assert pin(place, kids[0].pid, kids[1].pid) == place
        assert os.sched_getaffinity(kids[0].pid) == {allowed[0]}
        assert os.sched_getaffinity(kids[1].pid) == {allowed[-1]}
        assert pin(Placement(None, None), kids[0].pid, kids[1].pid).plant_cpu is None
    finally:
        for k in kids:
            k.kill()
            k.wait()
    assert pin(place, kids[0].pid, kids[1].pid).plant_cpu is None  # the processes are gone: reported, not raised
