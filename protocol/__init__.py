"""fwswarm MAVLink 2 protocol package: a sans-I/O core plus a thin UDP transport.

Modules
-------
* :mod:`protocol.errors`     -- ``MavlinkError`` -> ``LocalProtocolError`` / ``RemoteProtocolError`` tree.
* :mod:`protocol.codec`      -- :class:`Encoder` (pymavlink msg -> frame), :class:`Parser` (never raises).
* :mod:`protocol.fastpath`   -- :class:`FastDecoder` / :class:`FastMessage` for the hot inbound messages.
* :mod:`protocol.batch`      -- numpy :class:`BatchEncoder` / :class:`BatchDecoder` for N frames of one type.
* :mod:`protocol.connection` -- :class:`Link` per-peer state machine with explicit ``now`` and events.
* :mod:`protocol.frames`     -- ENU (paper) <-> NED (MAVLink), heading <-> yaw, local metres <-> lat/lon.
* :mod:`protocol.signing`    -- :class:`SigningConfig` for MAVLink 2 signing.
* :mod:`protocol.tlog`       -- :class:`TlogWriter`, :func:`read_tlog`.
* :mod:`protocol.udp`        -- :class:`UdpEndpoint`, :class:`UdpMux` (bytes only).

Importing this package has no side effects.
"""

from .batch import BatchDecoder, BatchEncoder, DecodedBatch, EncodedBatch
from .codec import Encoder, Parser, ParserStats
from .connection import (
    CommandAcked,
    DecodeError,
    Event,
    HeartbeatReceived,
    Link,
    LinkStats,
    MessageReceived,
    PeerLost,
    PeerRecovered,
)
from .errors import (
    BadCRCError,
    EncodeError,
    FrameError,
    GarbageError,
    InvalidArgumentError,
    LocalProtocolError,
    MavlinkError,
    PortInUseError,
    RemoteProtocolError,
    SignatureError,
    TruncatedFrameError,
    UnknownMessageError,
    UnsignedRejectedError,
    WrongTargetError,
)
from .fastpath import HOT_MESSAGES, FastDecoder, FastMessage
from .frames import (
    MissionOrigin,
    enu_to_latlon,
    enu_to_latlon_e7,
    enu_to_ned,
    heading_to_yaw,
    latlon_e7_to_enu,
    latlon_to_enu,
    ned_to_enu,
    yaw_to_heading,
)
from .signing import SigningConfig
from .tlog import TlogWriter, read_tlog
from .udp import UdpEndpoint, UdpMux

__all__ = [
    # codec
    "Encoder",
    "Parser",
    "ParserStats",
    # fast paths
    "FastDecoder",
    "FastMessage",
    "HOT_MESSAGES",
    "BatchEncoder",
    "BatchDecoder",
    "EncodedBatch",
    "DecodedBatch",
    # link
    "Link",
    "LinkStats",
    "Event",
    "MessageReceived",
    "HeartbeatReceived",
    "PeerLost",
    "PeerRecovered",
    "CommandAcked",
    "DecodeError",
    # frames
    "MissionOrigin",
    "enu_to_ned",
    "ned_to_enu",
    "heading_to_yaw",
    "yaw_to_heading",
    "enu_to_latlon",
    "latlon_to_enu",
    "enu_to_latlon_e7",
    "latlon_e7_to_enu",
    # signing, logs, transport
    "SigningConfig",
    "TlogWriter",
    "read_tlog",
    "UdpEndpoint",
    "UdpMux",
    # errors
    "MavlinkError",
    "LocalProtocolError",
    "RemoteProtocolError",
    "EncodeError",
    "InvalidArgumentError",
    "PortInUseError",
    "FrameError",
    "BadCRCError",
    "TruncatedFrameError",
    "GarbageError",
    "UnknownMessageError",
    "SignatureError",
    "UnsignedRejectedError",
    "WrongTargetError",
]
