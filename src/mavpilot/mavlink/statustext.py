"""STATUSTEXT building and the send convention shared by the microservices.

A STATUSTEXT carries at most 50 characters. Longer text is split into
chunks that share a non-zero ``id`` and count up in ``chunk_seq``
(common.xml): a receiver joins them until a chunk shorter than 50
characters (a NUL in the field). When the last piece is exactly 50
characters an empty chunk follows so the receiver knows the text ended.

Every microservice here sends through a *sender*: either a callable
``send(msg, to)`` or an object with ``.send(msg, to=None)`` (the router).
``to`` is the router's ``Source`` of the peer to answer, or None for all
ground-station peers. :func:`as_send` turns either form into a callable.
"""

from __future__ import annotations

from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

TEXT_LEN = 50  # STATUSTEXT.text is char[50]

# MAV_SEVERITY, re-exported so callers need not import the dialect.
EMERGENCY = mavlink2.MAV_SEVERITY_EMERGENCY
ALERT = mavlink2.MAV_SEVERITY_ALERT
CRITICAL = mavlink2.MAV_SEVERITY_CRITICAL
ERROR = mavlink2.MAV_SEVERITY_ERROR
WARNING = mavlink2.MAV_SEVERITY_WARNING
NOTICE = mavlink2.MAV_SEVERITY_NOTICE
INFO = mavlink2.MAV_SEVERITY_INFO
DEBUG = mavlink2.MAV_SEVERITY_DEBUG

SendFn = Callable[[Any, Any], None]


def as_send(sender) -> SendFn:
    """Return a ``send(msg, to)`` callable for a callable or an object with ``.send``."""
    method = getattr(sender, "send", None)
    if callable(method):
        return lambda msg, to=None: method(msg, to=to)
    if callable(sender):
        return sender
    raise TypeError(f"sender must be callable or have a .send method, got {type(sender).__name__}")


def _ascii(text: str) -> bytes:
    # MAVLink text is ASCII; anything else would be garbled by the receiver anyway.
    return str(text).encode("ascii", errors="replace")


def statustext(severity: int, text: str, chunk_id: int = 1) -> list:
    """STATUSTEXT messages for ``text`` (one if it fits in 50 characters).

    Parameters
    ----------
    severity : int
        MAV_SEVERITY value, 0 (emergency) .. 7 (debug).
    text : str
        Message text; non-ASCII characters become ``?``.
    chunk_id : int
        ``id`` shared by the chunks of a long text (1..65535). Unused (0 is
        sent) when the text fits in one message.

    Returns
    -------
    list of MAVLink_statustext_message
    """
    if not 0 <= int(severity) <= 7:
        raise ValueError(f"severity must be a MAV_SEVERITY 0..7, got {severity}")
    raw = _ascii(text)
    if len(raw) <= TEXT_LEN:
        return [mavlink2.MAVLink_statustext_message(int(severity), raw, 0, 0)]
    if not 1 <= int(chunk_id) <= 0xFFFF:
        raise ValueError(f"chunk_id must be 1..65535, got {chunk_id}")
    pieces = [raw[i:i + TEXT_LEN] for i in range(0, len(raw), TEXT_LEN)]
    if len(pieces[-1]) == TEXT_LEN:
        pieces.append(b"")  # terminator: a full last chunk carries no NUL
    if len(pieces) > 256:
        raise ValueError(f"text too long for STATUSTEXT chunking ({len(raw)} characters)")
    return [mavlink2.MAVLink_statustext_message(int(severity), p, int(chunk_id), seq)
            for seq, p in enumerate(pieces)]


class StatusTextOut:
    """Sends STATUSTEXT through a sender, numbering chunked texts.

    Parameters
    ----------
    sender : callable or object with ``.send``
        See the module docstring.
    """

    def __init__(self, sender) -> None:
        self._send = as_send(sender)
        self._next_id = 1

    def send(self, severity: int, text: str, to=None) -> None:
        """Send ``text`` with ``severity`` to peer ``to`` (None = all ground stations)."""
        msgs = statustext(severity, text, self._next_id)
        if len(msgs) > 1:
            self._next_id = self._next_id % 0xFFFF + 1
        for m in msgs:
            self._send(m, to)
