"""MAVLink 2 signing per link: key files, accept/reject/replay with real clients."""

from __future__ import annotations

import hashlib
import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import SigningConfig, SigningError, load_key, open_link
from mavpilot.mavlink.signing import make_mav, LinkSigning

mavutil.set_dialect("ardupilotmega")

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def poll_until(link, pred, n=2000):
    got = []
    for _ in range(n):
        got += link.poll()
        if pred(got):
            return got
        time.sleep(0.001)
    raise AssertionError(f"not reached; stats {link.stats}")


# ---- key files -------------------------------------------------------------
@pytest.mark.parametrize("content, expected", [
    (KEY, KEY),  # raw 32 bytes
    (KEY.hex().encode() + b"\n", KEY),  # hex text, newline ignored
    (KEY.hex().upper().encode(), KEY),
    (b"  correct horse battery staple\n", hashlib.sha256(b"correct horse battery staple").digest()),
])
def test_key_file_forms(tmp_path, content, expected):
    path = tmp_path / "key"
    path.write_bytes(content)
    assert load_key(path) == expected


@pytest.mark.parametrize("content, words", [
    (b"", "empty"),
    (b"\n \n", "empty"),
    (b"\xff\xfe\x00" * 5, "binary"),  # 15 bytes of binary: neither raw key nor text
])
def test_bad_key_files_name_the_problem(tmp_path, content, words):
    path = tmp_path / "key"
    path.write_bytes(content)
    with pytest.raises(SigningError, match=words):
        load_key(path)


def test_missing_key_file_and_bad_config():
    with pytest.raises(SigningError, match="cannot read"):
        load_key("/nonexistent/key")
    with pytest.raises(SigningError, match="32 bytes"):
        SigningConfig(key=b"short")
    with pytest.raises(SigningError, match="link_id"):
        SigningConfig(key=KEY, link_id=300)


# ---- on the wire -----------------------------------------------------------
@pytest.fixture
def signed_link():
    link = open_link("udpin:127.0.0.1:0", signing=SigningConfig(key=KEY, link_id=3))
    yield link, link.local_address[1]
    link.close()


def client(port, key, sysid):
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    return c


def test_right_key_accepted_and_replies_signed(signed_link):
    link, port = signed_link
    good = client(port, KEY, 200)
    try:
        good.mav.heartbeat_send(6, 8, 0, 0, 0)
        got = poll_until(link, lambda g: g)
        assert got[0][1].get_srcSystem() == 200 and got[0][1].get_signed()
        link.send(mavlink2.MAVLink_statustext_message(6, b"signed reply"), peer=got[0][0])
        m = good.recv_match(type="STATUSTEXT", blocking=True, timeout=2)
        assert m is not None and m.text == "signed reply"
        assert m.get_signed() and m.get_link_id() == 3  # the client verified our signature
    finally:
        good.close()


def test_unsigned_and_wrong_key_rejected_and_counted(signed_link):
    link, port = signed_link
    bad, plain, good = client(port, OTHER_KEY, 201), client(port, None, 202), client(port, KEY, 203)
    try:
        for _ in range(3):
            bad.mav.heartbeat_send(6, 8, 0, 0, 0)
            plain.mav.heartbeat_send(6, 8, 0, 0, 0)
        good.mav.heartbeat_send(6, 8, 0, 0, 0)  # sent last: once seen, the rest has arrived
        got = poll_until(link, lambda g: g)
        assert [m.get_srcSystem() for _, m in got] == [203]
        assert link.stats.rx_signing_rejected == 6 and link.stats.rx_msgs == 1
        # Rejected senders never become peers, so they get nothing back.
        assert link.peers() == [got[0][0]]
    finally:
        bad.close(); plain.close(); good.close()


def test_replay_rejected_even_from_another_port(signed_link):
    link, port = signed_link
    attacker = mavlink2.MAVLink(None, 200, 190)
    attacker.signing = LinkSigning(SigningConfig(key=KEY, link_id=1)).state
    frame = mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(attacker)
    s1 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s2 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s1.sendto(frame, ("127.0.0.1", port))
        got = poll_until(link, lambda g: g)
        assert got[0][1].get_type() == "COMMAND_LONG"
        s1.sendto(frame, ("127.0.0.1", port))  # same port
        s2.sendto(frame, ("127.0.0.1", port))  # another port (new parser, shared state)
        poll_until(link, lambda g: link.stats.rx_signing_rejected == 2)
        assert link.stats.rx_msgs == 1
    finally:
        s1.close(); s2.close()


def test_forged_future_timestamp_does_not_lock_out_the_real_sender(signed_link):
    link, port = signed_link
    real = mavlink2.MAVLink(None, 200, 190)
    real.signing = LinkSigning(SigningConfig(key=KEY, link_id=1)).state
    forger = mavlink2.MAVLink(None, 200, 190)
    forger.signing = LinkSigning(SigningConfig(key=OTHER_KEY, link_id=1,
                                               initial_timestamp_10us=2**47)).state
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        s.sendto(hb.pack(forger), ("127.0.0.1", port))  # same stream key, far future
        s.sendto(hb.pack(real), ("127.0.0.1", port))
        got = poll_until(link, lambda g: g)
        assert len(got) == 1 and link.stats.rx_signing_rejected == 1
    finally:
        s.close()


def test_allow_unsigned_list_and_sim_time_follow():
    cfg = SigningConfig(key=KEY, allow_unsigned_msgids=frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS}),
                        initial_timestamp_10us=1000, follow_sim_time=True)
    link = open_link("udpin:127.0.0.1:0", signing=cfg)
    port = link.local_address[1]
    radio = mavlink2.MAVLink(None, 51, 68)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.sendto(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(radio), ("127.0.0.1", port))
        s.sendto(mavlink2.MAVLink_radio_status_message(200, 190, 0, 0, 50, 0, 0).pack(radio),
                 ("127.0.0.1", port))
        got = poll_until(link, lambda g: g)
        assert [m.get_type() for _, m in got] == ["RADIO_STATUS"]
        assert link.stats.rx_signing_rejected == 1
        assert link.signing.timestamp_10us == 1000
        link.advance_time(5_000_000)  # 5 s of sim time = 500000 x 10 us
        assert link.signing.timestamp_10us == 501_000
        link.advance_time(1_000_000)  # never goes back
        assert link.signing.timestamp_10us == 501_000
    finally:
        s.close(); link.close()


def test_default_timestamp_starts_from_wall_clock_and_ignores_sim_time():
    sig = LinkSigning(SigningConfig(key=KEY))
    start = sig.timestamp_10us
    assert start > (2024 - 2015) * 365 * 86400 * 100_000  # plausibly "now" since 2015
    sig.advance(10**12)
    assert sig.timestamp_10us == start
    mav = make_mav(1, 1, sig)
    mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(mav)
    assert sig.timestamp_10us == start + 1  # +1 per signed packet: monotone without a clock
