"""Receive-side sieve (sans-I/O): every frame counted from its header, only the frames somebody uses kept.

A real autopilot streams more than a ground station uses (ArduPlane's default streams on a port: some 24
message types at 1 Hz, most of them ArduPilot's own). Decoding those costs time and, done wrong, loses the
loss count: a frame that is not decoded must still count for its link's sequence numbers, or every
undecoded frame shows as a lost packet. :func:`sift_frames` is the one place every received frame of a
vehicle link passes, before any decoding:

* every frame with a valid header (MAVLink 2 or 1, known incompat flags, a length that fits) is noted:
  ``seq | sysid << 8 | compid << 16`` into ``seqs`` (for :meth:`protocol.linkloss.LinkLoss.note_frames`)
  and one more in ``counts[(sysid, compid, msgid)]``, whatever its message id;
* frames whose id is in ``wanted`` are handed on, in order, for decoding (their CRC is checked there);
  the others are dropped from their header, never decoded.

Garbage (bytes that are no frame start) is skipped. A frame found by hunting after garbage is only believed
when its CRC checks (ids of ``crc_extra``) or, for an id without CRC_EXTRA, when the next byte starts a
frame or ends the data -- so a stray 0xFD in garbage cannot invent a sequence number. Frames in the
normal, contiguous case are taken from their header alone: cheap, and on a TCP link
:class:`protocol.stream.StreamFramer` has checked their CRC already.
"""

from __future__ import annotations

from collections.abc import Collection

from fastcrc import crc16

__all__ = ["SiftStats", "sift_frames"]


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


def _believable(data: bytes, i: int, flen: int, msgid: int, hlen: int, n: int, crc_extra: dict[int, int]) -> bool:
    """A frame found after garbage: its CRC checks (or, without CRC_EXTRA, the next byte starts a frame)."""
    ce = crc_extra.get(msgid)
    if ce is None:
        nxt = i + flen
        return nxt == n or data[nxt] in (0xFD, 0xFE)
    plen = data[i + 1]
    crc = crc16.mcrf4xx(bytes((ce,)), crc16.mcrf4xx(data[i + 1:i + hlen + plen], 0xFFFF))
    return crc == (data[i + hlen + plen] | (data[i + hlen + plen + 1] << 8))


def sift_frames(data: bytes, wanted: Collection[int], seqs: list[int], counts: dict[tuple[int, int, int], int],
                stats: SiftStats, crc_extra: dict[int, int]) -> bytes:
    """Note every frame of ``data`` and return the frames whose message id is in ``wanted``.

    Args:
        data: whole frames (a UDP datagram, or a chunk of :class:`protocol.stream.StreamFramer`).
        wanted: message ids that somebody decodes.
        seqs: ``seq | sysid << 8 | compid << 16`` of every frame is appended, in order.
        counts: (sysid, compid, message id) -> frames received, updated.
        stats: the link's counters, updated.
        crc_extra: message id -> CRC_EXTRA, for frames found after garbage (:func:`protocol.stream.crc_extra_table`).

    Returns:
        The kept frames back to back (``data`` itself when every frame is kept, ``b""`` when none is).
    """
    n = len(data)
    i = 0
    keep: list[tuple[int, int]] = []
    noted = kept = 0
    resync = False
    while i < n:
        hdr = _frame_at(data, i, n)
        if hdr is None or (resync and not _believable(data, i, hdr[0], hdr[1], hdr[3], n, crc_extra)):
            j = i + 1
            while j < n and data[j] != 0xFD and data[j] != 0xFE:
                j += 1
            stats.garbage_bytes += j - i
            i = j
            resync = True
            continue
        resync = False
        flen, msgid, packed, _ = hdr
        seqs.append(packed)
        noted += 1
        key = ((packed >> 8) & 0xFF, packed >> 16, msgid)
        counts[key] = counts.get(key, 0) + 1
        if msgid in wanted:
            kept += 1
            if keep and keep[-1][1] == i:
                keep[-1] = (keep[-1][0], i + flen)
            else:
                keep.append((i, i + flen))
        i += flen
    stats.frames += noted
    stats.kept += kept
    stats.dropped += noted - kept
    if not keep:
        return b""
    if len(keep) == 1 and keep[0] == (0, n):
        return data
    return b"".join(data[a:b] for a, b in keep)
