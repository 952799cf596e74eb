"""The SITL test harness's port bookkeeping."""

from mavpilot import sitl_harness as H


def test_instances_handed_out_are_not_given_twice_until_released():
    a = H.free_instance()
    b = H.free_instance()  # nothing is bound on a's ports yet: they still look free
    team = H.free_instance(count=3)
    try:
        assert len({a, b}) == 2
        assert not {a, b} & set(range(team, team + 3))
    finally:
        H.release_instance(a)
        H.release_instance(b)
        H.release_instance(team, 3)
    assert H.free_instance() == min(a, b, team)  # released: the first free one again
    H.release_instance(min(a, b, team))


def test_udp_ports_are_not_given_twice(monkeypatch):
    """The kernel may hand a released ephemeral port out again: the harness must not."""
    import socket

    real = socket.socket
    reused = []

    class _SameEphemeral(real):
        """A UDP socket whose bind(0) returns the port of the previous one, as the kernel may."""

        def bind(self, addr):
            if reused:
                return super().bind((addr[0], reused[-1]))
            return super().bind(addr)

        def getsockname(self):
            name = super().getsockname()
            reused.append(name[1])
            return name

    first = H.free_udp_port()
    monkeypatch.setattr(socket, "socket", _SameEphemeral)
    reused.append(first)
    # Every bind now lands on `first` again: the harness must refuse it and give up cleanly.
    try:
        H.free_udp_port()
    except RuntimeError as exc:
        assert "UDP port" in str(exc)
    else:
        raise AssertionError("free_udp_port handed out a port twice")
    monkeypatch.undo()
    ports = {H.free_udp_port() for _ in range(50)}
    assert len(ports) == 50 and first not in ports
