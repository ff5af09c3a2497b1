"""Receive-side sieve (sans-I/O): every frame counted from its header, only the frames somebody uses kept.

A real autopilot streams more than a ground station uses (ArduPlane's default streams on a port: some 24
message types at 1 Hz, most of them ArduPilot's own). Decoding those costs time and, done wrong, loses the
loss count: a frame that is not decoded must still count for its link's sequence numbers, or every
undecoded frame shows as a lost packet. :func:`sift_frames` is the one place every received frame of a
vehicle link passes, before any decoding:

* every frame with a valid header (MAVLink 2 or 1, known incompat flags, a length that fits) and a good CRC
  (below) is noted:
  ``seq | sysid << 8 | compid << 16`` into ``seqs`` (for :meth:`protocol.linkloss.LinkLoss.note_frames`)
  and one more in ``counts[(sysid, compid, msgid)]``, whatever its message id;
* frames whose id is in ``wanted`` are handed on, in order, for decoding; the others are dropped, never
  decoded.

A frame is believed -- its sequence number counted -- only when its CRC checks (every id of ``crc_extra``:
ardupilotmega, common and fwswarm) or, for a MAVLink 2 id without CRC_EXTRA, when the data ends with it or the
frame after it checks (every MAVLink 1 id is in those dialects, so an unknown one is garbage); anything else
is garbage, skipped to the next start marker. So garbage with a 0xFD in it cannot invent a sequence number or
swallow the frames behind it (left: a garbage MAVLink 2 header with valid flags, an unknown id and a length
that ends exactly where a real frame starts). The CRC costs one C call per frame (``fastcrc``); nothing is
decoded.
"""

from __future__ import annotations

from collections.abc import Collection

from fastcrc import crc16

__all__ = ["SiftStats", "sift_frames", "split_by_source"]

_EXTRA = tuple(bytes((k,)) for k in range(256))  # CRC_EXTRA byte -> the one-byte string the CRC is fed


class SiftStats:
    """Counters of one link's sieve.

    Attributes:
        frames: frames noted (valid header).
        kept: frames handed on for decoding.
        dropped: frames dropped from their header (an id nobody uses).
        garbage_bytes: bytes skipped while hunting a frame start.
    """

    __slots__ = ("frames", "kept", "dropped", "garbage_bytes")

    def __init__(self) -> None:
        self.frames = 0
        self.kept = 0
        self.dropped = 0
        self.garbage_bytes = 0


def _frame_at(data: bytes, i: int, n: int) -> tuple[int, int, int, int] | None:
    """(frame length, msgid, packed seq, header length) of a frame header at ``i``, or None."""
    b0 = data[i]
    if b0 == 0xFD:
        if i + 12 > n or data[i + 2] & ~1:
            return None
        flen = data[i + 1] + 12 + (13 if data[i + 2] & 1 else 0)
        if i + flen > n:
            return None
        return (flen, data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16),
                data[i + 4] | (data[i + 5] << 8) | (data[i + 6] << 16), 10)
    if b0 == 0xFE:
        if i + 8 > n:
            return None
        flen = data[i + 1] + 8
        if i + flen > n:
            return None
        return flen, data[i + 5], data[i + 2] | (data[i + 3] << 8) | (data[i + 4] << 16), 6
    return None


def split_by_source(data: bytes) -> list[tuple[int, bytes]]:
    """A datagram from an address several vehicles share, cut into ``(system id, bytes)`` runs of consecutive
    frames from one sender system, in order (headers only: the CRCs are for :func:`sift_frames` of each run).

    A byte where no frame header fits (garbage, a truncated frame) goes with the run it follows, so that the
    sieve of that sender counts it; garbage before any frame is a run of system id -1.
    """
    out: list[tuple[int, bytes]] = []
    n = len(data)
    i = 0
    start = 0
    cur = -1
    while i < n:
        hdr = _frame_at(data, i, n)
        if hdr is None:
            i += 1
            continue
        sysid = (hdr[2] >> 8) & 0xFF
        if sysid != cur:
            if i > start:
                out.append((cur, data[start:i]))
            start, cur = i, sysid
        i += hdr[0]
    if n > start:
        out.append((cur, data[start:n] if start else data))
    return out


def _checks(data: bytes, i: int, n: int, crc_extra: dict[int, int], unknown_ok: bool) -> bool:
    """The frame at ``i`` has a header that fits and a CRC that checks; an id without CRC_EXTRA passes when
    ``unknown_ok`` (the look-ahead of an unknown frame goes one frame deep)."""
    hdr = _frame_at(data, i, n)
    if hdr is None:
        return False
    ce = crc_extra.get(hdr[1])
    if ce is None:
        return unknown_ok
    c = i + hdr[3] + data[i + 1]  # the CRC follows the payload (before a signature)
    return crc16.mcrf4xx(_EXTRA[ce], crc16.mcrf4xx(data[i + 1:c], 0xFFFF)) == (data[c] | (data[c + 1] << 8))


def sift_frames(data: bytes, wanted: Collection[int], seqs: list[int], counts: dict[tuple[int, int, int], int],
                stats: SiftStats, crc_extra: dict[int, int]) -> bytes:
    """Note every frame of ``data`` and return the frames whose message id is in ``wanted``.

    Args:
        data: received frames (a UDP datagram, or a chunk of :class:`protocol.stream.StreamFramer`).
        wanted: message ids that somebody decodes.
        seqs: ``seq | sysid << 8 | compid << 16`` of every frame is appended, in order.
        counts: (sysid, compid, message id) -> frames received, updated.
        stats: the link's counters, updated.
        crc_extra: message id -> CRC_EXTRA (:func:`protocol.stream.crc_extra_table`).

    Returns:
        The kept frames back to back (``data`` itself when every frame is kept, ``b""`` when none is).
    """
    n = len(data)
    i = 0
    keep: list[tuple[int, int]] = []
    noted = kept = 0
    get = counts.get
    while i < n:
        hdr = _frame_at(data, i, n)
        if hdr is not None:
            flen, msgid, packed, _ = hdr
            end = i + flen
            ce = crc_extra.get(msgid)
            if ce is None:  # no CRC_EXTRA to check it with: a MAVLink 2 frame followed by a good one (or the end)
                ok = data[i] == 0xFD and (end == n or _checks(data, end, n, crc_extra, True))
            else:
                ok = _checks(data, i, n, crc_extra, False)
        if hdr is None or not ok:
            j = i + 1
            while j < n and data[j] != 0xFD and data[j] != 0xFE:
                j += 1
            stats.garbage_bytes += j - i
            i = j
            continue
        seqs.append(packed)
        noted += 1
        key = ((packed >> 8) & 0xFF, packed >> 16, msgid)
        counts[key] = get(key, 0) + 1
        if msgid in wanted:
            kept += 1
            if keep and keep[-1][1] == i:
                keep[-1] = (keep[-1][0], end)
            else:
                keep.append((i, end))
        i = end
    stats.frames += noted
    stats.kept += kept
    stats.dropped += noted - kept
    if not keep:
        return b""
    if len(keep) == 1 and keep[0] == (0, n):
        return data
    return b"".join(data[a:b] for a, b in keep)
