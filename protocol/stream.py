"""Sans-I/O MAVLink stream framing: cut a byte stream (TCP, serial) into whole MAVLink frames.

A TCP link delivers bytes, not datagrams: a read may end inside a frame, or hold several. The rest of
fwswarm -- the parsers' datagram mode, the fast paths that scan a datagram of telemetry, the tlog
writers -- works on *whole frames*. :class:`StreamFramer` sits between the two: :meth:`StreamFramer.feed`
takes whatever a read returned and gives back the concatenation of every complete frame in it (the
incomplete tail waits for the next read), so one read of a stream becomes one "datagram" of whole frames.

Framing follows :class:`protocol.codec.Parser`: hunt a start marker (0xFD MAVLink 2, 0xFE MAVLink 1),
read the length from the header (+13 signature bytes when the MAVLink 2 signed flag is set), and check
the CRC of every frame whose message id the framer knows (common, ardupilotmega and fwswarm dialects);
a bad CRC resumes the hunt one byte after the marker, so garbage with a 0xFD in it never swallows the
frames behind it. A frame of an unknown id (no CRC_EXTRA to check it with) is trusted only when the next
byte is a start marker, so it is handed on when the next frame begins. Nothing here touches a socket or reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fastcrc import crc16

__all__ = ["StreamFramer", "FramerStats", "crc_extra_table"]

_MAX_FRAME = 280  # MAVLink 2: 10 header + 255 payload + 2 CRC + 13 signature


def crc_extra_table(*dialects: Any) -> dict[int, int]:
    """message id -> CRC_EXTRA over pymavlink dialect modules (default: fwswarm, which includes ardupilotmega and
    common with the same CRC_EXTRA; tested)."""
    if not dialects:
        from protocol.dialects import fwswarm

        dialects = (fwswarm,)
    out: dict[int, int] = {}
    for d in dialects:
        for msgid, cls in d.mavlink_map.items():
            out[int(msgid)] = int(cls.crc_extra)
    return out


_DEFAULT_TABLE: dict[int, int] | None = None


@dataclass
class FramerStats:
    """Counters of one stream."""

    frames: int = 0
    garbage_bytes: int = 0
    bad_crc: int = 0
    unknown_msgid: int = 0
    bytes_in: int = 0


class StreamFramer:
    """Whole MAVLink frames out of a byte stream.

    Args:
        crc_extra: message id -> CRC_EXTRA (default :func:`crc_extra_table`).
    """

    def __init__(self, crc_extra: dict[int, int] | None = None) -> None:
        global _DEFAULT_TABLE
        if crc_extra is None:
            if _DEFAULT_TABLE is None:
                _DEFAULT_TABLE = crc_extra_table()
            crc_extra = _DEFAULT_TABLE
        self._extra = crc_extra
        self._buf = b""
        self.stats = FramerStats()

    @property
    def pending(self) -> int:
        """Bytes of an incomplete frame held for the next :meth:`feed`."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget a partial frame (a new connection starts a new stream)."""
        self._buf = b""

    def feed(self, data: bytes | bytearray | memoryview) -> bytes:
        """Add ``data`` (the next bytes of the stream); return every frame completed by it, concatenated
        (``b""`` if none). Garbage and frames with a bad CRC are dropped and counted."""
        st = self.stats
        st.bytes_in += len(data)
        buf = self._buf + bytes(data) if self._buf else bytes(data)
        n = len(buf)
        out: list[bytes] = []
        i = 0
        extra = self._extra
        while i < n:
            b0 = buf[i]
            if b0 != 0xFD and b0 != 0xFE:
                j2 = buf.find(b"\xfd", i)
                j1 = buf.find(b"\xfe", i)
                j = min(j for j in (j1, j2, n) if j >= 0)
                st.garbage_bytes += j - i
                i = j
                continue
            avail = n - i
            if b0 == 0xFD:
                if avail < 10:
                    break
                if buf[i + 2] & ~1:  # unknown incompat flags: not a frame start
                    st.garbage_bytes += 1
                    i += 1
                    continue
                plen = buf[i + 1]
                msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
                hlen = 10
                flen = plen + 12 + (13 if buf[i + 2] & 1 else 0)
            else:
                if avail < 6:
                    break
                plen = buf[i + 1]
                msgid = buf[i + 5]
                hlen = 6
                flen = plen + 8
            if avail < flen:
                break
            ce = extra.get(msgid)
            if ce is None:
                nxt = i + flen
                if nxt == n:  # the end of a read is no frame boundary: wait for the next byte
                    break
                if buf[nxt] == 0xFD or buf[nxt] == 0xFE:
                    st.unknown_msgid += 1
                    out.append(buf[i:nxt])
                    st.frames += 1
                    i = nxt
                else:
                    st.garbage_bytes += 1
                    i += 1
                continue
            crc = crc16.mcrf4xx(bytes((ce,)), crc16.mcrf4xx(buf[i + 1:i + hlen + plen], 0xFFFF))
            got = buf[i + hlen + plen] | (buf[i + hlen + plen + 1] << 8)
            if crc != got:
                st.bad_crc += 1
                i += 1
                continue
            out.append(buf[i:i + flen])
            st.frames += 1
            i += flen
        rest = buf[i:]
        if len(rest) > _MAX_FRAME:  # cannot happen with the rules above; keeps the buffer bounded anyway
            st.garbage_bytes += len(rest) - _MAX_FRAME
            rest = rest[-_MAX_FRAME:]
        self._buf = rest
        return b"".join(out)
