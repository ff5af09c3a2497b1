"""The group controllers' datagrams to the ground station, decoded without pymavlink's decoder where that is exact.

Most of what the controllers send the station is FWSWARM_GROUP_STATUS (every group every 0.25 s of simulated time)
and their HEARTBEATs and TIMESYNC answers. :class:`protocol.codec.Parser` decodes the dialect's own messages with
pymavlink's ``MAVLink.decode``, which checks the CRC again in Python: about 25 us per status. :class:`ControllerDecoder`
takes a datagram of nothing but unsigned MAVLink 2 FWSWARM_GROUP_STATUS frames and frames of
:class:`protocol.fastpath.FastDecoder`'s messages, with correct CRCs, and gives the same message objects the parser
gives (the status as the pymavlink message ``MAVLink.decode`` builds, the others as the parser's
:class:`protocol.fastpath.FastMessage`); anything else is left to the parser (None).
"""

from __future__ import annotations

from typing import Any

from fastcrc import crc16

from protocol.dialects import fwswarm as fwd
from protocol.fastpath import FastDecoder

__all__ = ["ControllerDecoder"]


class ControllerDecoder:
    """Decode the usual datagrams of the controller link (module docstring)."""

    def __init__(self) -> None:
        cls = fwd.MAVLink_fwswarm_group_status_message
        self._cls = cls
        self._id = int(cls.id)
        self._unpacker = cls.unpacker
        self._orders = list(cls.orders)
        self._pad = bytes(cls.unpacker.size)
        self._extras = {int(k): bytes((int(c.crc_extra),)) for k, c in fwd.mavlink_map.items()}
        self._fast = FastDecoder()

    def decode(self, data: bytes) -> list[Any] | None:
        """The messages of datagram ``data`` in order, as :meth:`protocol.codec.Parser.feed` (``fast=True``, dialect
        fwswarm) gives them, or None when a frame is not one this takes (module docstring)."""
        out: list[Any] = []
        n = len(data)
        i = 0
        fast = self._fast
        while i < n:
            if data[i] != 0xFD or i + 12 > n or data[i + 2] != 0:
                return None
            plen = data[i + 1]
            end = i + 12 + plen
            if end > n:
                return None
            msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            hot = fast.supports(msgid)
            if msgid != self._id and not hot:
                return None
            extra = self._extras.get(msgid)
            got = data[end - 2] | (data[end - 1] << 8)
            if extra is None or crc16.mcrf4xx(extra, crc16.mcrf4xx(data[i + 1:i + 10 + plen], 0xFFFF)) != got:
                return None
            seq, sysid, compid = data[i + 4], data[i + 5], data[i + 6]
            if hot:
                out.append(fast.decode_verified(data, i, plen, msgid, sysid, compid, seq))
            else:
                out.append(self._status(data, i, plen, seq, sysid, compid, got))
            i = end
        return out

    def _status(self, data: bytes, i: int, plen: int, seq: int, sysid: int, compid: int, crc: int) -> Any:
        """The FWSWARM_GROUP_STATUS at ``i``, built as ``MAVLink.decode`` builds it (no arrays, no strings)."""
        size = len(self._pad)
        payload = data[i + 10:i + 10 + plen]
        t = self._unpacker.unpack(payload + self._pad[plen:] if plen < size else payload[:size])
        m = self._cls(*[t[k] for k in self._orders])
        msgbuf = bytearray(data[i:i + 12 + plen])
        m._signed = False
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:-2]
        m._crc = crc
        m._header = fwd.MAVLink_header(self._id, 0, 0, plen, seq, sysid, compid)
        return m
