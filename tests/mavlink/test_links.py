"""Links over real loopback sockets and a real pty pair, against pymavlink clients."""

from __future__ import annotations

import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.links import parse_address, open_link, Address

mavutil.set_dialect("ardupilotmega")


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hb(mav_type=mavlink2.MAV_TYPE_GCS, custom_mode=0):
    return mavlink2.MAVLink_heartbeat_message(mav_type, mavlink2.MAV_AUTOPILOT_INVALID, 0,
                                              custom_mode, 0, 3)


def statustext(text: str):
    return mavlink2.MAVLink_statustext_message(6, text.encode())


def poll_until(link, pred, n=2000, max_bytes=8192):
    """Poll (with tiny sleeps) until pred(collected) holds; return collected pairs."""
    got = []
    for _ in range(n):
        got += link.poll(max_bytes)
        if pred(got):
            return got
        time.sleep(0.001)
    raise AssertionError(f"condition not reached on {link.name}; got {[m.get_type() for _, m in got]}")


def client_recv(conn, mtype, timeout=2.0):
    msg = conn.recv_match(type=mtype, blocking=True, timeout=timeout)
    assert msg is not None, f"client {conn.address} got no {mtype}"
    return msg


# ---- addresses -------------------------------------------------------------
@pytest.mark.parametrize("text, expected", [
    ("127.0.0.1:14550", Address("udpout", "127.0.0.1", 14550)),  # bare = send to
    ("udpout:localhost:14550", Address("udpout", "localhost", 14550)),
    ("udpin:0.0.0.0:14540", Address("udpin", "0.0.0.0", 14540)),
    ("udp:0.0.0.0:14540", Address("udpin", "0.0.0.0", 14540)),  # mavutil: udp = listen
    ("udpin://0.0.0.0:14540", Address("udpin", "0.0.0.0", 14540)),  # MAVSDK spelling
    ("tcp:127.0.0.1:5760", Address("tcp", "127.0.0.1", 5760)),
    ("tcpin:0.0.0.0:5760", Address("tcpin", "0.0.0.0", 5760)),
    ("serial:/dev/ttyUSB0:921600", Address("serial", "/dev/ttyUSB0", 921600)),
    ("/dev/ttyACM0:57600", Address("serial", "/dev/ttyACM0", 57600)),
])
def test_parse_address_accepts_mavproxy_syntax(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize("text, words", [
    ("", "non-empty"),
    ("bogus:1.2.3.4:5", "unknown scheme"),
    ("udpin:14550", "expected udpin:HOST:PORT"),
    ("serial:/dev/ttyUSB0", "DEVICE:BAUD"),
    ("tcp:127.0.0.1:http", "not an integer"),
    ("udpout:127.0.0.1:0", "out of range"),  # a target needs a real port
    ("tcp:127.0.0.1:70000", "out of range"),
    ("serial:/dev/ttyS0:-5", "baud rate must be"),
    ("serial:/dev/ttyS0:99999999", "baud rate must be"),
    ("tcp::5760", "expected tcp:HOST:PORT"),
])
def test_parse_address_rejects_with_reason(text, words):
    with pytest.raises(ValueError, match=words):
        parse_address(text)


def test_unresolvable_host_is_value_error():
    with pytest.raises(ValueError, match="cannot resolve"):
        open_link("udpout:no-such-host.invalid:14550")


# ---- UDP -------------------------------------------------------------------
def test_udpin_tracks_two_peers_and_answers_only_the_asker():
    port = free_port()
    link = open_link(f"udpin:127.0.0.1:{port}")
    a = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=200)
    b = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=201)
    try:
        a.mav.heartbeat_send(6, 8, 0, 0, 0)
        b.mav.heartbeat_send(6, 8, 0, 0, 0)
        got = poll_until(link, lambda g: len({p for p, _ in g}) == 2)
        by_sys = {m.get_srcSystem(): p for p, m in got}
        assert set(by_sys) == {200, 201} and len(link.peers()) == 2
        # Reply to a only, then broadcast a marker: b's first message must be the marker.
        assert link.send(statustext("for-a"), peer=by_sys[200]) == 1
        assert link.send(statustext("marker")) == 2
        assert client_recv(a, "STATUSTEXT").text == "for-a"
        assert client_recv(a, "STATUSTEXT").text == "marker"
        assert client_recv(b, "STATUSTEXT").text == "marker"
        assert link.stats.rx_msgs == 2 and link.stats.tx_msgs == 2 and link.stats.tx_bytes > 0
    finally:
        a.close(); b.close(); link.close()


def test_udpout_sends_to_target_and_hears_replies():
    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    link = open_link(f"127.0.0.1:{port}", source_system=1, source_component=1)
    try:
        assert link.peers() == [("127.0.0.1", port)]  # known before it speaks
        link.send(hb(mavlink2.MAV_TYPE_HELICOPTER))
        m = client_recv(gcs, "HEARTBEAT")
        assert (m.get_srcSystem(), m.type) == (1, mavlink2.MAV_TYPE_HELICOPTER)
        assert m.get_header().incompat_flags == 0 and m.get_msgbuf()[0] == 0xFD  # MAVLink 2
        gcs.mav.heartbeat_send(6, 8, 0, 0, 0)  # mavutil udpin answers the last sender
        got = poll_until(link, lambda g: len(g) == 1)
        assert got[0][0] == ("127.0.0.1", port) and got[0][1].get_srcSystem() == 255
    finally:
        gcs.close(); link.close()


def test_udp_batch_coalesces_a_tick_into_datagrams_a_mavutil_gcs_reads():
    port = free_port()
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind(("127.0.0.1", port))
    raw.settimeout(2.0)
    link = open_link(f"127.0.0.1:{port}")
    try:
        with link.batch():
            with link.batch():  # nested: held until the outer block ends
                link.send(statustext("first"))
            raw.settimeout(0.05)
            with pytest.raises(TimeoutError):
                raw.recv(65536)  # nothing left the link yet
            for i in range(40):  # 40 x 55 bytes: more than one DATAGRAM_MAX, sent as each fills
                link.send(statustext(f"m{i:02d}" + "x" * 40))
        raw.settimeout(2.0)
        parser = mavlink2.MAVLink(None)
        texts, sizes = [], []
        while len(texts) < 41:
            d = raw.recv(65536)
            sizes.append(len(d))
            texts += [m.text for m in parser.parse_buffer(d) or []]
        assert texts == ["first"] + [f"m{i:02d}" + "x" * 40 for i in range(40)]  # order kept, nothing lost
        assert 2 <= len(sizes) <= 3 and max(sizes) <= link.DATAGRAM_MAX
        assert link.stats.tx_msgs == 41 and link.stats.tx_dropped == 0
        link.send(statustext("now"))  # outside a batch: sent at once
        assert mavlink2.MAVLink(None).parse_buffer(raw.recv(65536))[0].text == "now"
    finally:
        raw.close(); link.close()
    # pymavlink's mavutil (MAVProxy's reader) takes every frame of a coalesced datagram
    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    link = open_link(f"127.0.0.1:{port}")
    try:
        with link.batch():
            for i in range(5):
                link.send(statustext(f"g{i}"))
        assert [client_recv(gcs, "STATUSTEXT").text for _ in range(5)] == [f"g{i}" for i in range(5)]
    finally:
        gcs.close(); link.close()


def test_tcp_batch_is_one_write_and_bounded_by_the_tx_buffer():
    link = open_link("tcpin:127.0.0.1:0", max_tx_buffer=500)
    port = link.local_address[1]
    a = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=200)
    try:
        poll_until(link, lambda g: len(link.peers()) == 1)
        with link.batch():
            sent = [link.send(statustext(f"t{i:02d}" + "y" * 40)) for i in range(12)]  # 12 x 55 B > 500 B
        assert sent[:8] == [1] * 8 and sent[-1] == 0 and link.stats.tx_dropped >= 1
        got = [client_recv(a, "STATUSTEXT").text for _ in range(sent.count(1))]
        assert got == [f"t{i:02d}" + "y" * 40 for i in range(sent.count(1))]
    finally:
        a.close(); link.close()


def test_flood_of_garbage_and_bad_crc_is_bounded_per_poll_and_counted():
    link = open_link("udpin:127.0.0.1:0")
    port = link.local_address[1]
    rng = np.random.default_rng(np.random.SeedSequence(1234))
    packer = mavlink2.MAVLink(None, 250, 1)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    try:
        n_bad_crc, datagram, max_bytes = 50, 400, 1024
        polls, good = 0, []

        def drain():
            nonlocal polls
            for _ in range(2000):
                before = link.stats.rx_bytes
                got = link.poll(max_bytes)
                polls += 1
                # Budget plus at most one datagram that straddles it.
                assert link.stats.rx_bytes - before <= max_bytes + datagram
                good.extend(m for _, m in got if m.get_type() == "HEARTBEAT" and m.custom_mode == 77)
                if link.stats.rx_bytes == before:
                    return

        # 80 kB of random bytes in 400-byte datagrams, in rounds the socket buffer holds.
        for _ in range(10):
            for _ in range(20):
                raw.sendto(rng.integers(0, 256, datagram, dtype=np.uint8).tobytes(), ("127.0.0.1", port))
            time.sleep(0.005)
            drain()
        for i in range(n_bad_crc):
            frame = bytearray(hb().pack(packer))
            frame[-1] ^= 0x5A  # corrupt the CRC
            raw.sendto(bytes(frame), ("127.0.0.1", port))
        raw.sendto(hb(custom_mode=77).pack(packer), ("127.0.0.1", port))
        for _ in range(200):
            drain()
            if good:
                break
            time.sleep(0.001)
        assert link.stats.rx_bytes == 200 * datagram + (n_bad_crc + 1) * 21
        assert len(good) == 1
        assert polls >= (200 * datagram) // (max_bytes + datagram)  # it really took many polls
        assert link.stats.rx_bad >= n_bad_crc  # every bad frame (and garbage run) counted
        # Random-byte frames that happen to pass the CRC would be "valid": essentially none.
        assert link.stats.rx_msgs <= 2
    finally:
        raw.close(); link.close()


# ---- TCP -------------------------------------------------------------------
def test_tcpin_two_clients_answers_asker_and_survives_a_disconnect():
    link = open_link("tcpin:127.0.0.1:0")
    port = link.local_address[1]
    a = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=200)
    b = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=201)
    try:
        poll_until(link, lambda g: len(link.peers()) == 2)
        a.mav.heartbeat_send(6, 8, 0, 0, 0)
        b.mav.heartbeat_send(6, 8, 0, 0, 0)
        got = poll_until(link, lambda g: len(g) == 2)
        by_sys = {m.get_srcSystem(): p for p, m in got}
        assert set(by_sys) == {200, 201} and by_sys[200] != by_sys[201]
        link.send(statustext("for-b"), peer=by_sys[201])
        link.send(statustext("marker"))
        assert client_recv(b, "STATUSTEXT").text == "for-b"
        assert client_recv(a, "STATUSTEXT").text == "marker"
        assert client_recv(b, "STATUSTEXT").text == "marker"
        a.close()
        poll_until(link, lambda g: len(link.peers()) == 1)
        assert link.peers() == [by_sys[201]] and link.stats.disconnects == 1
        assert link.send(statustext("still")) == 1
        assert client_recv(b, "STATUSTEXT").text == "still"
    finally:
        b.close(); link.close()


def test_tcpin_interleaved_half_frames_keep_per_peer_parser_state():
    link = open_link("tcpin:127.0.0.1:0")
    port = link.local_address[1]
    sa = socket.create_connection(("127.0.0.1", port))
    sb = socket.create_connection(("127.0.0.1", port))
    try:
        poll_until(link, lambda g: len(link.peers()) == 2)
        fa = hb(custom_mode=1).pack(mavlink2.MAVLink(None, 200, 1))
        fb = hb(custom_mode=2).pack(mavlink2.MAVLink(None, 201, 1))
        sa.sendall(fa[:7])
        poll_until(link, lambda g: link.stats.rx_bytes == 7)
        sb.sendall(fb)
        got = poll_until(link, lambda g: len(g) == 1)
        sa.sendall(fa[7:])
        got += poll_until(link, lambda g: len(g) == 1)
        assert sorted(m.custom_mode for _, m in got) == [1, 2]
        assert link.stats.rx_bad == 0
    finally:
        sa.close(); sb.close(); link.close()


def test_tcpin_flood_is_bounded_exactly_per_poll():
    link = open_link("tcpin:127.0.0.1:0")
    port = link.local_address[1]
    s = socket.create_connection(("127.0.0.1", port))
    try:
        poll_until(link, lambda g: len(link.peers()) == 1)
        rng = np.random.default_rng(np.random.SeedSequence(99))
        s.sendall(rng.integers(0, 256, 100_000, dtype=np.uint8).tobytes())
        polls = 0
        while link.stats.rx_bytes < 100_000 and polls < 5000:
            before = link.stats.rx_bytes
            link.poll(2048)
            assert link.stats.rx_bytes - before <= 2048
            polls += 1
            if link.stats.rx_bytes == before:
                time.sleep(0.001)
        assert link.stats.rx_bytes == 100_000 and polls >= 49
        assert link.stats.rx_bad > 0
    finally:
        s.close(); link.close()


def test_tcp_client_reconnects_to_restarted_server():
    port = free_port(socket.SOCK_STREAM)
    server = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=255)
    link = open_link(f"tcp:127.0.0.1:{port}", max_backoff_polls=8)
    try:
        poll_until(link, lambda g: link.connected)
        link.send(hb(mavlink2.MAV_TYPE_HELICOPTER, custom_mode=1))
        assert client_recv(server, "HEARTBEAT").custom_mode == 1
        server.mav.heartbeat_send(6, 8, 0, 0, 0)
        poll_until(link, lambda g: len(g) == 1)
        server.close()
        poll_until(link, lambda g: not link.connected)
        assert link.peers() == [] and link.send(hb()) == 0  # dropped, not blocked
        for _ in range(20):  # nobody listening: attempts fail, back-off grows
            link.poll()
        assert link.stats.disconnects == 1 and not link.connected
        server = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=255)
        poll_until(link, lambda g: link.connected)
        assert link.stats.connects == 2
        link.send(hb(mavlink2.MAV_TYPE_HELICOPTER, custom_mode=2))
        assert client_recv(server, "HEARTBEAT").custom_mode == 2
    finally:
        server.close(); link.close()


# ---- serial over a pty pair -------------------------------------------------
class FakeBoard:
    """The far end of a pty pair, reachable through a symlink that can vanish."""

    def __init__(self, path):
        self.path = path
        self.mav = mavlink2.MAVLink(None, 42, 1)
        self.plug()

    def plug(self):
        self.master, self._slave = os.openpty()
        os.symlink(os.ttyname(self._slave), self.path)
        os.close(self._slave)  # the link opens the slave by path

    def unplug(self):
        os.unlink(self.path)
        os.close(self.master)

    def send(self, msg):
        os.write(self.master, msg.pack(self.mav))

    def recv(self, n=40):
        msgs = []
        for _ in range(n):
            try:
                msgs += self.mav.parse_buffer(os.read(self.master, 4096)) or []
            except BlockingIOError:
                pass
            if msgs:
                return msgs
            time.sleep(0.002)
        return msgs


def test_serial_pty_at_921600_survives_unplug_and_replug(tmp_path):
    board = FakeBoard(str(tmp_path / "ttyBOARD"))
    os.set_blocking(board.master, False)
    link = open_link(f"serial:{board.path}:921600", max_backoff_polls=4)
    try:
        assert link.connected and link.peers() == [board.path]
        board.send(hb(mavlink2.MAV_TYPE_HELICOPTER, custom_mode=3))
        got = poll_until(link, lambda g: len(g) == 1)
        assert got[0][1].custom_mode == 3 and got[0][0] == board.path
        link.send(statustext("hello board"))
        assert [m.text for m in board.recv()] == ["hello board"]

        board.unplug()  # fd errors (EIO) and the path disappears
        poll_until(link, lambda g: not link.connected)
        for _ in range(10):
            assert link.poll() == []
        assert link.send(statustext("lost")) == 0 and link.stats.disconnects == 1

        board.plug()
        os.set_blocking(board.master, False)
        poll_until(link, lambda g: link.connected)
        board.send(hb(mavlink2.MAV_TYPE_HELICOPTER, custom_mode=4))
        got = poll_until(link, lambda g: len(g) == 1)
        assert got[0][1].custom_mode == 4 and link.stats.connects == 2
        link.send(statustext("back"))
        assert [m.text for m in board.recv()] == ["back"]
    finally:
        link.close()
        try:
            board.unplug()
        except OSError:
            pass


def test_serial_missing_device_keeps_retrying(tmp_path):
    link = open_link(f"serial:{tmp_path / 'absent'}:115200", max_backoff_polls=2)
    try:
        assert not link.connected and link.send(statustext("x")) == 0
        for _ in range(9):
            assert link.poll() == []
        assert link.stats.errors >= 4 and link.stats.connects == 0  # tried, never blocked
    finally:
        link.close()


def test_udpin_port_clash_is_loud_and_peer_table_is_bounded():
    link = open_link("udpin:127.0.0.1:0", max_peers=3)
    port = link.local_address[1]
    with pytest.raises(OSError, match=f"udpin:127.0.0.1:{port}"):
        open_link(f"udpin:127.0.0.1:{port}")
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(6)]
    try:
        socks[0].sendto(b"\x00garbage", ("127.0.0.1", port))  # garbage: never a send target
        poll_until(link, lambda g: link.stats.rx_bytes > 0)
        assert link.peers() == []
        for i, s in enumerate(socks[1:]):
            s.sendto(hb(custom_mode=i).pack(mavlink2.MAVLink(None, 100 + i, 1)), ("127.0.0.1", port))
        poll_until(link, lambda g: len(g) == 5)
        kept = {p[1] for p in link.peers()}
        assert len(kept) == 3  # least recently heard forgotten first
        assert kept == {s.getsockname()[1] for s in socks[3:]}
    finally:
        for s in socks:
            s.close()
        link.close()
