"""CommandService: COMMAND_LONG/INT -> handler -> COMMAND_ACK, duplicates, refusals."""

import math
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import commands as C
from mavpilot.mavlink.router import Router, Source
from mavpilot.mavlink.streams import StreamService

sys.path.insert(0, str(Path(__file__).parent))
from mavlink_doubles import GCS, Pump, Rec, wire  # noqa: E402

OTHER = Source(1, ("127.0.0.1", 14540), 245, 1)
NAN = math.nan


def long(cmd, *p, target=(1, 1), confirmation=0):
    p = list(p) + [0.0] * (7 - len(p))
    return wire(mavlink2.MAVLink_command_long_message(target[0], target[1], cmd, confirmation, *p))


class Clock:
    t_us = 0

    def __call__(self):
        return self.t_us


@pytest.fixture
def svc():
    rec, clock = Rec(), Clock()
    s = C.CommandService(rec, clock)
    return s, rec, clock


def test_accepted_command_reaches_handler_and_ack_goes_to_sender_only(svc):
    s, rec, clock = svc
    seen = []
    s.register(400, lambda req: (seen.append(req), C.ACCEPTED)[1])
    clock.t_us = 1_234_000
    s.handle_COMMAND_LONG(long(400, 1, 21196, 3, 4, 5, 6, 7), GCS)
    req = seen[0]
    assert (req.command, req.params) == (400, (1.0, 21196.0, 3.0, 4.0, 5.0, 6.0, 7.0))
    assert not req.is_int and req.src is GCS and req.t_us == 1_234_000
    (ack, to), = rec.of("COMMAND_ACK")
    assert to is GCS
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (400, 0, 255, 190)


def test_command_int_keeps_frame_and_integer_coordinates(svc):
    s, rec, _ = svc
    seen = []
    s.register(192, lambda req: (seen.append(req), C.ACCEPTED)[1])
    msg = wire(mavlink2.MAVLink_command_int_message(
        1, 0, 6, 192, 0, 0, -1, 1, 0, NAN, -353632621, 1491652371, 25.5))
    s.handle_COMMAND_INT(msg, GCS)
    req = seen[0]
    assert req.is_int and req.frame == 6 and (req.x, req.y, req.z) == (-353632621, 1491652371, 25.5)
    assert req.p5 == -353632621.0 and req.p7 == 25.5 and math.isnan(req.p4)
    lat, lon, alt = C.global_position(req)
    assert lat == pytest.approx(-35.3632621, abs=1e-9) and lon == pytest.approx(149.1652371, abs=1e-9)
    assert alt == 25.5
    assert rec.of("COMMAND_ACK")[0][0].result == C.ACCEPTED


def test_int32_max_coordinates_mean_unchanged():
    req = C.CommandRequest(192, 0, 0, 0, 0, float(C.INT32_MAX), float(C.INT32_MAX), NAN,
                           is_int=True, frame=6, x=C.INT32_MAX, y=C.INT32_MAX, z=NAN)
    assert all(math.isnan(v) for v in C.global_position(req))


def test_unknown_command_is_unsupported_and_never_silent(svc):
    s, rec, _ = svc
    s.handle_COMMAND_LONG(long(31337), GCS)
    (ack, to), = rec.of("COMMAND_ACK")
    assert ack.result == C.UNSUPPORTED and to is GCS


def test_handler_exception_gives_failed_and_service_keeps_working(svc):
    s, rec, _ = svc

    def broken(req):
        raise ZeroDivisionError("bug")

    s.register(21, broken)
    s.register(20, lambda req: C.ACCEPTED)
    s.handle_COMMAND_LONG(long(21), GCS)
    s.handle_COMMAND_LONG(long(20), GCS)
    assert [m.result for m, _ in rec.of("COMMAND_ACK")] == [C.FAILED, C.ACCEPTED]


@pytest.mark.parametrize("ret, result", [
    (C.TEMPORARILY_REJECTED, C.TEMPORARILY_REJECTED),  # plain MAV_RESULT
    ((C.DENIED, "not while flying"), C.DENIED),         # (result, reason)
    ("yes", C.FAILED),                                  # not a MAV_RESULT
    (99, C.FAILED),                                     # unknown MAV_RESULT value
])
def test_handler_return_forms(svc, ret, result):
    s, rec, _ = svc
    s.register(300, lambda req: ret)
    s.handle_COMMAND_LONG(long(300), GCS)
    assert rec.of("COMMAND_ACK")[0][0].result == result


def test_refusal_reason_goes_out_as_statustext_to_the_sender(svc):
    s, rec, _ = svc
    s.register(400, lambda req: (C.DENIED, "PreArm: GPS fix needed"))
    s.handle_COMMAND_LONG(long(400, 1), GCS)
    (txt, to), = rec.of("STATUSTEXT")
    assert to is GCS and txt.text == "PreArm: GPS fix needed"


def test_duplicates_in_window_are_acked_again_without_re_executing(svc):
    s, rec, clock = svc
    calls = []
    s.register(400, lambda req: (calls.append(req.t_us), C.ACCEPTED)[1])
    for t in (0, 500_000, 1_000_000, 1_500_000):  # MAVSDK: original + 3 retries at 0.5 s
        clock.t_us = t
        s.handle_COMMAND_LONG(long(400, 1), GCS)
    assert calls == [0]
    assert [m.result for m, _ in rec.of("COMMAND_ACK")] == [C.ACCEPTED] * 4
    assert s.duplicates == 3
    clock.t_us = 10_000_000  # well after the window: a new request
    s.handle_COMMAND_LONG(long(400, 1), GCS)
    assert calls == [0, 10_000_000]


def test_a_refused_request_is_tried_again_when_repeated(svc):
    # e.g. ARM denied while the pre-arm checks still fail, repeated a moment later when they pass
    s, rec, clock = svc
    results = iter([C.DENIED, C.ACCEPTED])
    s.register(400, lambda req: next(results))
    s.handle_COMMAND_LONG(long(400, 1), GCS)
    clock.t_us = 400_000
    s.handle_COMMAND_LONG(long(400, 1), GCS)
    assert [m.result for m, _ in rec.of("COMMAND_ACK")] == [C.DENIED, C.ACCEPTED]


def test_an_accepted_request_repeated_after_forget_duplicates_runs_again(svc):
    # GcsInterface forgets on a mode or arming change: DO_SET_MODE GUIDED, another way to
    # LOITER, DO_SET_MODE GUIDED again at once must switch again.
    s, rec, clock = svc
    calls = []
    s.register(176, lambda req: (calls.append(req.t_us), C.ACCEPTED)[1])
    s.handle_COMMAND_LONG(long(176, 1, 4), GCS)
    clock.t_us = 100_000
    s.handle_COMMAND_LONG(long(176, 1, 4), GCS)  # a retransmission: not run again
    s.forget_duplicates()
    clock.t_us = 200_000
    s.handle_COMMAND_LONG(long(176, 1, 4), GCS)
    assert calls == [0, 200_000]
    # a MAVSDK retry (higher confirmation) of what was accepted is still a retransmission,
    # even after the state it changed (MISSION_START must not restart the mission)
    s.forget_duplicates()
    clock.t_us = 50_000_000
    s.handle_COMMAND_LONG(long(176, 1, 4, confirmation=1), GCS)
    assert calls == [0, 200_000]


def test_higher_confirmation_is_a_retransmission_even_after_the_window(svc):
    # At 100x speed-up MAVSDK's 0.5 s wall retry arrives 50 s of sim time later.
    s, rec, clock = svc
    calls = []
    s.register(400, lambda req: (calls.append(1), C.ACCEPTED)[1])
    s.handle_COMMAND_LONG(long(400, 1, confirmation=0), GCS)
    clock.t_us = 50_000_000
    s.handle_COMMAND_LONG(long(400, 1, confirmation=1), GCS)
    assert len(calls) == 1 and len(rec.of("COMMAND_ACK")) == 2


@pytest.mark.parametrize("second, src, executes", [
    ((400, 0.0), GCS, True),    # different params: a new command (disarm after arm)
    ((400, 1.0), OTHER, True),  # same command from another ground station
    ((400, 1.0), GCS, False),   # same: duplicate
])
def test_duplicate_key_is_command_params_and_source(svc, second, src, executes):
    s, _, _ = svc
    calls = []
    s.register(400, lambda req: (calls.append(req.p1), C.ACCEPTED)[1])
    s.handle_COMMAND_LONG(long(400, 1.0), GCS)
    s.handle_COMMAND_LONG(long(*second), src)
    assert len(calls) == (2 if executes else 1)


def test_nan_in_required_param_is_denied_with_reason(svc):
    s, rec, _ = svc
    calls = []
    s.register(400, lambda req: (calls.append(1), C.ACCEPTED)[1])
    s.handle_COMMAND_LONG(long(400, NAN), GCS)
    assert not calls
    assert rec.of("COMMAND_ACK")[0][0].result == C.DENIED
    assert "param1" in rec.of("STATUSTEXT")[0][0].text


@pytest.mark.parametrize("cmd, params, result", [
    (400, (2.0,), C.DENIED),                 # arm p1 must be 0 or 1
    (176, (1.0, NAN), C.DENIED),             # set mode without a mode number
    (176, (1.0, 4.0, NAN), C.ACCEPTED),      # p3 NaN: no sub-mode, fine
    (22, (NAN,) * 7, C.ACCEPTED),            # takeoff: all NaN = defaults
    (511, (1e9, 1000.0), C.DENIED),          # message id beyond 24 bits
])
def test_registry_rules(svc, cmd, params, result):
    s, rec, _ = svc
    s.register(cmd, lambda req: C.ACCEPTED)
    s.handle_COMMAND_LONG(long(cmd, *params), GCS)
    assert rec.of("COMMAND_ACK")[0][0].result == result


def test_nan_optional_param_reaches_handler_as_unchanged(svc):
    s, _, _ = svc
    alts = []
    s.register(22, lambda req: (alts.append(C.value_or(req, 7, 10.0)), C.ACCEPTED)[1])
    s.handle_COMMAND_LONG(long(22, 0, 0, 0, NAN, NAN, NAN, NAN), GCS)
    assert alts == [10.0]


def test_validation_helpers_raise_command_denied():
    req = C.CommandRequest(178, 1.0, 25.0, NAN, 0, 0, 0, 0)
    assert C.in_range(req, 2, 0.0, 30.0) == 25.0
    with pytest.raises(C.CommandDenied, match=r"param2 25 outside \[0, 20\]"):
        C.in_range(req, 2, 0.0, 20.0)
    with pytest.raises(C.CommandDenied, match="param3"):
        C.require_finite(req, 1, 3)
    with pytest.raises(ValueError):
        req.param(8)


def test_handler_raising_command_denied_sets_result(svc):
    s, rec, _ = svc

    def handler(req):
        C.in_range(req, 7, 1.0, 100.0)
        return C.ACCEPTED

    s.register(22, handler)
    s.handle_COMMAND_LONG(long(22, 0, 0, 0, 0, 0, 0, 500.0), GCS)
    assert rec.of("COMMAND_ACK")[0][0].result == C.DENIED
    assert "NAV_TAKEOFF: param7 500" in rec.of("STATUSTEXT")[0][0].text


@pytest.mark.parametrize("target, answered", [
    ((1, 1), True), ((0, 0), True), ((1, 0), True),  # ours, broadcast
    ((2, 1), False), ((1, 154), False),              # another system / a camera
])
def test_addressing(svc, target, answered):
    s, rec, _ = svc
    s.register(20, lambda req: C.ACCEPTED)
    s.handle_COMMAND_LONG(long(20, target=target), GCS)
    assert len(rec.of("COMMAND_ACK")) == (1 if answered else 0)


def test_duplicate_cache_is_bounded_under_a_flood(svc):
    s, rec, _ = svc
    for cmd in range(1000, 6000):
        s.handle_COMMAND_LONG(long(cmd), GCS)
    assert len(s._seen) <= 64 and len(rec.of("COMMAND_ACK")) == 5000


def test_register_rejects_double_registration(svc):
    s, _, _ = svc
    s.register(20, lambda req: C.ACCEPTED)
    with pytest.raises(ValueError, match="NAV_RETURN_TO_LAUNCH"):
        s.register(20, lambda req: C.ACCEPTED)


# -- over a real UDP socket with a pymavlink client ------------------------------

def test_pymavlink_client_over_udp_gets_ack_and_message_interval():
    from mavpilot.mavlink.links import open_link

    router = Router(1, 1)
    link = open_link("udpin:127.0.0.1:0")
    link_id = router.add_link(link)
    pump = Pump(router)
    cmds = C.CommandService(router, lambda: pump.t_us)
    streams = StreamService(router)
    streams.register_commands(cmds)
    cmds.register(400, lambda req: C.ACCEPTED if req.p1 == 1.0 else C.DENIED)
    cmds.subscribe(router)
    port = link.local_address[1]
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                        source_component=190)
    try:
        with pump:
            client.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = client.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
            assert ack is not None and (ack.command, ack.result) == (400, C.ACCEPTED)
            assert (ack.target_system, ack.target_component) == (255, 190)
            assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
            client.mav.command_long_send(1, 1, 511, 0, 30, 250_000, 0, 0, 0, 0, 0)
            mi = client.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=5)
            ack = client.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
            assert (mi.message_id, mi.interval_us) == (30, 250_000)
            assert (ack.command, ack.result) == (511, C.ACCEPTED)
        assert streams.link(link_id).interval_us("ATTITUDE") == 250_000
    finally:
        client.close()
