"""ParamService: paced lists, reads by name/index, PARAM_SET bounds and echoes."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.params_service import REAL32, ParamService, decode_param_id
from mavpilot.mavlink.router import Router, Source
from mavpilot.params import ParamDef, ParamStore

sys.path.insert(0, str(Path(__file__).parent))
from mavlink_doubles import GCS, Pump, Rec, wire  # noqa: E402

SDK = Source(1, ("127.0.0.1", 14540), 245, 190)


def make_store(n=3):
    defs = [ParamDef("ATC_RAT_RLL_P", 0.135, 0.0, 0.3, "", "roll rate P"),
            ParamDef("WPNAV_SPEED_CMS", 500.0, 20.0, 2000.0, "cm/s"),
            ParamDef("A_SIXTEEN_CHARS_", 1.0, 0.0, 10.0)]
    defs += [ParamDef(f"TEST_P{i:03d}", float(i), 0.0, 1000.0) for i in range(n - 3)]
    return ParamStore(defs)


@pytest.fixture
def svc():
    store, rec = make_store(), Rec()
    return ParamService(store, rec, per_tick=2), store, rec


def list_req(target=(1, 1)):
    return wire(mavlink2.MAVLink_param_request_list_message(*target))


def read_req(name=b"", index=-1):
    return wire(mavlink2.MAVLink_param_request_read_message(1, 1, name, index))


def set_req(name, value, target=(1, 1)):
    return wire(mavlink2.MAVLink_param_set_message(*target, name, value, REAL32))


def test_list_is_paced_per_tick_with_count_and_index():
    store, rec = make_store(200), Rec()
    svc = ParamService(store, rec, per_tick=5)
    svc.handle_PARAM_REQUEST_LIST(list_req(), GCS)
    assert rec.out == []  # nothing until the telemetry task ticks
    ticks = 0
    while svc.busy:
        assert svc.tick(ticks * 20_000) <= 5
        ticks += 1
    assert ticks == 40
    values = [wire(m) for m, to in rec.of("PARAM_VALUE")]
    assert all(to is GCS for _, to in rec.out)
    assert [v.param_index for v in values] == list(range(200))
    assert {v.param_count for v in values} == {200} and {v.param_type for v in values} == {REAL32}
    assert [v.param_id for v in values] == store.names()
    assert values[1].param_value == 500.0
    assert svc.tick(0) == 0


def test_two_requesters_share_the_budget_and_a_new_request_restarts(svc):
    s, store, rec = svc
    s.handle_PARAM_REQUEST_LIST(list_req(), GCS)
    s.handle_PARAM_REQUEST_LIST(list_req(), SDK)
    s.tick(0)
    assert [(m.param_index, to) for m, to in rec.out] == [(0, GCS), (0, SDK)]
    s.handle_PARAM_REQUEST_LIST(list_req(), GCS)  # GCS asks again: starts over, after SDK
    while s.busy:
        s.tick(0)
    gcs = [m.param_index for m, to in rec.out if to is GCS]
    sdk = [m.param_index for m, to in rec.out if to is SDK]
    assert gcs == [0, 0, 1, 2] and sdk == [0, 1, 2]


@pytest.mark.parametrize("name, index, expected", [
    (b"WPNAV_SPEED_CMS", -1, "WPNAV_SPEED_CMS"),   # by name
    (b"A_SIXTEEN_CHARS_", -1, "A_SIXTEEN_CHARS_"),  # full 16 chars, no NUL
    (b"", 0, "ATC_RAT_RLL_P"),                     # by index
    (b"IGNORED", 2, "A_SIXTEEN_CHARS_"),           # index wins over name
])
def test_read_by_name_and_index(svc, name, index, expected):
    s, store, rec = svc
    s.handle_PARAM_REQUEST_READ(read_req(name, index), GCS)
    (m, to), = rec.out
    m = wire(m)
    assert to is GCS and m.param_id == expected and m.param_index == store.index(expected)
    assert m.param_count == 3


@pytest.mark.parametrize("name, index", [(b"NO_SUCH", -1), (b"", 3), (b"", -7)])
def test_read_unknown_answers_statustext_only(svc, name, index):
    s, _, rec = svc
    s.handle_PARAM_REQUEST_READ(read_req(name, index), GCS)
    assert rec.of("PARAM_VALUE") == [] and len(rec.of("STATUSTEXT")) == 1


def test_set_accepted_changes_store_and_broadcasts_once(svc):
    s, store, rec = svc
    s.handle_PARAM_SET(set_req(b"WPNAV_SPEED_CMS", 750.0), GCS)
    assert store["WPNAV_SPEED_CMS"] == 750.0
    (m, to), = rec.out
    assert to is None and m.param_value == 750.0 and m.param_index == 1 and m.param_type == REAL32


def test_set_to_the_same_value_still_echoes(svc):
    s, store, rec = svc
    s.handle_PARAM_SET(set_req(b"WPNAV_SPEED_CMS", 500.0), GCS)
    assert [(m.param_value, to) for m, to in rec.out] == [(500.0, None)]


@pytest.mark.parametrize("value, why", [
    (5000.0, "outside"),      # above max
    (-1.0, "outside"),        # below min
    (math.nan, "not finite"),
    (math.inf, "not finite"),
])
def test_set_refused_echoes_old_value_and_says_why(svc, value, why):
    s, store, rec = svc
    s.handle_PARAM_SET(set_req(b"WPNAV_SPEED_CMS", value), GCS)
    assert store["WPNAV_SPEED_CMS"] == 500.0
    (pv, to), = rec.of("PARAM_VALUE")
    assert to is GCS and pv.param_value == 500.0
    texts = rec.of("STATUSTEXT")
    text = "".join(m.text for m, _ in texts)  # chunked if over 50 characters
    assert {to for _, to in texts} == {GCS} and why in text and "WPNAV_SPEED_CMS" in text


def test_set_unknown_name_sends_statustext_only(svc):
    s, _, rec = svc
    s.handle_PARAM_SET(set_req(b"NOT_A_PARAM", 1.0), GCS)
    assert rec.of("PARAM_VALUE") == []
    assert "NOT_A_PARAM" in rec.of("STATUSTEXT")[0][0].text


def test_float32_rounded_bound_is_the_bound(svc):
    # 0.3 sent as float32 arrives as 0.30000001192..., above the max 0.3 in float64.
    s, store, rec = svc
    s.handle_PARAM_SET(set_req(b"ATC_RAT_RLL_P", 0.3), GCS)
    assert store["ATC_RAT_RLL_P"] == 0.3
    assert wire(rec.out[0][0]).param_value == float(np.float32(0.3))


def test_other_changes_are_broadcast_and_addressing_is_checked(svc):
    s, store, rec = svc
    store.set("ATC_RAT_RLL_P", 0.2)  # e.g. a parameter file load
    assert [(m.param_id, to) for m, to in rec.out] == [("ATC_RAT_RLL_P", None)]
    rec.out.clear()
    s.handle_PARAM_SET(set_req(b"ATC_RAT_RLL_P", 0.1, target=(2, 1)), GCS)
    s.handle_PARAM_REQUEST_LIST(list_req(target=(1, 154)), GCS)
    s.tick(0)
    assert rec.out == [] and store["ATC_RAT_RLL_P"] == 0.2


@pytest.mark.parametrize("raw, name", [
    (b"ATC_RAT_RLL_P\0\0\0", "ATC_RAT_RLL_P"),
    ("ATC_RAT_RLL_P\0junk", "ATC_RAT_RLL_P"),
    (b"A_SIXTEEN_CHARS_", "A_SIXTEEN_CHARS_"),
    (b"\xffBAD", "\ufffdBAD"),  # non-ASCII does not raise
    ("", ""),
])
def test_decode_param_id(raw, name):
    assert decode_param_id(raw) == name


# -- over a real UDP socket with pymavlink's own parameter client ------------------

def test_mavutil_fetches_all_and_sets_over_udp():
    from mavpilot.mavlink.links import open_link

    store = make_store(60)
    router = Router(1, 1)
    link = open_link("udpin:127.0.0.1:0")
    router.add_link(link)
    params = ParamService(store, router, per_tick=5)
    params.subscribe(router)
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{link.local_address[1]}",
                                        source_system=255, source_component=190)
    client.target_system, client.target_component = 1, 1
    try:
        with Pump(router, params.tick):
            client.param_fetch_all()
            got = {}
            while len(got) < 60:
                m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
                assert m is not None, f"list stalled after {len(got)} values"
                assert m.param_count == 60
                got[m.param_index] = (m.param_id, m.param_value)
            assert [got[i][0] for i in range(60)] == store.names()
            assert got[59] == ("TEST_P056", 56.0)
            client.param_set_send("WPNAV_SPEED_CMS", 1234.0)
            echo = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
            assert (echo.param_id, echo.param_value) == ("WPNAV_SPEED_CMS", 1234.0)
            client.param_set_send("WPNAV_SPEED_CMS", 99999.0)
            echo = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
            text = client.recv_match(type="STATUSTEXT", blocking=True, timeout=5)
            assert echo.param_value == 1234.0 and "outside" in text.text
        assert store["WPNAV_SPEED_CMS"] == 1234.0
    finally:
        client.close()
