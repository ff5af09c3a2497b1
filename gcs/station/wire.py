"""The ground station's MAVLink glue, without sockets: greetings, stream requests and message dispatch.

:class:`gcs.station.core.GroundStation` decides; this class turns bytes received from a vehicle or a controller
into calls on it, and sends the greetings and stream requests a vehicle needs, through two callables. The
socket host (:class:`gcs.station.host.StationHost`) and the in-process loopback (:mod:`gcs.insim.loopback`) both use
it, so both paths handle every message the same way.

Per vehicle: a HEARTBEAT every second (autopilots stop streaming to a silent peer); until it is identified
(AUTOPILOT_VERSION, asked with MAV_CMD_REQUEST_MESSAGE) and its streams are set (SET_MESSAGE_INTERVAL:
LOCAL_POSITION_NED at the frame rate, ADSB_VEHICLE, ATTITUDE, VFR_HUD and GLOBAL_POSITION_INT off on this
link; with ``mavlink.position: global`` GLOBAL_POSITION_INT at the frame rate and LOCAL_POSITION_NED off), the
greeting and the requests every 0.5 s; once flying, a TIMESYNC latency probe with each greeting
(when ``latency_probes``).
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
from protocol.codec import Parser
from protocol.dialects import fwswarm as fwd
from protocol.fastpath import scan_traffic_datagram
from protocol.linkloss import sequence_gap

__all__ = ["StationWire", "HELLO_PERIOD", "GREET_PERIOD", "GCS_SYSID", "GCS_COMPID", "overall_loss",
           "vehicle_link_stats"]

log = logging.getLogger(__name__)

GCS_SYSID = 255
"""System id of the ground station on every link."""
GCS_COMPID = mav.MAV_COMP_ID_MISSIONPLANNER
"""Component id of the ground station (190)."""
HELLO_PERIOD = 0.5
"""Wall seconds between greetings of a vehicle that is not identified and set up yet."""
GREET_PERIOD = 1.0
"""Wall seconds between heartbeats to every vehicle."""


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
        msgs_in: MAVLink messages received (vehicles and controllers).
        ctl_seq: sequence-gap loss on the controller link.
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
        self.vparsers = [Parser(fast=True) for _ in range(station.n_groups)]
        self.cparser = Parser(fast=True, dialect=fwd)
        self.ctl_seq = _Seq()
        self.msgs_in = 0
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
        for i in due.tolist():
            self.hello_at[i] = now
            self.send_vehicle(i, hb)
            if self.latency_probes and st.known[i] and st.flying:  # once flying: start-up is not the link
                self.send_vehicle(i, mav.MAVLink_timesync_message(0, ts1))
            if not st.known[i] and st.sysid[i] > 0:
                self.send_vehicle(i, mav.MAVLink_command_long_message(
                    int(st.sysid[i]), 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                    0, 0, 0, 0, 0, 0))
            if st.known[i] and not self.stream_ok[i]:
                self.streams(i)

    def streams(self, i: int) -> None:
        """Set vehicle ``i``'s streams on the station's link."""
        sysid = int(self.st.sysid[i])
        rate = self.st.cfg.rate
        pos = self.st.position_msgid  # LOCAL_POSITION_NED, or GLOBAL_POSITION_INT (mavlink.position: global)
        other = (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT if pos == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
                 else mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        for msgid, interval in ((pos, 1e6 / rate),
                                (mav.MAVLINK_MSG_ID_ADSB_VEHICLE, -1.0), (mav.MAVLINK_MSG_ID_ATTITUDE, -1.0),
                                (mav.MAVLINK_MSG_ID_VFR_HUD, -1.0), (other, -1.0)):
            self.send_vehicle(i, mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid,
                                                                  interval, 0, 0, 0, 0, 0))

    def link_up(self, i: int) -> None:
        """Vehicle ``i``'s link (re)connected: greet it and set its streams again."""
        self.stream_ok[i] = False
        self.hello_at[i] = -math.inf
        self.st.vlink.reset(i)

    def on_vehicle_data(self, i: int, data: bytes) -> None:
        """Whole MAVLink frames received from vehicle ``i``."""
        st = self.st
        seqs = self._seqs
        seqs.clear()
        _, positions, rest = scan_traffic_datagram(data, seqs)
        if not rest:  # the per-frame position report: no message objects
            self.msgs_in += len(positions)
            st.vlink.note_frames(i, seqs, int(st.sysid[i]))
            for sysid, compid, (ms, x, y, _z, vx, vy, _vz) in positions:
                if compid == 1 and sysid == st.sysid[i]:
                    st.on_vehicle_position(i, int(ms), x, y, vx, vy)
            return
        for msg in self.vparsers[int(st.group[i])].feed(data):
            self.msgs_in += 1
            if msg.get_srcComponent() == 1 and msg.get_srcSystem() == st.sysid[i]:
                st.note_vehicle_seq(i, msg.get_seq())
            name = msg.get_type()
            if name == "HEARTBEAT" and msg.get_srcComponent() == 1 and st.sysid[i] == 0:
                st.sysid[i] = msg.get_srcSystem()
                self.hello_at[i] = -math.inf
                if st.late[i]:
                    log.info("vehicle %d (group %d, joining) heard: system %d", i, int(st.group[i]), st.sysid[i])
            elif name == "AUTOPILOT_VERSION" and not st.known[i]:
                st.identify(i, msg.get_srcSystem(), int(msg.uid) & 0xFFFFFF)
                self.streams(i)
                if st.known.all():
                    log.info("every vehicle identified after %.2f s", (self.clock_ns() - self._started_ns) / 1e9)
            elif name == "TIMESYNC" and int(msg.tc1) != 0:
                st.note_round_trip((self.clock_ns() - int(msg.ts1)) / 1e6, vehicle=i)
            elif (name == "COMMAND_ACK" and int(msg.command) == mav.MAV_CMD_SET_MESSAGE_INTERVAL
                  and int(msg.result) == mav.MAV_RESULT_ACCEPTED):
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
        for msg in self.cparser.feed(data):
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


def vehicle_link_stats(st: GroundStation) -> dict[str, Any]:
    """The vehicle links' packet counts for ``metrics.json``: sequence-gap loss, and the per-frame position
    reports that did not arrive (a frame closed without them)."""
    vl = st.vlink
    worst = np.divide(vl.lost, vl.lost + vl.received, out=np.zeros(st.n), where=(vl.lost + vl.received) > 0)
    return {"vehicle_link_packets_received": int(vl.received.sum()), "vehicle_link_packets_lost": int(vl.lost.sum()),
            "vehicle_link_loss_worst": float(worst.max()) if st.n else 0.0,
            "vehicle_link_loss_worst_vehicle": int(worst.argmax()) if st.n else -1,
            "position_reports_missing": st.reports_missing, "position_reports_expected": st.reports_expected}
