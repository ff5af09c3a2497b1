"""Sans-I/O MAVLink link state: one remote peer seen from one local endpoint (aioquic style).

Theory of operation
-------------------
A :class:`Link` never touches a socket or a clock.  The caller feeds it datagrams with
:meth:`Link.receive_bytes` ``(data, addr, now)``, drains events with :meth:`Link.next_event`, turns
messages into bytes with :meth:`Link.send`, and drives liveness with :meth:`Link.get_timer` /
:meth:`Link.handle_timer` -- all times are explicit ``now`` values in seconds (any monotonic epoch, but
one epoch per link).

Events (frozen, keyword-only dataclasses):

* :class:`MessageReceived` -- every accepted message, in arrival order.
* :class:`HeartbeatReceived` / :class:`CommandAcked` -- *derived* summaries queued right after the
  :class:`MessageReceived` of a HEARTBEAT / COMMAND_ACK; handlers that dispatch on message type can
  ignore them.
* :class:`PeerLost` -- no HEARTBEAT for ``heartbeat_timeout`` seconds (MAVProxy uses 5 s, MAVSDK 3 s).
* :class:`PeerRecovered` -- a HEARTBEAT after :class:`PeerLost`.
* :class:`DecodeError` -- a frame was rejected (bad CRC, garbage, signature...) or a message was
  addressed to somebody else (:class:`protocol.errors.WrongTargetError`).

Peer identity: ``remote_sysid``/``remote_compid`` given to the constructor, or latched from the first
accepted message.  Messages from other sources are dropped and counted in ``stats.foreign``.

Sequence accounting: MAVLink's 8-bit ``seq`` increments per sent frame.  A gap ``g = (seq - last - 1)
mod 256`` counts ``g`` lost frames; ``seq == last`` counts a duplicate.  A real loss of 255 frames in a
row is indistinguishable from a duplicate, and a reordered frame looks like a large loss -- the same
limitation as MAVProxy's and mavlink-router's counters.
"""

from __future__ import annotations

import collections
import logging
from dataclasses import dataclass
from typing import Any

from .codec import Encoder, Parser
from .errors import InvalidArgumentError, MavlinkError, WrongTargetError
from .signing import SigningConfig

__all__ = [
    "Link",
    "LinkStats",
    "Event",
    "MessageReceived",
    "HeartbeatReceived",
    "PeerLost",
    "PeerRecovered",
    "CommandAcked",
    "DecodeError",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class MessageReceived:
    """A message was accepted from the peer."""

    message: Any
    """pymavlink message object (or :class:`protocol.fastpath.FastMessage` with ``fast=True``)."""
    addr: Any
    """Source address as given to :meth:`Link.receive_bytes` (e.g. ``("127.0.0.1", 14550)``)."""
    time: float
    """``now`` of the :meth:`Link.receive_bytes` call (s)."""


@dataclass(frozen=True, kw_only=True)
class HeartbeatReceived:
    """A HEARTBEAT from the peer (fields as in MAVLink HEARTBEAT)."""

    sysid: int
    """Source system id."""
    compid: int
    """Source component id."""
    type: int
    """MAV_TYPE (1 = fixed wing, 6 = GCS)."""
    autopilot: int
    """MAV_AUTOPILOT (3 = ArduPilot, 12 = PX4, 8 = invalid / not a flight controller)."""
    base_mode: int
    """MAV_MODE_FLAG bitmask."""
    custom_mode: int
    """Autopilot-specific mode number."""
    system_status: int
    """MAV_STATE."""


@dataclass(frozen=True, kw_only=True)
class PeerLost:
    """No HEARTBEAT from the peer within ``heartbeat_timeout``."""

    sysid: int
    """Peer system id (-1 if never latched)."""
    compid: int
    """Peer component id (-1 if never latched)."""
    last_heartbeat: float
    """Time of the last HEARTBEAT (s)."""
    time: float
    """``now`` when the loss was detected (s)."""


@dataclass(frozen=True, kw_only=True)
class PeerRecovered:
    """A HEARTBEAT arrived after :class:`PeerLost`."""

    sysid: int
    """Peer system id."""
    compid: int
    """Peer component id."""
    outage: float
    """Seconds between the previous and this HEARTBEAT."""
    time: float
    """``now`` of the recovering HEARTBEAT (s)."""


@dataclass(frozen=True, kw_only=True)
class CommandAcked:
    """A COMMAND_ACK from the peer."""

    command: int
    """MAV_CMD that is acknowledged."""
    result: int
    """MAV_RESULT (0 accepted, 1 temporarily rejected, 2 denied, 3 unsupported, 4 failed, 5 in progress)."""


@dataclass(frozen=True, kw_only=True)
class DecodeError:
    """A frame or message from the network was rejected."""

    error: MavlinkError
    """The typed error (see :mod:`protocol.errors`), with the failing values in its message."""


Event = MessageReceived | HeartbeatReceived | PeerLost | PeerRecovered | CommandAcked | DecodeError


@dataclass
class LinkStats:
    """Per-peer link statistics.

    Attributes:
        packets_received: messages accepted from the peer.
        packets_lost: frames missing according to MAVLink sequence gaps.
        duplicates: frames whose ``seq`` repeated the previous one.
        foreign: valid messages from another (sysid, compid), dropped.
        wrong_target: messages addressed to another system, dropped.
        decode_errors: rejected frames (see the :class:`Parser` stats for the breakdown).
        bytes_received: bytes fed to :meth:`Link.receive_bytes`.
        last_heartbeat: time of the last HEARTBEAT (s), ``None`` if none yet.
        last_receive: time of the last accepted message (s), ``None`` if none yet.
    """

    packets_received: int = 0
    packets_lost: int = 0
    duplicates: int = 0
    foreign: int = 0
    wrong_target: int = 0
    decode_errors: int = 0
    bytes_received: int = 0
    last_heartbeat: float | None = None
    last_receive: float | None = None

    @property
    def loss_rate(self) -> float:
        """Lost / (received + lost), 0.0 before any traffic."""
        total = self.packets_received + self.packets_lost
        return self.packets_lost / total if total else 0.0


class Link:
    """State of one MAVLink peer seen from one local endpoint.

    Args:
        system_id: our system id (source of :meth:`send`), 1..255.
        component_id: our component id.
        remote_sysid: the peer's system id, or ``None`` to latch it from the first accepted message.
        remote_compid: the peer's component id, or ``None`` to latch it.
        heartbeat_timeout: seconds without HEARTBEAT before :class:`PeerLost` (default 5.0, as MAVProxy).
        signing: sign outgoing and verify incoming frames, or ``None``.
        fast: use the fast decoder for hot messages (see :class:`protocol.codec.Parser`).
        check_target: drop messages whose ``target_system`` is neither 0 nor ``system_id`` (or whose
            ``target_component`` is neither 0 nor ``component_id``) with a :class:`DecodeError`.

    Raises:
        InvalidArgumentError: for out-of-range ids or a non-positive timeout.
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        remote_sysid: int | None = None,
        remote_compid: int | None = None,
        *,
        heartbeat_timeout: float = 5.0,
        signing: SigningConfig | None = None,
        fast: bool = False,
        check_target: bool = True,
    ) -> None:
        if not heartbeat_timeout > 0:
            raise InvalidArgumentError(f"heartbeat_timeout must be > 0 s, got {heartbeat_timeout}")
        self.encoder = Encoder(system_id, component_id, signing)
        self.parser = Parser(signing, fast=fast)
        self.system_id = system_id
        self.component_id = component_id
        self.remote_sysid = remote_sysid
        self.remote_compid = remote_compid
        self.heartbeat_timeout = float(heartbeat_timeout)
        self.check_target = check_target
        self.stats = LinkStats()
        #: True after a HEARTBEAT and until :class:`PeerLost`.
        self.alive = False
        #: Source address of the last accepted datagram (where to reply), ``None`` before.
        self.peer_addr: Any = None
        self._last_seq: int | None = None
        self._events: collections.deque[Event] = collections.deque()
        self._ever_lost = False

    # ------------------------------------------------------------------ receive

    def receive_bytes(self, data: bytes, addr: Any, now: float) -> None:
        """Parse one datagram from the peer and queue the resulting events.

        Args:
            data: the datagram.
            addr: its source address (opaque; stored in events and :attr:`peer_addr`).
            now: current time (s).
        """
        self.stats.bytes_received += len(data)
        msgs, errors = self.parser.feed_with_errors(data, datagram=True)
        for err in errors:
            self.stats.decode_errors += 1
            self._events.append(DecodeError(error=err))
        for m in msgs:
            self._handle_message(m, addr, now)

    def _handle_message(self, m: Any, addr: Any, now: float) -> None:
        sysid = m.get_srcSystem()
        compid = m.get_srcComponent()
        if self.remote_sysid is None:
            self.remote_sysid = sysid
        if self.remote_compid is None and sysid == self.remote_sysid:
            self.remote_compid = compid
        if sysid != self.remote_sysid or compid != self.remote_compid:
            self.stats.foreign += 1
            return
        if self.check_target:
            tsys = getattr(m, "target_system", 0)
            tcomp = getattr(m, "target_component", 0)
            if (tsys not in (0, self.system_id)) or (tcomp not in (0, self.component_id)):
                self.stats.wrong_target += 1
                self._events.append(DecodeError(error=WrongTargetError(
                    m.get_type(), tsys, tcomp, self.system_id, self.component_id)))
                self._account_seq(m.get_seq())
                return
        self._account_seq(m.get_seq())
        st = self.stats
        st.packets_received += 1
        st.last_receive = now
        self.peer_addr = addr
        self._events.append(MessageReceived(message=m, addr=addr, time=now))
        mtype = m.get_type()
        if mtype == "HEARTBEAT":
            prev = st.last_heartbeat
            st.last_heartbeat = now
            self._events.append(HeartbeatReceived(
                sysid=sysid, compid=compid, type=m.type, autopilot=m.autopilot, base_mode=m.base_mode,
                custom_mode=m.custom_mode, system_status=m.system_status))
            if not self.alive:
                self.alive = True
                if self._ever_lost:
                    outage = now - prev if prev is not None else 0.0
                    self._events.append(PeerRecovered(sysid=sysid, compid=compid, outage=outage, time=now))
        elif mtype == "COMMAND_ACK":
            self._events.append(CommandAcked(command=m.command, result=m.result))

    def _account_seq(self, seq: int) -> None:
        last = self._last_seq
        self._last_seq = seq
        if last is None:
            return
        gap = (seq - last - 1) & 0xFF
        if gap == 255:
            self.stats.duplicates += 1
        else:
            self.stats.packets_lost += gap

    # ------------------------------------------------------------------ events / timers

    def next_event(self) -> Event | None:
        """Pop the oldest queued event, or ``None`` when the queue is empty."""
        return self._events.popleft() if self._events else None

    def events(self) -> list[Event]:
        """Pop and return all queued events."""
        out = list(self._events)
        self._events.clear()
        return out

    def get_timer(self) -> float | None:
        """Time (s) at which :meth:`handle_timer` must next be called, or ``None`` if no timer is armed.

        Armed while the peer is alive: last HEARTBEAT + ``heartbeat_timeout``.
        """
        if self.alive and self.stats.last_heartbeat is not None:
            return self.stats.last_heartbeat + self.heartbeat_timeout
        return None

    def handle_timer(self, now: float) -> None:
        """Expire liveness: queue :class:`PeerLost` if no HEARTBEAT since ``now - heartbeat_timeout``.

        Args:
            now: current time (s); calling early is harmless.
        """
        deadline = self.get_timer()
        if deadline is not None and now >= deadline:
            self.alive = False
            self._ever_lost = True
            last = self.stats.last_heartbeat
            self._events.append(PeerLost(
                sysid=self.remote_sysid if self.remote_sysid is not None else -1,
                compid=self.remote_compid if self.remote_compid is not None else -1,
                last_heartbeat=last if last is not None else now, time=now))
            log.info("peer %s:%s lost at t=%.3f s (last heartbeat %.3f s)",
                     self.remote_sysid, self.remote_compid, now, last)

    # ------------------------------------------------------------------ send

    def send(self, msg: Any) -> bytes:
        """Encode a message to the peer (advancing our sequence number).

        Args:
            msg: a pymavlink message object.

        Returns:
            The frame to transmit.

        Raises:
            EncodeError: if the message cannot be encoded.
        """
        return self.encoder.encode(msg)
