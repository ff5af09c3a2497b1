"""Missions and fences of the simulated autopilots (sans-I/O): what AUTO flies, what the fence checks.

Theory of operation: :class:`MissionStore` holds, per aircraft and MAV_MISSION_TYPE, the items a
ground station uploaded through the mission protocol (:mod:`vehicle_sim.core` runs the protocol).
Like ArduPlane:

* the mission (type 0) has *home at seq 0*: a download always starts with home (NAV_WAYPOINT at the
  home position), an uploaded seq 0 is not flown; AUTO flies seq 1, 2, ... in order -- NAV_WAYPOINT
  (16) to within WP_RADIUS, NAV_LOITER_UNLIM (17) loiters there for good, NAV_RETURN_TO_LAUNCH (20)
  switches to RTL, DO_CHANGE_SPEED (178) sets the speed, anything else is skipped -- announcing
  MISSION_CURRENT on every change and MISSION_ITEM_REACHED for every waypoint reached, and at the end
  switches to RTL ("Mission complete, changing mode to RTL");
* the fence (type 1) starts as the mission's obstacles, one MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
  (5004) item per circle (param1 = radius m); uploads replace it. While FENCE_ENABLE is 1, an aircraft
  inside an exclusion circle is in breach: on entering, FENCE_STATUS (breach_status 1, type
  FENCE_BREACH_BOUNDARY) and a STATUSTEXT go to every peer, and FENCE_ACTION 1 switches it to RTL
  (0: report only); FENCE_STATUS again when it leaves.
* rally points (type 2) are stored and served back, never flown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from protocol import frames

__all__ = ["Item", "MissionStore", "home_item", "fence_items", "item_xy"]

CMD_WAYPOINT = 16
CMD_LOITER_UNLIM = 17
CMD_RTL = 20
CMD_CHANGE_SPEED = 178
CMD_FENCE_CIRCLE_EXCLUSION = 5004


@dataclass(frozen=True)
class Item:
    """One stored mission item (MISSION_ITEM_INT fields; x, y in degE7 for global frames)."""

    frame: int
    command: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


def home_item(lat_e7: int, lon_e7: int, alt_amsl: float) -> Item:
    """Seq 0 of a mission download: NAV_WAYPOINT at home (MAV_FRAME_GLOBAL, AMSL), as ArduPlane."""
    return Item(mav.MAV_FRAME_GLOBAL, CMD_WAYPOINT, 1, 0.0, 0.0, 0.0, 0.0, int(lat_e7), int(lon_e7), float(alt_amsl))


def fence_items(circles: np.ndarray, origin: Any) -> list[Item]:
    """Exclusion-circle fence items for [K, 3] ENU circles (x m, y m, radius m)."""
    out = []
    for x, y, r in np.asarray(circles, dtype=float).reshape(-1, 3):
        lat, lon = frames.enu_to_latlon_e7(np.array([x, y]), origin)
        out.append(Item(mav.MAV_FRAME_GLOBAL, CMD_FENCE_CIRCLE_EXCLUSION, 1, float(r), 0.0, 0.0, 0.0, int(lat), int(lon),
                        0.0))
    return out


def item_xy(it: Item, origin: Any) -> tuple[float, float]:
    """ENU position (m) of a global-frame item."""
    xy = np.asarray(frames.latlon_e7_to_enu(np.array([it.x]), np.array([it.y]), origin), dtype=float).reshape(-1)
    return float(xy[0]), float(xy[1])


class MissionStore:
    """Per-aircraft mission, fence and rally lists, the AUTO cursor and the fence state.

    Args:
        n: number of aircraft.
        fence: [K, 3] ENU exclusion circles every aircraft starts with (the mission's obstacles).
        origin: geodetic origin of the ENU plane.
    """

    def __init__(self, n: int, fence: np.ndarray, origin: Any) -> None:
        self.origin = origin
        self.items: dict[tuple[int, int], list[Item]] = {}
        default = fence_items(fence, origin)
        for i in range(n):
            if default:
                self.items[(i, mav.MAV_MISSION_TYPE_FENCE)] = list(default)
        self._default_circles = np.asarray(fence, dtype=float).reshape(-1, 3)
        self._circles: dict[int, np.ndarray] = {}
        self._custom = np.zeros(n, dtype=np.bool_)
        """[N] aircraft whose fence was uploaded (the others share the default circles)."""
        self.current = np.ones(n, dtype=np.int64)
        """[N] seq of the mission item AUTO flies (1 = first after home)."""
        self.breached = np.zeros(n, dtype=np.bool_)
        self.breach_count = np.zeros(n, dtype=np.int64)

    # ------------------------------------------------------------------ storage
    def get(self, i: int, mtype: int) -> list[Item]:
        """Stored items of aircraft ``i`` (for the mission: as uploaded, seq 0 included)."""
        return self.items.get((i, mtype), [])

    def put(self, i: int, mtype: int, items: list[Item]) -> None:
        """Replace aircraft ``i``'s list of ``mtype`` (an empty list clears it)."""
        if items:
            self.items[(i, mtype)] = items
        else:
            self.items.pop((i, mtype), None)
        if mtype == mav.MAV_MISSION_TYPE_FENCE:
            self._circles.pop(i, None)
            self._custom[i] = True
        if mtype == mav.MAV_MISSION_TYPE_MISSION:
            self.current[i] = 1

    def circles(self, i: int) -> np.ndarray:
        """[K, 3] ENU exclusion circles (x, y, r m) of aircraft ``i``'s fence."""
        c = self._circles.get(i)
        if c is None:
            rows = []
            for it in self.get(i, mav.MAV_MISSION_TYPE_FENCE):
                if it.command == CMD_FENCE_CIRCLE_EXCLUSION and it.param1 > 0 and math.isfinite(it.param1):
                    x, y = item_xy(it, self.origin)
                    rows.append((x, y, it.param1))
            c = np.array(rows, dtype=float).reshape(-1, 3)
            self._circles[i] = c
        return c

    # ------------------------------------------------------------------ AUTO
    def flown(self, i: int) -> list[Item]:
        """The items AUTO flies: the uploaded mission without seq 0 (home)."""
        return self.get(i, mav.MAV_MISSION_TYPE_MISSION)[1:]

    # ------------------------------------------------------------------ fence
    def inside_fence(self, pos: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """[N] bool: aircraft inside one of their exclusion circles."""
        n = pos.shape[0]
        out = np.zeros(n, dtype=np.bool_)
        c = self._default_circles
        if c.shape[0]:  # every aircraft with the default fence at once
            d = np.hypot(pos[:, None, 0] - c[None, :, 0], pos[:, None, 1] - c[None, :, 1])
            out = (d < c[None, :, 2]).any(axis=1) & ~self._custom
        for i in np.flatnonzero(self._custom).tolist():
            ci = self.circles(i)
            if ci.shape[0]:
                out[i] = bool((np.hypot(ci[:, 0] - pos[i, 0], ci[:, 1] - pos[i, 1]) < ci[:, 2]).any())
        return out & alive
