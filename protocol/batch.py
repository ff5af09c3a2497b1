"""Vectorised MAVLink 2 batch encoder and decoder (numpy), for one message type at a time.

Theory of operation
-------------------
The simulator emits the same few telemetry messages for thousands of aircraft every tick.  pymavlink
costs ~12 µs to encode one message; here we build all N frames of one message type at once:

1. *Payload.*  A packed little-endian numpy structured array with pymavlink's wire layout (see
   :mod:`protocol._layout`) is filled column by column from the field arrays (shape [N], or [N, k] for
   ``type[k]`` arrays, ``S<k>`` for ``char[k]``) and viewed as a ``uint8`` matrix [N, L].
2. *Truncation.*  MAVLink 2 drops trailing zero bytes of the payload, keeping at least one byte (exactly
   what pymavlink's ``_pack`` does); the per-row payload length is found with one ``argmax``.
3. *Header.*  Columns of a [N, 12 + L] frame matrix: 0xFD, len, incompat 0, compat 0, seq, sysid,
   compid, msgid (3 bytes LE).
4. *CRC.*  CRC-16/MCRF4XX (x25) with a 256-entry table, advanced for all N rows at once column by
   column: header bytes 1..9, payload bytes while ``j < len``, then the CRC_EXTRA byte at ``j == len``
   (a ``np.where`` keeps rows that are already finished).
5. *Pack.*  The CRC goes to columns ``10+len`` and ``11+len`` of each row; a boolean mask over the
   matrix gathers the variable-length rows into one ``bytes`` buffer, with offsets from a cumsum.

The output is byte-identical to pymavlink (property-tested in ``tests/protocol``).  Unsigned frames
only: signed telemetry goes through :class:`protocol.codec.Encoder`.

:class:`BatchDecoder` is the inverse for many frames of one type: frames are gathered into a zero-padded
matrix, header/length/CRC are checked vectorised (bad frames are flagged in ``valid``, never raised, in
the jax-md "errors are data" style) and the payload matrix is viewed as the structured dtype.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from ._layout import MessageLayout, build_layout, x25_table
from .errors import EncodeError, InvalidArgumentError

__all__ = ["BatchEncoder", "BatchDecoder", "EncodedBatch", "DecodedBatch", "x25_crc_rows", "restamp_frames", "restamp_frame",
           "seq_crc_table", "unpack_payloads", "scan_datagram"]


@dataclass(frozen=True)
class EncodedBatch:
    """N encoded frames stored back to back.

    Attributes:
        buffer: all frames concatenated (ready to send as one stream, or sliced per datagram).
        offsets: int64 array [N + 1]; frame ``i`` is ``buffer[offsets[i]:offsets[i + 1]]``.
    """

    buffer: bytes
    offsets: np.ndarray

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getitem__(self, i: int) -> bytes:
        return self.buffer[int(self.offsets[i]) : int(self.offsets[i + 1])]

    def packets(self) -> list[bytes]:
        """Return the frames as a list of ``bytes`` (one per aircraft)."""
        b = self.buffer
        o = self.offsets.tolist()
        return [b[o[i] : o[i + 1]] for i in range(len(o) - 1)]


@dataclass(frozen=True)
class DecodedBatch:
    """Field arrays decoded from N frames of one message type.

    Attributes:
        fields: field name -> array [N] (or [N, k] for arrays; ``S<k>`` bytes for char arrays, numpy
            strips trailing NULs on element access).  Values of invalid rows are unspecified.
        sysid: uint8 [N] source system ids.
        compid: uint8 [N] source component ids.
        seq: uint8 [N] sequence numbers.
        valid: bool [N]; False if the frame is not an unsigned MAVLink 2 frame of this type with a
            consistent length and a correct CRC.
    """

    fields: dict[str, np.ndarray]
    sysid: np.ndarray
    compid: np.ndarray
    seq: np.ndarray
    valid: np.ndarray

    def __len__(self) -> int:
        return len(self.valid)


def x25_crc_rows(
    table: np.ndarray, rows: np.ndarray, lengths: np.ndarray, extra: int, start: int = 0
) -> np.ndarray:
    """CRC-16/MCRF4XX of each row's first ``lengths[r]`` bytes (from column ``start``) then ``extra``.

    Args:
        table: the 256-entry table from :func:`protocol._layout.x25_table`.
        rows: uint8 matrix [N, W].
        lengths: int array [N]; bytes of each row to include (``start + lengths <= W``).
        extra: one final byte appended to every row (the message's CRC_EXTRA).
        start: first column to include.

    Returns:
        uint16 array [N] of CRCs.
    """
    n = rows.shape[0]
    if n == 0:
        return np.full(0, 0xFFFF, dtype=np.uint16)
    lengths = np.ascontiguousarray(lengths, dtype=np.int64)
    if rows.dtype != np.uint8 or int(lengths.min()) < 0 or int(lengths.max()) > rows.shape[1] - start:
        # a row may run past the matrix: bytes beyond it are replaced by ``extra`` (numpy path)
        return _x25_crc_rows_np(table, rows, lengths, extra, start)
    return _x25_crc_rows_nb(table, rows, lengths, np.uint8(extra), start)


@njit(cache=True)
def _x25_crc_rows_nb(table: np.ndarray, rows: np.ndarray, lengths: np.ndarray, extra: np.uint8,
                     start: int) -> np.ndarray:
    n = rows.shape[0]
    out = np.empty(n, dtype=np.uint16)
    for r in range(n):
        crc = np.uint16(0xFFFF)
        for j in range(start, start + lengths[r]):
            crc = (crc >> np.uint16(8)) ^ table[(crc ^ rows[r, j]) & np.uint16(0xFF)]
        crc = (crc >> np.uint16(8)) ^ table[(crc ^ extra) & np.uint16(0xFF)]
        out[r] = crc
    return out


def _x25_crc_rows_np(table: np.ndarray, rows: np.ndarray, lengths: np.ndarray, extra: int,
                     start: int) -> np.ndarray:
    n = rows.shape[0]
    crc = np.full(n, 0xFFFF, dtype=np.uint16)
    lmin = int(lengths.min())
    lmax = int(lengths.max())
    extra_col = np.full(n, extra, dtype=np.uint8)
    # Columns every row includes: no masking needed (in-place ops, np.take: ~4 ufunc calls per column).
    idx = np.empty(n, dtype=np.uint16)
    looked = np.empty(n, dtype=np.uint16)
    cols = np.ascontiguousarray(rows[:, start : start + lmin].T)
    for j in range(lmin):
        np.bitwise_xor(crc, cols[j], out=idx)
        np.bitwise_and(idx, 0xFF, out=idx)
        np.right_shift(crc, 8, out=crc)
        np.take(table, idx, out=looked)
        np.bitwise_xor(crc, looked, out=crc)
    for j in range(lmin, lmax + 1):
        if j < rows.shape[1] - start:
            byte = np.where(j < lengths, rows[:, start + j], extra_col)
        else:
            byte = extra_col
        new = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
        crc = np.where(j <= lengths, new, crc)
    return crc


def _as_column(layout: MessageLayout, name: str, code: str, alen: int, value: Any, n: int) -> np.ndarray:
    """Convert and range-check one field's values for ``n`` rows."""
    target = layout.dtype.fields[name][0]  # type: ignore[index]
    if code == "c":
        width = max(alen, 1)
        if isinstance(value, np.ndarray) and value.dtype.kind == "S" and value.shape == (n,):
            if value.dtype.itemsize > width and (np.char.str_len(value) > width).any():
                k = int(np.argmax(np.char.str_len(value) > width))
                raise EncodeError(layout.name, name, f"row {k}: {value[k]!r} longer than char[{width}]")
            return value.astype(f"S{width}")
        if isinstance(value, str | bytes):
            value = [value] * n
        items = []
        for k, v in enumerate(value if not isinstance(value, np.ndarray) else value.tolist()):
            b = v.encode("ascii") if isinstance(v, str) else bytes(v)
            if len(b) > width:
                raise EncodeError(layout.name, name, f"row {k}: {b!r} longer than char[{width}]")
            items.append(b)
        arr = np.array(items, dtype=f"S{width}")
        if arr.shape != (n,):
            raise EncodeError(layout.name, name, f"expected {n} strings, got shape {arr.shape}")
        return arr
    a = np.asarray(value)
    shape = (n, alen) if alen else (n,)
    if a.ndim == 0 and n:
        # a scalar: check it once, the structured assignment broadcasts it to every row
        return _as_column(layout, name, code, alen, a.reshape(1), 1).reshape(())
    if a.shape != shape:
        try:
            a = np.broadcast_to(a, shape)
        except ValueError:
            raise EncodeError(layout.name, name, f"shape {a.shape} does not broadcast to {shape}") from None
    base = target.base if alen else target
    if code in "fd":
        if a.dtype.kind not in "fiub":
            raise EncodeError(layout.name, name, f"dtype {a.dtype} is not numeric")
        with np.errstate(over="ignore", invalid="ignore"):
            out = a.astype(base)
        inf = np.isinf(out)
        if inf.any() and (bad := inf & np.isfinite(a.astype(np.float64))).any():
            k = np.argwhere(bad)[0]
            raise EncodeError(layout.name, name, f"value {a[tuple(k)]!r} at {tuple(int(x) for x in k)} "
                                                 f"overflows {base}")
        return out
    info = _iinfo(base)
    if a.dtype.kind == "f":
        if not np.all(np.isfinite(a)) or np.any(a != np.floor(a)):
            k = np.argwhere(~np.isfinite(a) | (a != np.floor(a)))[0]
            raise EncodeError(layout.name, name, f"non-integral value {a[tuple(k)]!r} for {base}")
    elif a.dtype.kind not in "iub":
        raise EncodeError(layout.name, name, f"dtype {a.dtype} is not an integer type")
    if a.size:
        lo, hi = a.min(), a.max()
        if lo < info.min or hi > info.max:
            bad_v = lo if lo < info.min else hi
            raise EncodeError(layout.name, name, f"value {bad_v} out of range [{info.min}, {info.max}] "
                                                 f"for {base}")
    return a.astype(base)


@functools.cache
def _iinfo(dtype: np.dtype) -> Any:
    """``np.iinfo(dtype)``, made once per integer dtype."""
    return np.iinfo(dtype)


_SCALAR_CACHE_SIZE = 4096
"""Converted scalar field values one :class:`BatchEncoder` keeps (a bound: floats of a scalar field may vary)."""


def _ids(name: str, value: Any, n: int) -> np.ndarray:
    a = np.broadcast_to(np.asarray(value), (n,))
    if a.dtype.kind not in "iu":
        raise InvalidArgumentError(f"{name} must be integers, got dtype {a.dtype}")
    if a.size and (a.min() < 0 or a.max() > 255):
        raise InvalidArgumentError(f"{name} must be 0..255, got range [{a.min()}, {a.max()}]")
    return a.astype(np.uint8)


class BatchEncoder:
    """Encode N unsigned MAVLink 2 frames of one message type from field arrays.

    Args:
        message: message name (``"GLOBAL_POSITION_INT"``), id or pymavlink class.

    Raises:
        InvalidArgumentError: if the message is unknown.
    """

    def __init__(self, message: str | int | type) -> None:
        self.layout = build_layout(message)
        self._table = x25_table()
        self._wire = frozenset(self.layout.wire_fields)
        self._columns = tuple(zip(self.layout.wire_fields, self.layout.wire_codes, self.layout.array_lengths,
                                  strict=True))
        self._scalars: dict[tuple[str, type, Any], np.ndarray] = {}
        """(field, type, value) of a Python or numpy scalar -> its checked column (:meth:`_column`)."""

    def _column(self, name: str, code: str, alen: int, value: Any, n: int) -> np.ndarray:
        """:func:`_as_column`, with the checked conversion of a scalar (the same for every ``n``) kept."""
        if n and not alen and code != "c" and isinstance(value, int | float | np.number):
            key = (name, type(value), value)
            col = self._scalars.get(key)
            if col is None:
                col = _as_column(self.layout, name, code, alen, value, n)
                if len(self._scalars) >= _SCALAR_CACHE_SIZE:
                    self._scalars.clear()
                self._scalars[key] = col
            return col
        return _as_column(self.layout, name, code, alen, value, n)

    def encode(
        self, fields: Mapping[str, Any], *, sysid: Any, compid: Any, seq: Any, n: int | None = None
    ) -> EncodedBatch:
        """Encode one frame per row.

        Args:
            fields: field name -> array-like [N] ([N, k] for ``type[k]``, list of str/bytes for
                ``char[k]``) or scalar (broadcast).  Fields with a default in pymavlink's ``<name>_encode``
                (extensions, HEARTBEAT ``mavlink_version``) may be omitted.  Units are MAVLink's.
            sysid: source system id per row (array [N] or scalar), 0..255.
            compid: source component id per row, 0..255.
            seq: sequence number per row, 0..255 (the caller owns the per-aircraft counters).
            n: number of rows; inferred from the longest array argument when omitted.

        Returns:
            The :class:`EncodedBatch`.

        Raises:
            EncodeError: missing/unknown field, value out of range, non-integral value for an int field.
            InvalidArgumentError: bad sysid/compid/seq.
        """
        lay = self.layout
        unknown = set(fields) - self._wire
        if unknown:
            raise EncodeError(lay.name, sorted(unknown)[0], f"unknown field(s) {sorted(unknown)}")
        if n is None:
            n = 1
            for v in (sysid, compid, seq, *fields.values()):
                if isinstance(v, str | bytes):
                    continue
                shape = np.shape(v)
                if shape:
                    n = max(n, shape[0])
        rec = np.zeros(n, dtype=lay.dtype)
        for name, code, alen in self._columns:
            if name in fields:
                value = fields[name]
            elif name in lay.defaults:
                value = lay.defaults[name]
            else:
                raise EncodeError(lay.name, name, "missing field (no default)")
            rec[name] = self._column(name, code, alen, value, n)
        L = lay.payload_len
        payload = rec.view(np.uint8).reshape(n, L)
        buf, offsets = _pack_frames(payload, _ids("seq", seq, n), _ids("sysid", sysid, n), _ids("compid", compid, n),
                                    lay.msgid, lay.crc_extra, self._table)
        return EncodedBatch(buffer=buf.tobytes(), offsets=offsets)


@njit(cache=True)
def _pack_frames(payload: np.ndarray, seq: np.ndarray, sysid: np.ndarray, compid: np.ndarray, msgid: int,
                 crc_extra: int, table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steps 2-5 of the module docstring in one compiled pass: truncate, header, CRC, pack."""
    n, L = payload.shape
    plen = np.empty(n, dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int64)
    for r in range(n):
        k = L
        while k > 1 and payload[r, k - 1] == 0:
            k -= 1
        plen[r] = k
        offsets[r + 1] = offsets[r] + k + 12
    out = np.empty(offsets[n], dtype=np.uint8)
    extra = np.uint16(crc_extra)
    for r in range(n):
        o = offsets[r]
        k = plen[r]
        out[o] = 0xFD
        out[o + 1] = k
        out[o + 2] = 0
        out[o + 3] = 0
        out[o + 4] = seq[r]
        out[o + 5] = sysid[r]
        out[o + 6] = compid[r]
        out[o + 7] = msgid & 0xFF
        out[o + 8] = (msgid >> 8) & 0xFF
        out[o + 9] = (msgid >> 16) & 0xFF
        for j in range(k):
            out[o + 10 + j] = payload[r, j]
        crc = np.uint16(0xFFFF)
        for j in range(1, 10 + k):
            crc = (crc >> np.uint16(8)) ^ table[(crc ^ np.uint16(out[o + j])) & np.uint16(0xFF)]
        crc = (crc >> np.uint16(8)) ^ table[(crc ^ extra) & np.uint16(0xFF)]
        out[o + 10 + k] = crc & 0xFF
        out[o + 11 + k] = crc >> 8
    return out, offsets


def seq_crc_table(table: np.ndarray) -> np.ndarray:
    """What changing a MAVLink 2 frame's sequence byte does to its CRC: ``[262, 256]`` uint16 table ``D``.

    The CRC (X.25, the table of :func:`protocol._layout.x25_table`) is linear over GF(2) in its input
    bytes, so flipping the bits ``d`` of one byte that is followed by ``m`` more bytes changes the CRC by
    ``D[m, d]`` whatever the other bytes are: the CRC, from register 0, of ``d`` then ``m`` zero bytes.
    Behind the sequence byte (byte 4) of a frame with payload length ``L`` come ``L + 5`` header and
    payload bytes and the CRC_EXTRA byte: ``m = L + 6``.
    """
    d = np.arange(256)
    out = np.empty((262, 256), dtype=np.uint16)
    reg = table[d].astype(np.uint16)
    for m in range(262):
        out[m] = reg
        reg = (reg >> np.uint16(8)) ^ table[reg & np.uint16(0xFF)]
    return out


def restamp_frames(buffer: np.ndarray, start: np.ndarray, seq: np.ndarray, dtable: np.ndarray) -> None:
    """Give MAVLink 2 frames new sequence numbers, in place, and correct their CRCs.

    One encoding can then serve several links, each with its own sequence counter (a MAVLink
    channel numbers its own packets). Only the seq byte and the CRC change (by :func:`seq_crc_table`,
    no pass over the payload); a signed frame's signature covers both and must be made again
    (:func:`protocol.signing.resign_frame`).

    Args:
        buffer: uint8 array holding the frames (modified in place).
        start: int64 [F] byte offset of each frame in ``buffer`` (its 0xFD).
        seq: [F] new sequence numbers (taken modulo 256).
        dtable: :func:`seq_crc_table`.

    Raises:
        InvalidArgumentError: a frame does not start with 0xFD or runs past the buffer (nothing is changed).
    """
    start = np.ascontiguousarray(start, dtype=np.int64)
    if start.size == 0:
        return
    if buffer.dtype != np.uint8 or buffer.ndim != 1:
        raise InvalidArgumentError(f"buffer must be a 1-D uint8 array, got {buffer.dtype} {buffer.shape}")
    bad = int(_check_frames(buffer, start))
    if bad >= 0:
        raise InvalidArgumentError(f"no MAVLink 2 frame at byte {int(start[bad])} (frame {bad}) of a "
                                   f"{buffer.size}-byte buffer")
    _restamp(buffer, start, np.ascontiguousarray(seq, dtype=np.int64), dtable)


def restamp_frame(frame: bytes, seq: int, dtable: np.ndarray) -> bytearray:
    """One frame of :func:`restamp_frames`, returned as a new ``bytearray``.

    Raises:
        InvalidArgumentError: ``frame`` is not one whole MAVLink 2 frame.
    """
    n = len(frame)
    if n < 12 or frame[0] != 0xFD or 12 + frame[1] + (13 if frame[2] & 0x01 else 0) != n:
        raise InvalidArgumentError(f"not one whole MAVLink 2 frame ({n} bytes)")
    out = bytearray(frame)
    k = out[1]
    delta = int(dtable[k + 6, (out[4] ^ seq) & 0xFF])
    out[4] = seq & 0xFF
    out[10 + k] ^= delta & 0xFF
    out[11 + k] ^= delta >> 8
    return out


@njit(cache=True)
def _check_frames(buffer: np.ndarray, start: np.ndarray) -> int:
    """Index of the first frame that is not a whole MAVLink 2 frame inside ``buffer``, or -1."""
    n = buffer.shape[0]
    for f in range(start.shape[0]):
        o = start[f]
        if o < 0 or o + 12 > n or buffer[o] != 0xFD or o + 12 + buffer[o + 1] > n:
            return f
    return -1


@njit(cache=True)
def _restamp(buffer: np.ndarray, start: np.ndarray, seq: np.ndarray, dtable: np.ndarray) -> None:
    for f in range(start.shape[0]):
        o = start[f]
        k = np.int64(buffer[o + 1])
        new = seq[f] & 0xFF
        delta = dtable[k + 6, (np.int64(buffer[o + 4]) ^ new) & 0xFF]
        buffer[o + 4] = new
        buffer[o + 10 + k] ^= delta & 0xFF
        buffer[o + 11 + k] ^= delta >> 8


def unpack_payloads(buffer: np.ndarray, start: np.ndarray, payload_len: int, crc_extra: int,
                    table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CRC check and zero-padded payloads of unsigned MAVLink 2 frames of one message type stored in ``buffer``.

    For frames whose header the caller has already checked (start marker, unsigned, the message id): one compiled
    pass, no per-frame Python.

    Args:
        buffer: uint8 array [B] holding the frames.
        start: int64 [K] byte offset of each frame (its 0xFD).
        payload_len: the message's full payload length ``L`` (bytes).
        crc_extra: the message's CRC_EXTRA byte.
        table: :func:`protocol._layout.x25_table`.

    Returns:
        ``(valid [K] bool, payload [K, L] uint8)``: ``valid`` is False for a frame that runs past the buffer, whose
        payload is longer than ``L`` or whose CRC is wrong (its payload row is then unspecified); a valid row holds
        the frame's payload, zero-padded to ``L`` (MAVLink 2 truncates trailing zeros), ready to view as the
        layout's dtype.
    """
    start = np.ascontiguousarray(start, dtype=np.int64)
    return _unpack_payloads(buffer, start, payload_len, np.uint16(crc_extra), table)


@njit(cache=True)
def _unpack_payloads(buffer: np.ndarray, start: np.ndarray, payload_len: int, extra: np.uint16,
                     table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = start.shape[0]
    n = buffer.shape[0]
    valid = np.zeros(k, dtype=np.bool_)
    out = np.zeros((k, payload_len), dtype=np.uint8)
    for f in range(k):
        o = start[f]
        if o < 0 or o + 12 > n:
            continue
        plen = np.int64(buffer[o + 1])
        if plen > payload_len or o + 12 + plen > n:
            continue
        crc = np.uint16(0xFFFF)
        for j in range(1, 10 + plen):
            crc = (crc >> np.uint16(8)) ^ table[(crc ^ np.uint16(buffer[o + j])) & np.uint16(0xFF)]
        crc = (crc >> np.uint16(8)) ^ table[(crc ^ extra) & np.uint16(0xFF)]
        if crc != (np.uint16(buffer[o + 10 + plen]) | (np.uint16(buffer[o + 11 + plen]) << np.uint16(8))):
            continue
        valid[f] = True
        for j in range(plen):
            out[f, j] = buffer[o + 10 + j]
    return valid, out


def scan_datagram(data: bytes, msgid: int, payload_len: int, crc_extra: int,
                  table: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The frames of a datagram that holds nothing but whole unsigned MAVLink 2 frames of message ``msgid``.

    Args:
        data: the datagram.
        msgid: the message id every frame must have.
        payload_len: the message's full payload length ``L`` (bytes).
        crc_extra: the message's CRC_EXTRA byte.
        table: :func:`protocol._layout.x25_table`.

    Returns:
        None if ``data`` is empty or anything but such frames back to back (signed, another message, a frame
        cut short), else ``(bounds [K, 2] int64, valid [K] bool, payload [K, L] uint8)``: frame ``k`` is
        ``data[bounds[k, 0]:bounds[k, 1]]``; ``valid`` as :func:`unpack_payloads` (a correct CRC and a payload of at
        most ``L`` bytes); ``payload`` its first ``L`` payload bytes, zero-padded (whatever the CRC).
    """
    buf = np.frombuffer(data, dtype=np.uint8)
    bounds, valid, payload = _scan_datagram(buf, msgid, payload_len, np.uint16(crc_extra), table)
    if bounds.shape[0] == 0:
        return None
    return bounds, valid, payload


@njit(cache=True)
def _scan_datagram(buf: np.ndarray, msgid: int, payload_len: int, extra: np.uint16,
                   table: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = buf.shape[0]
    k = 0
    i = np.int64(0)
    while i < n:  # count the frames (and check their headers)
        if (n - i < 12 or buf[i] != 0xFD or buf[i + 2] != 0 or buf[i + 7] != (msgid & 0xFF)
                or buf[i + 8] != ((msgid >> 8) & 0xFF) or buf[i + 9] != ((msgid >> 16) & 0xFF)):
            k = 0
            break
        end = i + 12 + np.int64(buf[i + 1])
        if end > n:
            k = 0
            break
        k += 1
        i = end
    bounds = np.empty((k, 2), dtype=np.int64)
    valid = np.zeros(k, dtype=np.bool_)
    out = np.zeros((k, payload_len), dtype=np.uint8)
    o = np.int64(0)
    for f in range(k):
        plen = np.int64(buf[o + 1])
        bounds[f, 0] = o
        bounds[f, 1] = o + 12 + plen
        for j in range(plen if plen < payload_len else payload_len):
            out[f, j] = buf[o + 10 + j]
        if plen <= payload_len:
            crc = np.uint16(0xFFFF)
            for j in range(1, 10 + plen):
                crc = (crc >> np.uint16(8)) ^ table[(crc ^ np.uint16(buf[o + j])) & np.uint16(0xFF)]
            crc = (crc >> np.uint16(8)) ^ table[(crc ^ extra) & np.uint16(0xFF)]
            valid[f] = crc == (np.uint16(buf[o + 10 + plen]) | (np.uint16(buf[o + 11 + plen]) << np.uint16(8)))
        o += 12 + plen
    return bounds, valid, out


class BatchDecoder:
    """Decode many unsigned MAVLink 2 frames of one message type into field arrays.

    Args:
        message: message name, id or pymavlink class.

    Raises:
        InvalidArgumentError: if the message is unknown.
    """

    def __init__(self, message: str | int | type) -> None:
        self.layout = build_layout(message)
        self._table = x25_table()

    def decode(self, frames: Sequence[bytes]) -> DecodedBatch:
        """Decode a list of single frames.

        Args:
            frames: one complete frame per item.

        Returns:
            The :class:`DecodedBatch` (check ``valid``).
        """
        lens = np.fromiter((len(f) for f in frames), dtype=np.int64, count=len(frames))
        offsets = np.zeros(len(frames) + 1, dtype=np.int64)
        np.cumsum(lens, out=offsets[1:])
        return self.decode_buffer(b"".join(frames), offsets)

    def decode_buffer(self, buffer: bytes, offsets: Any) -> DecodedBatch:
        """Decode frames stored back to back (e.g. an :class:`EncodedBatch`).

        Args:
            buffer: concatenated frames.
            offsets: int array [N + 1] of frame boundaries.

        Returns:
            The :class:`DecodedBatch` (check ``valid``).

        Raises:
            InvalidArgumentError: if the offsets are not non-decreasing within the buffer.
        """
        lay = self.layout
        L = lay.payload_len
        off = np.asarray(offsets, dtype=np.int64)
        n = len(off) - 1
        lens = np.diff(off)
        if n < 0 or (n and (lens.min() < 0 or off[0] < 0 or off[-1] > len(buffer))):
            raise InvalidArgumentError(f"offsets do not describe frames inside a {len(buffer)}-byte buffer")
        raw = np.frombuffer(buffer, dtype=np.uint8)
        width = max(int(lens.max()) if n else 0, L + 12)
        cols = np.arange(width)
        if raw.size:
            idx = np.minimum(off[:-1, None] + cols[None, :], raw.size - 1)
            m = np.where(cols[None, :] < lens[:, None], raw[idx], 0).astype(np.uint8)
        else:
            m = np.zeros((n, width), dtype=np.uint8)
        plen = m[:, 1].astype(np.int64)
        msgid = m[:, 7].astype(np.int64) | (m[:, 8].astype(np.int64) << 8) | (m[:, 9].astype(np.int64) << 16)
        valid = (lens >= 12) & (m[:, 0] == 0xFD) & (m[:, 2] == 0) & (msgid == lay.msgid) & (plen + 12 == lens)
        crc_len = np.where(valid, plen + 9, 0)
        crc = x25_crc_rows(self._table, m, crc_len, lay.crc_extra, start=1)
        rows = np.arange(n)
        lo = m[rows, np.minimum(10 + plen, width - 1)].astype(np.uint16)
        hi = m[rows, np.minimum(11 + plen, width - 1)].astype(np.uint16)
        valid &= (lo | (hi << 8)) == crc
        payload = np.where(np.arange(L)[None, :] < plen[:, None], m[:, 10 : 10 + L], 0).astype(np.uint8)
        rec = np.ascontiguousarray(payload).view(lay.dtype).reshape(n)
        fields = {name: rec[name] for name in lay.wire_fields}
        return DecodedBatch(fields=fields, sysid=m[:, 5].copy(), compid=m[:, 6].copy(), seq=m[:, 4].copy(),
                            valid=valid)
