"""Router: dispatch, filtering, reply-to-asker and GCS presence, over real UDP."""

from __future__ import annotations

import os
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import Router, Source, open_link

mavutil.set_dialect("ardupilotmega")


def statustext(text):
    return mavlink2.MAVLink_statustext_message(6, text.encode())


def pump(router, pred, t_us=0, n=2000):
    for _ in range(n):
        router.poll(t_us)
        if pred():
            return
        time.sleep(0.001)
    raise AssertionError("router condition not reached")


@pytest.fixture
def setup():
    router = Router(1, 1, raise_callback_errors=True)
    link = open_link("udpin:127.0.0.1:0")
    lid = router.add_link(link)
    port = link.local_address[1]
    clients = [mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=s,
                                          source_component=190) for s in (200, 201)]
    yield router, lid, clients
    for c in clients:
        c.close()
    router.close()


def test_dispatch_by_type_and_reply_goes_only_to_the_asker(setup):
    router, lid, (a, b) = setup
    got: list[tuple[str, Source]] = []
    everything: list[str] = []
    router.subscribe("PARAM_REQUEST_LIST", lambda m, s: got.append((m.get_type(), s)))
    router.subscribe_all(lambda m, s: everything.append(m.get_type()))
    # b speaks first so it is a known peer that would get a broadcast.
    b.mav.heartbeat_send(6, 8, 0, 0, 0)
    a.mav.param_request_list_send(1, 1)
    pump(router, lambda: len(got) == 1 and len(everything) == 2)
    src = got[0][1]
    assert (src.link_id, src.sysid, src.compid) == (lid, 200, 190)
    assert sorted(everything) == ["HEARTBEAT", "PARAM_REQUEST_LIST"]
    with pytest.raises(AttributeError):  # frozen
        src.sysid = 5
    assert router.send(statustext("answer"), to=src) == 1
    assert router.send(statustext("all")) == 2
    assert a.recv_match(type="STATUSTEXT", blocking=True, timeout=2).text == "answer"
    assert b.recv_match(type="STATUSTEXT", blocking=True, timeout=2).text == "all"


def test_echoes_and_other_targets_are_not_dispatched(setup):
    router, lid, (a, _b) = setup
    seen = []
    router.subscribe_all(lambda m, s: seen.append((m.get_type(), getattr(m, "target_system", None))))
    echo = mavutil.mavlink_connection("udpout:" + a.address, source_system=1, source_component=1)
    try:
        echo.mav.heartbeat_send(2, 3, 0, 0, 0)  # looks like ourselves: dropped
        a.mav.param_request_list_send(7, 1)  # for system 7: dropped
        a.mav.param_request_list_send(0, 0)  # broadcast: dispatched
        a.mav.param_request_list_send(1, 0)  # for us, any component: dispatched
        pump(router, lambda: router.rx_echo + router.rx_not_for_us + len(seen) == 4)
        assert seen == [("PARAM_REQUEST_LIST", 0), ("PARAM_REQUEST_LIST", 1)]
        assert (router.rx_echo, router.rx_not_for_us, router.rx_dispatched) == (1, 1, 2)
    finally:
        echo.close()


def test_gcs_heartbeat_tracking_in_sim_time(setup):
    router, lid, (a, b) = setup
    assert not router.gcs_heartbeat_seen(lid) and router.last_gcs_heartbeat_us() is None
    b.mav.heartbeat_send(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0)  # a companion
    pump(router, lambda: len(router.systems(lid)) == 1, t_us=1_000_000)
    assert not router.gcs_heartbeat_seen(lid)  # not a ground station
    a.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, 8, 0, 0, 0)
    pump(router, lambda: router.gcs_heartbeat_seen(lid), t_us=2_500_000)
    assert router.last_gcs_heartbeat_us(lid) == 2_500_000 == router.last_gcs_heartbeat_us()
    a.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, 8, 0, 0, 0)
    pump(router, lambda: router.last_gcs_heartbeat_us(lid) == 7_000_000, t_us=7_000_000)
    seen = {s.sysid: s for s in router.systems(lid)}
    assert seen[200].heartbeats == 2 and seen[200].mav_type == mavlink2.MAV_TYPE_GCS
    assert seen[201].last_heartbeat_us == 1_000_000
    assert router.now_us() == 7_000_000


def test_broadcast_skips_non_gcs_links_and_send_link_targets_one():
    router = Router()
    gcs = open_link("udpin:127.0.0.1:0")
    sim = open_link("udpin:127.0.0.1:0")
    gid, sid = router.add_link(gcs), router.add_link(sim, gcs=False)
    g = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs.local_address[1]}")
    s = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sim.local_address[1]}")
    try:
        g.mav.heartbeat_send(6, 8, 0, 0, 0)
        s.mav.heartbeat_send(6, 8, 0, 0, 0)
        pump(router, lambda: gcs.peers() and sim.peers())
        assert router.send(statustext("gcs only")) == 1
        assert router.send_link(sid, statustext("sim only")) == 1
        assert g.recv_match(type="STATUSTEXT", blocking=True, timeout=2).text == "gcs only"
        assert s.recv_match(type="STATUSTEXT", blocking=True, timeout=2).text == "sim only"
        assert router.send(statustext("x"), to=Source(99, None, 1, 1)) == 0  # unknown link
        assert (gcs.tlog_channel, sim.tlog_channel) == (gid & 3, sid & 3)
    finally:
        g.close(); s.close(); router.close()


def test_handler_errors_are_counted_and_do_not_stop_dispatch(setup):
    router, _lid, (a, _b) = setup
    router.raise_callback_errors = False
    ok = []

    def broken(m, s):
        raise RuntimeError("bad handler")

    router.subscribe("HEARTBEAT", broken)
    router.subscribe("HEARTBEAT", lambda m, s: ok.append(m))
    a.mav.heartbeat_send(6, 8, 0, 0, 0)
    pump(router, lambda: ok)
    assert router.callback_errors == 1 and len(ok) == 1


def test_subscribe_rejects_unknown_types():
    router = Router()
    with pytest.raises(ValueError, match="unknown MAVLink message type"):
        router.subscribe("HEARTBEET", lambda m, s: None)
    with pytest.raises(ValueError, match="upper-case"):
        router.subscribe("heartbeat", lambda m, s: None)


def test_heartbeat_round_trip_over_udp_loopback(setup):
    # Functional check of the reply path at volume; the cost is reported, not asserted.
    router, _lid, (a, _b) = setup
    router.subscribe("HEARTBEAT", lambda m, s: router.send(
        mavlink2.MAVLink_heartbeat_message(2, 3, 0, m.custom_mode, 0, 3), to=s))
    n, times = 200, []
    for i in range(n):
        t0 = time.perf_counter()
        a.mav.heartbeat_send(6, 8, 0, i, 0)
        for _ in range(100000):
            if router.poll(0):
                break
        m = a.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        times.append(time.perf_counter() - t0)
        assert m is not None and m.custom_mode == i and m.get_srcSystem() == 1
    times.sort()
    print(f"HEARTBEAT round trip median {times[n // 2] * 1e6:.0f} us")
