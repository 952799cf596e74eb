"""The launcher: ports per instance, team links, and how a dead child is reported."""

import argparse
import sys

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
