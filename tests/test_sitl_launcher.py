"""The launcher: ports per instance, team links, and how a dead child is reported."""

import argparse
import sys

import pytest

from mavpilot import sitl_launcher as L


def _args(**kw):
    base = dict(out=[], no_default_outs=False, instance=0)
    base.update(kw)
    return argparse.Namespace(**base)


def test_instance_ports_follow_px4_and_ardupilot_offsets():
    p = L.instance_ports(2, ["udpout:10.0.0.1:14999"])
    assert (p.sim_port, p.tcp_port) == (4562, 5780)
    assert p.outs == ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14542", "udpout:10.0.0.1:14999"]


def test_every_team_member_sends_to_the_one_gcs_port_and_its_own_api_port():
    outs = [L._member_outs(_args(), i) for i in range(3)]
    assert [o[0] for o in outs] == ["tcpin:0.0.0.0:5760", "tcpin:0.0.0.0:5770", "tcpin:0.0.0.0:5780"]
    assert all("udpout:127.0.0.1:14550" in o for o in outs)
    assert [o[2] for o in outs] == ["udpout:127.0.0.1:14540", "udpout:127.0.0.1:14541", "udpout:127.0.0.1:14542"]
    assert L._member_outs(_args(no_default_outs=True, out=["udpout:127.0.0.1:1"]), 1) == \
        ["tcpin:0.0.0.0:5770", "udpout:127.0.0.1:1"]


def _child(name, code, text, delay=0.0):
    prog = f"import sys, time; time.sleep({delay}); print({text!r}, file=sys.stderr, flush=True); sys.exit({code})"
    return L._Child(name, [sys.executable, "-c", prog], echo=False)


def test_supervise_reports_the_root_cause_first_and_stops_the_rest(capsys):
    sleeper = L._Child("plant", [sys.executable, "-c", "import time; time.sleep(60)"], echo=False)
    gone = _child("autopilot host 2", 3, "the plant closed the simulator link", delay=0.2)
    crash = _child("autopilot host 1", 7, "ValueError: boom", delay=0.3)
    code = L.supervise([sleeper, gone, crash], settle_s=1.0)
    err = capsys.readouterr().err.splitlines()
    assert code == 7
    assert "autopilot host 1" in err[0] and "exited with code 7: ValueError: boom" in err[0]
    assert "autopilot host 2" in err[1] and "code 3" in err[1]
    assert sleeper.proc.poll() is not None  # stopped by PID
    assert sleeper.proc.returncode == -15


def test_a_killed_child_is_named_with_its_signal(capsys):
    victim = L._Child("autopilot host 1", [sys.executable, "-c", "import os, signal; os.kill(os.getpid(), 9)"],
                      echo=False)
    assert L.supervise([victim], settle_s=0.2) == 1
    assert "was killed by SIGKILL" in capsys.readouterr().err


def test_auto_placement_gives_plant_and_autopilot_a_cpu_each_the_instances_pair():
    import os

    from mavpilot.sitl_launcher import SPIN_WAIT_TRIES, Placement, choose_placement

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
    from mavpilot.sitl_launcher import SPIN_WAIT_TRIES, Placement, choose_placement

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

    from mavpilot.sitl_harness import free_instance, release_instance
    from mavpilot.sitl_launcher import SIM_PORT_BASE, running_instances

    n = free_instance()
    try:
        assert n not in running_instances(n + 1)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", SIM_PORT_BASE + n))
            s.listen(1)
            assert n in running_instances(n + 1)
    finally:
        release_instance(n)


def test_explicit_cpus_and_bad_cpu_choices():
    import os

    from mavpilot.cli import CliError
    from mavpilot.sitl_launcher import SPIN_WAIT_TRIES, Placement, choose_placement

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

    from mavpilot.sitl_launcher import Placement, pin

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


def test_banner_lists_the_outs_this_instance_sends_to():
    from types import SimpleNamespace

    from mavpilot.sitl_launcher import _where_to_connect, instance_ports

    args = SimpleNamespace(instance=1)
    default = _where_to_connect(args, instance_ports(1, ["udpout:10.0.0.5:14555"]))
    assert default[0].startswith("udp 127.0.0.1:14550 (QGroundControl")
    assert default[1] == "udp 127.0.0.1:14541 (MAVSDK udpin://0.0.0.0:14541)"
    assert default[2:] == ["udpout:10.0.0.5:14555", "tcp 127.0.0.1:5770"]
    quiet = _where_to_connect(args, instance_ports(1, ["udpout:127.0.0.1:15000"], default_outs=False))
    assert quiet == ["udpout:127.0.0.1:15000", "tcp 127.0.0.1:5770"]  # no 14550/14540 claimed


def test_forwarded_values_that_start_with_a_minus_reach_the_children_whole():
    from mavpilot.cli import build_parser
    from mavpilot.sitl_launcher import autopilot_argv, instance_ports, plant_argv

    args = build_parser().parse_args(["sitl", "--vehicle", "heli", "--home=-35.36,149.17,584",
                                      "--wind=3,270", "--tlog-dir=-logs"])
    plant = plant_argv(args, 0, 4560)
    ap = autopilot_argv(args, 0, instance_ports(0))
    assert "--home=-35.36,149.17,584" in plant and "--home=-35.36,149.17,584" in ap
    assert "--wind=3,270" in plant and "--tlog-dir=-logs" in ap
    # and the children's own parsers take them as values
    from sitl.__main__ import build_parser as plant_parser

    assert plant_parser().parse_args(plant[3:]).home == "-35.36,149.17,584"
    assert build_parser().parse_args(ap[3:]).home == "-35.36,149.17,584"
