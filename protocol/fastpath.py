"""Fast single-frame MAVLink 2 decoder for the hot inbound messages.

Theory of operation
-------------------
pymavlink's ``MAVLink.decode`` costs ~20 µs per message: it copies the frame several times, builds a
``bytearray`` for the CRC, reorders fields through Python lists and runs a generated ``__init__``.
For the handful of messages that dominate a swarm link (setpoints, commands, heartbeats, position
telemetry) we instead:

1. unpack the header with one precompiled ``struct.Struct``;
2. check the CRC with ``fastcrc.crc16.mcrf4xx`` over a ``memoryview`` (no copy) plus the CRC_EXTRA byte;
3. ``unpack_from`` the payload with pymavlink's own precompiled payload struct (zero-padding a
   MAVLink 2 truncated payload first);
4. wrap the values in a :class:`FastMessage` -- a ``__slots__`` object that stores the value tuple in
   wire order and resolves field names through a per-type index.

:class:`FastMessage` duck-types the parts of the pymavlink message API that the rest of fwswarm uses:
attribute access by field name, ``get_type()``, ``get_msgId()``, ``get_srcSystem()``,
``get_srcComponent()``, ``get_seq()``, ``get_signed()`` and ``to_dict()``.  Field values are identical
to pymavlink's (ints, floats widened from float32, ``str`` for char arrays, ``list`` for numeric arrays).

Only *unsigned* frames take the fast path; signed frames (and ids not in the hot set) go through
pymavlink.  Every table lives on the :class:`FastDecoder` instance; nothing is built at import.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from typing import Any

import numpy as np
from fastcrc import crc16
from numba import njit
from pymavlink.dialects.v20 import common as _mav

from ._layout import MessageLayout, build_layout, message_class
from .errors import (
    BadCRCError,
    FrameError,
    GarbageError,
    TruncatedFrameError,
    UnknownMessageError,
)

__all__ = ["FastMessage", "FastDecoder", "outgoing_type", "HOT_MESSAGES", "scan_traffic_datagram", "scan_network_datagram",
           "SourceRun", "scan_records", "Record", "RecordRun", "RECORD_IDS", "scan_command_int", "CommandFrame"]

#: Names of the messages decoded on the fast path by default.
HOT_MESSAGES: tuple[str, ...] = (
    "HEARTBEAT",
    "SET_POSITION_TARGET_LOCAL_NED",
    "COMMAND_INT",
    "COMMAND_LONG",
    "COMMAND_ACK",
    "GLOBAL_POSITION_INT",
    "ADSB_VEHICLE",
    "ATTITUDE",
    "LOCAL_POSITION_NED",
    "VFR_HUD",
    "SYS_STATUS",
    "TIMESYNC",
)


class _FastType:
    """Per-message-type decode table shared by all :class:`FastMessage` of that type."""

    __slots__ = ("layout", "name", "msgid", "fieldnames", "index", "crc_extra", "unpacker", "groups", "pad")

    def __init__(self, layout: MessageLayout) -> None:
        self.layout = layout
        self.name = layout.name
        self.msgid = layout.msgid
        self.fieldnames = layout.fieldnames
        self.index = {name: i for i, name in enumerate(layout.wire_fields)}
        self.crc_extra = bytes([layout.crc_extra])
        self.unpacker = layout.unpacker
        self.pad = bytes(layout.payload_len)
        # groups: None for array-free messages, else per wire field (kind, count):
        # kind 0 scalar, 1 numeric array (count items), 2 char array (one bytes item).
        if layout.has_arrays or "c" in layout.wire_codes:
            groups: list[tuple[int, int]] = []
            for code, alen in zip(layout.wire_codes, layout.array_lengths, strict=True):
                if code == "c":
                    groups.append((2, 1))
                elif alen:
                    groups.append((1, alen))
                else:
                    groups.append((0, 1))
            self.groups: list[tuple[int, int]] | None = groups
        else:
            self.groups = None

    def regroup(self, flat: tuple[Any, ...]) -> tuple[Any, ...]:
        """Group a flat unpacked tuple into per-field values (lists for arrays, str for chars)."""
        out: list[Any] = []
        i = 0
        for kind, count in self.groups or ():
            if kind == 0:
                out.append(flat[i])
            elif kind == 1:
                out.append(list(flat[i : i + count]))
            else:
                out.append(flat[i].split(b"\x00", 1)[0].decode("ascii", errors="replace"))
            i += count
        return tuple(out)


class FastMessage:
    """Lightweight decoded message (see module docstring for the duck-typed API).

    Field values are read as attributes (``m.lat``); header values through the pymavlink-style getters. An outgoing
    message of scalar fields may be one too (:func:`outgoing_type`, values in wire order, header values 0):
    :meth:`protocol.codec.Encoder.encode` packs it straight from its values, without a pymavlink object.
    """

    __slots__ = ("_t", "_values", "_sysid", "_compid", "_seq")

    def __init__(self, t: _FastType, values: tuple[Any, ...], sysid: int, compid: int, seq: int) -> None:
        self._t = t
        self._values = values
        self._sysid = sysid
        self._compid = compid
        self._seq = seq

    def __getattr__(self, name: str) -> Any:
        # Only called when normal lookup fails, i.e. for payload fields.
        t = object.__getattribute__(self, "_t")
        try:
            return object.__getattribute__(self, "_values")[t.index[name]]
        except KeyError:
            raise AttributeError(f"{t.name} has no field {name!r}") from None

    def get_type(self) -> str:
        """Return the message name, e.g. ``"ATTITUDE"``."""
        return self._t.name

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink spelling
        """Return the 24-bit message id."""
        return self._t.msgid

    def get_srcSystem(self) -> int:  # noqa: N802
        """Return the source system id from the header."""
        return self._sysid

    def get_srcComponent(self) -> int:  # noqa: N802
        """Return the source component id from the header."""
        return self._compid

    def get_seq(self) -> int:
        """Return the MAVLink sequence number (0..255)."""
        return self._seq

    def get_signed(self) -> bool:
        """Return False: only unsigned frames take the fast path."""
        return False

    def get_fieldnames(self) -> list[str]:
        """Return the field names in pymavlink (XML) order."""
        return list(self._t.fieldnames)

    def to_mavlink(self) -> Any:
        """The pymavlink message object with the same field values (header values are not carried over)."""
        t = self._t
        return message_class(t.name)(*[getattr(self, name) for name in t.fieldnames])

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"mavpackettype": name, field: value, ...}`` like pymavlink's ``to_dict``."""
        t = self._t
        d: dict[str, Any] = {"mavpackettype": t.name}
        for name in t.fieldnames:
            d[name] = self._values[t.index[name]]
        return d

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if k != "mavpackettype")
        return f"FastMessage<{self._t.name} from {self._sysid}:{self._compid} seq {self._seq}>({body})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FastMessage):
            return NotImplemented
        return (
            self._t.msgid == other._t.msgid
            and self._values == other._values
            and (self._sysid, self._compid, self._seq) == (other._sysid, other._compid, other._seq)
        )

    __hash__ = None  # type: ignore[assignment]


def outgoing_type(name: str, wire_fields: tuple[str, ...]) -> _FastType:
    """The table for outgoing :class:`FastMessage` of message ``name``, whose values the caller gives in wire order.

    Raises:
        InvalidArgumentError: ``name`` is not in the common dialect.
        ValueError: the message has array or char fields (pymavlink packs those), or its wire order is not
            ``wire_fields`` (a pymavlink whose message definition changed).
    """
    t = _FastType(build_layout(name))
    if t.groups is not None:
        raise ValueError(f"{name} has array or char fields: not an outgoing fast message")
    if tuple(t.layout.wire_fields) != tuple(wire_fields):
        raise ValueError(f"{name}'s wire order is {t.layout.wire_fields}, not {wire_fields}")
    return t


class FastDecoder:
    """Decode single MAVLink 2 frames quickly; falls back to pymavlink for other ids / signed frames.

    Args:
        messages: names, ids or classes to decode on the fast path (default :data:`HOT_MESSAGES`).

    Raises:
        InvalidArgumentError: if a message is not in the common dialect.
    """

    def __init__(self, messages: Iterable[str | int | type] | None = None) -> None:
        names = HOT_MESSAGES if messages is None else tuple(messages)
        # a message's decode table is built when the first one arrives: the simulator has one parser per aircraft,
        # and each sees a few of the hot messages (building all 12 for 360 parsers took 0.15 s of its start)
        self._classes: dict[int, Any] = {}
        for m in names:
            cls: Any = message_class(m)
            self._classes[int(cls.id)] = cls
        self._types: dict[int, _FastType] = {}
        self._header = struct.Struct("<BBBBBBBHB")
        self._crc = struct.Struct("<H")
        self._mav = _mav.MAVLink(None)
        self._mav.robust_parsing = False

    def supports(self, msgid: int) -> bool:
        """Return True if ``msgid`` is decoded on the fast path."""
        return msgid in self._classes

    @property
    def msgids(self) -> frozenset[int]:
        """Message ids decoded on the fast path."""
        return frozenset(self._classes)

    def _type(self, msgid: int) -> _FastType | None:
        """The decode table of fast-path id ``msgid`` (built on first use), else None."""
        t = self._types.get(msgid)
        if t is None:
            cls = self._classes.get(msgid)
            if cls is None:
                return None
            t = self._types[msgid] = _FastType(build_layout(cls))
        return t

    def decode_verified(
        self, buf: bytes | bytearray | memoryview, pos: int, plen: int, msgid: int, sysid: int, compid: int,
        seq: int,
    ) -> FastMessage:
        """Decode the payload of a frame whose framing and CRC the caller has already verified.

        Args:
            buf: buffer holding the frame.
            pos: offset of the frame's 0xFD start marker in ``buf``.
            plen: payload length from the header (bytes, after trailing-zero truncation).
            msgid: message id (must satisfy :meth:`supports`).
            sysid: source system id.
            compid: source component id.
            seq: sequence number.

        Returns:
            The decoded :class:`FastMessage`.
        """
        t = self._types.get(msgid) or self._type(msgid)
        if t is None:
            raise KeyError(msgid)
        full = t.unpacker.size
        if plen >= full:
            flat = t.unpacker.unpack_from(buf, pos + 10)
        else:
            flat = t.unpacker.unpack(bytes(buf[pos + 10 : pos + 10 + plen]) + t.pad[: full - plen])
        if t.groups is not None:
            flat = t.regroup(flat)
        return FastMessage(t, flat, sysid, compid, seq)

    def crc_extra(self, msgid: int) -> bytes | None:
        """Return the CRC_EXTRA byte (as 1-byte ``bytes``) of a fast-path id, else None."""
        t = self._types.get(msgid) or self._type(msgid)
        return None if t is None else t.crc_extra

    def decode(self, frame: bytes | bytearray) -> Any:
        """Decode exactly one complete MAVLink frame.

        Args:
            frame: one frame starting at the start marker (0xFD, or 0xFE for MAVLink 1).

        Returns:
            A :class:`FastMessage` for unsigned fast-path ids, else a pymavlink message object.

        Raises:
            GarbageError: no start marker / invalid incompat flags.
            TruncatedFrameError: fewer bytes than the header announces.
            UnknownMessageError: message id not in the common dialect.
            BadCRCError: CRC mismatch.
            FrameError: pymavlink rejected the frame for another reason.
        """
        n = len(frame)
        if n < 1 or frame[0] not in (0xFD, 0xFE):
            raise GarbageError(n, frame[0] if n else 0, 0)
        if frame[0] == 0xFD and n >= 10:
            _, plen, iflags, _cflags, seq, sysid, compid, lo, hi = self._header.unpack_from(frame, 0)
            msgid = lo | (hi << 16)
            if iflags & ~1:
                raise GarbageError(1, frame[0], 0)
            need = plen + 12 + (13 if iflags & 1 else 0)
            if n < need:
                raise TruncatedFrameError(need, n, 0)
            t = self._types.get(msgid) or self._type(msgid)
            if t is not None and not iflags & 1:
                crc = crc16.mcrf4xx(t.crc_extra, crc16.mcrf4xx(memoryview(frame)[1 : 10 + plen], 0xFFFF))
                got = self._crc.unpack_from(frame, 10 + plen)[0]
                if crc != got:
                    raise BadCRCError(got, crc, msgid, sysid, compid, 0)
                return self.decode_verified(frame, 0, plen, msgid, sysid, compid, seq)
            if msgid not in _mav.mavlink_map:
                raise UnknownMessageError(msgid, sysid, compid, 0)
        elif frame[0] == 0xFD:
            raise TruncatedFrameError(10, n, 0)
        try:
            return self._mav.decode(bytearray(frame))
        except _mav.MAVError as exc:
            text = str(exc.message)
            if "CRC" in text:
                raise FrameError(f"bad CRC: {text}", 0) from exc
            raise FrameError(f"pymavlink rejected frame: {text}", 0) from exc


_ADSB_HEAD = struct.Struct("<IiiiHH")  # ICAO_address, lat, lon, altitude, heading, hor_velocity
_LPN = struct.Struct("<Iffffff")  # time_boot_ms, x, y, z, vx, vy, vz
_ADSB_ID = int(_mav.MAVLINK_MSG_ID_ADSB_VEHICLE)
_LPN_ID = int(_mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
_ADSB_EXTRA = bytes([_mav.MAVLink_adsb_vehicle_message.crc_extra])
_LPN_EXTRA = bytes([_mav.MAVLink_local_position_ned_message.crc_extra])


def scan_traffic_datagram(data: bytes, seqs: list[int] | None = None
                          ) -> tuple[list[tuple[int, int, int, int, int]], list[tuple[int, int, tuple[float, ...]]], bool]:
    """The two messages a group controller gets most of, straight from a datagram, without message objects.

    Walks the unsigned MAVLink 2 frames of ``data``; for ADSB_VEHICLE and LOCAL_POSITION_NED with a correct
    CRC it unpacks only the fields a controller uses. Anything else in the datagram (other messages,
    MAVLink 1, signed frames, bad CRCs, garbage) makes the caller parse the whole datagram the normal way
    instead (``rest`` is True), so that every frame is still accounted for exactly once.

    Args:
        data: the datagram (whole frames).
        seqs: if given, ``seq | sysid << 8 | compid << 16`` of every frame is appended to it, in order
            (nothing is appended when ``rest`` is True: the normal parse then sees every frame).

    Returns:
        ``(traffic, positions, rest)``: traffic rows ``(icao, lat_e7, lon_e7, heading_cdeg, hor_velocity_cms)``
        with the sender's system id dropped (the caller knows the link), positions
        ``(sysid, compid, (time_boot_ms, x, y, z, vx, vy, vz))`` in NED metres and m/s, and ``rest``.
    """
    runs = scan_network_datagram(data)
    if runs is None:
        return [], [], True
    traffic: list[tuple[int, int, int, int, int]] = []
    positions: list[tuple[int, int, tuple[float, ...]]] = []
    for _, run_traffic, run_positions, run_seqs, _ in runs:
        traffic += run_traffic
        positions += run_positions
        if seqs is not None:
            seqs += run_seqs
    return traffic, positions, False


SourceRun = tuple[int, list[tuple[int, int, int, int, int]], list[tuple[int, int, tuple[float, ...]]], list[int],
                  dict[tuple[int, int, int], int]]
"""One run of :func:`scan_network_datagram`: ``(sysid, traffic, positions, seqs, counts)``."""


def scan_network_datagram(data: bytes) -> list[SourceRun] | None:
    """:func:`protocol.rxfilter.split_by_source` and :func:`scan_traffic_datagram` of every run in one walk, for a
    datagram from an address several vehicles share (one endpoint per network).

    Returns the runs of consecutive frames from one sender system, in order, each ``(sysid, traffic, positions,
    seqs, counts)``: the run's :func:`scan_traffic_datagram` rows, ``seq | sysid << 8 | compid << 16`` of each of
    its frames, and its frames per ``(sysid, compid, message id)`` (in the order of their first frame). None when
    any frame is not an unsigned MAVLink 2 ADSB_VEHICLE or LOCAL_POSITION_NED with a correct CRC (or there are bytes
    outside frames): the caller then splits and sifts the datagram the normal way, so that every frame is still
    accounted for exactly once.

    The walk, the CRC checks and the payloads' values are one compiled pass (:func:`_walk_network`); what is left in
    Python is one tuple per frame.
    """
    k, hdr, adsb, lp_ms, lp_f, runs_at = _walk_network(np.frombuffer(data, dtype=np.uint8), _ADSB_ID, _ADSB_EXTRA[0],
                                                        _LPN_ID, _LPN_EXTRA[0])
    if k < 0:
        return None
    traffic = list(map(tuple, adsb.tolist()))
    cols = hdr.T.tolist()  # sysid, compid, packed seq, msgid, row
    sysids, compids, packed, msgids = cols[0], cols[1], cols[2], cols[3]
    lpn = [j for j in range(k) if msgids[j] != _ADSB_ID]
    positions = [(sysids[j], compids[j], (ms, *f)) for j, ms, f in zip(lpn, lp_ms.tolist(), lp_f.tolist(), strict=True)]
    runs: list[SourceRun] = []
    for r0, r1, t0, t1, l0, l1 in runs_at.tolist():
        sysid = sysids[r0]
        counts: dict[tuple[int, int], int] = {}
        for key in zip(compids[r0:r1], msgids[r0:r1], strict=True):
            counts[key] = counts.get(key, 0) + 1
        runs.append((sysid, traffic[t0:t1], positions[l0:l1], packed[r0:r1],  # type: ignore[arg-type]
                     {(sysid, c, m): n for (c, m), n in counts.items()}))
    return runs


@njit(cache=True)
def _walk_network(buf: np.ndarray, adsb_id: int, adsb_extra: int, lpn_id: int, lpn_extra: int
                  ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The compiled walk of :func:`scan_network_datagram` over ``buf`` (uint8 [n], whole frames).

    Returns ``(k, hdr, adsb, lp_ms, lp_f, runs)``: ``k`` frames (-1: a frame that is not an unsigned MAVLink 2
    ADSB_VEHICLE or LOCAL_POSITION_NED with a correct CRC, or bytes outside frames); ``hdr`` int64 [k, 5] per frame
    ``(sysid, compid, seq | sysid << 8 | compid << 16, msgid, j)`` with ``j`` its row in ``adsb`` (int64 [ka, 5]:
    ICAO address, lat and lon (degE7), heading (cdeg), horizontal speed (cm/s)) or in ``lp_ms`` (int64 [kl]:
    time_boot_ms) and ``lp_f`` (float32 [kl, 6]: x, y, z (m, NED), vx, vy, vz (m/s, NED)); ``runs`` int64 [r, 6]
    per run of consecutive frames from one system: its frames ``[f0, f1)``, ADSB rows ``[a0, a1)`` and
    LOCAL_POSITION_NED rows ``[l0, l1)``. A truncated payload's missing bytes are zeros (MAVLink 2)."""
    table = np.zeros(256, dtype=np.int64)  # CRC-16/MCRF4XX, reflected 0x1021
    for t in range(256):
        c = t
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
        table[t] = c
    n = buf.size
    cap = n // 12 + 1
    hdr = np.empty((cap, 5), dtype=np.int64)
    adsb = np.empty((cap, 5), dtype=np.int64)
    lp_ms = np.empty(cap, dtype=np.int64)
    lp_bits = np.zeros(cap * 6, dtype=np.uint32)
    runs = np.empty((cap, 6), dtype=np.int64)
    none = (-1, hdr[:0], adsb[:0], lp_ms[:0], lp_bits[:0].view(np.float32).reshape(0, 6), runs[:0])  # not for us
    nr = 0
    k = 0
    ka = 0
    kl = 0
    i = 0
    while i < n:
        if buf[i] != 0xFD or i + 12 > n or buf[i + 2] != 0:
            return none
        plen = int(buf[i + 1])
        end = i + 12 + plen
        if end > n:
            return none
        msgid = int(buf[i + 7]) | (int(buf[i + 8]) << 8) | (int(buf[i + 9]) << 16)
        if msgid == adsb_id:
            extra = adsb_extra
        elif msgid == lpn_id:
            extra = lpn_extra
        else:
            return none
        crc = 0xFFFF
        for j in range(i + 1, i + 10 + plen):
            crc = (crc >> 8) ^ table[(crc ^ int(buf[j])) & 0xFF]
        crc = (crc >> 8) ^ table[(crc ^ extra) & 0xFF]
        if crc != (int(buf[end - 2]) | (int(buf[end - 1]) << 8)):
            return none
        sysid = int(buf[i + 5])
        compid = int(buf[i + 6])
        if nr == 0 or hdr[k - 1, 0] != sysid:  # a new run: close the last one
            if nr > 0:
                runs[nr - 1, 1] = k
                runs[nr - 1, 3] = ka
                runs[nr - 1, 5] = kl
            runs[nr, 0] = k
            runs[nr, 2] = ka
            runs[nr, 4] = kl
            nr += 1
        p = i + 10
        hdr[k, 0] = sysid
        hdr[k, 1] = compid
        hdr[k, 2] = int(buf[i + 4]) | (sysid << 8) | (compid << 16)
        hdr[k, 3] = msgid
        if msgid == adsb_id:  # ICAO_address u32, lat i32, lon i32, altitude i32, heading u16, hor_velocity u16
            hdr[k, 4] = ka
            adsb[ka, 0] = _le(buf, p, 0, 4, plen)
            adsb[ka, 1] = _signed32(_le(buf, p, 4, 4, plen))
            adsb[ka, 2] = _signed32(_le(buf, p, 8, 4, plen))
            adsb[ka, 3] = _le(buf, p, 16, 2, plen)
            adsb[ka, 4] = _le(buf, p, 18, 2, plen)
            ka += 1
        else:  # time_boot_ms u32, then x, y, z, vx, vy, vz float32
            hdr[k, 4] = kl
            lp_ms[kl] = _le(buf, p, 0, 4, plen)
            for f in range(6):
                lp_bits[kl * 6 + f] = np.uint32(_le(buf, p, 4 + 4 * f, 4, plen))
            kl += 1
        k += 1
        i = end
    if nr > 0:
        runs[nr - 1, 1] = k
        runs[nr - 1, 3] = ka
        runs[nr - 1, 5] = kl
    return k, hdr[:k], adsb[:ka], lp_ms[:kl], lp_bits[:kl * 6].view(np.float32).reshape(kl, 6), runs[:nr]


@njit(cache=True, inline="always")
def _le(buf: np.ndarray, p: int, off: int, size: int, plen: int) -> int:
    """The little-endian unsigned integer of ``size`` bytes at payload offset ``off`` (payload at ``buf[p:]``, ``plen``
    bytes long; bytes past it read as zero)."""
    v = 0
    for b in range(size):
        if off + b < plen:
            v |= int(buf[p + off + b]) << (8 * b)
    return v


@njit(cache=True, inline="always")
def _signed32(v: int) -> int:
    """``v`` (0..2^32-1) as a signed 32-bit integer."""
    return v - (1 << 32) if v >= (1 << 31) else v


# ---------------------------------------------------------------- records: what a group controller and the simulator
# take without message objects beyond the two telemetry messages above (issue 16, the ArduPlane adapter's traffic)

_GPI_ID = int(_mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
_VFR_ID = int(_mav.MAVLINK_MSG_ID_VFR_HUD)
_ACK_ID = int(_mav.MAVLINK_MSG_ID_COMMAND_ACK)
_HB_ID = int(_mav.MAVLINK_MSG_ID_HEARTBEAT)
_CMD_INT_ID = int(_mav.MAVLINK_MSG_ID_COMMAND_INT)


def _record_table() -> dict[int, tuple[bytes, struct.Struct | None, int]]:
    """msgid -> (CRC_EXTRA byte, payload struct or None for ADSB_VEHICLE's head, full payload length)."""
    out: dict[int, tuple[bytes, struct.Struct | None, int]] = {}
    for cls in (_mav.MAVLink_adsb_vehicle_message, _mav.MAVLink_local_position_ned_message,
                _mav.MAVLink_global_position_int_message, _mav.MAVLink_vfr_hud_message,
                _mav.MAVLink_command_ack_message, _mav.MAVLink_heartbeat_message):
        unpacker = struct.Struct(cls.unpacker.format)
        out[int(cls.id)] = (bytes([cls.crc_extra]), None if cls.id == _ADSB_ID else unpacker, unpacker.size)
    return out


_RECORDS = _record_table()
RECORD_IDS: frozenset[int] = frozenset(_RECORDS)
"""Message ids :func:`scan_records` takes: ADSB_VEHICLE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD,
COMMAND_ACK, HEARTBEAT."""

Record = tuple[int, int, int, int, int, tuple[Any, ...]]
"""One frame of :func:`scan_records`: ``(msgid, compid, seq, start, plen, values)``: values in wire order as
pymavlink's payload struct unpacks them (ADSB_VEHICLE: the traffic row ``(icao, lat_e7, lon_e7, heading_cdeg,
hor_velocity_cms)`` of :func:`scan_traffic_datagram`), ``start`` the frame's offset and ``plen`` its payload length
(for :meth:`FastDecoder.decode_verified` of a frame the caller hands on as a message)."""

RecordRun = tuple[int, list[Record], list[int], dict[tuple[int, int, int], int]]
"""One run of :func:`scan_records`: ``(sysid, records, seqs, counts)`` as :data:`SourceRun`'s."""


def scan_records(data: bytes) -> list[RecordRun] | None:
    """:func:`scan_network_datagram` for the messages of :data:`RECORD_IDS`: the runs of consecutive frames from
    one sender system, in order, each frame unpacked into a :data:`Record`.

    None when any frame is not an unsigned MAVLink 2 frame of those ids with a correct CRC (or there are bytes
    outside frames): the caller then takes the datagram the normal way (split, sift, parse), so that every frame
    is still accounted for exactly once.
    """
    runs: list[RecordRun] = []
    i = 0
    n = len(data)
    crc = crc16.mcrf4xx
    table = _RECORDS
    cur = -1
    records: list[Record] = []
    seqs: list[int] = []
    counts: dict[tuple[int, int, int], int] = {}
    while i < n:
        if data[i] != 0xFD or i + 12 > n or data[i + 2] != 0:
            return None
        plen = data[i + 1]
        end = i + 12 + plen
        if end > n:
            return None
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        entry = table.get(msgid)
        if entry is None:
            return None
        extra, unpacker, full = entry
        if crc(extra, crc(data[i + 1:i + 10 + plen], 0xFFFF)) != (data[end - 2] | (data[end - 1] << 8)):
            return None
        sysid = data[i + 5]
        if sysid != cur:
            records, seqs, counts = [], [], {}
            runs.append((sysid, records, seqs, counts))
            cur = sysid
        compid = data[i + 6]
        seq = data[i + 4]
        seqs.append(seq | (sysid << 8) | (compid << 16))
        key = (sysid, compid, msgid)
        counts[key] = counts.get(key, 0) + 1
        payload = data[i + 10:i + 10 + plen]
        if unpacker is None:  # ADSB_VEHICLE: the head a controller uses
            if plen < 20:
                payload = payload + bytes(20 - plen)
            icao, lat, lon, _, hdg, hv = _ADSB_HEAD.unpack_from(payload)
            values: tuple[Any, ...] = (icao, lat, lon, hdg, hv)
        else:
            if plen < full:
                payload = payload + bytes(full - plen)
            values = unpacker.unpack_from(payload)
        records.append((msgid, compid, seq, i, plen, values))
        i = end
    return runs


_CMD_INT = struct.Struct(_mav.MAVLink_command_int_message.unpacker.format)  # param1..4, x, y, z, command, ts, tc,
# frame, current, autocontinue
_CMD_INT_EXTRA = bytes([_mav.MAVLink_command_int_message.crc_extra])

CommandFrame = tuple[int, int, int, int, int, tuple[Any, ...]]
"""One frame of :func:`scan_command_int`: ``(sysid, compid, seq, start, plen, values)``, values in wire order
``(param1, param2, param3, param4, x, y, z, command, target_system, target_component, frame, current,
autocontinue)``."""


def scan_command_int(data: bytes) -> list[CommandFrame] | None:
    """Every frame of ``data`` if it is nothing but whole unsigned MAVLink 2 COMMAND_INT frames with a correct CRC
    (what the ArduPlane adapter sends a network each frame), unpacked without message objects; else None (the
    caller parses the datagram the normal way)."""
    out: list[CommandFrame] = []
    i = 0
    n = len(data)
    crc = crc16.mcrf4xx
    full = _CMD_INT.size
    while i < n:
        if data[i] != 0xFD or i + 12 > n or data[i + 2] != 0 or data[i + 7] != _CMD_INT_ID or data[i + 8] != 0 \
                or data[i + 9] != 0:
            return None
        plen = data[i + 1]
        end = i + 12 + plen
        if end > n:
            return None
        if crc(_CMD_INT_EXTRA, crc(data[i + 1:i + 10 + plen], 0xFFFF)) != (data[end - 2] | (data[end - 1] << 8)):
            return None
        payload = data[i + 10:i + 10 + plen]
        if plen < full:
            payload = payload + bytes(full - plen)
        out.append((data[i + 5], data[i + 6], data[i + 4], i, plen, _CMD_INT.unpack_from(payload)))
        i = end
    return out or None
