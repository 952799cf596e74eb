"""Tlog round trip through mavutil and pymavlink's mavlogdump, flush budgets, SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import TLOG_EPOCH_US, Router, TlogWriter, open_link

mavutil.set_dialect("ardupilotmega")


class SimClock:
    def __init__(self):
        self.t_us = 0

    def __call__(self):
        return self.t_us


def read_tlog(path):
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    log.close()
    return out


def test_round_trip_of_sent_and_received_traffic(tmp_path):
    path = tmp_path / "flight.tlog"
    router = Router()
    tlog = TlogWriter(path, router.now_us)
    link = open_link("udpin:127.0.0.1:0", tlog=tlog)
    router.add_link(router_link := link)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{link.local_address[1]}", source_system=255)
    try:
        gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
        for _ in range(2000):
            if router.poll(1_500_000):
                break
            time.sleep(0.001)
        router.poll(2_000_004)
        router.send(mavlink2.MAVLink_attitude_message(2000, 0.1, -0.2, 3.0, 0.0, 0.0, 0.5))
        router.poll(3_000_000)
        router.send(mavlink2.MAVLink_statustext_message(4, b"hello tlog"))
    finally:
        gcs.close(); router.close(); tlog.close()
    assert router_link.stats.rx_msgs == 1 and tlog.n_records == 3

    msgs = read_tlog(path)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "ATTITUDE", "STATUSTEXT"]
    assert [(m.get_srcSystem(), m.get_srcComponent()) for m in msgs] == [(255, 0), (1, 1), (1, 1)]
    assert msgs[1].roll == pytest.approx(0.1) and msgs[1].yaw == pytest.approx(3.0)
    assert msgs[2].text == "hello tlog"
    # Timestamps: epoch + sim time, low two bits = link channel (0 here).
    stamps_us = [round(m._timestamp * 1e6) for m in msgs]
    assert stamps_us == [TLOG_EPOCH_US + 1_500_000, TLOG_EPOCH_US + 2_000_004, TLOG_EPOCH_US + 3_000_000]

    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--format", "json",
                           str(path)], capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    import json
    rows = [json.loads(line) for line in dump.stdout.splitlines() if line.startswith("{")]
    assert [r["meta"]["type"] for r in rows] == ["HEARTBEAT", "ATTITUDE", "STATUSTEXT"]
    assert rows[1]["data"]["pitch"] == pytest.approx(-0.2)
    assert rows[0]["meta"]["timestamp"] == pytest.approx((TLOG_EPOCH_US + 1_500_000) * 1e-6)


def test_flush_on_one_second_of_sim_time_or_message_budget(tmp_path):
    clock = SimClock()
    path = tmp_path / "budget.tlog"
    tlog = TlogWriter(path, clock, flush_every_msgs=10)
    mav = mavlink2.MAVLink(None, 1, 1)
    frame = mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(mav)
    rec = 8 + len(frame)
    for _ in range(3):
        tlog.write(frame)
    assert os.path.getsize(path) == 0  # still in the process's buffer
    clock.t_us = 999_999
    tlog.write(frame)
    assert os.path.getsize(path) == 0  # less than 1 s of sim time since the last flush
    clock.t_us = 1_000_000
    tlog.write(frame)
    assert os.path.getsize(path) == 5 * rec  # a second of sim time: flushed
    for _ in range(10):
        tlog.write(frame)
    assert os.path.getsize(path) == 15 * rec  # the 10-message budget flushed too
    tlog.close()
    tlog.write(frame)  # after close: ignored, not an exception
    assert os.path.getsize(path) == 15 * rec


_KILLED_WRITER = r"""
import os, signal, sys
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from mavpilot.mavlink.tlog import TlogWriter
t = [0]
tlog = TlogWriter(sys.argv[1], lambda: t[0])
mav = mavlink2.MAVLink(None, 1, 1)
for i in range(1000):  # 10 s of sim time at 100 Hz
    t[0] = i * 10_000
    tlog.write(mavlink2.MAVLink_system_time_message(0, t[0] // 1000).pack(mav))
    mav.seq = (mav.seq + 1) & 0xFF
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_sigkill_loses_at_most_one_second_of_sim_time(tmp_path):
    path = tmp_path / "killed.tlog"
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(path)], timeout=60)
    assert proc.returncode == -signal.SIGKILL
    msgs = read_tlog(path)
    assert msgs, "nothing survived the kill"
    last_ms = msgs[-1].time_boot_ms
    assert 9_990 - last_ms <= 1_000  # the last flushed record is within 1 s of the end
    assert [m.time_boot_ms for m in msgs] == [10 * i for i in range(len(msgs))]  # no torn record
