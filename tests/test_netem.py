"""The UDP impairment proxy on loopback: loss rate, latency floor, both directions, bounds."""

from __future__ import annotations

import socket
import time

import pytest

from mavpilot.netem import TO_CLIENT, TO_SENDER, UdpImpairment


def _sock(timeout_s: float = 0.05) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(timeout_s)
    return s


def _drain(sock: socket.socket, until: float) -> list[tuple[bytes, float, tuple]]:
    got = []
    while time.monotonic() < until:
        try:
            data, addr = sock.recvfrom(65535)
        except socket.timeout:
            continue
        got.append((data, time.monotonic(), addr))
    return got


def _run(loss: float, latency_s: float, n: int, seed: int, **kw):
    sender, client = _sock(), _sock()
    proxy = UdpImpairment(("127.0.0.1", 0), client.getsockname(), loss=loss, latency_s=latency_s,
                          seed=seed, duration_s=30, **kw).start()
    sent_at = {}
    try:
        for k in range(n):
            sent_at[k] = time.monotonic()
            sender.sendto(k.to_bytes(4, "little"), proxy.listen_address)
            if k % 50 == 49:
                time.sleep(0.002)  # stay under the loopback socket buffers
        got = _drain(client, time.monotonic() + latency_s + 0.5)
    finally:
        proxy.stop()
        sender.close()
        client.close()
    return proxy, [(int.from_bytes(d, "little"), t, a) for d, t, a in got], sent_at


def test_loss_rate_is_seeded_and_near_the_setting():
    proxy, got, _ = _run(0.3, 0.0, 2000, seed=7)
    st = proxy.stats[TO_CLIENT]
    assert st.received == 2000 and st.dropped_loss + st.delivered == 2000
    assert 0.26 < st.dropped_loss / 2000 < 0.34
    again, got2, _ = _run(0.3, 0.0, 2000, seed=7)
    assert [k for k, _, _ in got] == [k for k, _, _ in got2], "same seed, same datagrams lost"
    other, got3, _ = _run(0.3, 0.0, 2000, seed=8)
    assert [k for k, _, _ in got3] != [k for k, _, _ in got]


def test_latency_is_a_floor_and_order_is_kept_without_jitter():
    proxy, got, sent_at = _run(0.0, 0.2, 100, seed=1)
    assert [k for k, _, _ in got] == list(range(100))
    # sent_at is stamped after sendto() returns, when the proxy may already hold the
    # datagram: allow that stamping offset (1 ms), not a shorter delay.
    assert min(t - sent_at[k] for k, t, _ in got) >= 0.2 - 1e-3


def test_client_replies_reach_the_sender_from_the_listen_port():
    sender, client = _sock(0.5), _sock(0.5)
    with UdpImpairment(("127.0.0.1", 0), client.getsockname(), loss=0.0, latency_s=0.01,
                       seed=1, duration_s=10) as proxy:
        listen = proxy.listen_address
        sender.sendto(b"hello", listen)
        data, via = client.recvfrom(100)
        client.sendto(b"reply", via)
        back, frm = sender.recvfrom(100)
    me = sender.getsockname()
    sender.close()
    client.close()
    assert (data, back) == (b"hello", b"reply")
    assert frm == listen and proxy.sender == me
    assert proxy.stats[TO_SENDER].delivered == 1


def test_queue_is_bounded_and_the_proxy_stops_by_itself():
    sender, client = _sock(), _sock()
    proxy = UdpImpairment(("127.0.0.1", 0), client.getsockname(), loss=0.0, latency_s=5.0,
                          seed=1, duration_s=0.5, max_queue=10).start()
    for k in range(50):
        sender.sendto(bytes(4), proxy.listen_address)
    proxy._thread.join(5.0)
    assert not proxy.running, "the proxy must stop after duration_s"
    st = proxy.stats[TO_CLIENT]
    assert st.received == 50 and st.dropped_queue == 40 and st.delivered == 0
    proxy.stop()
    sender.close()
    client.close()


@pytest.mark.parametrize("kw, what", [(dict(loss=1.5), "loss"), (dict(latency_s=-1), "latency_s"),
                                      (dict(jitter_s=float("nan")), "jitter_s"),
                                      (dict(duration_s=0), "duration_s"), (dict(max_queue=0), "max_queue")])
def test_bad_settings_are_named(kw, what):
    with pytest.raises(ValueError, match=what):
        UdpImpairment(("127.0.0.1", 0), ("127.0.0.1", 9), **kw)
