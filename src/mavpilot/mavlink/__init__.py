"""MAVLink transport (links, router, tlog, signing) and microservices."""

from mavpilot.mavlink.signing import SigningConfig, SigningError, load_key
from mavpilot.mavlink.tlog import TLOG_EPOCH_US, TlogWriter
from mavpilot.mavlink.links import Address, Link, LinkStats, PeerId, open_link, parse_address
from mavpilot.mavlink.router import Router, Source, SystemSeen

__all__ = [
    "Address", "Link", "LinkStats", "PeerId", "Router", "SigningConfig", "SigningError",
    "Source", "SystemSeen", "TLOG_EPOCH_US", "TlogWriter", "load_key", "open_link",
    "parse_address",
]
