"""MAVLink 2 signing through real processes: ``mavpilot sitl --signing-key FILE``.

Three pymavlink clients, each on its own ground-station link of one SITL:
the right key, a wrong key, and none. Only the right key arms the vehicle
or changes a parameter; a captured signed ARM packet sent again later, on
the same link or on the TCP server link, has no effect.
"""

from __future__ import annotations

import math
import socket
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex  # noqa: E402

pytestmark = pytest.mark.integration
MAV = mavutil.mavlink
KEY_HEX = "6d617670696c6f742d7369676e696e672d746573742d6b65792d303030303031"
WRONG_KEY = bytes(32)
PARAM, NEW_VALUE = "HCAS_KV_XY", -0.07
FORCE = 21196


wait_prearm = ex.wait_prearm


def _arm_msg(m, arm: bool):
    return m.mav.command_long_encode(m.target_system, m.target_component, MAV.MAV_CMD_COMPONENT_ARM_DISARM,
                                     0, 1.0 if arm else 0.0, FORCE, 0, 0, 0, 0, 0)


def _send_captured(m, msg) -> bytes:
    """Send ``msg`` through ``m`` and return the exact bytes on the wire (signed if ``m`` signs)."""
    buf = msg.pack(m.mav)
    m.mav.seq = (m.mav.seq + 1) % 256
    m.write(buf)
    return bytes(buf)


def _sim_s(m, what, seconds: float):
    """Read messages for ``seconds`` of vehicle time; return them (predicate ``what`` filters)."""
    seen = []
    start = ex.recv(m, ("ATTITUDE",)).time_boot_ms
    ex.wait_until(m, lambda x: (what(x) and seen.append(x)) or
                  (x.get_type() == "ATTITUDE" and x.time_boot_ms - start > seconds * 1e3),
                  f"{seconds} s of vehicle time", seconds + 30)
    return seen


def _armed(hb) -> bool:
    return bool(hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)


def _param(m, name: str) -> float:
    for _ in range(5):
        m.param_fetch_one(name)
        try:
            return ex.wait_until(m, lambda x: x.get_type() == "PARAM_VALUE" and x.param_id == name,
                                 f"PARAM_VALUE {name}", 3).param_value
        except TimeoutError:
            continue
    raise TimeoutError(name)


def test_only_the_right_key_arms_or_sets_params_and_replays_are_rejected(sitl_factory, tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_text(KEY_HEX + "\n")
    key = bytes.fromhex(KEY_HEX)
    s = sitl_factory("heli", "--signing-key", str(key_file), speedup=0, n_extra_outs=2)

    # The right key: after the first (signed) heartbeat, sign and verify everything.
    good = ex.connect(s.url())
    good.setup_signing(key, sign_outgoing=True, link_id=7)
    hb = ex.recv(good, ("HEARTBEAT",))
    assert hb.get_signed(), "the vehicle must sign what it sends"
    assert good.mav.signing.goodsig_count > 0 and good.mav.signing.badsig_count == 0
    old_value = _param(good, PARAM)
    assert old_value != pytest.approx(NEW_VALUE)

    # A wrong key and no key, each on its own link: they read the vehicle's address
    # from its stream (the unsigned client can even decode it), then try to arm and tune.
    wrong = mavutil.mavlink_connection(s.url(s.extra_ports[0]), source_system=246, source_component=190)
    unsigned = ex.connect(s.url(s.extra_ports[1]))
    wrong.wait_heartbeat(timeout=30)
    wrong.setup_signing(WRONG_KEY, sign_outgoing=True, link_id=9)
    for _ in range(20):
        for m in (wrong, unsigned):
            m.mav.send(_arm_msg(m, True))
            m.param_set_send(PARAM, NEW_VALUE, MAV.MAV_PARAM_TYPE_REAL32)
    acks = []
    for m in (wrong, unsigned):
        while (msg := m.recv_match(blocking=False)) is not None:
            acks += [msg] if msg.get_type() in ("COMMAND_ACK", "PARAM_VALUE") else []
    assert wrong.mav.signing.badsig_count > 0, "the wrong key cannot verify the vehicle's packets either"
    heartbeats = _sim_s(good, lambda x: x.get_type() == "HEARTBEAT", 5.0)
    assert heartbeats and not any(_armed(h) for h in heartbeats), "a wrong-key or unsigned client armed it"
    assert _param(good, PARAM) == pytest.approx(old_value), "a wrong-key or unsigned PARAM_SET took effect"
    unsigned_acks = [a for a in acks if a.get_type() == "COMMAND_ACK"]
    assert not unsigned_acks, f"rejected packets must not be answered: {unsigned_acks}"

    # The right key can: arm (this exact signed packet is kept for the replay), tune, disarm.
    wait_prearm(good)
    ex.set_mode(good, "GUIDED")
    captured = None
    for _ in range(10):
        captured = _send_captured(good, _arm_msg(good, True))
        ack = ex.recv(good, ("COMMAND_ACK",), 5)
        if ack.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM and ack.result == MAV.MAV_RESULT_ACCEPTED:
            break
    else:
        pytest.fail("the right key could not arm")
    assert ack.get_signed()
    ex.wait_until(good, lambda x: x.get_type() == "HEARTBEAT" and _armed(x), "armed heartbeat", 10)
    ex.tune(good, PARAM, NEW_VALUE)
    assert _param(good, PARAM) == pytest.approx(NEW_VALUE)
    good.mav.send(_arm_msg(good, False))
    ex.wait_until(good, lambda x: x.get_type() == "HEARTBEAT" and not _armed(x), "disarmed heartbeat", 10)

    # Replays of the captured ARM: on the same UDP link, from a fresh UDP socket,
    # and on the TCP server link (a different link of the same vehicle).
    target = next(iter(good.clients))  # the vehicle's end of this UDP link
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tcp = socket.create_connection(("127.0.0.1", s.tcp_port), timeout=10)
    try:
        for _ in range(5):
            good.write(captured)
            raw.sendto(captured, target)
            tcp.sendall(captured)
        after = _sim_s(good, lambda x: x.get_type() in ("HEARTBEAT", "COMMAND_ACK"), 5.0)
    finally:
        raw.close()
        tcp.close()
    assert not any(_armed(h) for h in after if h.get_type() == "HEARTBEAT"), "a replayed ARM armed the vehicle"
    assert not [a for a in after if a.get_type() == "COMMAND_ACK"], "a replay was answered"
    assert math.isfinite(_param(good, PARAM))
