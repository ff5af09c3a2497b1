"""Exception hierarchy for the fwswarm MAVLink protocol package.

Theory of operation
-------------------
Every error says *whose fault it is* (the h11 split):

* :class:`LocalProtocolError` -- we did something wrong: a field value that cannot be encoded, a bad
  configuration value, a UDP port that is already in use.  Fix the calling code.
* :class:`RemoteProtocolError` -- the peer (or the network) sent something bad: a frame with a bad CRC,
  a truncated frame, garbage bytes, an unknown message id, a bad or missing signature, a message
  addressed to somebody else.  These are never raised out of :meth:`protocol.codec.Parser.feed`; they
  are counted and handed back as data so that callers can log "what and where".

Every message carries the failing values, e.g.
``"bad CRC 0x1234 != 0x5678 for msgid 84 from 3:1"``.  Secret keys never appear in any message.
"""

from __future__ import annotations

__all__ = [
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


class MavlinkError(Exception):
    """Base class of every error raised or reported by :mod:`protocol`."""


class LocalProtocolError(MavlinkError):
    """We did something wrong (bad argument, unencodable value, unusable local resource)."""


class RemoteProtocolError(MavlinkError):
    """The peer or the network sent something we cannot accept."""


# --------------------------------------------------------------------------------------------------
# Local errors
# --------------------------------------------------------------------------------------------------


class InvalidArgumentError(LocalProtocolError, ValueError):
    """An argument is out of its documented range (also a :class:`ValueError`)."""


class EncodeError(LocalProtocolError, ValueError):
    """A message (or a column of a batch) cannot be encoded.

    Attributes:
        msgname: MAVLink message name, e.g. ``"GLOBAL_POSITION_INT"``.
        field: offending field name, or ``None`` when the whole message failed.
        detail: human-readable reason including the failing value(s).
    """

    def __init__(self, msgname: str, field: str | None, detail: str) -> None:
        self.msgname = msgname
        self.field = field
        self.detail = detail
        where = f"{msgname}.{field}" if field else msgname
        super().__init__(f"cannot encode {where}: {detail}")


class PortInUseError(LocalProtocolError, OSError):
    """A UDP (or TCP) ``host:port`` could not be bound because it is already in use.

    Attributes:
        host: the host we tried to bind.
        port: the port we tried to bind.
        proto: ``"UDP"`` or ``"TCP"``.
    """

    def __init__(self, host: str, port: int, detail: str = "address already in use", proto: str = "UDP") -> None:
        self.host = host
        self.port = port
        self.proto = proto
        super().__init__(f"cannot bind {proto} {host}:{port}: {detail}")


# --------------------------------------------------------------------------------------------------
# Remote errors: decode failures
# --------------------------------------------------------------------------------------------------


class FrameError(RemoteProtocolError):
    """Base class of decode failures for one frame or one run of bytes.

    Attributes:
        offset: byte offset of the failing frame/run inside the data handed to ``feed`` (or ``-1``).
    """

    def __init__(self, message: str, offset: int = -1) -> None:
        self.offset = offset
        super().__init__(message if offset < 0 else f"{message} at offset {offset}")


class BadCRCError(FrameError):
    """The CRC-16/MCRF4XX of a frame does not match.

    Attributes:
        received: CRC found in the frame.
        computed: CRC we computed (including the message's CRC_EXTRA byte).
        msgid: message id from the header.
        sysid: source system id from the header.
        compid: source component id from the header.
    """

    def __init__(
        self, received: int, computed: int, msgid: int, sysid: int, compid: int, offset: int = -1
    ) -> None:
        self.received = received
        self.computed = computed
        self.msgid = msgid
        self.sysid = sysid
        self.compid = compid
        super().__init__(
            f"bad CRC 0x{received:04x} != 0x{computed:04x} for msgid {msgid} from {sysid}:{compid}", offset
        )


class TruncatedFrameError(FrameError):
    """A frame header announces more bytes than the datagram holds.

    Attributes:
        needed: total frame length announced by the header (bytes).
        available: bytes actually available from the start marker (bytes).
    """

    def __init__(self, needed: int, available: int, offset: int = -1) -> None:
        self.needed = needed
        self.available = available
        super().__init__(f"truncated frame: header needs {needed} bytes, only {available} available", offset)


class GarbageError(FrameError):
    """A run of bytes that is not a MAVLink frame (no start marker, or invalid header flags).

    Attributes:
        nbytes: number of bytes discarded.
        first_byte: value of the first discarded byte.
    """

    def __init__(self, nbytes: int, first_byte: int, offset: int = -1) -> None:
        self.nbytes = nbytes
        self.first_byte = first_byte
        super().__init__(f"discarded {nbytes} garbage byte(s) starting with 0x{first_byte:02x}", offset)


class UnknownMessageError(FrameError):
    """A frame carries a message id that is not in the common dialect.

    Attributes:
        msgid: the unknown message id.
        sysid: source system id.
        compid: source component id.
    """

    def __init__(self, msgid: int, sysid: int, compid: int, offset: int = -1) -> None:
        self.msgid = msgid
        self.sysid = sysid
        self.compid = compid
        super().__init__(f"unknown msgid {msgid} from {sysid}:{compid}", offset)


class SignatureError(FrameError):
    """A signed frame failed verification (bad signature, replayed or stale timestamp).

    Attributes:
        msgid: message id.
        sysid: source system id.
        compid: source component id.
        reason: short reason string (never contains key material).
    """

    def __init__(self, msgid: int, sysid: int, compid: int, reason: str = "bad signature", offset: int = -1):
        self.msgid = msgid
        self.sysid = sysid
        self.compid = compid
        self.reason = reason
        super().__init__(f"{reason} for msgid {msgid} from {sysid}:{compid}", offset)


class UnsignedRejectedError(SignatureError):
    """An unsigned frame arrived while signing is required."""

    def __init__(self, msgid: int, sysid: int, compid: int, offset: int = -1) -> None:
        super().__init__(msgid, sysid, compid, reason="unsigned message rejected", offset=offset)


class WrongTargetError(RemoteProtocolError):
    """A message is addressed to another system/component.

    Attributes:
        msgname: message name.
        target_system: ``target_system`` field of the message.
        target_component: ``target_component`` field of the message (``-1`` when absent).
        own_system: our system id.
        own_component: our component id.
    """

    def __init__(
        self, msgname: str, target_system: int, target_component: int, own_system: int, own_component: int
    ) -> None:
        self.msgname = msgname
        self.target_system = target_system
        self.target_component = target_component
        self.own_system = own_system
        self.own_component = own_component
        super().__init__(
            f"{msgname} addressed to {target_system}:{target_component}, we are {own_system}:{own_component}"
        )
