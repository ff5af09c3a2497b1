"""The ground station's MAVLink glue, without sockets: greetings, stream requests and message dispatch.

:class:`gcs.station.core.GroundStation` decides; this class turns bytes received from a vehicle or a controller
into calls on it, and sends the greetings and stream requests a vehicle needs, through two callables. The
socket host (:class:`gcs.station.host.StationHost`) and the in-process loopback (:mod:`gcs.insim.loopback`) both use
it, so both paths handle every message the same way.

Per vehicle: a HEARTBEAT every second (autopilots stop streaming to a silent peer); until it is identified
(AUTOPILOT_VERSION, asked with MAV_CMD_REQUEST_MESSAGE) and its streams are set, the greeting every 0.5 s and the
requests paced by the answers: an unanswered request is sent again after 0.5 s, then after twice the previous
wait each time (up to :data:`ASK_MAX`), and the stream requests that follow an identification wait twice as long
as the identity's answer took (at least 0.5 s). With requests every 0.5 s whatever came back, a 1 980-aircraft
start sent 31 identity requests and 27 rounds of the six stream requests per vehicle (450 000 datagrams in 100 s):
the simulator, answering each copy in turn, fell further behind with every round. Once flying, a TIMESYNC latency
probe with each greeting (when ``latency_probes``).

Streams (:meth:`StationWire.streams`, on the station's own link of each vehicle; ``docs/protocol.md`` "Stream
configuration"): REQUEST_DATA_STREAM MAV_DATA_STREAM_ALL at rate 0 turns the port's default streams off
(ArduPilot: every MAVn_* / SRn_* group of the port it arrives on), then SET_MESSAGE_INTERVAL sets the one
message the station uses -- LOCAL_POSITION_NED at the frame rate, or with ``mavlink.position: global``
GLOBAL_POSITION_INT -- and turns ADSB_VEHICLE, ATTITUDE, VFR_HUD and the other position message off (checked
with their COMMAND_ACK). A message the station does not use that still arrives from the autopilot
:data:`UNUSED_GRACE` s after that (a port whose MAVn_OPTIONS forbid stream overrides, a message outside the
stream groups) is switched off by itself with SET_MESSAGE_INTERVAL -1, up to :data:`OFF_TRIES` times.

Receiving: every frame passes :func:`protocol.rxfilter.sift_frames` first -- its sequence number counts for
the link's loss whatever its id, it is counted per (source, message id), and only the ids of
:attr:`StationWire.wanted` are decoded. The per-frame traffic of a read pass over the sockets (positions, heartbeats,
latency answers) takes :meth:`StationWire.on_vehicle_batch` instead: the same counts and the same calls on the
station, with array operations over every vehicle's frames at once (:mod:`gcs.station.rxbatch`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from gcs.station.core import GroundStation
from gcs.station.ctlrx import ControllerDecoder
from gcs.station.rxbatch import KIND_COUNT, KIND_TIMESYNC, BatchScan, DatagramBatch, count_frames, crc_extra_array, kind_table
from protocol.codec import Parser
from protocol.dialects import fwswarm as fwd
from protocol.fastpath import SourceRun, scan_traffic_datagram
from protocol.linkloss import sequence_gap
from protocol.rxfilter import SiftStats, sift_frames
from protocol.stream import crc_extra_table

__all__ = ["StationWire", "HELLO_PERIOD", "GREET_PERIOD", "GCS_SYSID", "GCS_COMPID", "UNUSED_GRACE", "OFF_TRIES",
           "station_msgids", "message_name", "overall_loss", "vehicle_link_stats"]

log = logging.getLogger(__name__)

GCS_SYSID = 255
"""System id of the ground station on every link."""
GCS_COMPID = mav.MAV_COMP_ID_MISSIONPLANNER
"""Component id of the ground station (190)."""
HELLO_PERIOD = 0.5
"""Wall seconds between greetings of a vehicle that is not identified and set up yet."""
GREET_PERIOD = 1.0
"""Wall seconds between heartbeats to every vehicle."""
ASK_MAX = 8.0
"""The longest wait (wall s) before an unanswered identity or stream request to a vehicle is sent again: each
unanswered request doubles the wait from :data:`HELLO_PERIOD` (module docstring)."""
UNUSED_GRACE = 3.0
"""Wall seconds after the streams were set before an unused message that still arrives is switched off alone."""
OFF_TRIES = 3
"""SET_MESSAGE_INTERVAL -1 requests per unused message and vehicle, at least :data:`UNUSED_GRACE` s apart."""
_STREAMS_OFF = mav.MAV_DATA_STREAM_ALL
_N_KINDS = 4  # KIND_COUNT .. KIND_TIMESYNC of gcs.station.rxbatch
_KIND_MSGID = (-1, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_TIMESYNC)
_STREAK = 3  # checks in a row in which an unused message arrived before it is switched off alone
_NEVER_OFF = frozenset({mav.MAVLINK_MSG_ID_STATUSTEXT, mav.MAVLINK_MSG_ID_PARAM_VALUE, mav.MAVLINK_MSG_ID_COMMAND_ACK,
                        mav.MAVLINK_MSG_ID_HOME_POSITION, mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                        mav.MAVLINK_MSG_ID_MISSION_ITEM_REACHED, mav.MAVLINK_MSG_ID_MISSION_ACK,
                        mav.MAVLINK_MSG_ID_MISSION_COUNT, mav.MAVLINK_MSG_ID_MISSION_ITEM_INT,
                        mav.MAVLINK_MSG_ID_MISSION_REQUEST, mav.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
                        mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL})


def station_msgids(position_msgid: int) -> frozenset[int]:
    """The message ids the station decodes from a vehicle: HEARTBEAT, AUTOPILOT_VERSION, COMMAND_ACK, TIMESYNC
    and its position message (LOCAL_POSITION_NED or GLOBAL_POSITION_INT)."""
    return frozenset({mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mav.MAVLINK_MSG_ID_COMMAND_ACK,
                      mav.MAVLINK_MSG_ID_TIMESYNC, position_msgid})


def message_name(msgid: int) -> str:
    """The name of message ``msgid`` in the fwswarm dialect (ardupilotmega + common), else ``MSG_<id>``."""
    cls = fwd.mavlink_map.get(msgid)
    return str(cls.msgname) if cls is not None else f"MSG_{msgid}"


class _Seq:
    """Packet-loss accounting from MAVLink sequence numbers, per source (system, component)."""

    def __init__(self) -> None:
        self.last: dict[tuple[int, int], int] = {}
        self.received = 0
        self.lost = 0

    def note(self, msg: Any) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = msg.get_seq()
        prev = self.last.get(key)
        self.received += 1
        gap = 0 if prev is None else sequence_gap(prev, seq)
        if gap >= 0:
            self.lost += gap
            self.last[key] = seq

    @property
    def loss(self) -> float:
        total = self.received + self.lost
        return self.lost / total if total else 0.0


class StationWire:
    """Bytes to and from the vehicles and controllers of ``station``.

    Args:
        station: the sans-I/O ground station.
        send_vehicle: ``send_vehicle(i, msg)`` sends a message to vehicle ``i``.
        send_controller: ``send_controller(g, msg)`` sends a message to group ``g``'s controller.
        latency_probes: send TIMESYNC probes (round trips measured with ``clock_ns``).
        clock_ns: monotonic clock (ns) of the latency probes.

    Attributes:
        msgs_in: MAVLink frames received (vehicles and controllers), decoded or not.
        ctl_seq: sequence-gap loss on the controller link.
        wanted: message ids decoded from the vehicles (:func:`station_msgids`); the others are dropped unread.
        off_sent: SET_MESSAGE_INTERVAL -1 requests sent for unused messages that kept arriving.
    """

    def __init__(self, station: GroundStation, send_vehicle: Callable[[int, Any], None],
                 send_controller: Callable[[int, Any], None], *, latency_probes: bool = True,
                 clock_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.st = station
        self.send_vehicle = send_vehicle
        self.send_controller = send_controller
        self.latency_probes = latency_probes
        self.clock_ns = clock_ns
        n = station.n
        self.hello_at = np.full(n, -math.inf)
        self.stream_ok = np.zeros(n, dtype=bool)
        self.asked_at = np.full(n, -math.inf)
        """Per vehicle, the last identity or stream request (wall s)."""
        self.ask_wait = np.full(n, HELLO_PERIOD)
        """Per vehicle, the wait (wall s) before that request is sent again."""
        self._ask_t0 = np.full(n, math.nan)  # first send of the request in progress (NaN: none)
        self._now = -math.inf  # the last greeting's wall time (the answers between greetings are timed by it)
        self.requests_sent = 0
        """Identity requests and stream-request rounds sent to the vehicles."""
        self.vparsers = [Parser(fast=True) for _ in range(station.n_groups)]
        self.cparser = Parser(fast=True, dialect=fwd)
        self.cdecoder = ControllerDecoder()
        self.ctl_seq = _Seq()
        self.msgs_in = 0
        self.wanted = station_msgids(station.position_msgid)
        self._rx_counts: list[dict[tuple[int, int, int], int]] = [{} for _ in range(n)]
        self._sift = [SiftStats() for _ in range(n)]
        # the batch path's counts not folded into those yet (:attr:`rx_counts`, :attr:`sift`): per vehicle, frames
        # and frames kept, and frames per kind of the decoded ids from (the system id then, component 1)
        self._pend_frames = np.zeros(n, dtype=np.int64)
        self._pend_kept = np.zeros(n, dtype=np.int64)
        self._pend_counts = np.zeros((n, _N_KINDS), dtype=np.int64)
        self._pend_sysid = np.zeros(n, dtype=np.int64)
        self.off_sent = 0
        self.shared_with: list[int] | None = None
        """Per vehicle, the first vehicle of the address it shares with others (itself if it has its own), or None
        when no address is shared: a HEARTBEAT or TIMESYNC (no target) to a shared address reaches every vehicle
        behind it, so a greeting round sends them once per address."""
        self._addr_hb_at: dict[int, float] = {}  # shared addresses (by :attr:`shared_with`): last HEARTBEAT, wall s
        self._addr_ts_at: dict[int, float] = {}  # and last TIMESYNC probe
        self._crc_extra = crc_extra_table()
        self._kinds = kind_table(self.wanted, self._crc_extra)  # the batch path's tables (gcs.station.rxbatch)
        self._extras = crc_extra_array(self._crc_extra)
        self._streams_at = np.full(n, math.inf)  # wall s the streams of a vehicle were last set
        self._unused_seen: list[dict[int, tuple[int, int]]] = [{} for _ in range(n)]  # msgid -> (count, streak)
        self._off: list[dict[int, tuple[int, float]]] = [{} for _ in range(n)]  # msgid -> (tries, wall s)
        # _unused_off's shortcut: per vehicle, frames of ids it does not decode were counted since its last check;
        # one of them arrived in the last check (only then can a check change anything or send a request)
        self._unused_new = np.ones(n, dtype=bool)
        self._unused_streak = np.zeros(n, dtype=bool)
        self._seqs: list[int] = []
        self._started_ns = clock_ns()

    # ------------------------------------------------------------------ vehicles
    def greet(self, now: float) -> None:
        """HEARTBEAT + the identity and stream requests to vehicles not yet set up (``now``: wall s)."""
        st = self.st
        hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE, 3)
        due = np.flatnonzero((~(st.known & self.stream_ok) & (now - self.hello_at >= HELLO_PERIOD))
                             | (now - self.hello_at >= GREET_PERIOD))
        ts1 = self.clock_ns()
        shared = self.shared_with
        hb_at, ts_at = self._addr_hb_at, self._addr_ts_at
        self._now = now
        if not due.size:
            return
        self.hello_at[due] = now
        probes = self.latency_probes and st.flying  # once flying: start-up is not the link
        # (what each due vehicle is, read once: nothing below changes another vehicle's)
        for i, known, sysid, set_up in zip(due.tolist(), st.known[due].tolist(), st.sysid[due].tolist(),
                                          self.stream_ok[due].tolist(), strict=True):
            addr = i if shared is None else shared[i]
            # one HEARTBEAT reaches every vehicle behind a shared address: at most every HELLO_PERIOD there (what a
            # vehicle not yet set up needs), a TIMESYNC probe at most every GREET_PERIOD
            if shared is None or now - hb_at.get(addr, -math.inf) >= HELLO_PERIOD:
                hb_at[addr] = now
                self.send_vehicle(i, hb)
            if probes and known and (shared is None or now - ts_at.get(addr, -math.inf) >= GREET_PERIOD):
                ts_at[addr] = now
                self.send_vehicle(i, mav.MAVLink_timesync_message(0, ts1))
            if not known and sysid > 0:
                if self._ask(i, now):
                    self.send_vehicle(i, mav.MAVLink_command_long_message(
                        sysid, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                        0, 0, 0, 0, 0, 0))
            elif known and not set_up:
                if self._ask(i, now):
                    self.streams(i, now)
            elif set_up:
                if math.isinf(self._streams_at[i]):  # set on a reply, between two greetings
                    self._streams_at[i] = now
                self._unused_off(i, now)

    def _ask(self, i: int, now: float) -> bool:
        """True when vehicle ``i``'s request in progress is due (it is then counted as sent now): the first send at
        once, a send again :attr:`ask_wait` s after the last, each of those doubling the wait (up to :data:`ASK_MAX`)."""
        if not math.isfinite(now):  # an answer before the first greeting (a replay): sent, nothing timed
            return True
        if now - self.asked_at[i] < self.ask_wait[i]:
            return False
        if math.isnan(self._ask_t0[i]):
            self._ask_t0[i] = now
        else:  # the last one went unanswered
            self.ask_wait[i] = min(2.0 * self.ask_wait[i], ASK_MAX)
        self.asked_at[i] = now
        self.requests_sent += 1
        return True

    def _answered(self, i: int) -> None:
        """Vehicle ``i`` answered its request in progress: the next one's first wait is twice this round trip
        (timed by the last greeting, at least :data:`HELLO_PERIOD`), and is sent at once."""
        t0 = self._ask_t0[i]
        if math.isfinite(t0):
            self.ask_wait[i] = min(max(2.0 * (self._now - t0), HELLO_PERIOD), ASK_MAX)
        self._ask_t0[i] = math.nan
        self.asked_at[i] = -math.inf

    def streams(self, i: int, now: float | None = None) -> None:
        """Set vehicle ``i``'s streams on the station's link: the default streams off, the position message at
        the frame rate, the messages a simulated or real autopilot may stream besides off (``now``: wall s)."""
        sysid = int(self.st.sysid[i])
        rate = self.st.cfg.rate
        pos = self.st.position_msgid  # LOCAL_POSITION_NED, or GLOBAL_POSITION_INT (mavlink.position: global)
        other = (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT if pos == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
                 else mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        if now is not None:
            self._streams_at[i] = now
        # first every default stream off (no ACK; checked by what keeps arriving), then the intervals: on
        # ArduPilot a REQUEST_DATA_STREAM resets the intervals of every message of the groups it sets
        self.send_vehicle(i, mav.MAVLink_request_data_stream_message(sysid, 1, _STREAMS_OFF, 0, 0))
        for msgid, interval in ((pos, 1e6 / rate),
                                (mav.MAVLINK_MSG_ID_ADSB_VEHICLE, -1.0), (mav.MAVLINK_MSG_ID_ATTITUDE, -1.0),
                                (mav.MAVLINK_MSG_ID_VFR_HUD, -1.0), (other, -1.0)):
            self.send_vehicle(i, mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid,
                                                                  interval, 0, 0, 0, 0, 0))

    def _unused_off(self, i: int, now: float) -> None:
        """Switch off, one by one, the messages vehicle ``i``'s autopilot still streams that the station does not
        use: arriving in :data:`_STREAK` checks in a row (about a second apart), :data:`UNUSED_GRACE` s after its
        streams were set; replies and texts (:data:`_NEVER_OFF`) are left alone."""
        if now - self._streams_at[i] < UNUSED_GRACE:
            return
        if not (self._unused_new[i] or self._unused_streak[i]):  # nothing counted since the last check: no change
            return
        self._unused_new[i] = False
        sysid = int(self.st.sysid[i])
        seen = self._unused_seen[i]
        off = self._off[i]
        streaks = False
        for (src, comp, msgid), c in self._rx_counts[i].items():  # (the batch's pending counts: ids it uses)
            if src != sysid or comp != 1 or msgid in self.wanted or msgid in _NEVER_OFF:
                continue
            before, streak = seen.get(msgid, (0, 0))
            streak = streak + 1 if c > before else 0
            seen[msgid] = (c, streak)
            streaks |= streak > 0
            tries, at = off.get(msgid, (0, -math.inf))
            if streak < _STREAK or tries >= OFF_TRIES or now - at < UNUSED_GRACE:
                continue
            off[msgid] = (tries + 1, now)
            self.off_sent += 1
            if tries + 1 == OFF_TRIES:
                log.warning("vehicle %d still sends %s, which the station does not use, after %d requests to stop",
                            i, message_name(msgid), OFF_TRIES)
            self.send_vehicle(i, mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid,
                                                                  -1.0, 0, 0, 0, 0, 0))
        self._unused_streak[i] = streaks

    def link_up(self, i: int) -> None:
        """Vehicle ``i``'s link (re)connected: greet it and set its streams again."""
        self.stream_ok[i] = False
        self.hello_at[i] = -math.inf
        self.asked_at[i], self.ask_wait[i], self._ask_t0[i] = -math.inf, HELLO_PERIOD, math.nan
        self._off[i].clear()
        self._unused_seen[i].clear()
        self._unused_new[i] = True
        self._streams_at[i] = math.inf
        self.st.vlink.reset(i)

    def on_vehicle_data(self, i: int, data: bytes) -> None:
        """Whole MAVLink frames received from vehicle ``i``: every frame counted (sequence gaps, per message id),
        the ones the station uses decoded."""
        st = self.st
        seqs = self._seqs
        seqs.clear()
        self._unused_new[i] = True
        data = sift_frames(data, self.wanted, seqs, self._rx_counts[i], self._sift[i], self._crc_extra)
        self.msgs_in += len(seqs)
        known = int(st.sysid[i])
        if known:
            st.vlink.note_frames(i, seqs, known)
        if not data:
            return
        _, positions, rest = scan_traffic_datagram(data)
        if not rest:  # the per-frame position report: no message objects
            for sysid, compid, (ms, x, y, _z, vx, vy, _vz) in positions:
                if compid == 1 and sysid == known:
                    st.on_vehicle_position(i, int(ms), x, y, vx, vy)
            return
        self._decode(i, data)
        if not known and st.sysid[i]:  # its first HEARTBEAT was in these frames: they count on its link
            st.vlink.note_frames(i, seqs, int(st.sysid[i]))

    def on_network_runs(self, runs: list[SourceRun], by_sysid: dict[int, int]) -> int:
        """The runs of :func:`protocol.fastpath.scan_network_datagram` of a datagram from an address several vehicles
        share (``by_sysid``: system id -> vehicle): each counted, noted and applied as :meth:`on_vehicle_data` does
        with the same frames. Returns the runs from a system id that is no vehicle's there (dropped)."""
        st = self.st
        wanted = self.wanted
        lpn_kept = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED in wanted
        adsb_kept = mav.MAVLINK_MSG_ID_ADSB_VEHICLE in wanted
        foreign = 0
        for sysid, _traffic, positions, seqs, counts in runs:
            i = by_sysid.get(sysid)
            if i is None:
                foreign += 1
                continue
            rc = self._rx_counts[i]
            self._unused_new[i] = True
            for key, c in counts.items():
                rc[key] = rc.get(key, 0) + c
            n = len(seqs)
            n_lpn = len(positions)
            kept = (n_lpn if lpn_kept else 0) + ((n - n_lpn) if adsb_kept else 0)
            sift = self._sift[i]
            sift.frames += n
            sift.kept += kept
            sift.dropped += n - kept
            self.msgs_in += n
            known = int(st.sysid[i])
            if known:
                st.vlink.note_frames(i, seqs, known)
            if lpn_kept:
                for src, compid, (ms, x, y, _z, vx, vy, _vz) in positions:
                    if compid == 1 and src == known:
                        st.on_vehicle_position(i, int(ms), x, y, vx, vy)
        return foreign

    @property
    def rx_counts(self) -> list[dict[tuple[int, int, int], int]]:
        """Per vehicle, (sysid, compid, message id) -> frames received on its link."""
        self._fold(np.flatnonzero(self._pend_counts.any(axis=1)))
        return self._rx_counts

    @property
    def sift(self) -> list[SiftStats]:
        """Per vehicle, the receive sieve's counters (frames, kept, dropped, garbage bytes)."""
        for i in np.flatnonzero(self._pend_frames).tolist():
            s = self._sift[i]
            frames, kept = int(self._pend_frames[i]), int(self._pend_kept[i])
            s.frames += frames
            s.kept += kept
            s.dropped += frames - kept
        self._pend_frames[:] = 0
        self._pend_kept[:] = 0
        return self._sift

    def _fold(self, idx: np.ndarray) -> None:
        """Fold the batch path's pending frame counts of vehicles ``idx`` into :attr:`rx_counts`."""
        for i in idx.tolist():
            rc = self._rx_counts[i]
            src = int(self._pend_sysid[i])
            for k in np.flatnonzero(self._pend_counts[i]).tolist():
                key = (src, 1, _KIND_MSGID[k])
                rc[key] = rc.get(key, 0) + int(self._pend_counts[i, k])
            self._pend_counts[i] = 0

    def on_vehicle_batch(self, batch: DatagramBatch, slow: Callable[[int], None]) -> None:
        """The datagrams of ``batch`` (:mod:`gcs.station.rxbatch`), in order: those its scan takes applied together
        (:meth:`_apply`), every other one handed to ``slow(d)`` (its index in the batch) in its place, to go the
        message-by-message way; what follows a datagram that changed a vehicle's system id is scanned again."""
        st = self.st
        first = 0
        while first < len(batch):
            scan = batch.scan(st.sysid, self._kinds, self._extras, first)
            bad = np.flatnonzero(~scan.ok)
            if not bad.size:
                self._apply(scan, 0, scan.vehicle.size)
                return
            row = 0
            for d in bad.tolist():
                end = int(np.searchsorted(scan.dgram, d))
                self._apply(scan, row, end)
                row = end
                before = st.sysid.copy()
                slow(first + d)
                if not np.array_equal(before, st.sysid):
                    first += d + 1
                    break
            else:
                self._apply(scan, row, scan.vehicle.size)
                return

    def _apply(self, scan: BatchScan, a: int, b: int) -> None:
        """Frames ``a:b`` of ``scan``: counted and noted as :meth:`on_vehicle_data` counts them
        (:func:`gcs.station.rxbatch.count_frames`), their heartbeats and positions to the station one after another
        (:meth:`gcs.station.core.GroundStation.on_reports`), its latency probes' answers timed."""
        if b <= a:
            return
        st = self.st
        v, kind = scan.vehicle[a:b], scan.kind[a:b]
        self.msgs_in += b - a
        moved = np.flatnonzero(self._pend_sysid != st.sysid)  # (counted under the system id they come from)
        if moved.size:
            self._fold(moved)
            self._pend_sysid[moved] = st.sysid[moved]
        vl = st.vlink
        count_frames(v, kind, scan.seq[a:b], self._pend_frames, self._pend_kept, self._pend_counts, vl.seq_last,
                     vl.recv_pending, vl.lost_pending)
        ints = scan.ints[a:b]
        st.on_reports(v, kind, ints, scan.floats[a:b], scan.times[scan.dgram[a:b]])
        other = np.flatnonzero(kind <= KIND_COUNT)
        if other.size:  # an id the station does not decode: counted only (nothing of it pending)
            msgid = scan.msgid[a:b]
            for k in other.tolist():
                i = int(v[k])
                key = (int(st.sysid[i]), 1, int(msgid[k]))
                rc = self._rx_counts[i]
                rc[key] = rc.get(key, 0) + 1
                self._unused_new[i] = True
        ts = np.flatnonzero((kind == KIND_TIMESYNC) & (ints[:, 0] != 0))
        if ts.size:
            now_ns = self.clock_ns()
            st.note_round_trips(v[ts], np.array([(now_ns - ts1) / 1e6 for ts1 in ints[ts, 1].tolist()]))

    def _decode(self, i: int, data: bytes) -> None:
        """Decode the frames vehicle ``i``'s link kept (:attr:`wanted`) and act on them."""
        st = self.st
        for msg in self.vparsers[int(st.group[i])].feed(data):
            name = msg.get_type()
            if name == "HEARTBEAT" and msg.get_srcComponent() == 1 and st.sysid[i] == 0:
                st.sysid[i] = msg.get_srcSystem()
                self.hello_at[i] = -math.inf
                self.asked_at[i], self.ask_wait[i], self._ask_t0[i] = -math.inf, HELLO_PERIOD, math.nan
                if st.late[i]:
                    log.info("vehicle %d (group %d, joining) heard: system %d", i, int(st.group[i]), st.sysid[i])
            elif name == "AUTOPILOT_VERSION" and not st.known[i]:
                st.identify(i, msg.get_srcSystem(), int(msg.uid) & 0xFFFFFF)
                self._answered(i)
                self._ask(i, self._now)  # the stream requests at once, their wait from this round trip
                self.streams(i)
                if st.known.all():
                    log.info("every vehicle identified after %.2f s", (self.clock_ns() - self._started_ns) / 1e9)
            elif name == "TIMESYNC" and int(msg.tc1) != 0:
                st.note_round_trip((self.clock_ns() - int(msg.ts1)) / 1e6, vehicle=i)
            elif (name == "COMMAND_ACK" and int(msg.command) == mav.MAV_CMD_SET_MESSAGE_INTERVAL
                  and int(msg.result) == mav.MAV_RESULT_ACCEPTED):
                if not self.stream_ok[i]:
                    self._answered(i)
                self.stream_ok[i] = True
            st.on_vehicle_message(i, msg)

    # ------------------------------------------------------------------ controllers
    def probe_controllers(self) -> None:
        """A TIMESYNC latency probe to every controller."""
        ts1 = self.clock_ns()
        for g in range(self.st.n_groups):
            self.send_controller(g, mav.MAVLink_timesync_message(0, ts1))

    def on_controller_data(self, data: bytes, addr: Hashable, now: float) -> None:
        """MAVLink frames received on the controller socket from ``addr`` (``now``: wall s)."""
        st = self.st
        msgs = self.cdecoder.decode(data)  # the usual statuses without pymavlink's decoder (gcs.station.ctlrx)
        for msg in self.cparser.feed(data) if msgs is None else msgs:
            self.msgs_in += 1
            self.ctl_seq.note(msg)
            g = msg.get_srcSystem() - 1
            if msg.get_srcComponent() != mav.MAV_COMP_ID_ONBOARD_COMPUTER or not 0 <= g < st.n_groups:
                continue
            if msg.get_type() == "TIMESYNC" and int(msg.tc1) != 0:
                st.note_round_trip((self.clock_ns() - int(msg.ts1)) / 1e6, group=g)
                continue
            for r in st.on_controller_message(g, msg, addr, now):
                self.send_controller(g, r)


def overall_loss(st: GroundStation, wire: StationWire) -> float:
    """Share of packets lost (sequence gaps) over every link the station hears: vehicles' and controllers'."""
    vl = st.vlink
    lost = int(vl.lost.sum()) + wire.ctl_seq.lost
    total = lost + int(vl.received.sum()) + wire.ctl_seq.received
    return lost / total if total else 0.0


def vehicle_link_stats(st: GroundStation, wire: StationWire | None = None) -> dict[str, Any]:
    """The vehicle links' packet counts for ``metrics.json``: sequence-gap loss, and the per-frame position
    reports that did not arrive (a frame closed without them); with ``wire`` also what the autopilots sent: frames
    per message name (from every vehicle's own autopilot, component 1), how many of them were decoded and how
    many dropped unread, and the SET_MESSAGE_INTERVAL -1 requests for unused messages that kept coming."""
    vl = st.vlink
    worst = np.divide(vl.lost, vl.lost + vl.received, out=np.zeros(st.n), where=(vl.lost + vl.received) > 0)
    out: dict[str, Any] = {
        "vehicle_link_packets_received": int(vl.received.sum()), "vehicle_link_packets_lost": int(vl.lost.sum()),
        "vehicle_link_loss_worst": float(worst.max()) if st.n else 0.0,
        "vehicle_link_loss_worst_vehicle": int(worst.argmax()) if st.n else -1,
        "position_reports_missing": st.reports_missing, "position_reports_expected": st.reports_expected}
    if wire is not None:
        by_name: dict[str, int] = {}
        for i, counts in enumerate(wire.rx_counts):
            for (src, comp, msgid), c in counts.items():
                if comp == 1 and src == st.sysid[i]:
                    name = message_name(msgid)
                    by_name[name] = by_name.get(name, 0) + c
        out["vehicle_messages_by_type"] = dict(sorted(by_name.items(), key=lambda kv: (-kv[1], kv[0])))
        out["vehicle_frames_decoded"] = sum(s.kept for s in wire.sift)
        out["vehicle_frames_dropped_unread"] = sum(s.dropped for s in wire.sift)
        out["vehicle_unused_off_requests"] = wire.off_sent
    return out
