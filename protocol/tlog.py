"""Telemetry logs (``.tlog``) in the MAVProxy / Mission Planner format.

Format: a sequence of records, each an 8-byte **big-endian** unsigned timestamp in microseconds since the
Unix epoch followed by one raw MAVLink frame (MAVLink 1 or 2, as received or sent).  This is what
``mavutil.mavlink_connection("x.tlog")`` and ``mavlogdump.py`` read.

Theory of operation
-------------------
*Writing.*  :class:`TlogWriter` appends each record with a single ``write`` call of the concatenated
timestamp + frame and flushes it to the OS immediately, so a crash (or an exception in the ``with``
body) can lose at most the record being written; everything already written stays on disk.  The file is
opened in append mode by default so an existing log is never truncated by accident.  ``fsync=True``
additionally forces records to stable storage (slow; for long unattended runs).

*Reading.*  :func:`read_tlog` walks the records, frames each packet from its header length and decodes it
with :class:`protocol.codec.Parser`.  A torn final record (crash during write) ends the iteration
cleanly; undecodable frames are skipped and logged.  Devguide advice: strip signatures from tlogs you
share -- we store frames as given.
"""

from __future__ import annotations

import logging
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from .codec import Parser
from .errors import InvalidArgumentError

__all__ = ["TlogWriter", "read_tlog", "iter_tlog_records"]

log = logging.getLogger(__name__)

_TS = struct.Struct(">Q")


class TlogWriter:
    """Append ``(timestamp, frame)`` records to a ``.tlog`` file.

    Args:
        path: file path (``.tlog`` so that pymavlink tools recognise it).
        append: append to an existing file (default) instead of truncating it.
        fsync: ``os.fsync`` after every record (durable but slow).
        buffered: keep records in a user-space buffer until :meth:`flush` / :meth:`close` (one system call
            per ~8 KiB instead of per record; a process killed with SIGKILL loses the unflushed tail).

    Raises:
        OSError: if the file cannot be opened.
    """

    def __init__(self, path: str | os.PathLike[str], *, append: bool = True, fsync: bool = False,
                 buffered: bool = False) -> None:
        self.path = Path(path)
        self._fsync = fsync
        self._f: Any = open(self.path, "ab" if append else "wb", buffering=-1 if buffered else 0)  # noqa: SIM115
        self.records = 0

    def write(self, packet: bytes, t_unix_us: int) -> None:
        """Append one record.

        Args:
            packet: one complete MAVLink frame.
            t_unix_us: timestamp, microseconds since the Unix epoch.

        Raises:
            InvalidArgumentError: if the writer is closed, the timestamp is out of range, or the packet
                does not start with a MAVLink start marker.
        """
        if self._f is None:
            raise InvalidArgumentError(f"TlogWriter for {self.path} is closed")
        if not 0 <= t_unix_us < 1 << 64:
            raise InvalidArgumentError(f"t_unix_us must be 0..2**64-1, got {t_unix_us}")
        if not packet or packet[0] not in (0xFD, 0xFE):
            first = f"0x{packet[0]:02x}" if packet else "empty"
            raise InvalidArgumentError(f"not a MAVLink frame (first byte {first})")
        self._f.write(_TS.pack(t_unix_us) + bytes(packet))
        if self._fsync:
            os.fsync(self._f.fileno())
        self.records += 1

    def flush(self) -> None:
        """Hand buffered records to the OS (unbuffered writers have none); fsyncs when ``fsync=True``."""
        if self._f is not None:
            self._f.flush()
            if self._fsync:
                os.fsync(self._f.fileno())

    def close(self) -> None:
        """Flush and close; idempotent."""
        if self._f is not None:
            try:
                self.flush()
            finally:
                self._f.close()
                self._f = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _frame_len(buf: bytes, pos: int) -> int:
    """Length of the frame at ``pos`` from its header, or -1 if not a start marker / too short."""
    if pos + 2 > len(buf):
        return -1
    magic = buf[pos]
    if magic == 0xFD:
        if pos + 3 > len(buf):
            return -1
        return buf[pos + 1] + 12 + (13 if buf[pos + 2] & 1 else 0)
    if magic == 0xFE:
        return buf[pos + 1] + 8
    return -1


def iter_tlog_records(path: str | os.PathLike[str]) -> Iterator[tuple[int, bytes]]:
    """Iterate ``(t_unix_us, raw_frame)`` records of a tlog without decoding.

    Args:
        path: the ``.tlog`` file.

    Returns:
        An iterator; it stops at the first torn or malformed record (logged at WARNING).

    Raises:
        OSError: if the file cannot be read.
    """
    data = Path(path).read_bytes()
    pos = 0
    n = len(data)
    while pos + 8 <= n:
        (t_us,) = _TS.unpack_from(data, pos)
        flen = _frame_len(data, pos + 8)
        if flen < 0 or pos + 8 + flen > n:
            if pos + 8 < n:
                log.warning("%s: torn or malformed record at byte %d; stopping", path, pos)
            return
        yield t_us, data[pos + 8 : pos + 8 + flen]
        pos += 8 + flen
    if pos != n:
        log.warning("%s: %d trailing byte(s) after the last record", path, n - pos)


def read_tlog(path: str | os.PathLike[str], parser: Parser | None = None) -> Iterator[tuple[int, Any]]:
    """Iterate ``(t_unix_us, msg)`` over a tlog, decoding each frame.

    Args:
        path: the ``.tlog`` file.
        parser: parser to use (e.g. one with signing, or ``fast=True``); a fresh plain one by default.

    Returns:
        An iterator of ``(timestamp µs since the Unix epoch, pymavlink message)``; frames that fail to
        decode are skipped (logged at DEBUG, counted in ``parser.stats``).
    """
    p = parser if parser is not None else Parser()
    for t_us, frame in iter_tlog_records(path):
        msgs = p.feed(frame, datagram=True)
        for err in p.last_errors:
            log.debug("%s: t=%d: %s", path, t_us, err)
        for m in msgs:
            yield t_us, m
