"""SpinWait: bounded polling before a blocking receive on the simulator socket."""

import socket
import threading

import pytest

from mavpilot.mavlink.spin_wait import PROBE_EVERY, SpinWait


@pytest.fixture
def pair():
    a, b = socket.socketpair()
    yield a, b
    a.close()
    b.close()


def test_data_already_there_is_taken_by_polling(pair):
    a, b = pair
    w = SpinWait(50)
    b.sendall(b"frame")
    assert w.recv(a) == b"frame"
    assert (w.spun, w.blocked, w.budget) == (1, 0, 50)


def test_a_wait_longer_than_the_budget_blocks_and_halves_it(pair):
    a, b = pair
    w = SpinWait(64)
    # No data during the 64 polls (~64 us): the receive falls through to the blocking one.
    sender = threading.Timer(0.05, b.sendall, args=(b"late",))
    sender.start()
    assert w.recv(a) == b"late"
    sender.join()
    assert (w.spun, w.blocked, w.budget) == (0, 1, 32)


def test_budget_shrinks_to_a_floor_and_a_probe_or_success_restores_it(pair):
    a, b = pair
    w = SpinWait(1000)
    for _ in range(10):  # each wait finds data only when it blocks: the budget shrinks to its floor
        threading.Timer(0.02, b.sendall, args=(b"x",)).start()
        assert w.recv(a) == b"x"
    assert 0 < w.budget < 1000
    b.sendall(b"ready")
    assert w.recv(a) == b"ready"  # covered by the (small) budget: back to the full one
    assert w.budget == 1000
    assert PROBE_EVERY > 11  # the shrinking above ran without a full-budget probe in between


def test_zero_budget_blocks_at_once_and_end_of_stream_is_empty(pair):
    a, b = pair
    w = SpinWait(0)
    b.sendall(b"y")
    assert w.recv(a) == b"y"
    assert (w.spun, w.blocked) == (0, 0)
    b.close()
    assert SpinWait(10).recv(a) == b""


def test_negative_budget_is_refused():
    with pytest.raises(ValueError, match="max_spins must be >= 0"):
        SpinWait(-1)
