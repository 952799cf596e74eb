"""MAVLink FTP refusal: NAK every file request so clients fall back at once.

mavpilot has no MAVLink file system. MAVProxy first tries to fetch
``@PARAM/param.pck`` over FTP and, without an answer, waits about 10 s
before using the parameter protocol; a NAK with FileNotFound makes it fall
back immediately. AUTOPILOT_VERSION does not claim the FTP capability.

The FILE_TRANSFER_PROTOCOL ``payload`` (251 bytes) is FTP application data
with its own little-endian header (mavlink.io FTP service)::

    0-1 seq_number uint16 | 2 session | 3 opcode | 4 size | 5 req_opcode
    6 burst_complete | 7 padding | 8-11 offset uint32 | 12.. data

A reply carries ``seq_number`` = request + 1 (mod 65536), the request's
session, ``req_opcode`` = the request's opcode, and for a NAK ``size`` 1
with the error code in data[0]. Replies are a pure function of the
request, so a retransmitted request gets the identical reply (the spec's
resend rule). MAVLink framing stays with pymavlink.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink.statustext import as_send

PAYLOAD_LEN = 251
_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, offset

# Opcodes (mavlink.io FTP service).
OP_NONE, OP_TERMINATE_SESSION, OP_RESET_SESSIONS, OP_LIST_DIRECTORY = 0, 1, 2, 3
OP_OPEN_FILE_RO, OP_READ_FILE, OP_CREATE_FILE, OP_WRITE_FILE = 4, 5, 6, 7
OP_REMOVE_FILE, OP_CREATE_DIRECTORY, OP_REMOVE_DIRECTORY, OP_OPEN_FILE_WO = 8, 9, 10, 11
OP_TRUNCATE_FILE, OP_RENAME, OP_CALC_FILE_CRC32, OP_BURST_READ_FILE = 12, 13, 14, 15
OP_ACK, OP_NAK = 128, 129

# NAK error codes.
ERR_FAIL, ERR_INVALID_SESSION, ERR_UNKNOWN_COMMAND = 1, 4, 7
ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 9, 10

#: Request opcode -> NAK error (None = ACK). Nothing exists, so a path
#: lookup is FileNotFound; no session can be open; nothing may be written.
REPLIES: dict[int, int | None] = {
    OP_TERMINATE_SESSION: None,  # closing what is not open is harmless: ACK
    OP_RESET_SESSIONS: None,     # pymavlink's MAVFTP starts with this and waits for the ACK
    OP_LIST_DIRECTORY: ERR_FILE_NOT_FOUND,
    OP_OPEN_FILE_RO: ERR_FILE_NOT_FOUND,
    OP_REMOVE_FILE: ERR_FILE_NOT_FOUND,
    OP_REMOVE_DIRECTORY: ERR_FILE_NOT_FOUND,
    OP_TRUNCATE_FILE: ERR_FILE_NOT_FOUND,
    OP_RENAME: ERR_FILE_NOT_FOUND,
    OP_CALC_FILE_CRC32: ERR_FILE_NOT_FOUND,
    OP_READ_FILE: ERR_INVALID_SESSION,
    OP_WRITE_FILE: ERR_INVALID_SESSION,
    OP_BURST_READ_FILE: ERR_INVALID_SESSION,
    OP_CREATE_FILE: ERR_FILE_PROTECTED,
    OP_OPEN_FILE_WO: ERR_FILE_PROTECTED,
    OP_CREATE_DIRECTORY: ERR_FILE_PROTECTED,
}


def reply_payload(request: bytes) -> bytes | None:
    """The 251-byte reply payload for a request payload, or None to stay silent.

    Silent for payloads shorter than the 12-byte header and for ACK/NAK
    opcodes (a reply must never be answered, or two endpoints ping-pong).
    """
    if len(request) < _HEADER.size:
        return None
    seq, session, opcode = _HEADER.unpack_from(request)[:3]
    if opcode in (OP_ACK, OP_NAK):
        return None
    error = REPLIES.get(opcode, ERR_UNKNOWN_COMMAND)
    if error is None:
        head = _HEADER.pack((seq + 1) & 0xFFFF, session, OP_ACK, 0, opcode, 0, 0, 0)
        return head + bytes(PAYLOAD_LEN - _HEADER.size)
    head = _HEADER.pack((seq + 1) & 0xFFFF, session, OP_NAK, 1, opcode, 0, 0, 0)
    return head + bytes((error,)) + bytes(PAYLOAD_LEN - _HEADER.size - 1)


class FtpService:
    """Answers FILE_TRANSFER_PROTOCOL addressed to us with :func:`reply_payload`.

    Parameters
    ----------
    sender : callable or object with ``.send``
        ``send(msg, to)``; replies go to the requester only.
    sysid, compid : int
        Our ids; targets 0 are accepted too.
    """

    def __init__(self, sender, sysid: int = 1, compid: int = 1) -> None:
        self._send = as_send(sender)
        self.sysid, self.compid = int(sysid), int(compid)
        self.replies = 0

    def subscribe(self, router) -> None:
        router.subscribe("FILE_TRANSFER_PROTOCOL", self.handle_FILE_TRANSFER_PROTOCOL)

    def handle_FILE_TRANSFER_PROTOCOL(self, msg, src) -> None:
        if msg.target_system not in (self.sysid, 0) or msg.target_component not in (self.compid, 0):
            return
        payload = msg.payload
        raw = payload if isinstance(payload, (bytes, bytearray)) else bytes(v & 0xFF for v in payload)
        out = reply_payload(bytes(raw))
        if out is None:
            return
        self.replies += 1
        self._send(mavlink2.MAVLink_file_transfer_protocol_message(
            0, int(getattr(src, "sysid", 0)), int(getattr(src, "compid", 0)), out), src)
