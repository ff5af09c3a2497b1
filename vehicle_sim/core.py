"""Autopilot core (sans-I/O): MAVLink message handling and telemetry for a :class:`Fleet`.

:class:`AutopilotCore` is what the UDP server drives::

    replies = core.handle_message(i, msg, peer, now)   # pymavlink messages back to ``peer``
    core.step(dt)                                      # physics of every aircraft
    for i, peer, datagram in core.telemetry_due(frame): ...
    for i, msg in core.drain_outbox(): ...             # to every peer of aircraft i
    data = core.encode_for(row, msg)                   # a reply, numbered on peer row ``row``'s link

Every (aircraft, peer) pair is a link with its own sequence numbers (:attr:`PeerTable.seq
<vehicle_sim.telemetry.PeerTable.seq>`), so a peer can count the packets lost on its link.

``peer`` is any hashable address (``(host, port)`` for UDP); ``now`` is a wall-clock time (s) used
only for peer liveness. Simulated time is ``core.fleet.t``; frame ``k`` has
``time_boot_ms = round(k * 1000 / rate)``.

What the autopilot speaks follows ``mavlink.md`` §1.9 and ArduPlane GUIDED (§2.1); see the
handler docstrings for each message. Every message addressed to another system/component
(``target_system`` not 0/own, ``target_component`` not 0/1) is dropped and counted in
``fleet.counters["wrong_target"]``; so is everything an aircraft that is not launched yet receives
(``unpowered_dropped``: its autopilot is powered off, :meth:`vehicle_sim.autopilot.Fleet.powered`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mav

from protocol import frames
from protocol.batch import EncodedBatch
from protocol.ftp import ftp_nak
from protocol.signing import SigningConfig

from .autopilot import SP_COURSE, SP_POINT, SP_RATE, Fleet, PlaneMode
from .config import SimConfig
from .missions import CMD_CHANGE_SPEED, CMD_LOITER_UNLIM, CMD_RTL, CMD_WAYPOINT, Item, MissionStore, home_item, item_xy
from .profiles import ARDUPLANE_RESPONSE, heading_response, speed_slew
from .sitl_telemetry import SITL_ONLY
from .telemetry import (
    DATA_STREAM_GROUPS,
    STREAM_INDEX,
    STREAM_MSGID,
    STREAMS,
    PeerTable,
    Transmitter,
    build_fields,
    traffic_fields,
    traffic_lists,
)

__all__ = ["AutopilotCore", "is_setpoint", "MAX_DATAGRAM", "GUIDED_COMMANDS"]

log = logging.getLogger(__name__)

MAX_DATAGRAM = 1400
"""Telemetry datagrams are cut at MAVLink frame boundaries to stay below this many bytes."""
GUIDED_COMMANDS = frozenset((mav.MAV_CMD_GUIDED_CHANGE_SPEED, mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                             mav.MAV_CMD_GUIDED_CHANGE_HEADING))
"""COMMAND_INT/LONG ids that count as setpoints (ArduPlane guided slew)."""
_FORCE_DISARM = 21196.0
_MODE_COMMANDS = {mav.MAV_CMD_NAV_LOITER_UNLIM: 12, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: 11, mav.MAV_CMD_MISSION_START: 10}
"""COMMAND_INT/LONG that switch mode, as ArduPlane: LOITER, RTL, AUTO."""
_MASK_VELOCITY = 3527
_MASK_SPEED_YAWRATE = 1479
_GUIDED = int(PlaneMode.GUIDED)
_SP_RATE = int(SP_RATE)
_FRAME_BODY_NED = int(mav.MAV_FRAME_BODY_NED)
_FRAME_BODY_FRD = int(mav.MAV_FRAME_BODY_FRD)
_MISSION_TYPES = (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY)
_MAX_MISSION_ITEMS = 1000
_TIME_STREAMS = [STREAM_INDEX[n] for n in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
                                           "SYSTEM_TIME")]
_WARN_PERIOD = 1.0  # s sim time between two setpoint-rejection STATUSTEXTs of one aircraft
_CMD_NAMES = {mav.MAV_CMD_GUIDED_CHANGE_SPEED: "Guided speed", mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE: "Guided alt",
              mav.MAV_CMD_GUIDED_CHANGE_HEADING: "Guided heading", mav.MAV_CMD_DO_SET_MODE: "Set mode",
              mav.MAVLINK_MSG_ID_SET_MODE: "Set mode", mav.MAV_CMD_DO_CHANGE_SPEED: "Change speed",
              mav.MAV_CMD_COMPONENT_ARM_DISARM: "Arm/disarm", mav.MAV_CMD_DO_REPOSITION: "Reposition",
              mav.MAV_CMD_SET_MESSAGE_INTERVAL: "Message interval"}
"""Short command names for refusal STATUSTEXTs."""
_RESULT_NAMES = {mav.MAV_RESULT_FAILED: "failed", mav.MAV_RESULT_DENIED: "denied",
                 mav.MAV_RESULT_UNSUPPORTED: "unsupported"}


def _mode_name(mode: int) -> str:
    """ArduPlane's name of custom mode ``mode`` (its number if this autopilot does not fly it)."""
    try:
        return PlaneMode(mode).name
    except ValueError:
        return str(mode)


def is_setpoint(msg: Any) -> bool:
    """True for messages that make their sender a controlling peer (setpoints, guided-slew commands)."""
    name = msg.get_type()
    if name == "SET_POSITION_TARGET_LOCAL_NED":
        return True
    return name in ("COMMAND_INT", "COMMAND_LONG") and msg.command in GUIDED_COMMANDS


@njit(cache=True)
def _datagram_cuts(row: np.ndarray, length: np.ndarray, limit: int) -> np.ndarray:
    """Indices of the frames that start a datagram: frames of one row are packed greedily in order,
    a new datagram starts at a new row or when the next frame would exceed ``limit`` bytes."""
    out = np.empty(row.shape[0], dtype=np.int64)
    m = 0
    size = 0
    for f in range(row.shape[0]):
        if f == 0 or row[f] != row[f - 1] or size + length[f] > limit:
            out[m] = f
            m += 1
            size = 0
        size += length[f]
    return out[:m]


@njit(cache=True)
def _joined_cuts(row: np.ndarray, key: np.ndarray, length: np.ndarray, limit: int, join_limit: int) -> np.ndarray:
    """Indices of the frames that start a joined datagram: frames are first cut into datagrams as by
    :func:`_datagram_cuts` (``limit``), then consecutive datagrams of one key are joined greedily in order into
    datagrams of at most ``join_limit`` bytes (a datagram longer than that goes alone)."""
    n = row.shape[0]
    out = np.empty(n, dtype=np.int64)
    m = 0
    size = 0  # bytes of the current datagram (limit)
    joined = 0  # bytes of the current joined datagram, without the current datagram
    f = 0
    while f < n:
        # the datagram that starts at f
        g = f
        size = 0
        while g < n and (g == f or (row[g] == row[g - 1] and size + length[g] <= limit)):
            size += length[g]
            g += 1
        if f == 0 or key[f] != key[f - 1] or (joined > 0 and joined + size > join_limit):
            out[m] = f
            m += 1
            joined = 0
        joined += size
        f = g
    return out[:m]


def _group_order(key: np.ndarray) -> np.ndarray | None:
    """A stable permutation of ``key`` [F] that brings equal keys together, keys in the order they first appear
    (None: they already are together)."""
    if key.size < 2 or np.count_nonzero(key[1:] != key[:-1]) + 1 == np.unique(key).size:
        return None
    uniq, first = np.unique(key, return_index=True)
    rank = np.empty(uniq.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(uniq.size)
    return np.argsort(rank[np.searchsorted(uniq, key)], kind="stable")


def _senders(veh: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(senders, where)`` of aircraft indices ``veh`` [K] in 0..n-1: the distinct ones ascending (as
    ``np.unique``) and each entry's place among them (as ``np.searchsorted(senders, veh)``)."""
    mark = np.zeros(n, dtype=np.bool_)
    mark[veh] = True
    senders = np.flatnonzero(mark)
    pos = np.cumsum(mark) - 1
    return senders, pos[veh]


@njit(cache=True)
def _gather(src: np.ndarray, start: np.ndarray, length: np.ndarray, total: int) -> np.ndarray:
    """Concatenate ``src[start[f]:start[f] + length[f]]`` for every f."""
    out = np.empty(total, dtype=np.uint8)
    k = 0
    for f in range(start.shape[0]):
        a = start[f]
        for b in range(length[f]):
            out[k] = src[a + b]
            k += 1
    return out


@njit(cache=True)
def _accept_rate_setpoints(idx: np.ndarray, valid: np.ndarray, ts: np.ndarray, tc: np.ndarray, cframe: np.ndarray,
                           mask: np.ndarray, vx: np.ndarray, yr: np.ndarray, sysid: np.ndarray, mode: np.ndarray,
                           faults: np.ndarray, alive: np.ndarray, failed: np.ndarray, armed: np.ndarray,
                           lo: np.ndarray, hi: np.ndarray, tol: np.ndarray, rmax: np.ndarray, t: float,
                           sp_kind: np.ndarray, v_sp: np.ndarray, r_sp: np.ndarray, last_sp_t: np.ndarray,
                           accepted: np.ndarray, ok: np.ndarray) -> None:
    """:meth:`AutopilotCore.accept_setpoints` in one compiled pass: ``ok[r]`` for the rows it applies, and applies
    them (the same float64 operations as :meth:`AutopilotCore._h_setpoint`)."""
    for r in range(idx.shape[0]):
        i = idx[r]
        if not valid[r]:
            continue
        t_sys = np.int64(ts[r])
        t_comp = np.int64(tc[r])
        fr = np.int64(cframe[r])
        if not ((t_sys == 0 or t_sys == np.int64(sysid[i])) and (t_comp == 0 or t_comp == 1)):
            continue
        if not (mode[i] == _GUIDED and faults[i] == 0 and alive[i] and not failed[i] and armed[i]):
            continue
        if not ((fr == _FRAME_BODY_NED or fr == _FRAME_BODY_FRD) and np.int64(mask[r]) == _MASK_SPEED_YAWRATE):
            continue
        v = np.float64(vx[r])
        w = np.float64(yr[r])
        if not (np.isfinite(v) and np.isfinite(w)):
            continue
        if not (v >= lo[i] - tol[i] and v <= hi[i] + tol[i] and abs(w) <= rmax[i]):
            continue
        ok[r] = True
        m = v if v >= lo[i] else lo[i]  # np.minimum(np.maximum(v, lo), hi)
        sp_kind[i] = _SP_RATE
        v_sp[i] = m if m <= hi[i] else hi[i]
        r_sp[i] = -w  # protocol.frames.yaw_rate_to_heading_rate
        last_sp_t[i] = t
        accepted[i] += 1


def _text(s: str) -> bytes:
    return s.encode("ascii", "replace")[:50]


class AutopilotCore:
    """N autopilots: state, parameters, per-peer streams and message handling (no I/O).

    Args:
        config: simulator configuration.
        signing: sign outgoing frames with this config (``None``: unsigned, batch-encoded telemetry).
    """

    def __init__(self, config: SimConfig, signing: SigningConfig | None = None) -> None:
        self.config = config
        self.fleet = Fleet(config)
        self.peers = PeerTable(config.count, config.rate)
        self.tx = Transmitter(self.fleet.ident.sysid, signing)
        self.frame = 0
        self.frames_out = 0
        """MAVLink frames in the telemetry datagrams built so far (a frame sent to two peers counts twice)."""
        self.traffic_once_per_network = config.endpoints == "network"
        """Each traffic aircraft is reported once per frame, network and peer (by the first of the network's
        aircraft, in peer-row order, that hears it) instead of by every aircraft that hears it: the aircraft of a
        network share one endpoint, and a receiver of the whole network's traffic needs each report once (a group
        controller takes the union of its members' traffic; the reports of one aircraft in one frame are the
        same bytes whoever heard it)."""
        self._outbox: list[tuple[int, Any]] = []
        self._last_warn = np.full(config.count, -math.inf)
        self._warned_mode = np.zeros(config.count, dtype=np.bool_)
        ob = np.array([[o.x, o.y, o.r] for o in config.obstacles], dtype=float).reshape(-1, 3)
        self.store = MissionStore(config.count, ob, config.origin)
        """Missions, fences (the mission's obstacles) and rally points of every aircraft."""
        self._auto_on = np.zeros(config.count, dtype=np.bool_)
        self._upload: dict[int, tuple[int, int, list[Any]]] = {}
        self._unknown: set[str] = set()
        self.unhandled = np.zeros(config.count, dtype=np.int64)
        """Per-aircraft count of valid messages of types this autopilot does not handle."""
        self._handlers: dict[str, Callable[[int, Any], list[Any]]] = {
            "HEARTBEAT": self._nop, "SET_POSITION_TARGET_LOCAL_NED": self._h_setpoint,
            "COMMAND_LONG": self._h_command, "COMMAND_INT": self._h_command, "SET_MODE": self._h_set_mode,
            "PARAM_REQUEST_LIST": self._h_param_list, "PARAM_REQUEST_READ": self._h_param_read,
            "PARAM_SET": self._h_param_set, "REQUEST_DATA_STREAM": self._h_request_data_stream,
            "MISSION_REQUEST_LIST": self._h_mission_list, "MISSION_REQUEST_INT": self._h_mission_request,
            "MISSION_REQUEST": self._h_mission_request, "MISSION_CLEAR_ALL": self._h_mission_clear,
            "MISSION_COUNT": self._h_mission_count, "MISSION_ITEM_INT": self._h_mission_item,
            "MISSION_ITEM": self._h_mission_item, "MISSION_ACK": self._nop, "TIMESYNC": self._h_timesync,
            "FILE_TRANSFER_PROTOCOL": self._h_ftp, "SYSTEM_TIME": self._nop, "RADIO_STATUS": self._nop,
        }
        self._peer: Hashable = None
        self._row = -1
        self._why: str | None = None
        """Why the command being handled is refused (the STATUSTEXT :meth:`_h_command` sends with a refusal)."""

    # ------------------------------------------------------------------ time
    @property
    def time_boot_ms(self) -> int:
        """time_boot_ms of the current frame."""
        return int(round(self.frame * 1000.0 / self.config.rate))

    def step(self, dt: float) -> None:
        """Advance the physics of every aircraft by ``dt`` seconds (see :meth:`Fleet.step`)."""
        self.fleet.step(dt)

    def step_frame(self) -> None:
        """Advance one telemetry frame: ``substeps`` physics steps of ``dt``, then ``frame += 1``."""
        for _ in range(self.config.substeps):
            self.fleet.step(self.config.dt)
        self.frame += 1
        self._frame_checks()

    # ------------------------------------------------------------------ entry points
    def target_ok(self, i: int, msg: Any) -> bool:
        """True unless ``msg`` names a target system/component other than aircraft ``i`` (0 = broadcast)."""
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, int(self.fleet.ident.sysid[i])):
            return False
        return getattr(msg, "target_component", 0) in (0, 1)

    def handle_message(self, i: int, msg: Any, peer: Hashable, now: float) -> list[Any]:
        """Process one decoded message received by aircraft ``i`` from ``peer``.

        Args:
            i: aircraft index.
            msg: pymavlink message (or :class:`protocol.fastpath.FastMessage`).
            peer: hashable sender address; it is registered as a telemetry peer.
            now: wall-clock time (s), for peer liveness only.

        Returns:
            pymavlink messages to send back to ``peer`` (broadcast replies go to :meth:`drain_outbox`).
        """
        if not self.fleet.powered(i):  # not launched yet: powered off, hears nothing
            self.fleet.counters["unpowered_dropped"][i] += 1
            return []
        if not self.target_ok(i, msg):
            self.fleet.counters["wrong_target"][i] += 1
            return []
        row, _ = self.peers.touch(i, peer, now, self.frame)
        return self.handle_touched(i, msg, peer, row)

    def handle_touched(self, i: int, msg: Any, peer: Hashable, row: int) -> list[Any]:
        """:meth:`handle_message` of a message its caller has checked (aircraft ``i`` powered, :meth:`target_ok`)
        and whose pair it has touched (``row``: ``peers.touch(i, peer, now, frame)``)."""
        self._row = row
        self._peer = peer
        name = msg.get_type()
        h = self._handlers.get(name)
        if h is None:
            self.unhandled[i] += 1
            if name not in self._unknown:
                self._unknown.add(name)
                log.info("ignoring %s messages (not handled by the simulated autopilot)", name)
            return []
        try:
            return h(i, msg)
        except Exception:  # a handler bug must not stop the simulation
            log.exception("error handling %s for aircraft %d", name, i)
            return []

    def drain_outbox(self) -> list[tuple[int, Any]]:
        """Return and clear ``(aircraft, message)`` pairs to send to every peer of that aircraft
        (STATUSTEXT announcements, PARAM_VALUE after a PARAM_SET)."""
        for i, sev, text in self.fleet.drain_announcements():
            self._outbox.append((i, mav.MAVLink_statustext_message(sev, _text(text))))
        out, self._outbox = self._outbox, []
        return out

    def telemetry_due(self, frame: int | None = None, rows: list[int] | None = None,
                      need_time: set[int] | np.ndarray | None = None) -> list[tuple[int, Hashable, bytes]]:
        """Build the telemetry datagrams due at ``frame`` (default: the current frame).

        Args:
            frame: frame number.
            rows: only these peer rows (a new peer's catch-up); default every active pair.
            need_time: peer rows that must get a message carrying ``time_boot_ms`` in every frame
                (lockstep controllers), as a set of rows or a bool mask over the rows; SYSTEM_TIME is added when
                none of their due streams has one.

        Returns:
            ``(aircraft, peer, datagram)`` triples in deterministic order (by pair registration).
        """
        built = self._telemetry_frames(frame, rows, need_time)
        if built is None:
            return []
        prow, veh, buf, fpos, flen, frow = built
        data = buf.tobytes()
        cuts = _datagram_cuts(frow, flen, MAX_DATAGRAM)  # first output frame of every datagram
        d_start = fpos[cuts].tolist()
        d_end = d_start[1:] + [len(data)]
        d_row = frow[cuts].tolist()
        vl = veh.tolist()
        pl = prow.tolist()
        peer = self.peers.peer
        return [(vl[r], peer[pl[r]], data[a:b]) for r, a, b in zip(d_row, d_start, d_end, strict=True)]

    def telemetry_joined(self, key_of_row: np.ndarray, limit: int, rows: list[int] | None = None,
                         need_time: set[int] | np.ndarray | None = None) -> list[tuple[int, bytes]]:
        """:meth:`telemetry_due` with the datagrams of every key joined: the datagrams of the rows that share a key
        (e.g. one endpoint's aircraft to one peer), in order, into as few datagrams of at most ``limit`` bytes as
        possible without splitting one (one longer than ``limit`` goes alone); keys in the order their first
        datagram comes in :meth:`telemetry_due`. The same bytes, numbers and order as joining its result.

        Args:
            key_of_row: int64 [P] a key per peer row (at least every row of the table).
            limit: largest joined datagram (bytes).
            rows, need_time: as :meth:`telemetry_due`.

        Returns:
            ``(key, datagram)`` pairs in sending order.
        """
        built = self._telemetry_frames(None, rows, need_time, key_of_row)
        if built is None:
            return []
        prow, _, buf, fpos, flen, frow = built
        fkey = key_of_row[prow[frow]]
        cuts = _joined_cuts(frow, fkey, flen, MAX_DATAGRAM, limit)
        data = buf.tobytes()
        d_start = fpos[cuts].tolist()
        d_end = d_start[1:] + [len(data)]
        return [(k, data[a:b]) for k, a, b in zip(fkey[cuts].tolist(), d_start, d_end, strict=True)]

    def _telemetry_frames(self, frame: int | None, rows: list[int] | None, need_time: set[int] | np.ndarray | None,
                          key_of_row: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """The frames :meth:`telemetry_due` sends, numbered on their links: ``(prow [R], veh [R], buffer [B] uint8,
        start [F], length [F], row [F])`` (``row`` indexes ``prow``; a row's frames are contiguous and in order), or
        None when nothing is due. With ``key_of_row`` the rows come grouped by key (keys in the order of their first
        row, rows in order within a key)."""
        frame = self.frame if frame is None else frame
        ms = int(round(frame * 1000.0 / self.config.rate))
        prow, due = self.peers.due(self.fleet, frame, None if rows is None else np.asarray(rows))
        if prow.size == 0:
            return None
        if need_time is not None and len(need_time):
            has_time = due[:, _TIME_STREAMS].any(axis=1)
            if isinstance(need_time, np.ndarray):
                need = np.zeros(max(int(prow.max()) + 1, need_time.size), dtype=np.bool_)
                need[:need_time.size] = need_time
                force = need[prow] & ~has_time
            else:
                force = np.isin(prow, list(need_time)) & ~has_time
            due[force, STREAM_INDEX["SYSTEM_TIME"]] = True
        if not due.any():
            return None
        veh = self.peers.veh[prow]
        rr, kk = np.nonzero(due)  # due (row, stream) pairs in output order: by row, then by stream
        start = np.zeros(rr.size, dtype=np.int64)  # first global frame index of each pair
        count = np.zeros(rr.size, dtype=np.int64)  # frames of each pair
        bufs: list[bytes] = []
        offs: list[np.ndarray] = []
        g0 = 0  # global index of the next stream's first frame
        b0 = 0  # byte offset of the next stream's buffer in the joined buffer
        prev_v: np.ndarray | None = None
        senders = where = np.zeros(0, dtype=np.int64)
        for k, name in enumerate(STREAMS):
            sel = kk == k
            if not sel.any():
                continue
            vk = veh[rr[sel]]
            if prev_v is None or vk.size != prev_v.size or not np.array_equal(vk, prev_v):
                senders, where = _senders(vk, self.fleet.n)
                prev_v = vk
            if name == "ADSB_VEHICLE" and self.traffic_once_per_network:
                start[sel], count[sel], enc = self._first_traffic(prow, veh, rr[sel], senders, where, g0)
                nf = int(count[sel].sum())
            elif name == "ADSB_VEHICLE":
                ptr, heard = traffic_lists(self.fleet, senders)
                owner = np.repeat(senders, np.diff(ptr))
                enc = self.tx.encode_batch(name, traffic_fields(self.fleet, heard), owner)
                start[sel] = g0 + ptr[where]
                count[sel] = ptr[where + 1] - ptr[where]
                nf = int(ptr[-1])
            else:
                enc = self.tx.encode_batch(name, build_fields(self.fleet, name, senders, ms), senders)
                start[sel] = g0 + where
                count[sel] = 1
                nf = senders.size
            if nf:
                bufs.append(enc.buffer)
                offs.append(enc.offsets[:-1] + b0)
                b0 += len(enc.buffer)
            g0 += nf
        if g0 == 0:
            return None
        goff = np.concatenate(offs)
        glen = np.diff(np.r_[goff, b0])
        total = int(count.sum())
        self.frames_out += total
        # global frame index of every output frame, rows' frames contiguous and in order
        fidx = np.repeat(start - (np.cumsum(count) - count), count) + np.arange(total)
        frow = np.repeat(rr, count)
        if total == 0:
            return None
        if key_of_row is not None:  # rows grouped by key, keys in the order of their first row
            order = _group_order(key_of_row[prow[frow]])
            if order is not None:
                fidx, frow = fidx[order], frow[order]
        flen = glen[fidx]
        fend = np.cumsum(flen)
        fpos = fend - flen
        buf = _gather(np.frombuffer(b"".join(bufs), dtype=np.uint8), goff[fidx], flen, int(fend[-1]))
        # number every copy on its own link: rows' frames are contiguous
        first = np.flatnonzero(np.r_[True, frow[1:] != frow[:-1]])
        nrow = np.diff(np.r_[first, total])
        seq0 = self.peers.take_seq(prow[frow[first]], nrow)
        self.tx.stamp(buf, fpos, flen, np.repeat(seq0 - first, nrow) + np.arange(total))
        return prow, veh, buf, fpos, flen, frow

    def _first_traffic(self, prow: np.ndarray, veh: np.ndarray, rsel: np.ndarray, senders: np.ndarray,
                       where: np.ndarray, g0: int) -> tuple[np.ndarray, np.ndarray, EncodedBatch]:
        """:attr:`traffic_once_per_network`: the traffic reports of the rows ``rsel`` (indices into ``prow``, in
        order; ``where`` their place in ``senders``), each aircraft reported once per network and peer: by the
        first of the network's rows, in row order, whose aircraft hears it. Only the reports kept are encoded, a
        row's contiguous in order.

        Returns:
            ``(start [R], count [R], encoded)``: row ``rsel[r]``'s reports are the global frames ``start[r]`` ..
            ``start[r] + count[r] - 1`` (the encoding's frames from global index ``g0`` on).
        """
        ptr, heard = traffic_lists(self.fleet, senders)
        cnt = ptr[where + 1] - ptr[where]  # reports each row hears
        tot = int(cnt.sum())
        first = np.cumsum(cnt) - cnt
        rep_row = np.repeat(rsel, cnt)
        heard_r = heard[np.repeat(ptr[where] - first, cnt) + np.arange(tot)]
        peers = self.peers
        key = ((self.fleet.ident.network[veh[rep_row]] * peers.n_peer_ids + peers.peer_id[prow[rep_row]]) * (1 << 24)
               + self.fleet.ident.icao[heard_r])
        keep = np.zeros(tot, dtype=np.bool_)
        keep[np.unique(key, return_index=True)[1]] = True
        kept = np.bincount(np.repeat(np.arange(rsel.size), cnt)[keep], minlength=rsel.size)
        enc = self.tx.encode_batch("ADSB_VEHICLE", traffic_fields(self.fleet, heard_r[keep]), veh[rep_row[keep]])
        return g0 + np.cumsum(kept) - kept, kept, enc

    def encode_for(self, row: int, msg: Any) -> bytes:
        """Encode ``msg`` from the aircraft of peer row ``row``, numbered on that link."""
        return self.number_for(row, self.tx.encode_one(int(self.peers.veh[row]), msg))

    def number_for(self, row: int, frame: bytes) -> bytes:
        """A copy of one encoded frame (:attr:`tx`) with the next sequence number of peer row ``row``'s link."""
        seq = int(self.peers.seq[row])
        self.peers.seq[row] = (seq + 1) & 0xFF
        return self.tx.stamp_one(frame, seq)

    def message_now(self, i: int, name: str) -> Any:
        """A pymavlink message ``name`` describing aircraft ``i`` now (REQUEST_MESSAGE and tests)."""
        idx = np.array([i])
        fields = build_fields(self.fleet, name, idx, self.time_boot_ms)
        cls = getattr(mav, f"MAVLink_{name.lower()}_message", None) or getattr(apm, f"MAVLink_{name.lower()}_message")
        kw = {}
        for key, val in fields.items():
            a = np.asarray(val)
            kw[key] = (a[0] if a.ndim and a.shape[0] == 1 else a).tolist() if a.ndim else a.item()
        return cls(**kw)

    # ------------------------------------------------------------------ helpers
    def _ack(self, msg: Any, command: int, result: int) -> Any:
        return mav.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _reject(self, i: int, counter: str, text: str) -> list[Any]:
        self.fleet.counters[counter][i] += 1
        t = self.fleet.t
        if t - self._last_warn[i] >= _WARN_PERIOD:
            self._last_warn[i] = t
            self.fleet.announce(i, mav.MAV_SEVERITY_WARNING, text)
        return []

    def _refuse(self, i: int, result: int, why: str, counter: str | None = None) -> int:
        """Refuse the command being handled with MAV_RESULT ``result``; :meth:`_h_command` says ``why`` in a
        STATUSTEXT (WARNING, <= 50 chars) to every peer. ``counter`` names a fleet counter to count it in."""
        if counter is not None:
            self.fleet.counters[counter][i] += 1
        self._why = why
        return result

    def _out_of_control_why(self, i: int) -> str:
        """The state that makes aircraft ``i`` refuse every command (call only when it is out of control)."""
        return "terminated (collision)" if not self.fleet.s.alive[i] else "broken down"

    def _nop(self, i: int, msg: Any) -> list[Any]:
        return []

    def _set_mode(self, i: int, mode: int) -> bool:
        if not self.fleet.set_mode(i, mode):
            return False
        self._warned_mode[i] = False
        return True

    def _speed_ok(self, i: int, v: float) -> tuple[float | None, str]:
        p = self.fleet.params
        lo, hi, tol = p.get(i, "AIRSPEED_MIN"), p.get(i, "AIRSPEED_MAX"), p.get(i, "GUID_SPD_TOL")
        if not math.isfinite(v) or v < lo - tol or v > hi + tol:
            return None, f"Setpoint rejected: speed {v:.3g} not in [{lo:.3g},{hi:.3g}]"
        return min(max(v, lo), hi), ""

    def _guided_gate(self, i: int) -> str | None:
        """Why aircraft ``i`` cannot take a setpoint now (None if it can)."""
        if self.fleet.out_of_control(i):
            return "broken"
        if self.fleet.s.mode[i] != PlaneMode.GUIDED:
            return "mode"
        if not self.fleet.s.armed[i]:
            return "disarmed"
        return None

    # ------------------------------------------------------------------ setpoints
    def _h_setpoint(self, i: int, msg: Any) -> list[Any]:
        """SET_POSITION_TARGET_LOCAL_NED in GUIDED: velocity vector (LOCAL_NED, mask 3527) or forward
        speed + yaw rate (BODY_NED/BODY_FRD, mask 1479). Anything else is rejected and counted."""
        gate = self._guided_gate(i)
        if gate == "broken":
            self.fleet.counters["ignored_broken"][i] += 1
            return []
        if gate in ("mode", "disarmed"):
            self.fleet.counters["setpoints_not_guided"][i] += 1
            if not self._warned_mode[i]:
                self._warned_mode[i] = True
                why = "not in GUIDED" if gate == "mode" else "disarmed"
                self.fleet.announce(i, mav.MAV_SEVERITY_WARNING, f"Setpoint ignored: {why}")
            return []
        if self.fleet.arduplane:  # ArduPlane ignores these (no ACK, no text; frame 7 z aside)
            self.fleet.counters["rejected_setpoints"][i] += 1
            return []
        frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
        if frame == mav.MAV_FRAME_LOCAL_NED and mask == _MASK_VELOCITY:
            vn, ve = float(msg.vx), float(msg.vy)
            if not (math.isfinite(vn) and math.isfinite(ve)):
                return self._reject(i, "rejected_setpoints", "Setpoint rejected: non-finite velocity")
            v, why = self._speed_ok(i, math.hypot(vn, ve))
            if v is None:
                return self._reject(i, "rejected_setpoints", why)
            e, n = frames.ned_to_enu(np.array([vn, ve]))
            self.fleet.apply_setpoint(i, SP_COURSE, v, math.atan2(n, e))
            return []
        if frame in (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_FRD) and mask == _MASK_SPEED_YAWRATE:
            vx, yr = float(msg.vx), float(msg.yaw_rate)
            if not (math.isfinite(vx) and math.isfinite(yr)):
                return self._reject(i, "rejected_setpoints", "Setpoint rejected: non-finite value")
            v, why = self._speed_ok(i, vx)
            if v is None:
                return self._reject(i, "rejected_setpoints", why)
            rmax = self.fleet.params.get(i, "GUID_RATE_MAX")
            if abs(yr) > rmax:
                return self._reject(i, "rejected_setpoints", f"Setpoint rejected: yaw rate {yr:.3g} > {rmax:g}")
            self.fleet.apply_setpoint(i, SP_RATE, v, frames.yaw_rate_to_heading_rate(yr))
            return []
        return self._reject(i, "rejected_setpoints", f"Setpoint rejected: frame {frame} mask {mask}")

    def accept_setpoints(self, idx: np.ndarray, fields: dict[str, np.ndarray], valid: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`handle_message` for SET_POSITION_TARGET_LOCAL_NED rows that it would accept
        silently: forward speed + yaw rate setpoints (BODY_NED/BODY_FRD, mask 1479) addressed to the
        aircraft, in GUIDED without faults, inside the speed and yaw-rate limits.

        Args:
            idx: [R] receiving aircraft, each at most once.
            fields: decoded field arrays [R] (:class:`protocol.batch.BatchDecoder`).
            valid: [R] frames that decoded with a correct CRC.

        Returns:
            [R] bool: rows applied here (exactly as :meth:`_h_setpoint` would). The other rows are
            untouched and must go through :meth:`handle_message` (rejections, counters, warnings).
        """
        fl = self.fleet
        if fl.arduplane:  # nothing is accepted silently: _h_setpoint ignores and counts
            return np.zeros(len(idx), dtype=np.bool_)
        s = fl.s
        p = fl.params
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        ok = np.zeros(idx.size, dtype=np.bool_)
        _accept_rate_setpoints(
            idx, np.ascontiguousarray(valid, dtype=np.bool_), fields["target_system"], fields["target_component"],
            fields["coordinate_frame"], fields["type_mask"], fields["vx"], fields["yaw_rate"], fl.ident.sysid,
            s.mode, s.faults, s.alive, s.failed, s.armed, p.col("AIRSPEED_MIN"), p.col("AIRSPEED_MAX"),
            p.col("GUID_SPD_TOL"), p.col("GUID_RATE_MAX"), float(fl.t), s.sp_kind, s.v_sp, s.r_sp, s.last_sp_t,
            fl.counters["accepted_setpoints"], ok)
        return ok

    def _guided_command(self, i: int, msg: Any, cmd: int, p: list[float], z: float, cframe: int) -> int:
        """ArduPlane GUIDED_CHANGE_SPEED / _ALTITUDE / _HEADING; returns the MAV_RESULT.

        As ArduPlane (``GCS_Mavlink.cpp``): FAILED outside GUIDED; SPEED: param1 must be airspeed (else
        DENIED), param2 inside [AIRSPEED_MIN, AIRSPEED_MAX] (else FAILED), param3 the acceleration;
        HEADING: param1 course/heading (DEFAULT cancels: the current course is held), param2 in [0, 360)
        (else DENIED), param3 the lateral-acceleration limit; ALTITUDE: a target at or below the ground
        (relative altitude <= 0) or a non-altitude frame is DENIED, param3 the climb rate. Targets are
        held until replaced or GUIDED is re-entered (no setpoint timeout). Every float may be anything:
        NaN and inf are answered like any out-of-range value.
        """
        gate = self._guided_gate(i)
        if gate is not None:
            why = {"broken": self._out_of_control_why(i) if gate == "broken" else "", "mode": "not in GUIDED",
                   "disarmed": "disarmed"}[gate]
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"{_CMD_NAMES.get(cmd, cmd)} refused: {why}",
                                "ignored_broken" if gate == "broken" else "setpoints_not_guided")
        fl = self.fleet
        s = fl.s
        ap = fl.arduplane
        if cmd == mav.MAV_CMD_GUIDED_CHANGE_SPEED:
            if not (math.isfinite(p[0]) and int(p[0]) == mav.SPEED_TYPE_AIRSPEED):
                return self._refuse(i, mav.MAV_RESULT_DENIED, "Speed type must be airspeed (0)", "rejected_setpoints")
            lo, hi = fl.params.get(i, "AIRSPEED_MIN"), fl.params.get(i, "AIRSPEED_MAX")
            if not (math.isfinite(p[1]) and lo <= p[1] <= hi):
                return self._refuse(i, mav.MAV_RESULT_FAILED, f"Speed {p[1]:.3g} not in [{lo:.3g},{hi:.3g}]",
                                    "rejected_setpoints")
            s.v_sp[i] = p[1] * fl.tas_ratio  # airspeed (EAS) -> the TAS the model flies
            if ap:
                s.v_up[i], s.v_down[i] = speed_slew(p[2])
            else:
                a = p[2] if math.isfinite(p[2]) and p[2] > 0 else math.inf
                s.v_up[i] = s.v_down[i] = a
        elif cmd == mav.MAV_CMD_GUIDED_CHANGE_HEADING:
            htype = int(p[0]) if math.isfinite(p[0]) else -1
            if htype == mav.HEADING_TYPE_DEFAULT:
                chi, a_lat, err_sat = float(s.phi[i]), math.inf, 0.0
                s.sp_kind[i], s.chi_sp[i], s.a_lat[i], s.err_sat[i] = SP_COURSE, chi, a_lat, err_sat
                fl.hold_target(i)
                return mav.MAV_RESULT_ACCEPTED
            if htype not in (mav.HEADING_TYPE_COURSE_OVER_GROUND, mav.HEADING_TYPE_HEADING):
                return self._refuse(i, mav.MAV_RESULT_DENIED, f"Heading type {p[0]:.3g} not 0, 1 or 4",
                                    "rejected_setpoints")
            if not (math.isfinite(p[1]) and 0.0 <= p[1] < 360.0):
                return self._refuse(i, mav.MAV_RESULT_DENIED, f"Heading {p[1]:.4g} not in [0,360)", "rejected_setpoints")
            chi = float(frames.yaw_to_heading(math.radians(p[1])))
            if ap:
                a_lat, err_sat = heading_response(p[2], fl.params.get(i, "ROLL_LIMIT_DEG"))
            else:
                a_lat, err_sat = (p[2] if math.isfinite(p[2]) and p[2] > 0 else math.inf), 0.0
            s.sp_kind[i], s.chi_sp[i], s.a_lat[i], s.err_sat[i] = SP_COURSE, chi, a_lat, err_sat
        else:  # CHANGE_ALTITUDE
            rel_or_none = self._rel_alt(z, cframe)
            if rel_or_none is None:
                return self._refuse(i, mav.MAV_RESULT_DENIED, f"Altitude frame {cframe} not supported",
                                    "rejected_setpoints")
            rel = rel_or_none
            if not (math.isfinite(rel) and rel > 0.0):
                return self._refuse(i, mav.MAV_RESULT_DENIED, f"Altitude {z:.4g} at or below the ground",
                                    "rejected_setpoints")
            up = rel >= s.alt[i]
            if math.isfinite(p[2]) and p[2] != 0.0:
                rate = abs(p[2]) * (ARDUPLANE_RESPONSE.alt_creep if ap else 1.0)
            else:
                rate = fl.params.get(i, "TECS_CLMB_MAX" if up else "TECS_SINK_MAX")
            s.alt_target[i] = rel
            s.alt_rate[i] = rate
        fl.hold_target(i)
        return mav.MAV_RESULT_ACCEPTED

    def _arm_disarm(self, i: int, p: list[float]) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM: arm (param1 1; in TAKEOFF on the ground that starts the take-off), disarm
        (0). In the air a disarm is refused (FAILED, with a STATUSTEXT) unless forced with param2 = 21196, as
        ArduPlane does; on the ground (a ground start) it is accepted.
        A disarmed aircraft takes no setpoints: throttle off, it holds its course at AIRSPEED_MIN (the paper's
        airframe cannot glide down), and says so."""
        fl = self.fleet
        if p[0] == 1.0:
            if not fl.s.alive[i]:
                return self._refuse(i, mav.MAV_RESULT_FAILED, "Arm refused: terminated (collision)")
            fl.arm(i)
            return mav.MAV_RESULT_ACCEPTED
        if p[0] != 0.0:
            return self._refuse(i, mav.MAV_RESULT_DENIED, f"Arm/disarm: param1 {p[0]:.3g} not 0 or 1")
        if not fl.s.armed[i]:
            return mav.MAV_RESULT_ACCEPTED
        if p[1] != _FORCE_DISARM and fl.s.alive[i] and fl.s.airborne[i]:
            return self._refuse(i, mav.MAV_RESULT_FAILED, "Disarm refused: in flight (force 21196)")
        fl.disarm(i)
        return mav.MAV_RESULT_ACCEPTED

    def _change_speed(self, i: int, p: list[float]) -> int:
        """MAV_CMD_DO_CHANGE_SPEED (MAVProxy ``setspeed``), taken in the modes ArduPlane takes it in: GUIDED and
        AUTO (``GCS_MAVLINK_Plane::handle_command_DO_CHANGE_SPEED``: ``is_guided_mode()`` or AUTO; AVOID_ADSB, the
        other guided mode, is not simulated); in any other mode FAILED (ArduPlane: the failsafe and pilot
        modes ignore it). param1 0 airspeed / 1 groundspeed (the same here: no wind), param2 the speed, inside
        [AIRSPEED_MIN, AIRSPEED_MAX] (else FAILED), or -2 with airspeed: back to AIRSPEED_CRUISE (ArduPlane's
        ``do_change_speed``). The speed target slews like GUIDED_CHANGE_SPEED with param3 = 0. Accepted:
        "Set airspeed N m/s" as ArduPlane says; refused: a STATUSTEXT saying why."""
        fl = self.fleet
        if fl.out_of_control(i):
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"Change speed refused: {self._out_of_control_why(i)}")
        mode = int(fl.s.mode[i])
        if mode not in (PlaneMode.GUIDED, PlaneMode.AUTO):
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"Change speed refused in {_mode_name(mode)}: "
                                                          "GUIDED/AUTO only")
        lo, hi = fl.params.get(i, "AIRSPEED_MIN"), fl.params.get(i, "AIRSPEED_MAX")
        speed = p[1]
        if p[0] == 0.0 and speed == -2.0:
            speed = fl.params.get(i, "AIRSPEED_CRUISE")
        if p[0] not in (0.0, 1.0):
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"Speed type {p[0]:.3g} not 0 (air) or 1 (ground)",
                                "rejected_setpoints")
        if not (math.isfinite(speed) and lo <= speed <= hi):
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"Speed {p[1]:.3g} not in [{lo:.3g},{hi:.3g}]",
                                "rejected_setpoints")
        s = fl.s
        s.v_sp[i] = speed * fl.tas_ratio
        s.v_up[i], s.v_down[i] = speed_slew(0.0) if fl.arduplane else (math.inf, math.inf)
        fl.counters["accepted_setpoints"][i] += 1
        fl.announce(i, mav.MAV_SEVERITY_INFO, f"Set {'airspeed' if p[0] == 0.0 else 'groundspeed'} {speed:.3g} m/s")
        return mav.MAV_RESULT_ACCEPTED

    def _rel_alt(self, z: float, cframe: int) -> float | None:
        """Altitude above the origin (m) of a target ``z`` in MAV_FRAME ``cframe``; None for other frames."""
        if cframe in (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT):
            return z - self.config.origin.alt0
        if cframe in (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return z
        return None

    def _reposition(self, i: int, p: list[float], cframe: int, is_int: bool) -> int:
        """MAV_CMD_DO_REPOSITION (MAVProxy ``guided LAT LON ALT``): loiter about the point, as ArduPlane.

        Accepted in GUIDED, or from any mode when param2 has MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (1)
        (the aircraft enters GUIDED), else FAILED; a bad latitude/longitude is DENIED. param3 > 0 is the
        loiter radius (else WP_LOITER_RAD), param4 != 0 loiters counter-clockwise; the circle flown is
        about 1.2x the radius (:meth:`Fleet.loiter_radius`). z sets the altitude target when it is above
        the ground. The guided heading target is cleared; the speed target stays.
        """
        fl = self.fleet
        if fl.out_of_control(i):
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"Reposition refused: {self._out_of_control_why(i)}")
        change = math.isfinite(p[1]) and int(p[1]) & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if fl.s.mode[i] != PlaneMode.GUIDED and not change:
            return self._refuse(i, mav.MAV_RESULT_FAILED, "Reposition refused: not in GUIDED")
        lat, lon = (p[4] * 1e-7, p[5] * 1e-7) if is_int else (p[4], p[5])
        if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90.0 and abs(lon) <= 180.0):
            return self._refuse(i, mav.MAV_RESULT_DENIED, f"Reposition refused: bad lat/lon {lat:.4g},{lon:.4g}")
        if fl.s.mode[i] != PlaneMode.GUIDED:
            self._set_mode(i, int(PlaneMode.GUIDED))
        xy = frames.latlon_e7_to_enu(np.array([round(lat * 1e7)]), np.array([round(lon * 1e7)]), self.config.origin)
        xy = np.asarray(xy, dtype=float).reshape(-1)
        radius = fl.loiter_radius(i, p[2] if math.isfinite(p[2]) else None)
        fl.loiter_about(i, (float(xy[0]), float(xy[1])), radius, clockwise=not (math.isfinite(p[3]) and p[3] != 0))
        rel = self._rel_alt(p[6], cframe)
        if rel is not None and math.isfinite(rel) and rel > 0.0:
            fl.s.alt_target[i] = rel
            fl.s.alt_rate[i] = fl.params.get(i, "TECS_CLMB_MAX" if rel >= fl.s.alt[i] else "TECS_SINK_MAX")
        fl.hold_target(i)
        return mav.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ commands
    def _h_command(self, i: int, msg: Any) -> list[Any]:
        """COMMAND_LONG / COMMAND_INT -> COMMAND_ACK to the requester (+ requested messages)."""
        cmd = int(msg.command)
        if msg.get_type() == "COMMAND_INT":
            p = [float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                 float(msg.x), float(msg.y), float(msg.z)]
            cframe = int(msg.frame)
        else:
            p = [float(getattr(msg, f"param{k}")) for k in range(1, 8)]
            cframe = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
        fl = self.fleet
        extra: list[Any] = []
        self._why = None
        if cmd in GUIDED_COMMANDS:
            result = self._guided_command(i, msg, cmd, p[:4], p[6], cframe)
        elif cmd == mav.MAV_CMD_DO_REPOSITION:
            result = self._reposition(i, p, cframe, msg.get_type() == "COMMAND_INT")
        elif cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm_disarm(i, p)
        elif cmd == mav.MAV_CMD_DO_CHANGE_SPEED:
            result = self._change_speed(i, p)
        elif cmd in _MODE_COMMANDS:
            if cmd == mav.MAV_CMD_MISSION_START and not (p[0] == 0.0 and p[1] == 0.0):
                # first/last item not supported, as ArduPlane
                result = self._refuse(i, mav.MAV_RESULT_DENIED, "Mission start: first/last item not supported")
            elif fl.out_of_control(i):
                result = self._refuse(i, mav.MAV_RESULT_FAILED, f"Mode {_mode_name(_MODE_COMMANDS[cmd])} refused: "
                                                                f"{self._out_of_control_why(i)}")
            else:
                self._set_mode(i, int(_MODE_COMMANDS[cmd]))
                result = mav.MAV_RESULT_ACCEPTED
        elif cmd == mav.MAV_CMD_DO_SET_MODE:
            result = self._mode_change(i, p[0], p[1])
        elif cmd in (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_GET_HOME_POSITION,
                     mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            want = {mav.MAV_CMD_GET_HOME_POSITION: mav.MAVLINK_MSG_ID_HOME_POSITION,
                    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                    }.get(cmd, int(p[0]) if math.isfinite(p[0]) else -1)
            name = self._requestable().get(want)
            result = mav.MAV_RESULT_ACCEPTED if name else mav.MAV_RESULT_UNSUPPORTED
            if name:
                extra.append(self.message_now(i, name))
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = self._stream_name(p[0])
            if name in SITL_ONLY and "sitl_streams" not in self.fleet.quirks:  # ArduPilot's own: SITL profile only
                name = None
            if name is None or not math.isfinite(p[1]):
                result = (mav.MAV_RESULT_UNSUPPORTED if name is None else
                          self._refuse(i, mav.MAV_RESULT_DENIED, f"Message interval {p[1]} is not a number"))
            else:
                hz = None if p[1] == 0 else (0.0 if p[1] < 0 else 1e6 / p[1])
                if hz is not None and hz > 0:  # what is delivered: a whole number of frames apart
                    hz = self.config.rate / self.peers.interval_frames(hz)
                self.peers.set_rate(self._row, [name], hz, self.frame)  # GET_MESSAGE_INTERVAL reports it
                result = mav.MAV_RESULT_ACCEPTED
        elif cmd == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = self._stream_name(p[0])
            result = mav.MAV_RESULT_ACCEPTED
            extra.append(mav.MAVLink_message_interval_message(0, 0) if name is None else self._interval_message(name))
        else:
            result = mav.MAV_RESULT_UNSUPPORTED
        self._say_if_refused(i, cmd, result)
        return [self._ack(msg, cmd, result), *extra]

    def guided_command_int(self, i: int, peer: Hashable, row: int, cmd: int, p: list[float], z: float,
                           cframe: int) -> int | None:
        """:meth:`handle_message` of a COMMAND_INT GUIDED_CHANGE_* (``cmd`` in :data:`GUIDED_COMMANDS`) already
        decoded, for aircraft ``i`` from ``peer``, that the caller checked is powered, addressed to ``i`` and from
        the active peer row ``row`` it has touched: applied as :meth:`_h_command` does (refusals counted and said).

        Args:
            p: param1..param4 as floats; z: the frame's z; cframe: its frame field.

        Returns:
            The MAV_RESULT of the COMMAND_ACK :meth:`_h_command` would answer with (from the requester as
            :meth:`_ack` takes it), or None when the handler raised (logged, no answer, as :meth:`handle_message`).
        """
        self._row = row
        self._peer = peer
        try:
            self._why = None
            result = self._guided_command(i, None, cmd, p, z, cframe)
            self._say_if_refused(i, cmd, result)
            return result
        except Exception:  # a handler bug must not stop the simulation
            log.exception("error handling %s for aircraft %d", "COMMAND_INT", i)
            return None

    def _say_if_refused(self, i: int, command: int, result: int) -> None:
        """:meth:`_say_refused` when ``command``'s ``result`` is a refusal or a handler gave a reason (``_why``)."""
        if result in (mav.MAV_RESULT_FAILED, mav.MAV_RESULT_DENIED) or self._why is not None:
            self._say_refused(i, command, result)

    def _say_refused(self, i: int, command: int, result: int) -> None:
        """STATUSTEXT (WARNING) to every peer of aircraft ``i``: why ``command`` got ``result``. The GUIDED_CHANGE_*
        commands are streamed setpoints (the arduplane adapter sends them every frame): their refusals are said
        at most once per simulated second per aircraft, as rejected SET_POSITION_TARGET setpoints are."""
        why = self._why or f"{_CMD_NAMES.get(command, f'Command {command}')} {_RESULT_NAMES.get(result, result)}"
        self._why = None
        if command in GUIDED_COMMANDS:
            t = self.fleet.t
            if t - self._last_warn[i] < _WARN_PERIOD - 1e-9:  # (t sums steps of dt: 10 x 0.1 may be 0.999...)
                return
            self._last_warn[i] = t
        self.fleet.announce(i, mav.MAV_SEVERITY_WARNING, why)

    def _mode_change(self, i: int, base_mode: float, custom_mode: float) -> int:
        """DO_SET_MODE / SET_MODE: the MAV_RESULT of switching aircraft ``i`` to ``custom_mode`` (refusals
        set the reason :meth:`_say_refused` sends)."""
        if not (math.isfinite(base_mode) and int(base_mode) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            self._why = "Mode change needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED"
            return mav.MAV_RESULT_UNSUPPORTED
        if not math.isfinite(custom_mode):
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"No such mode {custom_mode}")
        mode = int(custom_mode)
        if self.fleet.out_of_control(i):
            return self._refuse(i, mav.MAV_RESULT_FAILED,
                                f"Mode {_mode_name(mode)} refused: {self._out_of_control_why(i)}")
        if not self._set_mode(i, mode):
            return self._refuse(i, mav.MAV_RESULT_FAILED, f"No such mode {mode}")  # ArduPilot's words
        return mav.MAV_RESULT_ACCEPTED

    def _interval_message(self, name: str) -> Any:
        """MESSAGE_INTERVAL with the interval stream ``name`` is delivered at to the current peer (-1: off)."""
        hz = float(self.peers.hz(self.fleet, np.array([self._row]))[0, STREAM_INDEX[name]])
        if hz > 0:
            hz = self.config.rate / self.peers.interval_frames(min(hz, self.config.rate))
        interval = min(int(round(1e6 / hz)), 2**31 - 1) if hz > 0 else -1  # int32 on the wire
        return mav.MAVLink_message_interval_message(STREAM_MSGID[name], interval)

    @staticmethod
    def _requestable() -> dict[int, str]:
        out = {mid: name for name, mid in STREAM_MSGID.items() if name != "ADSB_VEHICLE"}
        out[mav.MAVLINK_MSG_ID_HOME_POSITION] = "HOME_POSITION"
        out[mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION] = "AUTOPILOT_VERSION"
        return out

    @staticmethod
    def _stream_name(msgid: float) -> str | None:
        if not math.isfinite(msgid):
            return None
        for name, mid in STREAM_MSGID.items():
            if mid == int(msgid):
                return name
        return None

    def _h_set_mode(self, i: int, msg: Any) -> list[Any]:
        """SET_MODE (deprecated): like ArduPilot, answered with COMMAND_ACK whose command is 11; a refusal
        (FAILED, UNSUPPORTED) says why in a STATUSTEXT."""
        self._why = None
        result = self._mode_change(i, float(msg.base_mode), float(msg.custom_mode))
        if result != mav.MAV_RESULT_ACCEPTED:
            self._say_refused(i, mav.MAVLINK_MSG_ID_SET_MODE, result)
        return [self._ack(msg, mav.MAVLINK_MSG_ID_SET_MODE, result)]

    def _h_request_data_stream(self, i: int, msg: Any) -> list[Any]:
        """REQUEST_DATA_STREAM: set this peer's rate of an ArduPilot stream group (no reply)."""
        names = DATA_STREAM_GROUPS.get(int(msg.req_stream_id))
        if names is not None:
            hz = float(msg.req_message_rate) if msg.start_stop else 0.0
            if hz > 0:  # what is delivered: a whole number of frames apart, at most the frame rate
                hz = self.config.rate / self.peers.interval_frames(min(hz, self.config.rate))
            self.peers.set_rate(self._row, names, hz, self.frame)
        return []

    # ------------------------------------------------------------------ parameters
    def _param_value(self, i: int, k: int) -> Any:
        spec = self.fleet.params.table.specs[k]
        return mav.MAVLink_param_value_message(spec.name.encode(), float(self.fleet.params.values[i, k]),
                                               spec.ptype, len(self.fleet.params.table), k)

    def _h_param_list(self, i: int, msg: Any) -> list[Any]:
        """PARAM_REQUEST_LIST: every PARAM_VALUE."""
        return [self._param_value(i, k) for k in range(len(self.fleet.params.table))]

    def _h_param_read(self, i: int, msg: Any) -> list[Any]:
        """PARAM_REQUEST_READ by index (>= 0) or by id; unknown parameters get no reply."""
        tab = self.fleet.params.table
        k = int(msg.param_index)
        if k < 0:
            k = tab.index.get(str(msg.param_id).rstrip("\x00"), -1)
        return [self._param_value(i, k)] if 0 <= k < len(tab) else []

    def _h_param_set(self, i: int, msg: Any) -> list[Any]:
        """PARAM_SET: PARAM_VALUE with the current value to every peer; refusals add a STATUSTEXT."""
        name = str(msg.param_id).rstrip("\x00")
        tab = self.fleet.params.table
        if name not in tab:
            self.fleet.announce(i, mav.MAV_SEVERITY_WARNING, f"Unknown parameter {name}"[:50])
            return []
        why = self.fleet.params.set(i, name, float(msg.param_value))
        if why is not None:
            self.fleet.announce(i, mav.MAV_SEVERITY_WARNING, f"Param refused: {why}")
        else:
            self.fleet.note_log(logging.INFO, i, f"{name} = {self.fleet.params.get(i, name):g}")
        self._outbox.append((i, self._param_value(i, tab.index[name])))
        return []

    # ------------------------------------------------------------------ missions
    def _items_out(self, i: int, mtype: int) -> list[Item]:
        """Items a download serves: for the mission, home at seq 0 then the uploaded seq 1.. (ArduPlane)."""
        items = self.store.get(i, mtype)
        if mtype != mav.MAV_MISSION_TYPE_MISSION:
            return items
        lat, lon = frames.enu_to_latlon_e7(self.fleet.s.home[i], self.config.origin)
        return [home_item(int(lat), int(lon), self.config.origin.alt0), *items[1:]]

    def _h_mission_list(self, i: int, msg: Any) -> list[Any]:
        mtype = int(getattr(msg, "mission_type", 0))
        n = len(self._items_out(i, mtype)) if mtype in _MISSION_TYPES else 0
        return [mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), n, mtype)]

    def _mission_ack(self, msg: Any, result: int, mtype: int) -> Any:
        return mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result, mtype)

    def _h_mission_request(self, i: int, msg: Any) -> list[Any]:
        mtype = int(getattr(msg, "mission_type", 0))
        items = self._items_out(i, mtype) if mtype in _MISSION_TYPES else []
        seq = int(msg.seq)
        if not 0 <= seq < len(items):
            return [self._mission_ack(msg, mav.MAV_MISSION_INVALID_SEQUENCE, mtype)]
        it = items[seq]
        current = int(mtype == mav.MAV_MISSION_TYPE_MISSION and seq == int(self.store.current[i]))
        return [mav.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), seq, it.frame, it.command, current, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype)]

    def _h_mission_clear(self, i: int, msg: Any) -> list[Any]:
        mtype = int(getattr(msg, "mission_type", 0))
        for t in _MISSION_TYPES if mtype == mav.MAV_MISSION_TYPE_ALL else (mtype,):
            self.store.put(i, t, [])
        return [self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED, mtype)]

    def _h_mission_count(self, i: int, msg: Any) -> list[Any]:
        """MISSION_COUNT starts an upload: items are requested one by one, then ACKed. The mission's seq 0
        is home and not flown; AUTO flies seq 1.. (:mod:`vehicle_sim.missions`)."""
        mtype = int(getattr(msg, "mission_type", 0))
        n = int(msg.count)
        if mtype not in _MISSION_TYPES:
            return [self._mission_ack(msg, mav.MAV_MISSION_UNSUPPORTED, mtype)]
        if n > _MAX_MISSION_ITEMS:
            self.fleet.announce(i, mav.MAV_SEVERITY_WARNING, f"Mission too long: {n} > {_MAX_MISSION_ITEMS}")
            return [self._mission_ack(msg, mav.MAV_MISSION_NO_SPACE, mtype)]
        if n == 0:
            self.store.put(i, mtype, [])
            return [self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED, mtype)]
        self._upload[i] = (mtype, n, [])
        return [mav.MAVLink_mission_request_int_message(msg.get_srcSystem(), msg.get_srcComponent(), 0, mtype)]

    def _h_mission_item(self, i: int, msg: Any) -> list[Any]:
        mtype = int(getattr(msg, "mission_type", 0))
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM" and int(msg.frame) in (0, 3, 10):
            x, y = int(round(x * 1e7)) if math.isfinite(x) else 0, int(round(y * 1e7)) if math.isfinite(y) else 0
        if int(msg.current) == 2 and mtype == mav.MAV_MISSION_TYPE_MISSION:  # guided "goto" (MAVProxy guided)
            p = [0.0, 0.0, 0.0, 0.0, float(x), float(y), float(msg.z)]
            if self.fleet.s.mode[i] != PlaneMode.GUIDED:
                return [self._mission_ack(msg, mav.MAV_MISSION_ERROR, mtype)]
            ok = self._reposition(i, p, int(msg.frame), True) == mav.MAV_RESULT_ACCEPTED
            return [self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED if ok else mav.MAV_MISSION_ERROR, mtype)]
        up = self._upload.get(i)
        if up is None or up[0] != mtype:
            return [self._mission_ack(msg, mav.MAV_MISSION_DENIED, mtype)]
        _, n, items = up
        if int(msg.seq) != len(items):
            return [mav.MAVLink_mission_request_int_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                            len(items), mtype)]
        items.append(Item(int(msg.frame), int(msg.command), int(msg.autocontinue), float(msg.param1),
                          float(msg.param2), float(msg.param3), float(msg.param4), int(x), int(y), float(msg.z)))
        if len(items) < n:
            return [mav.MAVLink_mission_request_int_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                            len(items), mtype)]
        del self._upload[i]
        self.store.put(i, mtype, items)
        return [self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED, mtype)]

    # ------------------------------------------------------------------ AUTO and fence (every frame)
    def _announce(self, i: int, msg: Any) -> None:
        self._outbox.append((i, msg))

    def _auto_start(self, i: int) -> None:
        self.store.current[i] = 1
        self._announce(i, mav.MAVLink_mission_current_message(1))
        self._auto_item(i)

    def _auto_item(self, i: int) -> None:
        """Point aircraft ``i`` at its current AUTO item (skipping what it does not fly)."""
        fl = self.fleet
        items = self.store.flown(i)
        while True:
            seq = int(self.store.current[i])
            if seq > len(items):
                fl.announce(i, mav.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL")
                self._set_mode(i, int(PlaneMode.RTL))
                return
            it = items[seq - 1]
            if it.command in (CMD_WAYPOINT, CMD_LOITER_UNLIM):
                x, y = item_xy(it, self.config.origin)
                s = fl.s
                if it.command == CMD_WAYPOINT:
                    s.sp_kind[i] = SP_POINT
                    s.tgt[i, 0], s.tgt[i, 1] = x, y
                else:
                    r = it.param3 if math.isfinite(it.param3) and it.param3 != 0 else None
                    fl.loiter_about(i, (x, y), fl.loiter_radius(i, abs(r) if r else None),
                                    clockwise=not (r is not None and r < 0))
                rel = self._rel_alt(it.z, it.frame)
                if rel is not None and math.isfinite(rel) and rel > 0:
                    s.alt_target[i] = rel
                return
            if it.command == CMD_RTL:
                self._set_mode(i, int(PlaneMode.RTL))
                return
            if it.command == CMD_CHANGE_SPEED:
                self._change_speed(i, [it.param1, it.param2, it.param3, 0.0, 0.0, 0.0, 0.0])
            self.store.current[i] = seq + 1
            self._announce(i, mav.MAVLink_mission_current_message(seq + 1))

    def _frame_checks(self) -> None:
        """After each frame: AUTO waypoint progress and fence breaches."""
        fl = self.fleet
        s = fl.s
        auto = np.flatnonzero((s.mode == PlaneMode.AUTO) & s.alive & ~s.failed)
        for i in auto.tolist():
            if not self._auto_on[i]:
                self._auto_on[i] = True
                self._auto_start(i)
                continue
            if s.sp_kind[i] == SP_POINT:
                d = math.hypot(s.tgt[i, 0] - s.pos[i, 0], s.tgt[i, 1] - s.pos[i, 1])
                if d <= fl.params.get(i, "WP_RADIUS"):
                    seq = int(self.store.current[i])
                    self._announce(i, mav.MAVLink_mission_item_reached_message(seq))
                    fl.announce(i, mav.MAV_SEVERITY_INFO, f"Reached waypoint #{seq} dist {d:.1f}m")
                    self.store.current[i] = seq + 1
                    self._announce(i, mav.MAVLink_mission_current_message(seq + 1))
                    self._auto_item(i)
        self._auto_on &= s.mode == PlaneMode.AUTO
        enabled = fl.params.col("FENCE_ENABLE") > 0.5
        inside = self.store.inside_fence(s.pos, np.ones(fl.n, dtype=np.bool_)) & enabled  # a crash inside counts
        changed = np.flatnonzero(inside != self.store.breached)
        ms = self.time_boot_ms
        for i in changed.tolist():
            b = bool(inside[i])
            self.store.breached[i] = b
            if b:
                self.store.breach_count[i] += 1
                fl.announce(i, mav.MAV_SEVERITY_CRITICAL, "Fence breach: exclusion circle")
                if fl.params.get(i, "FENCE_ACTION") == 1 and s.mode[i] != PlaneMode.RTL:
                    self._set_mode(i, int(PlaneMode.RTL))
            self._announce(i, mav.MAVLink_fence_status_message(
                int(b), int(self.store.breach_count[i]), mav.FENCE_BREACH_BOUNDARY if b else mav.FENCE_BREACH_NONE, ms))

    # ------------------------------------------------------------------ misc
    def _h_timesync(self, i: int, msg: Any) -> list[Any]:
        """TIMESYNC request (tc1 = 0): reply with tc1 = sim time (ns) and the request's ts1."""
        if int(msg.tc1) != 0:
            return []
        return [mav.MAVLink_timesync_message(int(round(self.fleet.t * 1e9)), int(msg.ts1))]

    def _h_ftp(self, i: int, msg: Any) -> list[Any]:
        """FILE_TRANSFER_PROTOCOL: NAK everything (MAVProxy then falls back to PARAM_REQUEST_LIST)."""
        return [ftp_nak(msg)]

    def counters(self) -> dict[str, int]:
        """Fleet-wide totals of the autopilot counters."""
        out = self.fleet.counter_totals()
        out["unhandled"] = int(self.unhandled.sum())
        return out


