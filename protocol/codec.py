"""Sans-I/O MAVLink 2 codec (common dialect): :class:`Encoder` and :class:`Parser`.

Theory of operation
-------------------
*Message type.*  Messages are pymavlink message objects (``pymavlink.dialects.v20.common``).  We do not
wrap every message in a frozen dataclass: on the hot path that would add an allocation and a copy of
every field to pymavlink's already ~20 µs decode.  With ``Parser(fast=True)`` the hot inbound messages
(:data:`protocol.fastpath.HOT_MESSAGES`) come back as :class:`protocol.fastpath.FastMessage` instead,
which duck-types the pymavlink API (attribute access, ``get_type()``, ``get_srcSystem()``, ...).

*Encoding.*  :class:`Encoder` is a thin wrapper over a private pymavlink ``MAVLink(None, ...)`` object:
``msg.pack(mav)`` plus a per-encoder sequence counter.  For thousands of messages of one type per tick
use :class:`protocol.batch.BatchEncoder` instead.

*Parsing.*  :class:`Parser` does its own framing rather than pymavlink's ``parse_char`` state machine so
that it never raises and can classify every failure:

1. hunt for a start marker (0xFD MAVLink 2, 0xFE MAVLink 1); skipped bytes count as ``garbage_bytes``;
2. reject MAVLink 2 headers with unknown incompat flags (counted as garbage, skip one byte);
3. if the header announces more bytes than are available: in datagram mode count ``truncated`` and
   resume the hunt one byte after the marker (a valid frame may follow inside the same datagram); in
   stream mode keep the tail for the next ``feed``;
4. unknown message id (e.g. an ardupilotmega-only message): count ``unknown_msgid``, skip the frame;
5. verify the CRC with fastcrc; on mismatch count ``bad_crc`` and resume one byte after the marker,
   so a corrupted frame never hides a valid frame that starts inside it;
6. decode: the fast path (unsigned hot ids, no signing configured) or pymavlink's ``decode`` (which also
   verifies signatures and maintains pymavlink's signing counters).

UDP datagram boundaries: ``feed(data, datagram=True)`` (the default) treats ``data`` as a complete
datagram -- partial frames never leak into the next call.  Use ``datagram=False`` for byte streams
(TCP, serial, log files).
"""

from __future__ import annotations

import logging
import operator
import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any

from fastcrc import crc16
from pymavlink.dialects.v20 import common as _mav

from .errors import (
    BadCRCError,
    EncodeError,
    FrameError,
    GarbageError,
    InvalidArgumentError,
    RemoteProtocolError,
    SignatureError,
    TruncatedFrameError,
    UnknownMessageError,
    UnsignedRejectedError,
)
from .fastpath import FastDecoder, FastMessage
from .signing import SigningConfig, apply_signing

__all__ = ["Encoder", "Parser", "ParserStats", "Message"]


def _scalar_packer(cls: type) -> tuple[Any, Callable[[Any], tuple[Any, ...]], bytes, int] | None:
    """``(payload struct, the field values in wire order of a message, CRC_EXTRA byte, message id)`` of a pymavlink
    message class whose fields are all scalars (no arrays, no strings), or None (pymavlink packs those)."""
    try:
        lengths = list(cls.array_lengths)  # type: ignore[attr-defined]
        fmt = bytes(cls.native_format).decode().lstrip("<")  # type: ignore[attr-defined]
        names = tuple(cls.ordered_fieldnames)  # type: ignore[attr-defined]
        unpacker = cls.unpacker  # type: ignore[attr-defined]
        extra = bytes([int(cls.crc_extra)])  # type: ignore[attr-defined]
        msgid = int(cls.id)  # type: ignore[attr-defined]
    except (AttributeError, TypeError, ValueError):
        return None
    if (not names or any(lengths) or "c" in fmt or "s" in fmt or len(names) != len(fmt)
            or unpacker.format.lstrip("<") != fmt):
        return None
    return unpacker, operator.attrgetter(*names) if len(names) > 1 else _one_value(names[0]), extra, msgid


def _fast_values(msg: Any) -> tuple[Any, ...]:
    """The wire-order values of an outgoing :class:`protocol.fastpath.FastMessage`."""
    return msg._values  # type: ignore[no-any-return]


def _one_value(name: str) -> Callable[[Any], tuple[Any, ...]]:
    """What ``operator.attrgetter(*names)`` gives for two or more names, for one: the value as a 1-tuple."""
    get = operator.attrgetter(name)
    return lambda msg: (get(msg),)

log = logging.getLogger(__name__)

#: A decoded message: a pymavlink message object or a :class:`protocol.fastpath.FastMessage`.
Message = Any

_HDR2 = struct.Struct("<BBBBBBBHB")
_HDR1 = struct.Struct("<BBBBBB")
_CRC = struct.Struct("<H")


class Encoder:
    """Encode pymavlink message objects into MAVLink 2 frames for one (system, component) source.

    Args:
        system_id: our MAVLink system id, 1..255 (0 is the broadcast id and not a valid source).
        component_id: our component id, 0..255 (1 = MAV_COMP_ID_AUTOPILOT1, 190 = MISSIONPLANNER).
        signing: sign outgoing frames with this config (``sign_outgoing`` must be True), or ``None``.
        wall_clock: Unix-time clock, read once if ``signing.initial_timestamp`` is ``None`` (s).
        dialect: a pymavlink-generated dialect module (default ``common``; e.g.
            :mod:`protocol.dialects.fwswarm` for the ground-station/controller link).

    Raises:
        InvalidArgumentError: if an id is out of range.
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        signing: SigningConfig | None = None,
        *,
        wall_clock: Callable[[], float] = time.time,
        dialect: Any = None,
    ) -> None:
        if not 1 <= system_id <= 255:
            raise InvalidArgumentError(f"system_id must be 1..255, got {system_id}")
        if not 0 <= component_id <= 255:
            raise InvalidArgumentError(f"component_id must be 0..255, got {component_id}")
        self._mav = (dialect or _mav).MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        apply_signing(self._mav, signing, wall_clock)
        self.system_id = system_id
        self.component_id = component_id
        self.signing = signing
        self._packers: dict[type, tuple[Any, Callable[[Any], tuple[Any, ...]], bytes, int] | None] | None = (
            {} if signing is None else None)
        """Unsigned: per message class, what :meth:`encode` packs it with (None: through pymavlink)."""

    @property
    def seq(self) -> int:
        """Sequence number (0..255) that the next encoded frame will carry."""
        return int(self._mav.seq)

    @seq.setter
    def seq(self, value: int) -> None:
        if not 0 <= value <= 255:
            raise InvalidArgumentError(f"seq must be 0..255, got {value}")
        self._mav.seq = value

    @property
    def signing_timestamp(self) -> int:
        """Next outgoing signing timestamp (10 µs units since 2015-01-01), 0 if unsigned."""
        return int(self._mav.signing.timestamp)

    def encode(self, msg: Any) -> bytes:
        """Encode one message and advance the sequence counter.

        Args:
            msg: a pymavlink message object, e.g. ``MAVLink_heartbeat_message(...)``.

        Returns:
            The complete MAVLink 2 frame (signed if signing is on).

        Raises:
            EncodeError: if a field value cannot be packed (out of range, wrong type); the message
                includes the field values.
        """
        packers = self._packers
        cls = type(msg)
        if cls is FastMessage:  # an outgoing message of scalar fields (fastpath.outgoing_type), values in wire order
            if packers is not None:
                t = msg._t
                frame = self._pack_scalars(msg, (t.unpacker, _fast_values, t.crc_extra, t.msgid))
                if frame is not None:
                    return frame
            msg = msg.to_mavlink()  # signed, or a value that does not pack: pymavlink says why
            cls = type(msg)
        if packers is not None:
            if cls in packers:
                spec = packers[cls]
            else:
                spec = packers[cls] = _scalar_packer(cls)
            if spec is not None:
                frame = self._pack_scalars(msg, spec)
                if frame is not None:
                    return frame
        try:
            buf = msg.pack(self._mav)
        except (struct.error, OverflowError, TypeError, AttributeError, ValueError) as exc:
            name = msg.get_type() if hasattr(msg, "get_type") else type(msg).__name__
            try:
                values = {k: getattr(msg, k) for k in msg.get_fieldnames()}
            except Exception:  # noqa: BLE001 - best effort for the error text only
                values = {}
            raise EncodeError(name, None, f"{exc} (values {values})") from exc
        self._mav.seq = (self._mav.seq + 1) & 0xFF
        return bytes(buf)

    def _pack_scalars(self, msg: Any, spec: tuple[Any, Callable[[Any], tuple[Any, ...]], bytes, int]) -> bytes | None:
        """The unsigned MAVLink 2 frame of ``msg`` (a message of scalar fields only), byte for byte what pymavlink's
        ``pack`` gives (payload packed in wire order, trailing zero bytes cut to at least one, CRC with CRC_EXTRA),
        without its per-message objects; None if a value does not pack (pymavlink's path then says why)."""
        unpacker, values, extra, msgid = spec
        try:
            payload = unpacker.pack(*values(msg))
        except (struct.error, OverflowError, TypeError, AttributeError, ValueError):
            return None
        body = payload.rstrip(b"\x00") or payload[:1]
        mav = self._mav
        seq = mav.seq
        frame = _HDR2.pack(0xFD, len(body), 0, 0, seq, self.system_id, self.component_id, msgid & 0xFFFF,
                           msgid >> 16) + body
        crc = crc16.mcrf4xx(extra, crc16.mcrf4xx(frame[1:], 0xFFFF))
        mav.seq = (seq + 1) & 0xFF
        return frame + _CRC.pack(crc)

    def encode_many(self, msgs: Iterable[Any]) -> bytes:
        """Encode several messages into one coalesced datagram payload (frames back to back).

        Args:
            msgs: pymavlink message objects.

        Returns:
            The concatenated frames.

        Raises:
            EncodeError: as :meth:`encode`.
        """
        return b"".join(self.encode(m) for m in msgs)


@dataclass
class ParserStats:
    """Counters kept by a :class:`Parser` (all monotonically increasing).

    Attributes:
        ok: frames decoded and returned.
        bad_crc: frames with a CRC mismatch.
        bad_signature: signed frames that failed verification (bad signature or stale timestamp).
        unsigned_rejected: unsigned frames rejected because signing is required.
        garbage_bytes: bytes skipped while hunting for a start marker, not counting bytes inside the
            span of a frame already counted as ``bad_crc`` or ``truncated`` (those spans are rescanned
            byte by byte for a valid frame, but not reported twice).
        truncated: frames cut short by the end of a datagram (at most one per datagram).
        unknown_msgid: frames whose message id is not in the common dialect.
        decode_failed: frames pymavlink refused for another reason.
        bytes_in: bytes fed.
    """

    ok: int = 0
    bad_crc: int = 0
    bad_signature: int = 0
    unsigned_rejected: int = 0
    garbage_bytes: int = 0
    truncated: int = 0
    unknown_msgid: int = 0
    decode_failed: int = 0
    bytes_in: int = 0

    def as_dict(self) -> dict[str, int]:
        """Return the counters as a plain dict."""
        return asdict(self)

    @property
    def errors(self) -> int:
        """Number of rejected frames (garbage bytes not included)."""
        return (
            self.bad_crc + self.bad_signature + self.unsigned_rejected + self.truncated
            + self.unknown_msgid + self.decode_failed
        )


class Parser:
    """Parse MAVLink frames out of datagrams or a byte stream; never raises on bad input.

    Args:
        signing: verify signatures with this config (unsigned frames then need ``allow_unsigned``),
            or ``None`` to accept everything (signed frames are then accepted unverified).
        fast: decode the hot unsigned messages with :class:`protocol.fastpath.FastDecoder` and return
            :class:`protocol.fastpath.FastMessage` for them (ignored when ``signing`` is set).
        max_errors: cap on the number of error objects kept in :attr:`last_errors` per feed.
        wall_clock: Unix-time clock, read once if ``signing.initial_timestamp`` is ``None`` (s).
        dialect: a pymavlink-generated dialect module (default ``common``); messages of other
            dialects count as ``unknown_msgid``.
    """

    def __init__(
        self,
        signing: SigningConfig | None = None,
        *,
        fast: bool = False,
        max_errors: int = 64,
        wall_clock: Callable[[], float] = time.time,
        dialect: Any = None,
    ) -> None:
        self._dialect = dialect or _mav
        self._mav = self._dialect.MAVLink(None)
        self._mav.robust_parsing = False
        apply_signing(self._mav, signing, wall_clock)
        self.signing = signing
        self._fast = FastDecoder() if (fast and signing is None) else None
        self._map = self._dialect.mavlink_map
        self._buf = b""
        self._max_errors = max_errors
        self._truncated_seen = False
        self._shadow_end = 0
        self.stats = ParserStats()
        #: Errors found by the most recent :meth:`feed` (at most ``max_errors``).
        self.last_errors: list[RemoteProtocolError] = []

    def reset(self) -> None:
        """Discard any buffered partial frame (stream mode). Counters are kept."""
        self._buf = b""

    def signing_counters(self) -> dict[str, int]:
        """Return pymavlink's signing counters (sig, goodsig, badsig, unsigned accepted, reject)."""
        s = self._mav.signing
        return {
            "sig_count": s.sig_count,
            "goodsig_count": s.goodsig_count,
            "badsig_count": s.badsig_count,
            "unsigned_count": s.unsigned_count,
            "reject_count": s.reject_count,
        }

    def feed_with_errors(
        self, data: bytes | bytearray | memoryview, datagram: bool = True
    ) -> tuple[list[Message], list[RemoteProtocolError]]:
        """Like :meth:`feed` but also return the errors found in this call.

        Args:
            data: received bytes.
            datagram: see :meth:`feed`.

        Returns:
            ``(messages, errors)``.
        """
        msgs = self.feed(data, datagram)
        return msgs, list(self.last_errors)

    def _err(self, exc: RemoteProtocolError) -> None:
        if len(self.last_errors) < self._max_errors:
            self.last_errors.append(exc)

    def feed(self, data: bytes | bytearray | memoryview, datagram: bool = True) -> list[Message]:
        """Parse every frame in ``data``.

        Args:
            data: received bytes (one UDP datagram, or a chunk of a stream).
            datagram: True if ``data`` is a complete datagram: a frame cut short at its end is counted
                as truncated and dropped, and any partial frame left by an earlier stream-mode call is
                discarded.  False for byte streams: an incomplete tail is kept for the next call.

        Returns:
            All messages decoded from ``data``, in order.  Errors are counted in :attr:`stats` and
            listed in :attr:`last_errors`.
        """
        self.last_errors = []
        st = self.stats
        st.bytes_in += len(data)
        if datagram:
            if self._buf:
                st.truncated += 1
                self._err(TruncatedFrameError(-1, len(self._buf), -1))
                self._buf = b""
            buf = bytes(data)
        else:
            buf = self._buf + bytes(data) if self._buf else bytes(data)
            self._buf = b""
        out: list[Message] = []
        self._truncated_seen = False
        self._shadow_end = 0
        n = len(buf)
        i = 0
        fast = self._fast
        mmap = self._map
        view = memoryview(buf)
        while i < n:
            b0 = buf[i]
            if b0 != 0xFD and b0 != 0xFE:
                j2 = buf.find(b"\xfd", i)
                j1 = buf.find(b"\xfe", i)
                j = min(j for j in (j1, j2, n) if j >= 0)
                self._garbage(buf, i, j)
                i = j
                continue
            avail = n - i
            if b0 == 0xFD:
                if avail < 10:
                    need = 10 if avail < 2 else buf[i + 1] + 12
                    if self._incomplete(buf, i, need, avail, datagram):
                        break
                    i += 1
                    continue
                _, plen, iflags, _cf, seq, sysid, compid, lo, hi = _HDR2.unpack_from(buf, i)
                msgid = lo | (hi << 16)
                if iflags & ~1:
                    self._garbage(buf, i, i + 1)
                    i += 1
                    continue
                signed = iflags & 1
                hlen = 10
                flen = plen + 12 + (13 if signed else 0)
            else:
                if avail < 6:
                    if self._incomplete(buf, i, 8 if avail < 2 else buf[i + 1] + 8, avail, datagram):
                        break
                    i += 1
                    continue
                _, plen, seq, sysid, compid, msgid = _HDR1.unpack_from(buf, i)
                signed = 0
                hlen = 6
                flen = plen + 8
            if avail < flen:
                if self._incomplete(buf, i, flen, avail, datagram):
                    break
                i += 1
                continue
            cls = mmap.get(msgid)
            if cls is None:
                # Without CRC_EXTRA the CRC cannot be checked.  Trust the framing only if the next byte
                # is a start marker or the end of the data; otherwise this is garbage with a 0xFD in it.
                nxt = i + flen
                if nxt == n or buf[nxt] == 0xFD or buf[nxt] == 0xFE:
                    st.unknown_msgid += 1
                    self._err(UnknownMessageError(msgid, sysid, compid, i))
                    i = nxt
                else:
                    self._garbage(buf, i, i + 1)
                    i += 1
                continue
            crc = crc16.mcrf4xx(bytes((cls.crc_extra,)), crc16.mcrf4xx(view[i + 1 : i + hlen + plen], 0xFFFF))
            got = _CRC.unpack_from(buf, i + hlen + plen)[0]
            if crc != got:
                st.bad_crc += 1
                self._err(BadCRCError(got, crc, msgid, sysid, compid, i))
                self._shadow_end = max(self._shadow_end, i + flen)
                i += 1
                continue
            if fast is not None and hlen == 10 and not signed and fast.supports(msgid):
                out.append(fast.decode_verified(buf, i, plen, msgid, sysid, compid, seq))
                st.ok += 1
                i += flen
                continue
            try:
                out.append(self._mav.decode(bytearray(view[i : i + flen])))
                st.ok += 1
            except self._dialect.MAVError as exc:
                text = str(exc.message)
                if "signature" in text:
                    if signed:
                        st.bad_signature += 1
                        self._err(SignatureError(msgid, sysid, compid, offset=i))
                    else:
                        st.unsigned_rejected += 1
                        self._err(UnsignedRejectedError(msgid, sysid, compid, i))
                else:
                    st.decode_failed += 1
                    self._err(FrameError(f"msgid {msgid} from {sysid}:{compid}: {text}", i))
            i += flen
        return out

    def _incomplete(self, buf: bytes, i: int, need: int, avail: int, datagram: bool) -> bool:
        """Handle a frame cut short at ``i``; return True to stop parsing (stream mode keeps the tail)."""
        if not datagram:
            self._buf = buf[i:]
            return True
        # Every later start marker in this datagram lies inside the span this header announced, so a
        # datagram counts at most one truncated frame; later incomplete candidates are just garbage.
        if not self._truncated_seen:
            self._truncated_seen = True
            self.stats.truncated += 1
            self._err(TruncatedFrameError(need, avail, i))
        self._shadow_end = len(buf)
        return False

    def _garbage(self, buf: bytes, i: int, j: int) -> None:
        """Account bytes ``buf[i:j]`` skipped while hunting, except those inside a rejected frame."""
        start = max(i, self._shadow_end)
        if j > start:
            self.stats.garbage_bytes += j - start
            self._err(GarbageError(j - start, buf[start], start))
