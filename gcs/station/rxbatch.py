"""The vehicles' datagrams of one read pass, scanned together (sans-I/O): one compiled walk, arrays out.

Every frame the ground station gets one datagram per vehicle network (each of its aircraft's LOCAL_POSITION_NED,
and once a second its HEARTBEAT before it), and once a second per network the TIMESYNC answers. Walking them
frame by frame in Python, with a call per aircraft into the station, was most of the station's CPU (issue 16).
:class:`DatagramBatch` collects the datagrams the host read in one pass over its sockets, and :meth:`DatagramBatch.scan`
walks all of them in one call of a compiled kernel that checks every frame (an unsigned MAVLink 2 frame, the
datagram cut exactly into frames, a CRC that checks) and returns, per frame, the vehicle it is from and what the
station uses of it, as arrays. :meth:`gcs.station.wire.StationWire.on_vehicle_batch` applies them to the station
with array operations.

A datagram takes this path only when every frame in it is one the station handles here -- LOCAL_POSITION_NED,
HEARTBEAT, TIMESYNC, or an id the station does not decode (only counted) -- from component 1 of a vehicle behind the
datagram's address whose system id the station knows. Anything else (a frame the station decodes for its bring-up:
AUTOPILOT_VERSION, COMMAND_ACK; a signed frame, MAVLink 1, a bad CRC, garbage, a system id no vehicle has there,
another component, a vehicle not heard yet) sends the whole datagram down the message-by-message path
(:meth:`gcs.station.wire.StationWire.on_vehicle_data`), in its place in the order, so that each frame is handled by
exactly one of the two paths and both leave the same state (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import common as mav

from protocol._layout import x25_table

__all__ = ["DatagramBatch", "BatchScan", "count_frames", "take_reports", "KIND_COUNT", "KIND_POSITION",
           "KIND_HEARTBEAT", "KIND_TIMESYNC", "KIND_SLOW", "kind_table", "crc_extra_array", "warm_up"]

KIND_SLOW = -1
"""A message id the batch does not take (its datagram goes the message-by-message way)."""
KIND_COUNT = 0
"""A message id the station does not decode: counted (and its sequence number noted) only."""
KIND_POSITION = 1
"""LOCAL_POSITION_NED (when it is the station's position message)."""
KIND_HEARTBEAT = 2
"""HEARTBEAT: the system status and custom mode."""
KIND_TIMESYNC = 3
"""TIMESYNC: an answer to the station's latency probe."""

_N_IDS = 1 << 16  # message ids of the tables (every id of the fwswarm dialect is below it; a larger one: slow)


def kind_table(wanted: frozenset[int], crc_extra: dict[int, int]) -> np.ndarray:
    """[65536] int8: the :data:`KIND_COUNT` ... :data:`KIND_SLOW` of every message id, for a station that decodes
    ``wanted`` (:func:`gcs.station.wire.station_msgids`); ids without CRC_EXTRA are slow (their frames are checked by
    the frame after them, :func:`protocol.rxfilter.sift_frames`)."""
    kinds = np.full(_N_IDS, KIND_SLOW, dtype=np.int8)
    for msgid in crc_extra:
        if msgid < _N_IDS and msgid not in wanted:
            kinds[msgid] = KIND_COUNT
    for msgid, kind in ((mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, KIND_POSITION),
                        (mav.MAVLINK_MSG_ID_HEARTBEAT, KIND_HEARTBEAT), (mav.MAVLINK_MSG_ID_TIMESYNC, KIND_TIMESYNC)):
        if msgid in wanted:
            kinds[msgid] = kind
    return kinds


def crc_extra_array(crc_extra: dict[int, int]) -> np.ndarray:
    """[65536] int16: CRC_EXTRA of every message id below 65536, -1 where none is known."""
    out = np.full(_N_IDS, -1, dtype=np.int16)
    for msgid, extra in crc_extra.items():
        if msgid < _N_IDS:
            out[msgid] = extra
    return out


@njit(cache=True)
def _scan_kernel(buf: np.ndarray, starts: np.ndarray, rows: np.ndarray, vmap: np.ndarray, sysid: np.ndarray,
                 kinds: np.ndarray, extras: np.ndarray, x25: np.ndarray, ok: np.ndarray, f_dgram: np.ndarray,
                 f_vehicle: np.ndarray, f_kind: np.ndarray, f_msgid: np.ndarray, f_seq: np.ndarray,
                 f_int: np.ndarray, f_float: np.ndarray) -> int:
    """Walk datagrams ``buf[starts[d]:starts[d + 1]]``; returns the frames written (module docstring)."""
    scratch = np.zeros(256, dtype=np.uint8)
    as_f32 = scratch.view(np.float32)
    as_u32 = scratch.view(np.uint32)
    as_i64 = scratch.view(np.int64)
    nf = 0
    for d in range(starts.size - 1):
        i = starts[d]
        end = starts[d + 1]
        first = nf
        good = end > i
        while i < end and good:
            good = False
            if buf[i] != 0xFD or i + 12 > end or buf[i + 2] != 0:
                break
            plen = np.int64(buf[i + 1])
            fend = i + 12 + plen
            if fend > end:
                break
            msgid = np.int64(buf[i + 7]) | (np.int64(buf[i + 8]) << 8) | (np.int64(buf[i + 9]) << 16)
            if msgid >= kinds.size or kinds[msgid] < 0 or extras[msgid] < 0:
                break
            src = np.int64(buf[i + 5])
            v = vmap[rows[d], src]
            if v < 0 or buf[i + 6] != 1 or src == 0 or sysid[v] != src:
                break
            crc = np.int64(0xFFFF)
            for k in range(i + 1, i + 10 + plen):
                crc = (crc >> 8) ^ x25[(crc ^ buf[k]) & 0xFF]
            crc = (crc >> 8) ^ x25[(crc ^ extras[msgid]) & 0xFF]
            if crc != (np.int64(buf[fend - 2]) | (np.int64(buf[fend - 1]) << 8)):
                break
            kind = kinds[msgid]
            f_dgram[nf] = d
            f_vehicle[nf] = v
            f_kind[nf] = kind
            f_msgid[nf] = msgid
            f_seq[nf] = buf[i + 4]
            if kind > 0:  # a truncated payload (trailing zeros dropped) is zero-padded
                scratch[:] = 0
                scratch[:plen] = buf[i + 10:i + 10 + plen]
                if kind == 1:  # LOCAL_POSITION_NED: time_boot_ms, x, y, (z), vx, vy
                    f_int[nf, 0] = as_u32[0]
                    f_float[nf, 0] = as_f32[1]
                    f_float[nf, 1] = as_f32[2]
                    f_float[nf, 2] = as_f32[4]
                    f_float[nf, 3] = as_f32[5]
                elif kind == 2:  # HEARTBEAT: custom_mode, system_status
                    f_int[nf, 0] = as_u32[0]
                    f_int[nf, 1] = scratch[7]
                else:  # TIMESYNC: tc1, ts1
                    f_int[nf, 0] = as_i64[0]
                    f_int[nf, 1] = as_i64[1]
            nf += 1
            i = fend
            good = True
        if good and i == end:
            ok[d] = True
        else:
            ok[d] = False
            nf = first  # the whole datagram goes the other way
    return nf


@njit(cache=True)
def count_frames(vehicle: np.ndarray, kind: np.ndarray, seq: np.ndarray, frames: np.ndarray, kept: np.ndarray,
                 by_kind: np.ndarray, seq_last: np.ndarray, recv: np.ndarray, lost: np.ndarray) -> None:
    """Count frames ``vehicle``/``kind``/``seq`` [F] one after another: per vehicle the frames (``frames`` [N]),
    those decoded (``kept`` [N], kind > :data:`KIND_COUNT`) and frames per kind (``by_kind`` [N, 4]); and each
    sequence number noted on the vehicle's link as :meth:`protocol.linkloss.LinkLoss.note` notes it (``seq_last``,
    ``recv``, ``lost``: :class:`protocol.linkloss.ArrayLinkLoss`'s arrays)."""
    for k in range(vehicle.size):
        i = vehicle[k]
        frames[i] += 1
        if kind[k] > 0:
            kept[i] += 1
            by_kind[i, kind[k]] += 1
        prev = seq_last[i]
        recv[i] += 1
        if prev < 0:
            seq_last[i] = seq[k]
            continue
        gap = (seq[k] - prev - 1) & 0xFF
        if gap < 128:  # (128 or more: late or repeated, neither a loss nor the new last)
            lost[i] += gap
            seq_last[i] = seq[k]


@njit(cache=True)
def take_reports(vehicle: np.ndarray, kind: np.ndarray, ints: np.ndarray, floats: np.ndarray, rate: float,
                 closed: int, last_fix: np.ndarray, last_frame: np.ndarray, ring_frame: np.ndarray, have: np.ndarray,
                 pos: np.ndarray, status_at: np.ndarray, hb_status: np.ndarray, hb_mode: np.ndarray,
                 silent: np.ndarray, overrun: np.ndarray) -> int:
    """The HEARTBEAT and LOCAL_POSITION_NED rows of a scan one after another, as
    :meth:`gcs.station.core.GroundStation.on_vehicle_message` takes a HEARTBEAT (``hb_status``, ``hb_mode`` [N]) and
    :meth:`gcs.station.core.GroundStation._position` a position with frame timing (the station's record arrays,
    ``closed`` its last closed frame, ``rate`` Hz). Returns how many ring overruns it wrote to ``overrun`` [F, 2]
    ((the frame overwritten, the frame that came)), for the caller's warnings."""
    ring = ring_frame.size
    n_over = 0
    for k in range(vehicle.size):
        i = vehicle[k]
        if kind[k] == KIND_HEARTBEAT:
            hb_status[i] = ints[k, 1]
            hb_mode[i] = ints[k, 0]
            continue
        if kind[k] != KIND_POSITION:
            continue
        east, north = floats[k, 1], floats[k, 0]  # NED as sent -> ENU
        last_fix[i, 0] = east
        last_fix[i, 1] = north
        f = np.int64(np.rint(ints[k, 0] * rate / 1000.0))  # GroundStation.ms_frame (round half to even)
        if f <= closed or f <= last_frame[i]:
            continue
        r = f % ring
        if ring_frame[r] != f:
            if ring_frame[r] > closed:
                overrun[n_over, 0] = ring_frame[r]
                overrun[n_over, 1] = f
                n_over += 1
            ring_frame[r] = f
            have[r, :] = False
        pos[r, i, 0] = east
        pos[r, i, 1] = north
        pos[r, i, 2] = floats[k, 3]
        pos[r, i, 3] = floats[k, 2]
        have[r, i] = True
        status_at[r, i] = hb_status[i]
        last_frame[i] = f
        silent[i] = False
    return n_over


@dataclass
class BatchScan:
    """The frames of a :class:`DatagramBatch`, [F] arrays in arrival order (only datagrams with ``ok``).

    Attributes:
        ok: [D] bool, per datagram: its frames are below (else it goes the message-by-message way).
        times: [D] wall s each datagram was read off its socket.
        dgram: [F] the datagram of each frame.
        vehicle: [F] the vehicle (mission index) it is from.
        kind: [F] :data:`KIND_COUNT` ... :data:`KIND_TIMESYNC`.
        msgid: [F] message id.
        seq: [F] sequence number (0..255).
        ints: [F, 2] int64: LOCAL_POSITION_NED (time_boot_ms, 0); HEARTBEAT (custom_mode, system_status);
            TIMESYNC (tc1, ts1).
        floats: [F, 4] float64: LOCAL_POSITION_NED (x, y, vx, vy), NED m and m/s as sent (float32).
    """

    ok: np.ndarray
    times: np.ndarray
    dgram: np.ndarray
    vehicle: np.ndarray
    kind: np.ndarray
    msgid: np.ndarray
    seq: np.ndarray
    ints: np.ndarray
    floats: np.ndarray


class DatagramBatch:
    """Datagrams from the vehicles' addresses, collected and scanned together.

    Args:
        vmap: [A, 256] int64, per address row: system id -> the vehicle behind it (-1: none); an address of one
            vehicle maps every system id to it.
    """

    def __init__(self, vmap: np.ndarray) -> None:
        self.vmap = np.ascontiguousarray(vmap, dtype=np.int64)
        self.data: list[bytes] = []
        self.rows: list[int] = []
        self.times: list[float] = []
        self._lens: list[int] = []
        self._x25 = x25_table().astype(np.int64)

    def __len__(self) -> int:
        return len(self.data)

    def add(self, data: bytes, row: int, t_read: float) -> None:
        """A datagram from address row ``row``, read off its socket at ``t_read`` (wall s)."""
        self.data.append(data)
        self.rows.append(row)
        self.times.append(t_read)
        self._lens.append(len(data))

    def clear(self) -> None:
        """Forget the datagrams collected."""
        self.data.clear()
        self.rows.clear()
        self.times.clear()
        self._lens.clear()

    def scan(self, sysid: np.ndarray, kinds: np.ndarray, extras: np.ndarray, first: int = 0) -> BatchScan:
        """Walk the datagrams collected, from the ``first`` on (module docstring; the scan's datagram indices count
        from it).

        Args:
            sysid: [N] int64, each vehicle's system id as the station knows it (0: not heard yet).
            kinds: [65536] int8 :func:`kind_table`.
            extras: [65536] int16 :func:`crc_extra_array`.
            first: the first datagram to scan.
        """
        data = self.data[first:] if first else self.data
        buf = np.frombuffer(b"".join(data), dtype=np.uint8)
        starts = np.zeros(len(data) + 1, dtype=np.int64)
        np.cumsum(self._lens[first:], out=starts[1:])
        rows = np.asarray(self.rows[first:], dtype=np.int64)
        cap = buf.size // 12 + 1
        ok = np.zeros(len(data), dtype=np.bool_)
        dgram = np.empty(cap, dtype=np.int64)
        vehicle = np.empty(cap, dtype=np.int64)
        kind = np.empty(cap, dtype=np.int8)
        msgid = np.empty(cap, dtype=np.int64)
        seq = np.empty(cap, dtype=np.int64)
        ints = np.zeros((cap, 2), dtype=np.int64)
        floats = np.zeros((cap, 4), dtype=np.float64)
        nf = _scan_kernel(buf, starts, rows, self.vmap, sysid, kinds, extras, self._x25, ok, dgram, vehicle, kind,
                          msgid, seq, ints, floats)
        return BatchScan(ok, np.asarray(self.times[first:]), dgram[:nf], vehicle[:nf], kind[:nf], msgid[:nf],
                         seq[:nf], ints[:nf], floats[:nf])


def warm_up() -> None:
    """Compile (or load from the cache) the kernels on empty inputs of the types the station passes, so that no
    frame waits for them."""
    z1, z2 = np.zeros(0, dtype=np.int64), np.zeros((0, 2), dtype=np.int64)
    scan = DatagramBatch(np.full((1, 256), -1, dtype=np.int64)).scan(
        np.zeros(1, dtype=np.int64), np.full(_N_IDS, KIND_SLOW, dtype=np.int8), np.full(_N_IDS, -1, dtype=np.int16))
    count_frames(scan.vehicle, scan.kind, scan.seq, z1.copy(), z1.copy(), np.zeros((0, 4), dtype=np.int64), z1.copy(),
                 z1.copy(), z1.copy())
    take_reports(scan.vehicle, scan.kind, scan.ints, scan.floats, 20.0, -1, np.zeros((0, 2)), z1.copy(), z1.copy(),
                 np.zeros((1, 0), dtype=np.bool_), np.zeros((1, 0, 4)), np.zeros((1, 0), dtype=np.int64), z1.copy(),
                 z1.copy(), np.zeros(0, dtype=np.bool_), z2.copy())
