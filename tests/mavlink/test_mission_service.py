"""Unit tests of the mission protocol service with a recording sender (no sockets)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mv

from mavpilot.mavlink.mission_service import (
    MissionService, mission_current_msg, mission_item_reached_msg,
)
from mavpilot.navigation import mission as m
from mavpilot.params import ParamStore

NAN, INF = math.nan, math.inf
HOME_X, HOME_Y, HOME_ALT_M = 473977000, 85455000, 488.0


@dataclass(frozen=True)
class Src:
    """Stand-in for the router's Source (same fields)."""

    link_id: int
    peer: object
    sysid: int
    compid: int


GCS = Src(0, ("127.0.0.1", 14550), 255, 190)
OTHER = Src(1, ("127.0.0.1", 14540), 245, 190)


class Rec:
    """Recording sender: keeps every (msg, to)."""

    def __init__(self) -> None:
        self.sent: list[tuple[object, object]] = []

    def __call__(self, msg, to) -> None:
        self.sent.append((msg, to))

    def of(self, mtype: str) -> list:
        return [msg for msg, _ in self.sent if msg.get_type() == mtype]

    def acks(self) -> list[int]:
        return [a.type for a in self.of("MISSION_ACK")]

    def requests(self) -> list[int]:
        return [r.seq for r in self.of("MISSION_REQUEST_INT")]


def item(seq, cmd=m.NAV_WAYPOINT, frame=m.FRAME_GLOBAL_RELATIVE_ALT_INT, p=(0, 0, 0, 0),
         x=HOME_X + 1000, y=HOME_Y + 1000, z=20.0, current=0, legacy=False, mission_type=0):
    if legacy:
        return mv.MAVLink_mission_item_message(1, 1, seq, frame, cmd, current, 1, *p,
                                               x * 1e-7, y * 1e-7, z, mission_type)
    return mv.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, current, 1, *p, x, y, z,
                                               mission_type)


def home_item():
    return item(0, frame=m.FRAME_GLOBAL, x=HOME_X, y=HOME_Y, z=HOME_ALT_M, current=1)


def good_mission():
    """Home, takeoff, two waypoints, a jump back to 2, speed change, RTL."""
    return [home_item(),
            item(1, m.NAV_TAKEOFF, p=(0, 0, 0, NAN), x=0, y=0, z=15.0),
            item(2, p=(2.0, 1.5, 0, NAN)),
            item(3, x=HOME_X - 2000, y=HOME_Y + 500, z=25.0),
            item(4, m.DO_JUMP, frame=m.FRAME_MISSION, p=(2, 1, 0, 0), x=0, y=0, z=0),
            item(5, m.DO_CHANGE_SPEED, frame=m.FRAME_MISSION, p=(1, 5.0, -1, 0), x=0, y=0, z=0),
            item(6, m.NAV_RETURN_TO_LAUNCH, frame=m.FRAME_MISSION, x=0, y=0, z=0)]


def count_msg(n, mission_type=0):
    return mv.MAVLink_mission_count_message(1, 1, n, mission_type)


def upload(svc, rec, items, src=GCS):
    """Answer each MISSION_REQUEST_INT from ``items`` as a well-behaved client does."""
    acks_before = len(rec.acks())
    svc.handle_MISSION_COUNT(count_msg(len(items)), src)
    answered = 0
    while len(rec.acks()) == acks_before and answered < 10 * len(items) + 10:
        seq = rec.requests()[-1]
        svc.handle_MISSION_ITEM_INT(items[seq], src)
        answered += 1
    return rec.acks()[-1]


@pytest.fixture
def rig():
    rec = Rec()
    changed = []
    svc = MissionService(m.Mission(), rec, on_mission_changed=lambda: changed.append(1))
    svc.changed = changed  # test-side counter of hook calls
    return svc, rec


def test_upload_accepted_replaces_mission_and_calls_hook(rig):
    svc, rec = rig
    assert upload(svc, rec, good_mission()) == mv.MAV_MISSION_ACCEPTED
    assert len(svc.mission) == 7 and svc.changed == [1]
    assert rec.requests() == list(range(7))
    # Every request addressed to the uploader, on its link.
    assert all(to == GCS for msg, to in rec.sent)
    assert all((r.target_system, r.target_component) == (255, 190)
               for r in rec.of("MISSION_REQUEST_INT"))
    assert svc.mission[2].param1 == 2.0 and math.isnan(svc.mission[2].param4)  # NaN yaw kept
    assert svc.mission.current_seq == 1  # seq 0 is home



def test_upload_with_a_do_set_mode_item_is_accepted():
    rec = Rec()
    svc = MissionService(m.Mission(), rec, modes=frozenset({0, 4, 5}))
    items = [home_item(), item(1, x=HOME_X + 500),
             item(2, m.DO_SET_MODE, frame=m.FRAME_MISSION, p=(m.MODE_FLAG_CUSTOM, 4, 0, 0), x=0, y=0, z=0),
             item(3, x=HOME_X - 500)]
    assert upload(svc, rec, items) == mv.MAV_MISSION_ACCEPTED
    assert (svc.mission[2].command, svc.mission[2].param2) == (m.DO_SET_MODE, 4.0)
    bad = items[:2] + [item(2, m.DO_SET_MODE, frame=m.FRAME_MISSION, p=(1, 99, 0, 0), x=0, y=0, z=0)] + items[3:]
    assert upload(svc, rec, bad) == mv.MAV_MISSION_INVALID_PARAM2  # no mode 99 on this vehicle
    assert len(svc.mission) == 4 and svc.mission[2].param2 == 4.0  # the old mission kept

# One row per MAV_MISSION_RESULT error path of an item: (bad item at seq 1, expected result).
ITEM_ERRORS = [
    # command outside SUPPORTED_COMMANDS (DO_SET_SERVO)
    (item(1, 183), mv.MAV_MISSION_UNSUPPORTED),
    # waypoint in a local frame
    (item(1, frame=mv.MAV_FRAME_LOCAL_NED), mv.MAV_MISSION_UNSUPPORTED_FRAME),
    # terrain-relative altitude is not built
    (item(1, frame=mv.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), mv.MAV_MISSION_UNSUPPORTED_FRAME),
    # position item in MAV_FRAME_MISSION (ambiguous per MAVLink guide)
    (item(1, frame=m.FRAME_MISSION), mv.MAV_MISSION_UNSUPPORTED_FRAME),
    # negative waypoint hold time
    (item(1, p=(-1.0, 0, 0, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # negative loiter time
    (item(1, m.NAV_LOITER_TIME, p=(-5.0, 0, 0, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # NaN loiter time (no default for it)
    (item(1, m.NAV_LOITER_TIME, p=(NAN, 0, 0, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # negative loiter turns
    (item(1, m.NAV_LOITER_TURNS, p=(-1.0, 0, 0, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # DO_JUMP to a seq that does not exist (count is 3)
    (item(1, m.DO_JUMP, frame=m.FRAME_MISSION, p=(99, 1, 0, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # DO_JUMP to itself
    (item(1, m.DO_JUMP, frame=m.FRAME_MISSION, p=(1, 1, 0, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # DO_JUMP to a fractional seq
    (item(1, m.DO_JUMP, frame=m.FRAME_MISSION, p=(0.5, 1, 0, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # DO_CHANGE_SPEED with an unknown speed type
    (item(1, m.DO_CHANGE_SPEED, p=(7, 5, -1, 0)), mv.MAV_MISSION_INVALID_PARAM1),
    # DO_JUMP repeat count NaN
    (item(1, m.DO_JUMP, frame=m.FRAME_MISSION, p=(0, NAN, 0, 0)), mv.MAV_MISSION_INVALID_PARAM2),
    # negative speed other than -1 (no change) / -2 (default)
    (item(1, m.DO_CHANGE_SPEED, p=(1, -5, -1, 0)), mv.MAV_MISSION_INVALID_PARAM2),
    # heading-required flag not 0/1
    (item(1, m.NAV_LOITER_TURNS, p=(2, 0.5, 0, 0)), mv.MAV_MISSION_INVALID_PARAM2),
    # throttle above 100 %
    (item(1, m.DO_CHANGE_SPEED, p=(1, 5, 150, 0)), mv.MAV_MISSION_INVALID_PARAM3),
    # infinite pass radius
    (item(1, p=(0, 0, INF, 0)), mv.MAV_MISSION_INVALID_PARAM3),
    # yaw beyond one turn
    (item(1, p=(0, 0, 0, 720.0)), mv.MAV_MISSION_INVALID_PARAM4),
    # latitude beyond the pole (degE7)
    (item(1, x=910000000), mv.MAV_MISSION_INVALID_PARAM5_X),
    # NaN latitude in a legacy float item
    (item(1, x=NAN, legacy=True), mv.MAV_MISSION_INVALID_PARAM5_X),
    # longitude beyond the antimeridian
    (item(1, y=-1810000000), mv.MAV_MISSION_INVALID_PARAM6_Y),
    # infinite longitude in a legacy float item
    (item(1, y=INF, legacy=True), mv.MAV_MISSION_INVALID_PARAM6_Y),
    # NaN altitude
    (item(1, z=NAN), mv.MAV_MISSION_INVALID_PARAM7),
    # altitude beyond MIS_MAX_ALT_M
    (item(1, z=1e6), mv.MAV_MISSION_INVALID_PARAM7),
]


@pytest.mark.parametrize("bad, result", ITEM_ERRORS,
                         ids=[f"{i:02d}-{mv.enums['MAV_MISSION_RESULT'][r].name[12:]}"
                              for i, (_, r) in enumerate(ITEM_ERRORS)])
def test_bad_item_gets_specific_result_and_keeps_old_mission(rig, bad, result):
    svc, rec = rig
    upload(svc, rec, good_mission())
    old, version = svc.mission.items, svc.mission.version
    rec.sent.clear()
    items = [home_item(), bad, item(2)]
    assert upload(svc, rec, items) == result
    assert svc.mission.items == old and svc.mission.version == version
    assert not svc.uploading and svc.changed == [1]
    assert rec.of("STATUSTEXT"), "the reason is also told as text"
    # The upload is over: a late item is an error, not a continuation.
    svc.handle_MISSION_ITEM_INT(item(2), GCS)
    assert rec.acks()[-1] == mv.MAV_MISSION_ERROR


def test_no_space_when_count_exceeds_max_items(rig):
    svc, rec = rig
    svc.handle_MISSION_COUNT(count_msg(501), GCS)
    assert rec.acks() == [mv.MAV_MISSION_NO_SPACE] and rec.requests() == []
    svc.params.set("MIS_MAX_ITEMS", 600)  # live parameter
    svc.handle_MISSION_COUNT(count_msg(501), GCS)
    assert rec.requests() == [0]


def test_invalid_sequence_for_seq_beyond_count(rig):
    svc, rec = rig
    svc.handle_MISSION_COUNT(count_msg(3), GCS)
    svc.handle_MISSION_ITEM_INT(item(3), GCS)
    assert rec.acks() == [mv.MAV_MISSION_INVALID_SEQUENCE] and not svc.uploading


def test_item_ahead_is_rerequested_then_invalid_sequence_after_strikes(rig):
    svc, rec = rig
    svc.params.set("MIS_RETRIES", 3)
    svc.handle_MISSION_COUNT(count_msg(3), GCS)
    svc.handle_MISSION_ITEM_INT(home_item(), GCS)
    svc.handle_MISSION_ITEM_INT(item(2), GCS)  # skipped 1: re-request 1, no ACK
    assert rec.requests() == [0, 1, 1] and rec.acks() == []
    svc.handle_MISSION_ITEM_INT(item(1), GCS)  # progress resets the strikes
    assert rec.requests()[-1] == 2
    for _ in range(3):
        svc.handle_MISSION_ITEM_INT(item(1), GCS)  # duplicates: silently dropped
    assert rec.requests() == [0, 1, 1, 2] and rec.acks() == []
    svc.handle_MISSION_COUNT(count_msg(4), GCS)  # restart: expects 0 again
    svc.handle_MISSION_ITEM_INT(home_item(), GCS)
    for _ in range(4):  # items ahead: 3 strikes re-request, the 4th ends it
        svc.handle_MISSION_ITEM_INT(item(3), GCS)
    assert rec.acks() == [mv.MAV_MISSION_INVALID_SEQUENCE] and len(svc.mission) == 0


def test_concurrent_uploader_denied_and_first_upload_completes(rig):
    svc, rec = rig
    items = good_mission()
    svc.handle_MISSION_COUNT(count_msg(len(items)), GCS)
    svc.handle_MISSION_ITEM_INT(items[0], GCS)
    svc.handle_MISSION_COUNT(count_msg(2), OTHER)
    svc.handle_MISSION_ITEM_INT(item(0), OTHER)
    svc.handle_MISSION_CLEAR_ALL(mv.MAVLink_mission_clear_all_message(1, 1, 0), OTHER)
    denied = [(msg.type, to) for msg, to in rec.sent if msg.get_type() == "MISSION_ACK"]
    assert denied == [(mv.MAV_MISSION_DENIED, OTHER)] * 3
    for seq in range(1, len(items)):
        svc.handle_MISSION_ITEM_INT(items[seq], GCS)
    assert rec.acks()[-1] == mv.MAV_MISSION_ACCEPTED and len(svc.mission) == len(items)
    # Once idle, the other source may upload.
    rec.sent.clear()
    assert upload(svc, rec, [home_item(), item(1)], OTHER) == mv.MAV_MISSION_ACCEPTED


def test_timeout_retries_then_error_keeps_old_mission(rig):
    svc, rec = rig
    upload(svc, rec, good_mission())
    rec.sent.clear()
    svc.handle_MISSION_COUNT(count_msg(3), GCS)
    svc.tick(1_400_000)  # before MIS_RETRY_S = 1.5 s: no resend
    assert rec.requests() == [0]
    t_us = 1_500_000
    for _ in range(10):  # MIS_RETRIES = 10 resends, 1.5 s apart
        svc.tick(t_us)
        t_us += 1_500_000
    assert rec.requests() == [0] * 11 and rec.acks() == []
    svc.tick(t_us)
    assert rec.acks() == [mv.MAV_MISSION_ERROR] and len(svc.mission) == 7


def test_lost_items_recovered_by_resend_and_progress_resets_retries(rig):
    svc, rec = rig
    svc.params.set("MIS_RETRIES", 2)
    items = [home_item(), item(1), item(2)]
    svc.handle_MISSION_COUNT(count_msg(3), GCS)
    t_us = 0
    for seq in range(3):  # every item's first two answers are "lost"
        for _ in range(2):
            t_us += 1_500_000
            svc.tick(t_us)
        assert rec.requests()[-3:] == [seq] * 3
        svc.handle_MISSION_ITEM_INT(items[seq], GCS)
    assert rec.acks() == [mv.MAV_MISSION_ACCEPTED]


def test_client_cancel_mid_upload(rig):
    svc, rec = rig
    upload(svc, rec, good_mission())
    rec.sent.clear()
    svc.handle_MISSION_COUNT(count_msg(3), GCS)
    svc.handle_MISSION_ITEM_INT(home_item(), GCS)
    svc.handle_MISSION_ACK(mv.MAVLink_mission_ack_message(
        1, 1, mv.MAV_MISSION_OPERATION_CANCELLED, 0), GCS)
    assert rec.acks() == [mv.MAV_MISSION_OPERATION_CANCELLED]
    assert not svc.uploading and len(svc.mission) == 7
    svc.tick(60_000_000)  # no retries after a cancel
    assert rec.requests() == [0, 1]


def test_count_zero_clears_and_new_count_restarts(rig):
    svc, rec = rig
    upload(svc, rec, good_mission())
    svc.handle_MISSION_COUNT(count_msg(3), GCS)
    svc.handle_MISSION_ITEM_INT(home_item(), GCS)
    svc.handle_MISSION_COUNT(count_msg(0), GCS)  # same source: restart as an empty upload
    assert rec.acks()[-1] == mv.MAV_MISSION_ACCEPTED and len(svc.mission) == 0
    assert svc.changed == [1, 1] and svc.current_msg().total == 65535


def test_lost_final_ack_is_repeated_for_a_resent_last_item(rig):
    svc, rec = rig
    items = good_mission()
    upload(svc, rec, items)
    version = svc.mission.version
    svc.handle_MISSION_ITEM_INT(items[-1], GCS)
    assert rec.acks() == [mv.MAV_MISSION_ACCEPTED] * 2 and svc.mission.version == version
    svc.handle_MISSION_ITEM_INT(items[-1], OTHER)  # not its upload
    assert rec.acks()[-1] == mv.MAV_MISSION_ERROR


def test_fence_and_rally_not_built(rig):
    svc, rec = rig
    for mtype in (mv.MAV_MISSION_TYPE_FENCE, mv.MAV_MISSION_TYPE_RALLY):
        rec.sent.clear()
        svc.handle_MISSION_COUNT(count_msg(4, mtype), GCS)
        assert rec.acks() == [mv.MAV_MISSION_UNSUPPORTED] and not svc.uploading
        svc.handle_MISSION_REQUEST_LIST(mv.MAVLink_mission_request_list_message(1, 1, mtype), GCS)
        (cnt,) = rec.of("MISSION_COUNT")
        assert (cnt.count, cnt.mission_type) == (0, mtype)
        svc.handle_MISSION_CLEAR_ALL(mv.MAVLink_mission_clear_all_message(1, 1, mtype), GCS)
        assert rec.acks()[-1] == mv.MAV_MISSION_ACCEPTED
        svc.handle_MISSION_ITEM_INT(item(0, mission_type=mtype), GCS)
        assert rec.acks()[-1] == mv.MAV_MISSION_UNSUPPORTED


def _download(svc, rec, legacy=False):
    rec.sent.clear()
    svc.handle_MISSION_REQUEST_LIST(mv.MAVLink_mission_request_list_message(1, 1, 0), GCS)
    n = rec.of("MISSION_COUNT")[0].count
    req = mv.MAVLink_mission_request_message if legacy else mv.MAVLink_mission_request_int_message
    for seq in range(n):
        svc.handle_MISSION_REQUEST_INT(req(1, 1, seq, 0), GCS)
    return rec.of("MISSION_ITEM" if legacy else "MISSION_ITEM_INT")


FIELDS = ("seq", "frame", "command", "autocontinue", "x", "y", "z", "param1", "param2", "param3")


def test_upload_then_download_round_trip(rig):
    svc, rec = rig
    items = good_mission()
    upload(svc, rec, items)
    got = _download(svc, rec)
    assert len(got) == len(items)
    for sent, back in zip(items, got):
        assert [getattr(back, f) for f in FIELDS] == [getattr(sent, f) for f in FIELDS]
        assert back.param4 == sent.param4 or math.isnan(back.param4) and math.isnan(sent.param4)
    assert [g.current for g in got] == [0, 1, 0, 0, 0, 0, 0]
    assert svc.downloader == GCS
    svc.handle_MISSION_REQUEST_INT(mv.MAVLink_mission_request_int_message(1, 1, 7, 0), GCS)
    assert rec.acks() == [mv.MAV_MISSION_INVALID_SEQUENCE]
    svc.handle_MISSION_ACK(mv.MAVLink_mission_ack_message(1, 1, 0, 0), GCS)
    assert svc.downloader is None and len(svc.mission) == 7  # a download ACK changes nothing


def test_legacy_mission_item_upload_and_download(rig):
    svc, rec = rig
    legacy = [item(0, frame=m.FRAME_GLOBAL, x=HOME_X, y=HOME_Y, z=HOME_ALT_M, legacy=True),
              item(1, frame=m.FRAME_GLOBAL_RELATIVE_ALT, x=HOME_X + 12345, y=HOME_Y - 6789,
                   legacy=True)]
    svc.handle_MISSION_COUNT(count_msg(2), GCS)
    for it in legacy:
        svc.handle_MISSION_ITEM(it, GCS)
    assert rec.acks() == [mv.MAV_MISSION_ACCEPTED]
    assert (svc.mission[1].x, svc.mission[1].y) == (HOME_X + 12345, HOME_Y - 6789)
    got = _download(svc, rec, legacy=True)
    assert got[1].x == pytest.approx((HOME_X + 12345) * 1e-7, abs=1e-9)
    assert got[1].y == pytest.approx((HOME_Y - 6789) * 1e-7, abs=1e-9)


def test_soft_nan_params_take_defaults_and_unused_fields_are_zeroed(rig):
    svc, rec = rig
    items = [home_item(), item(1, p=(NAN, NAN, NAN, NAN)),
             item(2, m.NAV_RETURN_TO_LAUNCH, frame=m.FRAME_MISSION, p=(NAN, 3, NAN, 9),
                  x=123, y=456, z=NAN)]
    assert upload(svc, rec, items) == mv.MAV_MISSION_ACCEPTED
    wp, rtl = svc.mission[1], svc.mission[2]
    assert (wp.param1, wp.param2, wp.param3) == (0.0, 0.0, 0.0) and math.isnan(wp.param4)
    assert (rtl.param1, rtl.param2, rtl.param4, rtl.x, rtl.y, rtl.z) == (0, 0, 0, 0, 0, 0.0)


@pytest.mark.parametrize("mtype", [0, 255])
def test_clear_all_mission_and_all_types(rig, mtype):
    svc, rec = rig
    upload(svc, rec, good_mission())
    svc.handle_MISSION_CLEAR_ALL(mv.MAVLink_mission_clear_all_message(1, 1, mtype), GCS)
    assert rec.acks()[-1] == mv.MAV_MISSION_ACCEPTED and len(svc.mission) == 0
    assert rec.of("MISSION_ACK")[-1].mission_type == mtype  # answered for the type asked about
    assert svc.changed == [1, 1] and svc.mission_state == mv.MISSION_STATE_NO_MISSION


def test_set_current_message_broadcasts_mission_current_or_statustext(rig):
    svc, rec = rig
    upload(svc, rec, good_mission())
    rec.sent.clear()
    svc.handle_MISSION_SET_CURRENT(mv.MAVLink_mission_set_current_message(1, 1, 3), GCS)
    ((cur, to),) = rec.sent
    assert (cur.get_type(), cur.seq, cur.total, to) == ("MISSION_CURRENT", 3, 6, None)
    assert svc.mission.current_seq == 3
    rec.sent.clear()
    svc.handle_MISSION_SET_CURRENT(mv.MAVLink_mission_set_current_message(1, 1, 9), GCS)
    ((txt, to),) = rec.sent
    assert txt.get_type() == "STATUSTEXT" and to is None and svc.mission.current_seq == 3


@dataclass
class Req:
    params: tuple
    src: Src = GCS


# (param1 seq, param2 reset, MAV_RESULT, current_seq after); mission of 7, current 1.
SET_CURRENT_CASES = [
    (4, 0, mv.MAV_RESULT_ACCEPTED, 4),  # valid item
    (6, 1, mv.MAV_RESULT_ACCEPTED, 6),  # last item, with reset flag
    (-1, 0, mv.MAV_RESULT_ACCEPTED, 1),  # -1: keep the current item
    (NAN, NAN, mv.MAV_RESULT_ACCEPTED, 1),  # NaN: unchanged
    (7, 0, mv.MAV_RESULT_DENIED, 1),  # beyond the mission
    (2.5, 0, mv.MAV_RESULT_DENIED, 1),  # not an integer
    (2, 5, mv.MAV_RESULT_DENIED, 1),  # reset flag not 0/1
]


@pytest.mark.parametrize("seq, reset, result, after", SET_CURRENT_CASES)
def test_do_set_mission_current_command(rig, seq, reset, result, after):
    svc, rec = rig
    upload(svc, rec, good_mission())
    rec.sent.clear()
    fn = svc.command_handlers()[mv.MAV_CMD_DO_SET_MISSION_CURRENT]
    assert fn(Req((seq, reset, 0, 0, 0, 0, 0))) == result
    assert svc.mission.current_seq == after
    sent = rec.of("MISSION_CURRENT" if result == mv.MAV_RESULT_ACCEPTED else "STATUSTEXT")
    assert len(sent) == 1


def test_do_set_mission_current_on_empty_mission_denied(rig):
    svc, _ = rig
    assert svc.cmd_do_set_mission_current(Req((0, 0, 0, 0, 0, 0, 0))) == mv.MAV_RESULT_DENIED


def test_builders_pack_extension_fields():
    enc = mv.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mission_current_msg(4, 9, mv.MISSION_STATE_ACTIVE, 1)
    back = enc.decode(bytearray(msg.pack(enc)))
    assert (back.seq, back.total, back.mission_state, back.mission_mode) == (4, 9, 3, 1)
    back = enc.decode(bytearray(mission_item_reached_msg(5).pack(enc)))
    assert (back.get_type(), back.seq) == ("MISSION_ITEM_REACHED", 5)


def test_current_msg_total_excludes_stored_home(rig):
    svc, rec = rig
    assert svc.current_msg().total == 65535  # no mission
    upload(svc, rec, good_mission())
    svc.mission_state, svc.mission_mode = mv.MISSION_STATE_ACTIVE, 1
    cur = svc.current_msg()
    assert (cur.seq, cur.total, cur.mission_state, cur.mission_mode) == (1, 6, 3, 1)
    upload(svc, rec, [item(0, m.NAV_TAKEOFF), item(1)])  # MAVSDK style: no home
    assert svc.current_msg().total == 2


def test_guided_goto_and_change_alt_call_back_and_ack_their_result():
    rec, calls = Rec(), []

    def goto(it, src):
        calls.append(("goto", it, src))
        return mv.MAV_MISSION_ACCEPTED

    def alt(it, src):
        calls.append(("alt", it, src))
        return mv.MAV_MISSION_DENIED

    svc = MissionService(m.Mission(), rec, on_guided_goto=goto, on_change_alt=alt)
    svc.handle_MISSION_COUNT(count_msg(2), GCS)  # an upload in progress is not disturbed
    svc.handle_MISSION_ITEM_INT(item(0, x=HOME_X + 5, z=30.0, current=2), GCS)
    svc.handle_MISSION_ITEM_INT(item(0, z=40.0, current=3), GCS)
    svc.handle_MISSION_ITEM(item(0, x=NAN, current=2, legacy=True), GCS)  # rejected first
    svc.handle_MISSION_ITEM_INT(item(0, m.DO_JUMP, current=2), GCS)
    assert [(c[0], c[1].x, c[1].z) for c in calls] == [("goto", HOME_X + 5, 30.0),
                                                       ("alt", HOME_X + 1000, 40.0)]
    assert rec.acks() == [mv.MAV_MISSION_ACCEPTED, mv.MAV_MISSION_DENIED,
                          mv.MAV_MISSION_INVALID_PARAM5_X, mv.MAV_MISSION_UNSUPPORTED]
    assert svc.uploading
    bare = MissionService(m.Mission(), rec)
    bare.handle_MISSION_ITEM_INT(item(0, current=2), GCS)
    assert rec.acks()[-1] == mv.MAV_MISSION_UNSUPPORTED


def test_messages_for_another_system_are_ignored(rig):
    svc, rec = rig
    svc.handle_MISSION_COUNT(mv.MAVLink_mission_count_message(2, 1, 3, 0), GCS)
    svc.handle_MISSION_REQUEST_LIST(mv.MAVLink_mission_request_list_message(7, 1, 0), GCS)
    assert rec.sent == []
    svc.handle_MISSION_REQUEST_LIST(mv.MAVLink_mission_request_list_message(0, 0, 0), GCS)
    assert rec.of("MISSION_COUNT")[0].count == 0  # target 0 = broadcast


def test_subscribe_registers_every_handler_and_params_shared():
    class Router:
        def __init__(self):
            self.subs = {}

        def subscribe(self, mtype, fn):
            self.subs[mtype] = fn

    store = ParamStore()
    svc = MissionService(m.Mission(), Rec(), params=store)
    router = Router()
    svc.subscribe(router)
    assert set(router.subs) == {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                                "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
                                "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL",
                                "MISSION_SET_CURRENT"}
    assert store["MIS_RETRY_S"] == 1.5 and store["MIS_RETRIES"] == 10


def test_bad_construction_and_time_going_backwards():
    with pytest.raises(TypeError, match="send"):
        MissionService(m.Mission(), None)
    svc = MissionService(m.Mission(), Rec())
    svc.tick(2_000_000)
    with pytest.raises(ValueError, match="backwards"):
        svc.tick(1_000_000)
