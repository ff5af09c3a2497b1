"""Sans-I/O MAVLink mission protocol: upload a list of items (:class:`MissionSender`) and receive one
(:class:`MissionReceiver`), for any ``mission_type`` (mission, fence, rally).

Theory of operation (``mavlink.md`` 1.7; the MAVLink mission micro-service): the sender announces
``MISSION_COUNT``; the receiver asks for each item in order with ``MISSION_REQUEST_INT``; the sender
answers each request with ``MISSION_ITEM_INT``; after the last item the receiver sends ``MISSION_ACK``.
Both sides re-send their last message when nothing arrives within ``timeout`` seconds, at most
``retries`` times, then give up with an error. Time is passed in (``now``, seconds); nothing here reads a
clock or touches a socket. Messages are pymavlink message objects of the common dialect (or any dialect
that includes it); the caller encodes and sends what the methods return.

Local-frame items (``MAV_FRAME_LOCAL_ENU``, ``MAV_FRAME_LOCAL_NED``) carry x, y in MISSION_ITEM_INT as
metres x 1e4 (0.1 mm), as the MAVLink definition says; :func:`fence_circles_to_items` and
:func:`items_to_fence_circles` convert exclusion circles (ENU metres) both ways.

The reference route q^r(t) = q0 + v t is a plain mission (:func:`route_to_items`, :func:`items_to_route`):
NAV_WAYPOINT at q^r(0), DO_CHANGE_SPEED |v| (ground speed), NAV_WAYPOINT at q^r(t_end), in
``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (lat/lon degE7 about the mission origin), so that any ground station
(``wp list``, a map) shows it. It is a *display* of the route, not its definition: degE7 is ~1 cm and the
speed a float32, while the controllers need q0 and v to the last bit (docs/protocol.md, "The route").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

__all__ = ["MissionItem", "MissionSender", "MissionReceiver", "fence_circles_to_items", "items_to_fence_circles",
           "quantise_fence_circles", "LOCAL_SCALE", "route_to_items", "items_to_route", "RouteItems"]

LOCAL_SCALE = 1e4
"""MISSION_ITEM_INT x/y units per metre in local frames."""


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT (fields as on the wire)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1

    def to_message(self, target_system: int, target_component: int, mission_type: int) -> Any:
        """The MISSION_ITEM_INT message for this item."""
        return mav.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z, mission_type)

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """Build from a received MISSION_ITEM_INT."""
        return cls(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command), param1=float(msg.param1),
                   param2=float(msg.param2), param3=float(msg.param3), param4=float(msg.param4), x=int(msg.x),
                   y=int(msg.y), z=float(msg.z), current=int(msg.current), autocontinue=int(msg.autocontinue))


def fence_circles_to_items(circles: np.ndarray) -> list[MissionItem]:
    """Exclusion circles [K, 3] (x east, y north, radius; m) -> fence items in MAV_FRAME_LOCAL_ENU."""
    out = []
    for k, (x, y, r) in enumerate(np.asarray(circles, dtype=float).reshape(-1, 3).tolist()):
        out.append(MissionItem(seq=k, frame=mav.MAV_FRAME_LOCAL_ENU, command=mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                               param1=float(np.float32(r)), x=int(round(x * LOCAL_SCALE)),
                               y=int(round(y * LOCAL_SCALE))))
    return out


def items_to_fence_circles(items: list[MissionItem]) -> np.ndarray:
    """Exclusion-circle fence items (MAV_FRAME_LOCAL_ENU) -> [K, 3] circles (m); other items are skipped."""
    rows = [(it.x / LOCAL_SCALE, it.y / LOCAL_SCALE, it.param1) for it in items
            if it.command == mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION and it.frame == mav.MAV_FRAME_LOCAL_ENU]
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def quantise_fence_circles(circles: np.ndarray) -> np.ndarray:
    """What a receiver of :func:`fence_circles_to_items` gets back: centres to 0.1 mm, radii to float32."""
    return items_to_fence_circles(fence_circles_to_items(circles))


@dataclass(frozen=True)
class RouteItems:
    """What a route mission says (:func:`items_to_route`): start and end (ENU m) and ground speed (m/s)."""

    start: tuple[float, float]
    end: tuple[float, float]
    speed: float


def route_to_items(q0: Any, v: Any, t_end: float, origin: Any, alt: float = 100.0) -> list[MissionItem]:
    """The reference route ``q^r(t) = q0 + v t`` for ``0 <= t <= t_end`` as mission items.

    Args:
        q0: [2] q^r(0), ENU m.
        v: [2] route velocity p^r, ENU m/s.
        t_end: end of the mission (s).
        origin: the :class:`protocol.frames.MissionOrigin` of the ENU plane.
        alt: altitude above home of the waypoints (m).

    Returns:
        NAV_WAYPOINT at q^r(0), DO_CHANGE_SPEED (param1 = 1 ground speed, param2 = |v|, param3 = -1 throttle
        unchanged), NAV_WAYPOINT at q^r(t_end); frame MAV_FRAME_GLOBAL_RELATIVE_ALT (x, y = lat, lon degE7).
    """
    from protocol.frames import enu_to_latlon_e7

    q0 = np.asarray(q0, dtype=float).reshape(2)
    v = np.asarray(v, dtype=float).reshape(2)
    pts = np.stack([q0, q0 + v * float(t_end)])
    lat, lon = enu_to_latlon_e7(pts, origin)
    frame = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
    wp = mav.MAV_CMD_NAV_WAYPOINT
    speed = float(np.float32(math.hypot(float(v[0]), float(v[1]))))
    return [MissionItem(seq=0, frame=frame, command=wp, x=int(lat[0]), y=int(lon[0]), z=float(alt)),
            MissionItem(seq=1, frame=frame, command=mav.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=speed,
                        param3=-1.0),
            MissionItem(seq=2, frame=frame, command=wp, x=int(lat[1]), y=int(lon[1]), z=float(alt))]


def items_to_route(items: list[MissionItem], origin: Any) -> RouteItems | None:
    """Read back a route mission of :func:`route_to_items` (first and last NAV_WAYPOINT, first
    DO_CHANGE_SPEED); None if it has fewer than two waypoints or no speed."""
    from protocol.frames import latlon_e7_to_enu

    wps = [it for it in items if it.command == mav.MAV_CMD_NAV_WAYPOINT]
    spd = [it for it in items if it.command == mav.MAV_CMD_DO_CHANGE_SPEED]
    if len(wps) < 2 or not spd:
        return None
    a = np.asarray(latlon_e7_to_enu(wps[0].x, wps[0].y, origin), dtype=float).reshape(-1)
    b = np.asarray(latlon_e7_to_enu(wps[-1].x, wps[-1].y, origin), dtype=float).reshape(-1)
    return RouteItems((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), float(spd[0].param2))


@dataclass
class MissionSender:
    """Upload ``items`` to ``(target_system, target_component)``.

    Attributes:
        done: True once the receiver acknowledged (see ``result``) or the sender gave up (``error``).
        result: the MAV_MISSION_RESULT of the final MISSION_ACK, or None.
        error: why the upload failed ("" while running or on success).
    """

    items: list[MissionItem]
    target_system: int
    target_component: int
    mission_type: int = mav.MAV_MISSION_TYPE_MISSION
    timeout: float = 0.5
    retries: int = 10
    done: bool = False
    result: int | None = None
    error: str = ""
    _last: Any = field(default=None, repr=False)
    _sent_at: float = field(default=-math.inf, repr=False)
    _tries: int = field(default=0, repr=False)

    @property
    def ok(self) -> bool:
        """True when the upload was acknowledged with MAV_MISSION_ACCEPTED."""
        return self.done and self.result == mav.MAV_MISSION_ACCEPTED

    def start(self, now: float) -> list[Any]:
        """Begin (or restart) the upload: returns the MISSION_COUNT to send."""
        self.done, self.result, self.error, self._tries = False, None, "", 0
        return self._send(mav.MAVLink_mission_count_message(self.target_system, self.target_component,
                                                             len(self.items), self.mission_type), now)

    def _send(self, msg: Any, now: float) -> list[Any]:
        self._last, self._sent_at = msg, now
        return [msg]

    def _mine(self, msg: Any) -> bool:
        return (msg.get_srcSystem() == self.target_system and msg.get_srcComponent() == self.target_component
                and int(getattr(msg, "mission_type", 0)) == self.mission_type)

    def handle(self, msg: Any, now: float) -> list[Any]:
        """Feed a received message; returns the messages to send in reply."""
        if self.done or not self._mine(msg):
            return []
        name = msg.get_type()
        if name in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if not 0 <= seq < len(self.items):
                self.done, self.error = True, f"receiver asked for item {seq} of {len(self.items)}"
                return []
            self._tries = 0
            return self._send(self.items[seq].to_message(self.target_system, self.target_component,
                                                         self.mission_type), now)
        if name == "MISSION_ACK":
            self.done, self.result = True, int(msg.type)
            if self.result != mav.MAV_MISSION_ACCEPTED:
                self.error = f"receiver answered MAV_MISSION_RESULT {self.result}"
            return []
        return []

    def poll(self, now: float) -> list[Any]:
        """Re-send the last message after ``timeout`` s of silence; give up after ``retries``."""
        if self.done or self._last is None or now - self._sent_at < self.timeout:
            return []
        self._tries += 1
        if self._tries > self.retries:
            self.done, self.error = True, f"no answer after {self.retries} retries"
            return []
        return self._send(self._last, now)


@dataclass
class MissionReceiver:
    """Receive uploads of any mission type from any peer (one transfer at a time per mission type).

    Attributes:
        lists: mission_type -> the last complete list of items received.
        version: mission_type -> how many complete uploads were received.
    """

    system_id: int
    component_id: int
    timeout: float = 0.5
    retries: int = 10
    max_items: int = 1000
    lists: dict[int, list[MissionItem]] = field(default_factory=dict)
    version: dict[int, int] = field(default_factory=dict)
    _rx: dict[int, dict[str, Any]] = field(default_factory=dict, repr=False)
    _done: dict[int, tuple[tuple[int, int], int]] = field(default_factory=dict, repr=False)

    def handle(self, msg: Any, now: float) -> list[Any]:
        """Feed a received message addressed to us; returns the replies."""
        name = msg.get_type()
        if name not in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL"):
            return []
        if int(msg.target_system) not in (0, self.system_id) or int(msg.target_component) not in (0, self.component_id):
            return []
        mtype = int(getattr(msg, "mission_type", 0))
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if name == "MISSION_COUNT":
            n = int(msg.count)
            if n > self.max_items:
                return [self._ack(src, mav.MAV_MISSION_NO_SPACE, mtype)]
            if n == 0:
                self._finish(mtype, [])
                return [self._ack(src, mav.MAV_MISSION_ACCEPTED, mtype)]
            self._rx[mtype] = {"src": src, "n": n, "items": [], "at": now, "tries": 0}
            return [self._request(src, 0, mtype)]
        if name == "MISSION_ITEM_INT":
            st = self._rx.get(mtype)
            if st is None or st["src"] != src:
                # the last item of a finished upload again: our MISSION_ACK was lost, send it again
                if self._done.get(mtype) == (src, int(msg.seq)):
                    return [self._ack(src, mav.MAV_MISSION_ACCEPTED, mtype)]
                return []
            seq = int(msg.seq)
            want = len(st["items"])
            if seq != want:  # a duplicate or out-of-order item: ask again for the one we need
                return [self._request(src, want, mtype)]
            st["items"].append(MissionItem.from_message(msg))
            st["at"], st["tries"] = now, 0
            if len(st["items"]) == st["n"]:
                del self._rx[mtype]
                self._done[mtype] = (src, seq)
                self._finish(mtype, st["items"])
                return [self._ack(src, mav.MAV_MISSION_ACCEPTED, mtype)]
            return [self._request(src, len(st["items"]), mtype)]
        if name == "MISSION_CLEAR_ALL":
            self._finish(mtype, [])
            return [self._ack(src, mav.MAV_MISSION_ACCEPTED, mtype)]
        # MISSION_REQUEST_LIST: a download of what we hold (answer the count; items on request)
        return [mav.MAVLink_mission_count_message(src[0], src[1], len(self.lists.get(mtype, [])), mtype)]

    def item_for(self, msg: Any) -> list[Any]:
        """Answer a MISSION_REQUEST_INT (or the older MISSION_REQUEST) of a download with the held item as
        MISSION_ITEM_INT, as ArduPilot does (or nothing)."""
        mtype = int(getattr(msg, "mission_type", 0))
        items = self.lists.get(mtype, [])
        seq = int(msg.seq)
        if not 0 <= seq < len(items):
            return []
        return [items[seq].to_message(msg.get_srcSystem(), msg.get_srcComponent(), mtype)]

    def _finish(self, mtype: int, items: list[MissionItem]) -> None:
        self.lists[mtype] = list(items)
        self.version[mtype] = self.version.get(mtype, 0) + 1

    def _request(self, src: tuple[int, int], seq: int, mtype: int) -> Any:
        return mav.MAVLink_mission_request_int_message(src[0], src[1], seq, mtype)

    def _ack(self, src: tuple[int, int], result: int, mtype: int) -> Any:
        return mav.MAVLink_mission_ack_message(src[0], src[1], result, mtype)

    def poll(self, now: float) -> list[Any]:
        """Re-request the awaited item after ``timeout`` s; drop a transfer after ``retries``."""
        out = []
        for mtype, st in list(self._rx.items()):
            if now - st["at"] < self.timeout:
                continue
            st["tries"] += 1
            st["at"] = now
            if st["tries"] > self.retries:
                del self._rx[mtype]
                continue
            out.append(self._request(st["src"], len(st["items"]), mtype))
        return out
