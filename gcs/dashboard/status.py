"""What the ground station knows about the swarm at one moment, as plain immutable data.

The ground station's monitor (sans-I/O) produces a :class:`SwarmSnapshot` a few times per second;
the dashboard (:mod:`gcs.dashboard.render`) and the plain progress reporter only *render* snapshots, so
they can be tested without any network, process or clock. Units: metres and seconds; positions
in the mission's ENU plane (x east, y north).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["EVENT_KINDS", "GROUP_EVENT_KINDS", "GROUP_STATES", "AIRCRAFT_STATES", "AIRCRAFT_OK", "AIRCRAFT_BROKEN",
           "AIRCRAFT_LOST", "EventRecord", "GroupStatus", "SwarmSnapshot"]

EVENT_KINDS: tuple[str, ...] = ("breakdown", "vehicle_lost", "vehicle_back", "controller_lost", "controller_back",
                                "collision", "planner", "link_degraded", "link_ok", "join", "failsafe", "info",
                                "airborne", "overloaded", "caught_up")
"""The ``kind`` values of :class:`EventRecord` (and of ``events.jsonl``)."""

GROUP_EVENT_KINDS: frozenset[str] = frozenset({"controller_lost", "controller_back", "planner", "join",
                                               "airborne"})
"""Event kinds whose :attr:`EventRecord.who` is a group id; in the other kinds it is an aircraft's global
index (``-1``: swarm-wide, any kind). The dashboard and the log lines name the subject accordingly
(``group 7``, ``aircraft 157``, ``swarm``)."""

GROUP_STATES: tuple[str, ...] = ("waiting", "ok", "degraded", "broken", "lost")
"""Group states: ``waiting`` (not flying yet / joining later), ``ok``, ``degraded`` (a member lost or
broken down, or link loss above the threshold), ``broken`` (the whole group broken down), ``lost``
(its controller is lost)."""

AIRCRAFT_OK, AIRCRAFT_BROKEN, AIRCRAFT_LOST = 0, 1, 2
AIRCRAFT_STATES: tuple[str, ...] = ("ok", "broken", "lost")
"""Per-aircraft states in :attr:`SwarmSnapshot.state` (index = code)."""


@dataclass(frozen=True)
class EventRecord:
    """One ground-station event (one line of ``events.jsonl``).

    Attributes:
        t: simulated time (s) at which the event was detected.
        kind: one of :data:`EVENT_KINDS`.
        who: the aircraft's global index, the group id (controller events), or -1 (swarm-wide).
        detail: a short human-readable explanation.
    """

    t: float
    kind: str
    who: int
    detail: str

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form (``t`` rounded to the microsecond)."""
        return {"t": round(self.t, 6), "kind": self.kind, "who": self.who, "detail": self.detail}


@dataclass(frozen=True)
class GroupStatus:
    """Health of one group and its controller.

    Attributes:
        group: group id.
        state: one of :data:`GROUP_STATES`.
        size: members assigned.
        alive: members flying under control (not broken down, not lost).
        broken: members broken down.
        lost: members lost (collided or no telemetry).
        formation_error_mean: mean distance of the alive members from their slots (m).
        formation_error_max: largest such distance (m).
        speed_spread: max - min speed of the alive members (m/s).
        min_separation: smallest distance from an alive member to any other aircraft (m).
        controller_age: simulated seconds since the controller was last heard (inf: never).
        link_loss: fraction of packets lost on the group's links (0..1), from sequence gaps.
        latency_ms: round-trip time of TIMESYNC to the group's vehicles (mean, wall ms; NaN: not measured).
        controller_latency_ms: round-trip time of TIMESYNC to the group's controller (wall ms; NaN: none).
    """

    group: int
    state: str
    size: int
    alive: int
    broken: int
    lost: int
    formation_error_mean: float
    formation_error_max: float
    speed_spread: float
    min_separation: float
    controller_age: float
    link_loss: float
    latency_ms: float = float("nan")
    controller_latency_ms: float = float("nan")


@dataclass(frozen=True)
class SwarmSnapshot:
    """Everything the dashboard shows.

    Attributes:
        mission: mission name.
        method: ``ltm`` or ``olfati-saber``.
        clock: ``lockstep`` or ``realtime``.
        sim_time: simulated time (s).
        t_end: simulated time at which the mission ends (s).
        wall_time: wall seconds since the run started.
        realtime_factor: simulated seconds per wall second (recent average).
        msgs_in_per_s: MAVLink messages per wall second received by the ground station.
        msgs_out_per_s: MAVLink messages per wall second sent by the ground station.
        loss: overall packet loss fraction (0..1) over every link the ground station hears.
        groups: one :class:`GroupStatus` per group, by group id.
        pos: [N, 2] last known aircraft positions (m, ENU); NaN where never heard.
        group: [N] group id of every aircraft.
        state: [N] int8 aircraft state codes (:data:`AIRCRAFT_STATES`).
        obstacles: [K, 3] obstacle circles (x, y, radius), m.
        area_a: area A as (x_min, x_max, y_min, y_max), m.
        area_b: area B, same form.
        events: the most recent events, oldest first.
        phase: before t = 0, what the run waits for and how far it is (e.g. "bringing up: 212 / 360 aircraft
            in GUIDED; ..."); empty once flying.
        notes: the ground station's own state, one line each (``OVERLOADED: ...``, ``not up: aircraft 12 ...``),
            for the header and the progress lines.
    """

    mission: str
    method: str
    clock: str
    sim_time: float
    t_end: float
    wall_time: float
    realtime_factor: float
    msgs_in_per_s: float
    msgs_out_per_s: float
    loss: float
    groups: tuple[GroupStatus, ...]
    pos: np.ndarray
    group: np.ndarray
    state: np.ndarray
    obstacles: np.ndarray
    area_a: tuple[float, float, float, float]
    area_b: tuple[float, float, float, float]
    events: tuple[EventRecord, ...] = field(default=())
    phase: str = ""
    notes: tuple[str, ...] = field(default=())
