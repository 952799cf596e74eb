"""The command line (mavpilot.cli): option checks name the option, errors print no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mavpilot.cli import build_parser


@pytest.mark.parametrize("argv, text", [
    (["sitl", "--sysid", "0"], "argument --sysid: 0 is outside 1..255"),
    (["autopilot", "--sysid", "300"], "argument --sysid: 300 is outside 1..255"),
    (["sitl", "--instance", "-1"], "argument --instance: -1 is outside 0..1000"),
    (["sitl", "--instance", "x"], "argument --instance: 'x' is not an integer"),
])
def test_out_of_range_ids_are_refused_naming_the_option(argv, text, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(argv)
    assert exc.value.code == 2
    assert text in capsys.readouterr().err


def test_run_as_a_module_a_user_error_is_one_line_not_a_traceback(tmp_path):
    # How the launcher starts the autopilot: `python -m mavpilot.cli autopilot ...`.
    r = subprocess.run([sys.executable, "-m", "mavpilot.cli", "autopilot", "--params", str(tmp_path / "none.parm"),
                        "--sim", "tcp:127.0.0.1:1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert f"mavpilot: error: cannot read parameter file {tmp_path / 'none.parm'}" in r.stderr
    r = subprocess.run([sys.executable, "-m", "mavpilot.cli", "autopilot", "--home=1,2"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "mavpilot: error: --home must be LAT,LON,ALT" in r.stderr


def test_fly_refuses_a_non_positive_duration(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["fly", "--duration", "-5"])
    assert "argument --duration: -5 is not > 0" in capsys.readouterr().err


def test_fly_defaults_to_a_scenario_the_vehicle_has():
    assert build_parser().parse_args(["fly", "--vehicle", "elevon"]).scenario is None  # chosen per kind
    r = subprocess.run([sys.executable, "-m", "mavpilot.cli", "fly", "--vehicle", "elevon", "--duration", "5",
                        "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert '"scenario": "waypoints"' in r.stdout
