"""Per-link stream tables: defaults, SET/GET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM, one-shots."""

import sys
from collections import Counter
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import commands as C
from mavpilot.mavlink.router import Source
from mavpilot.mavlink.streams import DEFAULT_RATES_HZ, MSG_ID, StreamService

sys.path.insert(0, str(Path(__file__).parent))
from mavlink_doubles import Rec  # noqa: E402

GCS_A = Source(0, ("127.0.0.1", 14550), 255, 190)
GCS_B = Source(1, ("127.0.0.1", 14540), 245, 190)
NAN = float("nan")


def count_over(streams, link_id, seconds, tick_hz=50):
    """Messages returned by due() over ``seconds`` of sim time, ticking at ``tick_hz``."""
    n = Counter()
    dt = int(1e6 / tick_hz)
    for k in range(int(seconds * tick_hz)):
        n.update(streams.due(link_id, k * dt))
    return n


def req(cmd, *p, src=GCS_A):
    p = list(p) + [0.0] * (7 - len(p))
    return C.CommandRequest(cmd, *map(float, p), src=src)


def test_default_rates_are_met_on_sim_time():
    s = StreamService()
    n = count_over(s, 0, 10.0)
    for name, hz in DEFAULT_RATES_HZ.items():
        assert n[name] == pytest.approx(hz * 10, abs=1), name
    assert "AUTOPILOT_VERSION" not in n


def test_default_streams_are_staggered_heartbeat_first():
    s = StreamService()
    first = s.due(0, 0)
    assert first[0] == "HEARTBEAT"
    per_tick = [len(s.due(0, k * 20_000)) for k in range(1, 500)]
    # Fourteen streams; started together they would all fall on one tick every second.
    assert max(per_tick) <= 4
    assert sum(per_tick) + len(first) == pytest.approx(sum(DEFAULT_RATES_HZ.values()) * 10, abs=len(DEFAULT_RATES_HZ))


def test_rates_hold_with_a_tick_that_does_not_divide_the_interval():
    s = StreamService()
    n = count_over(s, 0, 9.0, tick_hz=30)  # the wing's 30 Hz loop, 33333 us periods
    assert n["ATTITUDE"] == pytest.approx(90, abs=1)
    assert n["GLOBAL_POSITION_INT"] == pytest.approx(45, abs=1)


def test_set_message_interval_changes_only_that_link():
    rec = Rec()
    s = StreamService(rec)
    assert s.cmd_set_message_interval(req(511, MSG_ID["GLOBAL_POSITION_INT"], 50_000)) == C.ACCEPTED
    (mi, to), = rec.out
    assert to is GCS_A and (mi.message_id, mi.interval_us) == (33, 50_000)
    assert count_over(s, GCS_A.link_id, 2.0)["GLOBAL_POSITION_INT"] == 40
    assert count_over(s, GCS_B.link_id, 2.0)["GLOBAL_POSITION_INT"] == 10


@pytest.mark.parametrize("interval_us, expected_us", [
    (-1, -1),          # disable
    (0, 200_000),      # back to the default (5 Hz)
    (1_000, 20_000),   # faster than max_rate_hz 50: clamped
    (2_000_000, 2_000_000),
])
def test_interval_semantics(interval_us, expected_us):
    s = StreamService(Rec())
    s.cmd_set_message_interval(req(511, 33, 10_000))
    s.cmd_set_message_interval(req(511, 33, interval_us))
    assert s.link(0).interval_us("GLOBAL_POSITION_INT") == expected_us


def test_disabled_stream_is_not_due_and_comes_back():
    s = StreamService(Rec())
    s.cmd_set_message_interval(req(511, 30, -1))
    assert count_over(s, 0, 2.0)["ATTITUDE"] == 0
    s.cmd_set_message_interval(req(511, 30, 0))
    assert count_over(s, 0, 2.0)["ATTITUDE"] == 20


@pytest.mark.parametrize("p1, p2, result", [
    (0, -1, C.DENIED),          # HEARTBEAT cannot be switched off
    (0, 5_000_000, C.DENIED),   # ... nor slowed
    (0, 0, C.ACCEPTED),         # default is its only rate
    (30, -5, C.DENIED),         # interval below -1
    (30, 1000.5, C.DENIED),     # not a whole number of us
    (30, NAN, C.DENIED),
    (12345, 1000, C.DENIED),    # no such message id
    (65, 100_000, C.UNSUPPORTED),  # RC_CHANNELS exists but is not produced
])
def test_set_interval_refusals(p1, p2, result):
    s = StreamService(Rec())
    try:
        got = s.cmd_set_message_interval(req(511, p1, p2))
    except C.CommandDenied as exc:
        got = exc.result
    assert got == result
    assert s.link(0).interval_us("HEARTBEAT") == 1_000_000


def test_get_message_interval_replies_per_link():
    rec = Rec()
    s = StreamService(rec)
    s.cmd_set_message_interval(req(511, 30, -1, src=GCS_B))
    rec.out.clear()
    assert s.cmd_get_message_interval(req(510, 30)) == C.ACCEPTED
    assert s.cmd_get_message_interval(req(510, 30, src=GCS_B)) == C.ACCEPTED
    assert [(m.interval_us, to) for m, to in rec.out] == [(100_000, GCS_A), (-1, GCS_B)]


def test_request_message_is_one_shot_on_the_requesting_link():
    s = StreamService()
    s.due(0, 0)
    assert s.cmd_request_message(req(512, MSG_ID["AUTOPILOT_VERSION"])) == C.ACCEPTED
    assert s.cmd_request_message(req(512, MSG_ID["HOME_POSITION"])) == C.ACCEPTED
    assert s.due(0, 1000) == ["AUTOPILOT_VERSION", "HOME_POSITION"]
    assert s.due(0, 2000) == []
    assert s.due(1, 2000).count("AUTOPILOT_VERSION") == 0


def test_request_autopilot_capabilities_queues_autopilot_version():
    s = StreamService()
    s.due(0, 0)
    assert s.cmd_request_autopilot_capabilities(req(520, 1)) == C.ACCEPTED
    assert s.due(0, 10) == ["AUTOPILOT_VERSION"]


def _rds(stream, rate, start, target=(1, 1)):
    return mavlink2.MAVLink_request_data_stream_message(target[0], target[1], stream, rate, start)


def test_request_data_stream_all_at_4hz_like_mavproxy():
    s = StreamService()
    s.handle_REQUEST_DATA_STREAM(_rds(mavlink2.MAV_DATA_STREAM_ALL, 4, 1), GCS_A)
    n = count_over(s, 0, 5.0)
    for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS", "VFR_HUD", "HOME_POSITION",
                 "SERVO_OUTPUT_RAW", "BATTERY_STATUS", "SIM_STATE"):
        assert n[name] == 20, name
    assert n["HEARTBEAT"] == 5  # not a member of any group


def test_request_data_stream_stop_one_group():
    s = StreamService()
    s.handle_REQUEST_DATA_STREAM(_rds(mavlink2.MAV_DATA_STREAM_POSITION, 0, 0), GCS_A)
    n = count_over(s, 0, 2.0)
    assert n["GLOBAL_POSITION_INT"] == 0 and n["LOCAL_POSITION_NED"] == 0
    assert n["ATTITUDE"] == 20
    s.handle_REQUEST_DATA_STREAM(_rds(mavlink2.MAV_DATA_STREAM_POSITION, 2, 1), GCS_A)
    assert count_over(s, 0, 2.0)["GLOBAL_POSITION_INT"] == 4


def test_request_data_stream_for_another_system_or_unknown_stream_is_ignored():
    s = StreamService()
    s.handle_REQUEST_DATA_STREAM(_rds(mavlink2.MAV_DATA_STREAM_ALL, 0, 0, target=(7, 1)), GCS_A)
    s.handle_REQUEST_DATA_STREAM(_rds(99, 0, 0), GCS_A)
    assert s.link(0).interval_us("ATTITUDE") == 100_000


def test_time_jump_restarts_the_grid_without_a_burst():
    s = StreamService()
    s.due(0, 0)
    assert s.due(0, 100_000_000).count("ATTITUDE") == 1
    n = Counter()
    for k in range(1, 51):
        n.update(s.due(0, 100_000_000 + k * 20_000))
    assert n["ATTITUDE"] == 10


def test_bad_defaults_raise():
    with pytest.raises(ValueError, match="NOT_A_MESSAGE"):
        StreamService(defaults_hz={"NOT_A_MESSAGE": 1.0})
    with pytest.raises(ValueError, match="ATTITUDE"):
        StreamService(defaults_hz={"ATTITUDE": -1.0})


def test_handlers_work_through_the_command_service():
    rec = Rec()
    s = StreamService(rec)
    cmds = C.CommandService(rec, lambda: 0)
    s.register_commands(cmds)
    msg = mavlink2.MAVLink_command_long_message(1, 1, 512, 0, 999999, 0, 0, 0, 0, 0, 0)
    cmds.handle_COMMAND_LONG(msg, GCS_A)
    ack = [m for m, _ in rec.out if m.get_type() == "COMMAND_ACK"][0]
    assert ack.result == C.DENIED  # 999999 is no message id
