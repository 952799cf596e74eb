"""MAVLink FTP refusal: NAK FileNotFound with the spec's header, and pymavlink's MAVFTP gives up at once."""

import struct
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import ftp
from mavpilot.mavlink.router import Router

sys.path.insert(0, str(Path(__file__).parent))
from mavlink_doubles import GCS, Pump, Rec  # noqa: E402

HDR = struct.Struct("<HBBBBBBI")


def request(seq, opcode, session=0, data=b"", size=None):
    head = HDR.pack(seq, session, opcode, len(data) if size is None else size, 0, 0, 0, 0)
    return (head + data).ljust(251, b"\0")


def parse(payload):
    seq, session, opcode, size, req_opcode, burst, _, offset = HDR.unpack_from(bytes(payload))
    return dict(seq=seq, session=session, opcode=opcode, size=size, req_opcode=req_opcode,
                burst=burst, offset=offset, data=bytes(payload[12:12 + size]))


@pytest.mark.parametrize("opcode, reply, error", [
    (ftp.OP_OPEN_FILE_RO, ftp.OP_NAK, 10),      # MAVProxy's @PARAM/param.pck: FileNotFound
    (ftp.OP_LIST_DIRECTORY, ftp.OP_NAK, 10),
    (ftp.OP_CALC_FILE_CRC32, ftp.OP_NAK, 10),
    (ftp.OP_BURST_READ_FILE, ftp.OP_NAK, 4),    # no session can be open: InvalidSession
    (ftp.OP_READ_FILE, ftp.OP_NAK, 4),
    (ftp.OP_CREATE_FILE, ftp.OP_NAK, 9),        # nothing writable: FileProtected
    (ftp.OP_NONE, ftp.OP_NAK, 7),               # UnknownCommand
    (200, ftp.OP_NAK, 7),
    (ftp.OP_RESET_SESSIONS, ftp.OP_ACK, None),  # MAVFTP's first request waits for this ACK
    (ftp.OP_TERMINATE_SESSION, ftp.OP_ACK, None),
])
def test_reply_header_per_spec(opcode, reply, error):
    out = ftp.reply_payload(request(41, opcode, session=3, data=b"@PARAM/param.pck"))
    assert len(out) == 251
    r = parse(out)
    assert (r["seq"], r["session"], r["opcode"], r["req_opcode"]) == (42, 3, reply, opcode)
    assert (r["burst"], r["offset"]) == (0, 0)
    if error is None:
        assert r["size"] == 0
    else:
        assert r["size"] == 1 and r["data"] == bytes([error])


def test_sequence_wraps_and_retransmission_gets_identical_reply():
    first = ftp.reply_payload(request(65535, ftp.OP_OPEN_FILE_RO))
    assert parse(first)["seq"] == 0
    assert ftp.reply_payload(request(65535, ftp.OP_OPEN_FILE_RO)) == first


@pytest.mark.parametrize("payload", [
    request(5, ftp.OP_ACK), request(5, ftp.OP_NAK),  # replies are never answered
    b"\x01\x02\x03",                                 # shorter than the header
    b"",
])
def test_silent_cases(payload):
    assert ftp.reply_payload(payload) is None


def ftp_msg(payload, target=(1, 1)):
    m = mavlink2.MAVLink_file_transfer_protocol_message(0, target[0], target[1], payload)
    buf = m.pack(mavlink2.MAVLink(None, srcSystem=255, srcComponent=190))
    return mavlink2.MAVLink(None).parse_buffer(buf)[0]  # payload arrives as a list of ints


def test_service_addresses_the_requester_and_checks_target():
    rec = Rec()
    svc = ftp.FtpService(rec)
    svc.handle_FILE_TRANSFER_PROTOCOL(ftp_msg(request(7, ftp.OP_OPEN_FILE_RO)), GCS)
    svc.handle_FILE_TRANSFER_PROTOCOL(ftp_msg(request(8, ftp.OP_OPEN_FILE_RO), target=(1, 100)), GCS)
    svc.handle_FILE_TRANSFER_PROTOCOL(ftp_msg(request(9, ftp.OP_OPEN_FILE_RO), target=(3, 1)), GCS)
    (m, to), = rec.out
    assert to is GCS and (m.target_system, m.target_component) == (255, 190)
    assert parse(m.payload)["seq"] == 8


def test_pymavlink_mavftp_gets_file_not_found_over_udp():
    from pymavlink.mavftp import MAVFTP, FtpError

    from mavpilot.mavlink.links import open_link

    router = Router(1, 1)
    link = open_link("udpin:127.0.0.1:0")
    router.add_link(link)
    svc = ftp.FtpService(router)
    svc.subscribe(router)
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{link.local_address[1]}",
                                        source_system=255, source_component=190)
    try:
        with Pump(router):
            mf = MAVFTP(client, 1, 1)  # sends ResetSessions and waits for our ACK
            # The NAK arrives at once; MAVFTP then still waits out its idle detection
            # (3.7 s by default) before returning: shorten it to keep the test fast.
            mf.ftp_settings.idle_detection_time = 1.2
            mf.cmd_get(["@PARAM/param.pck"], callback=lambda fh: None)
            ret = mf.process_ftp_reply("OpenFileRO", timeout=2)
        assert ret.error_code == FtpError.FileNotFound
        assert svc.replies >= 2  # ResetSessions ACK + OpenFileRO NAK (+ TerminateSession ACK)
    finally:
        client.close()
