"""MAVLink 2 packet signing per link, on pymavlink's signing support.

Key files
---------
:func:`load_key` accepts three forms, tried in this order:

1. exactly 32 bytes of raw binary: the key itself;
2. text that is 64 hexadecimal digits (surrounding white space ignored):
   the key in hex;
3. any other non-empty text: a passphrase, the key being
   ``sha256(passphrase.strip().encode("utf-8"))`` -- the same derivation as
   MAVProxy's ``signing setup PASSPHRASE``, so a MAVProxy user types the
   same passphrase.

Behaviour when signing is on
----------------------------
Outgoing packets are signed. Incoming packets that are unsigned, carry a
bad signature, or replay a timestamp not newer than the last one of their
stream (link id, sysid, compid) are rejected before decoding and counted
(``Link.stats.rx_signing_rejected``). A stream first seen with a timestamp
more than 60 s behind ours is rejected too (pymavlink's rule).
:class:`SignedMAVLink` checks the signature *before* it records the
stream's timestamp, so forged packets can neither advance a stream's
timestamp (which would lock out the real sender) nor grow the stream table.

Timestamp (10 us units since 2015-01-01 UTC)
--------------------------------------------
Starts at ``initial_timestamp_10us``; if that is None it is read once from
the wall clock when the link opens (set-up code, as pymavlink's
``setup_signing`` does), because peers judge a new stream against *their*
real-time clocks. After that it is monotone without any clock: +1 per
signed packet and raised to every accepted incoming timestamp. With
``follow_sim_time=True`` it is also raised to ``initial + sim_time`` on
every poll; that is right at 1x or against a real board, but in a sped-up
SITL it would run ahead of the ground stations' clocks, so it is off by
default.
"""

from __future__ import annotations

import hashlib
import string
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

KEY_LEN = 32
SIGNING_EPOCH_S = 1_420_070_400  # 2015-01-01T00:00:00Z, MAVLink's signing epoch
# A new stream may start at most this far (10 us units) behind our timestamp.
NEW_STREAM_WINDOW_10US = 6_000_000


class SigningError(ValueError):
    """A signing key or configuration is invalid; the message says which."""


def key_from_bytes(data: bytes) -> bytes:
    """Interpret key-file contents (raw 32 bytes, 64 hex digits or passphrase)."""
    if len(data) == KEY_LEN:
        return bytes(data)
    try:
        text = data.decode("utf-8").strip()
    except UnicodeDecodeError as exc:
        raise SigningError(
            f"key data is {len(data)} bytes of binary: a raw key must be exactly {KEY_LEN}"
        ) from exc
    if not text:
        raise SigningError("key data is empty")
    if len(text) == 2 * KEY_LEN and all(c in string.hexdigits for c in text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


def load_key(path: str | Path) -> bytes:
    """Read a 32-byte signing key from ``path`` (see the module docstring)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SigningError(f"cannot read signing key file {p}: {exc}") from exc
    try:
        return key_from_bytes(data)
    except SigningError as exc:
        raise SigningError(f"signing key file {p}: {exc}") from exc


def wall_timestamp_10us() -> int:
    """Signing timestamp for now from the wall clock (set-up time only)."""
    return int(max(time.time() - SIGNING_EPOCH_S, 0.0) * 100_000)


@dataclass(frozen=True)
class SigningConfig:
    """Signing set-up for one link.

    Parameters
    ----------
    key : bytes
        32-byte secret key.
    link_id : int
        Link id byte (0-255) put in our outgoing signatures.
    allow_unsigned_msgids : frozenset of int
        Message ids accepted unsigned (e.g. RADIO_STATUS 109 from a
        telemetry radio); empty by default: nothing unsigned is accepted.
    initial_timestamp_10us : int or None
        Starting timestamp, 10 us units since 2015-01-01; None = wall clock
        once, at link open.
    follow_sim_time : bool
        Raise the timestamp to ``initial + sim time`` on every poll.
    """

    key: bytes
    link_id: int = 0
    allow_unsigned_msgids: frozenset[int] = field(default_factory=frozenset)
    initial_timestamp_10us: int | None = None
    follow_sim_time: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.key, (bytes, bytearray)) or len(self.key) != KEY_LEN:
            raise SigningError(f"signing key must be {KEY_LEN} bytes")
        if not 0 <= int(self.link_id) <= 255:
            raise SigningError(f"signing link_id must be 0..255, got {self.link_id}")
        if self.initial_timestamp_10us is not None and self.initial_timestamp_10us < 0:
            raise SigningError("initial_timestamp_10us must be >= 0")

    @classmethod
    def from_file(cls, path: str | Path, **kwargs) -> "SigningConfig":
        """Config whose key is read with :func:`load_key`."""
        return cls(key=load_key(path), **kwargs)


def as_config(signing: "SigningConfig | str | Path | bytes | None") -> SigningConfig | None:
    """Accept a config, a key-file path or raw key bytes."""
    if signing is None or isinstance(signing, SigningConfig):
        return signing
    if isinstance(signing, (str, Path)):
        return SigningConfig.from_file(signing)
    if isinstance(signing, (bytes, bytearray)):
        return SigningConfig(key=key_from_bytes(bytes(signing)))
    raise SigningError(f"signing must be a SigningConfig, key path or key bytes, not {type(signing).__name__}")


class LinkSigning:
    """The one pymavlink signing state shared by every parser of a link.

    Sharing it means a replay is caught whichever peer (UDP port, TCP
    client) it arrives from, and our outgoing timestamp stays monotone.
    """

    def __init__(self, config: SigningConfig) -> None:
        self.config = config
        self.state = mavlink2.MAVLinkSigning()
        self.state.secret_key = bytes(config.key)
        self.state.sign_outgoing = True
        self.state.link_id = int(config.link_id)
        self._base_10us = (
            wall_timestamp_10us() if config.initial_timestamp_10us is None
            else int(config.initial_timestamp_10us))
        self.state.timestamp = self._base_10us
        allow = frozenset(int(m) for m in config.allow_unsigned_msgids)
        self.state.allow_unsigned_callback = (lambda _mav, msgid: msgid in allow) if allow else None

    @property
    def timestamp_10us(self) -> int:
        return self.state.timestamp

    def share_streams(self, other: "LinkSigning") -> None:
        """Use ``other``'s table of incoming stream timestamps from now on.

        Links of one vehicle that share a key must share this table (as
        ArduPilot's channels do): otherwise a packet captured on one link
        replays on another, whose table has never seen its stream. Our
        outgoing link id and timestamp stay per link.
        """
        if other.config.key != self.config.key:
            raise SigningError("only links with the same signing key can share replay protection")
        table = other.state.stream_timestamps
        for stream, ts in self.state.stream_timestamps.items():
            table[stream] = max(ts, table.get(stream, ts))
        self.state.stream_timestamps = table

    def advance(self, t_us: int) -> None:
        """Follow simulation time ``t_us`` (us) if configured; never goes back."""
        if self.config.follow_sim_time:
            ts = self._base_10us + int(t_us) // 10
            if ts > self.state.timestamp:
                self.state.timestamp = ts


class SignedMAVLink(mavlink2.MAVLink):
    """pymavlink's MAVLink with the signature verified before the replay check."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        s = self.signing
        digest = hashlib.sha256(s.secret_key + bytes(msgbuf[:-6])).digest()
        if digest[:6] != bytes(msgbuf[-6:]):
            return False
        stream = (msgbuf[-13], srcSystem, srcComponent)
        timestamp = int.from_bytes(msgbuf[-12:-6], "little")
        last = s.stream_timestamps.get(stream)
        if last is not None:
            if timestamp <= last:
                return False  # replay or reordering
        elif timestamp + NEW_STREAM_WINDOW_10US < s.timestamp:
            return False  # a new stream far in our past: an old recording
        s.stream_timestamps[stream] = timestamp
        if timestamp > s.timestamp:
            s.timestamp = timestamp
        return True


def make_mav(source_system: int, source_component: int,
             signing: LinkSigning | None = None) -> mavlink2.MAVLink:
    """A MAVLink 2 packer/parser, robust to garbage, sharing ``signing``."""
    mav = SignedMAVLink(None, srcSystem=source_system, srcComponent=source_component)
    mav.robust_parsing = True
    if signing is not None:
        mav.signing = signing.state
    return mav
