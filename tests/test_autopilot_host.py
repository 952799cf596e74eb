"""The autopilot host's spec file: a bad one is refused with the file, member and field named."""

import json
import signal

import pytest

from mavpilot import autopilot_host as H
from mavpilot.cli import CliError

GOOD = {"index": 0, "vehicle": "heli", "law": None, "home": [47.0, 8.0, 400.0],
        "sim": "tcp:127.0.0.1:4560", "outs": ["udpout:127.0.0.1:14550"]}


@pytest.fixture(autouse=True)
def _keep_signal_handlers():
    """main() installs SIGTERM/SIGINT handlers: give pytest its own back."""
    old = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    yield
    signal.signal(signal.SIGTERM, old[0])
    signal.signal(signal.SIGINT, old[1])


def test_a_complete_member_passes():
    H.check_member(dict(GOOD), "m")
    H.check_member({"index": 3, "vehicle": "elevon", "sim": "serial:/dev/ttyACM0:921600"}, "m")


@pytest.mark.parametrize("change, words", [
    ({"index": None}, '"index" must be an integer'),
    ({"index": True}, '"index" must be an integer'),
    ({"index": 255}, "outside 0..254"),
    ({"vehicle": 7}, '"vehicle" must be a string'),
    ({"home": [47.0, 8.0]}, '"home" must be [lat, lon, alt]'),
    ({"outs": "udpout:127.0.0.1:14550"}, '"outs" must be a list'),
    ({"law": 3}, '"law" must be a law name or null'),
])
def test_a_bad_field_is_named(change, words):
    with pytest.raises(CliError, match="^m: ") as info:
        H.check_member({**GOOD, **change}, "m")
    assert words in str(info.value)


def test_a_missing_field_is_named():
    member = dict(GOOD)
    del member["sim"]
    with pytest.raises(CliError, match='missing "sim"'):
        H.check_member(member, "m")


@pytest.mark.parametrize("text, words", [
    ("{not json", "not JSON"),
    (json.dumps({"members": []}), 'non-empty "members" list'),
    (json.dumps([GOOD]), 'non-empty "members" list'),
    (json.dumps({"members": [GOOD, {"index": 1, "vehicle": "heli"}]}), 'member 1: missing "sim"'),
])
def test_main_refuses_a_bad_spec_with_exit_2_and_says_why(tmp_path, capsys, text, words):
    spec = tmp_path / "host.json"
    spec.write_text(text)
    assert H.main(["--spec", str(spec)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("autopilot host: error: ") and str(spec) in err and words in err


def test_main_says_which_file_is_missing(tmp_path, capsys):
    assert H.main(["--spec", str(tmp_path / "nope.json")]) == 2
    assert "nope.json" in capsys.readouterr().err


def test_a_members_params_file_applies_what_it_can_and_names_what_it_ignored(tmp_path, capsys):
    import socket

    path = tmp_path / "p.parm"
    path.write_text("HCAS_KV_XY -0.05\nNO_SUCH_PARAM 1\n")
    a, b = socket.socketpair()

    class Sim(H.SocketIO):
        sock, address = a, "socketpair"

    v = H.build_vehicle({**GOOD, "outs": []}, str(path), None, None, lambda _addr: Sim())
    try:
        assert v.ap.params["HCAS_KV_XY"] == -0.05
        assert "sysid 1" in capsys.readouterr().err.split("ignored NO_SUCH_PARAM")[0]
    finally:
        v.close()
        b.close()
