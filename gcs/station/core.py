"""The ground station (sans-I/O): assignment, per-frame monitoring, breakdown detection, the group-level
planner, ticks for the group controllers, events, and the run record.

Theory of operation
-------------------
*Assignment.* Vehicle ``i`` of the mission flies slot ``i`` of the structure (group ``group[i]``, block
member ``local[i]``). Its MAVLink identity (system id on its network, ICAO address) comes from what it
reports: the system id of its HEARTBEAT and the ``uid`` of its AUTOPILOT_VERSION (fwswarm's autopilots put
their ICAO address there). Each group controller gets FWSWARM_SLOT for every member and FWSWARM_ROUTE (the
route's exact doubles), repeated until its FWSWARM_GROUP_STATUS says ``assigned``, and through the mission
protocol (:mod:`protocol.mission_xfer`) the obstacles as an exclusion fence (MAV_MISSION_TYPE_FENCE) and the
route as mission items (MAV_MISSION_TYPE_MISSION: waypoints and speed, what any ground station can list).

*Frames.* Every vehicle streams LOCAL_POSITION_NED at the frame rate to the ground station (and its
HEARTBEAT at 1 Hz, in the same datagram, before the position). The station keeps a ring of the last
frames; frame ``f`` is *closed* when every vehicle it waits for has reported it (or after
``frame_timeout`` wall seconds: the missing ones are marked silent, and lost after ``lost_after`` simulated
seconds). Closing frame f is where everything happens, from data of frames <= f only, which is what makes
a lockstep run deterministic:

1. the aircraft states: a HEARTBEAT with MAV_STATE_EMERGENCY while still moving is a breakdown;
   MAV_STATE_FLIGHT_TERMINATION, or a position report with zero ground speed (a fixed wing that is not
   flying), is a lost aircraft (collided); silence (``lost_after`` s without a report, not counting frames
   the station itself skipped or closed late while its host stalled, nor, with arrival timing, the first
   :data:`FIRST_FRESH_GRACE_S` s after tick 0 of a vehicle whose time_boot_ms has not moved since tick 0: a
   simulator holding frame 0 for its controllers) is a lost link, and an aircraft lost for silence alone
   that has reported half the frames of ``lost_after`` s again is back (a ``vehicle_back`` event, its loss dropped
   from the run's losses); MAV_STATE_CRITICAL is the autopilot's failsafe (an event); each change of state is an
   event and a FWSWARM_NOTICE to every controller, effective at the next tick frame -- except a loss for silence
   and its return: that is the station's own link, and the controllers, on their own links, keep commanding and
   avoiding the aircraft (told "lost", they would drop it from the law while it may still fly: a collision beside
   the suite, ``tests/mavlink/test_links_run.py``);
2. the controllers: one whose process the host saw exit, or whose FWSWARM_GROUP_STATUS lags frame f by
   more than ``controller_timeout`` simulated seconds while it has also been silent for
   ``controller_wall_timeout`` wall seconds, is lost -- an event, and its members, now uncontrolled,
   become obstacles (BROKEN) for everyone else;
3. the planner (:func:`swarm.detour.plan_detours`) every ``planner.period`` from the positions of frame f
   (:meth:`estimated_positions`: an aircraft whose report of frame f is missing is placed where its last report
   says it is by now, as the traffic relay places it);
4. FWSWARM_TICK for frame f+1 (when it is a tick frame) to every controller (the slot offset of its group and the number of
   notices so far): a controller computes frame f+1 only with it, so offsets and notices take effect at a
   defined frame;
5. the record: frame f's positions (every ``log_every`` frames, as ``fwswarm sim`` logs) and the full-rate
   path length and curvature.

*Late groups* (the mission's ``join``): their vehicles are silent until they take off. The station greets
them like every other vehicle, discovers each when its first HEARTBEAT arrives, identifies it and, once all
of a group's members are known, assigns the group its block (FWSWARM_SLOT with the block's slots, the route,
the fence) -- its controller has been running and receiving the ticks since the start. From the launch frame
the mission gives (:meth:`GroundStation.expected`) the station expects their reports (in lockstep it waits
for them; the simulator holds that frame until their controller answers it) and the group's ``join``
event is logged when that frame is closed (time: the launch frame, who: the group, detail: the block).
The ticks of frame 0 wait only for the controllers of the groups flying from the start.

*Ground start* (the mission's ``mavlink.start: ground``): the aircraft take off in their controllers' bring-up
(:data:`gcs.controller.group.BRINGUP_GROUND`); tick 0 -- the formation flight's t = 0, from which frames are closed and
the aircraft are judged (zero ground speed is "down") -- waits until every controller of a group flying from the
start reports FWSWARM_CONTROLLER_FLYING (every member airborne, up and in GUIDED; the controller decides it, the
station only reads it). Each group's ``airborne`` event is logged then, at the (negative) time it came up.

*Bring-up that names what is wrong* (``mavlink.bringup_timeout`` T, ``mavlink.require_all``): T wall seconds after
the station started, an aircraft of a group flying from the start that was never heard (no HEARTBEAT on the
station's link) is named -- "aircraft 12 (tcp:127.0.0.1:5880): no heartbeat for 60 s" (its connection, from
:attr:`GroundStation.names`) -- in a ``vehicle_lost`` event and :attr:`GroundStation.not_up`, and is lost; one that
was heard but never identified (AUTOPILOT_VERSION) is taken as it is (its ICAO address given by the station). A
group does not wait that long for a silent member: :data:`ASSIGN_GRACE_S` after the station started it is assigned
without the members still silent (their FWSWARM_SLOT with system id 0), so that its other aircraft take off with
everyone else's (waiting, they took off a minute late, and the groups were kilometres apart at t = 0 in a real SITL
run); tick 0 waits until every silent aircraft is heard or named, and never starts with a named one under
``require_all``. The controllers name the members they could
not bring up (arming refused, take-off short of 90 % TKOFF_ALT, ...; :mod:`gcs.controller.group`) in STATUSTEXT
"aircraft I: REASON" to the station, which names and loses them the same way, and a controller is flying once its
members are up or failed, so tick 0 comes with the aircraft that are up. A lost aircraft its controller reports
"up" again (brought up again after its autopilot restarted, or heard late) is OK again (a ``vehicle_back``
event; the notices tell every controller), and a late-heard one gets its FWSWARM_SLOT again with its system id.
The host stops the run on the first such line when ``require_all`` is set.

*Real SITL* (the mission's ``mavlink`` keys, ``docs/scale.md``): with ``position: global`` every aircraft is
placed from GLOBAL_POSITION_INT (degE7, cm/s) on the mission's geodetic origin, not from LOCAL_POSITION_NED
(a SITL instance's local frame is its own EKF origin). With ``traffic: relay`` every tick carries, before the
FWSWARM_TICK, one ADSB_VEHICLE per aircraft of another group within ADSB range (the vehicles'
ADSB_LIST_RADIUS) of one of the group's members, sorted by ICAO address, from the positions of the frame just
closed (SITL instances do not hear each other). With ``timing: arrival`` in real time the station keeps its
own frame clock (frame 0 = when tick 0 is sent): a report belongs to the frame in which it arrives (the
latest one wins), and frame f is closed half a frame after its end with what has arrived -- a vehicle's
``time_boot_ms`` is its own boot clock and is not used.

Everything here is a function of the messages fed in and of ``now`` (wall seconds, for timeouts only; with
``timing: arrival`` also the frame clock, from the last ``now`` given to :meth:`GroundStation.poll` or
:meth:`GroundStation.closable`).
The host (:mod:`gcs.station.host`) owns sockets, processes, files and the dashboard.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from gcs.controller.group import CONTROLLER_COMPONENT, gcs_sysid_of_group
from gcs.dashboard.status import AIRCRAFT_BROKEN, AIRCRAFT_LOST, AIRCRAFT_OK, EventRecord, GroupStatus, SwarmSnapshot
from gcs.mission.schema import Mission, generate_obstacles
from gcs.station import rxbatch
from gcs.station.rxbatch import KIND_COUNT, KIND_HEARTBEAT, KIND_POSITION, take_reports
from protocol import frames
from protocol.dialects import fwswarm as fwd
from protocol.frames import MissionOrigin
from protocol.linkloss import ArrayLinkLoss
from protocol.mission_xfer import MissionSender, fence_circles_to_items, route_to_items
from swarm.detour import N_PLAN_STATE, group_centres, pack_planner_params, plan_detours
from swarm.neighbors import nearest_distances

__all__ = ["GroundStation", "StationConfig", "FRAME_RING", "warm_up"]

log = logging.getLogger(__name__)

FRAME_RING = 16
"""Frames of telemetry the station buffers while it waits to close the oldest one."""
_LATE_FRAMES = 3  # arrival timing: a frame closed this many frames after it was due does not count as silence
_ASSIGN_PERIOD = 0.5  # wall s between repeats of the assignment
FIRST_FRESH_GRACE_S = 10.0
"""Arrival timing: simulated seconds after tick 0 during which a vehicle whose time_boot_ms has not advanced since
tick 0 (held at its frame 0) is not lost for silence."""
ASSIGN_GRACE_S = 10.0
"""Wall s after the station started (at most ``bringup_timeout``) that a group flying from the start waits for its
members to be heard before it is assigned without those still silent (module docstring, "Bring-up")."""
_UP_STATES = (fwd.FWSWARM_CONTROLLER_FLYING, fwd.FWSWARM_CONTROLLER_DEGRADED)  # every member brought up
_PLANE_GUIDED = 15  # ArduPlane's GUIDED custom_mode (the simulated autopilots' too)


@dataclass(frozen=True)
class StationConfig:
    """Settings of the ground station.

    Attributes:
        rate: telemetry frame rate = control rate (Hz).
        lockstep: the simulator runs lockstep (the station waits for every vehicle's frame).
        tick_every: frames between ticks (5 at 20 Hz: a tick every 0.25 s). Everything the station tells the
            controllers takes effect at the next tick frame; between ticks the controllers do not wait for it.
        frame_timeout: wall seconds a frame may wait for missing vehicles before it is closed without them.
        lost_after: simulated seconds of silence after which a vehicle is lost.
        controller_timeout: simulated seconds a controller's status may lag before it is lost ...
        controller_wall_timeout: ... if it has also been silent for this many wall seconds.
        origin: geodetic origin of the local ENU plane.
        adapter: adapter override passed to the controllers ("auto" = from the autopilot's identity).
        position, traffic, timing: see below.
        link_window: simulated seconds over which each vehicle link's sequence-gap loss is judged.
        link_degraded: a vehicle link that lost at least this share of its packets in a window is degraded
            (event ``link_degraded``) ...
        link_recovered: ... and ok again (``link_ok``) after a window with less than this share lost.
        speedup: simulated seconds per wall second of the vehicles' real-time clock (``--speedup``): the rate of
            the station's own frame clock with ``timing: arrival`` (SITL's ``--speedup``, fwswarm's).
    """

    rate: float = 20.0
    lockstep: bool = True
    tick_every: int = 5
    frame_timeout: float = 3.0
    lost_after: float = 1.0
    controller_timeout: float = 1.0
    controller_wall_timeout: float = 2.0
    origin: MissionOrigin = field(default_factory=lambda: MissionOrigin(47.397742, 8.545594, 488.0))
    adapter: str = "auto"
    position: str | None = None
    traffic: str | None = None
    timing: str | None = None
    link_window: float = 2.0
    link_degraded: float = 0.2
    link_recovered: float = 0.1
    speedup: float = 1.0
    """``position``, ``traffic``, ``timing``: the mission's ``mavlink.*`` keys unless given here (``timing:
    arrival`` applies only when not ``lockstep``)."""


class GroundStation:
    """The ground station of one mission.

    Args:
        mission: the mission.
        config: station settings.
        obstacles: [K, 3] obstacle circles (m); default: the mission's (seeded).
    """

    def __init__(self, mission: Mission, config: StationConfig, obstacles: np.ndarray | None = None) -> None:
        self.m = mission
        self.cfg = config
        s = mission.structure
        self.n = s.n_uav
        self.n_groups = s.n_groups
        self.group = s.group.astype(np.int64)
        self.local = s.local.astype(np.int64)
        self.slot = np.ascontiguousarray(s.slot, dtype=float)
        self.obstacles = generate_obstacles(mission) if obstacles is None else np.asarray(obstacles, float)
        # late groups (the mission's join): each aircraft's first frame; the station expects it from then on
        lt = mission.launch_times()
        self.first_frame = np.where(np.isfinite(lt), np.ceil(np.where(np.isfinite(lt), lt, 0.0) * config.rate - 1e-6),
                                    0).astype(np.int64)
        """[N] first frame of each aircraft: 0, or the launch frame of a late group (mission ``join``)."""
        self.late = self.first_frame > 0
        self.late_group = np.zeros(self.n_groups, dtype=bool)
        self.late_group[np.unique(self.group[self.late])] = True
        self.joined = ~self.late_group
        """[G] the group flies in the formation (late groups: from the frame of their launch)."""
        self._join_block = {j.group: j for j in mission.join}
        self.sysid = np.zeros(self.n, dtype=np.int64)
        self.icao = np.full(self.n, -1, dtype=np.int64)
        self.known = np.zeros(self.n, dtype=bool)
        n, ring = self.n, FRAME_RING
        self._pos = np.full((ring, n, 4), np.nan)
        self._have = np.zeros((ring, n), dtype=bool)
        self._status_at = np.zeros((ring, n), dtype=np.int64)
        self._ring_frame = np.full(ring, -1, dtype=np.int64)
        self._hb_status = np.zeros(n, dtype=np.int64)
        self._hb_mode = np.full(n, -1, dtype=np.int64)  # custom_mode of the last HEARTBEAT (-1: none yet)
        self.last_frame = np.full(n, -1, dtype=np.int64)
        self.state = np.zeros(n, dtype=np.int8)
        self._failsafe = np.zeros(n, dtype=bool)
        self.link_loss = np.zeros(self.n_groups)
        """[G] recent share of the packets lost on the group's links -- each member's link to the station and
        to its controller (as the controller reports it) -- from sequence gaps (moving average, ~1 s)."""
        self.vlink = ArrayLinkLoss(n, degraded=config.link_degraded, recovered=config.link_recovered)
        """Sequence-gap loss on each vehicle's link to the station (fed by the host, :meth:`note_vehicle_seq`)."""
        self._link_every = max(1, round(config.link_window * config.rate))
        self._ctl_pk = [(0, 0)] * self.n_groups  # controllers' member-link totals (rx, lost)
        self._ctl_pend = np.zeros((self.n_groups, 2), dtype=np.int64)  # ... not yet in link_loss
        self.reports_expected = 0
        self.rtt_ms = np.full(n, np.nan)
        """[N] TIMESYNC round trip to each vehicle (wall ms, moving average)."""
        self.ctl_rtt_ms = np.full(self.n_groups, np.nan)
        """[G] TIMESYNC round trip to each controller (wall ms, moving average)."""
        self.reports_missing = 0
        self.silent = np.zeros(n, dtype=bool)
        self.closed = -1
        self._open_since: float | None = None
        self._told = False  # the frame being waited for was already reported as waiting
        self.pos = np.full((n, 2), np.nan)
        self.vel = np.zeros((n, 2))
        self.pos_frame = np.full(n, -1, dtype=np.int64)
        """[N] the frame of each aircraft's record in :attr:`pos` / :attr:`vel` (-1: none yet)."""
        # controllers
        self.ctl_status: dict[int, Any] = {}
        self.ctl_last_ms = np.full(self.n_groups, -1, dtype=np.int64)
        self.ctl_lost = np.zeros(self.n_groups, dtype=bool)
        self.ctl_heard_wall = np.full(self.n_groups, math.inf)
        self.ctl_exited = np.zeros(self.n_groups, dtype=bool)
        self.ctl_addr: dict[int, Any] = {}
        self.ctl_assigned = np.zeros(self.n_groups, dtype=bool)
        self._fence: dict[int, MissionSender] = {}
        self._route: dict[int, MissionSender] = {}
        self._last_assign = -math.inf
        self._notices: list[list[Any]] = [[] for _ in range(self.n_groups)]
        self._pending_notices: dict[int, list[Any]] = {}
        self._started_ticks = False
        # planner
        self.planner_on = mission.planner.enabled and mission.method == "ltm"
        self._plan_prm = pack_planner_params(mission.planner)
        self._plan_state = np.zeros((self.n_groups, N_PLAN_STATE))
        self.offset = np.zeros((self.n_groups, 4))
        self._centre = group_centres(self.group, self.slot, self.n_groups)
        self._group_size = np.bincount(self.group, minlength=self.n_groups).tolist()
        """[G] members per group."""
        self._members: np.ndarray | None = None
        """[G, S] each group's members in ascending order, when every group has S (the dashboard's figures at once,
        :meth:`_group_stats`); None otherwise."""
        if self.n and min(self._group_size) == max(self._group_size):
            self._members = np.argsort(self.group, kind="stable").reshape(self.n_groups, -1)
        self._plan_every = max(1, round(mission.planner.period * config.rate))
        if self.planner_on:  # compile / load the planner now, not in the middle of a frame
            warm_up(self._plan_prm)
        self._shifted = np.zeros(self.n_groups, dtype=bool)
        # record
        self.log_every = max(1, round(mission.time.log_every * mission.time.dt * config.rate))
        self.rec_t: list[float] = []
        self.rec_pos: list[np.ndarray] = []
        self.rec_state: list[np.ndarray] = []
        self.rec_off: list[np.ndarray] = []
        self.path = np.zeros(n)
        self._prev_pos: np.ndarray | None = None
        self._prev_phi: np.ndarray | None = None
        self.k_traj_max = 0.0
        self.min_sep = math.inf
        self.lost_events: list[dict[str, object]] = []
        self.events: list[EventRecord] = []
        self._new_events: list[EventRecord] = []
        # real SITL (module docstring)
        self.position_global = (config.position or mission.mavlink_position) == "global"
        self.relay = (config.traffic or mission.mavlink_traffic) == "relay"
        self.arrival = (config.timing or mission.mavlink_timing) == "arrival" and not config.lockstep
        self._epoch: float | None = None  # wall time of frame 0 (arrival timing)
        self._ms_before = np.full(self.n, -1, dtype=np.int64)  # arrival: each one's last time_boot_ms before tick 0
        self._fresh = np.full(self.n, not self.arrival)  # arrival: its clock has moved on since tick 0
        self.last_fix = np.full((self.n, 2), np.nan)
        """[N, 2] m ENU: every vehicle's latest reported position, whatever frame it belongs to (also before t = 0)."""
        self.route_shift_s = 0.0
        """Ground start: how far along its line (in seconds of p^r) the reference starts, set at tick 0 from where
        the take-off left the aircraft (:meth:`_shift_route`); 0 otherwise. FWSWARM_ROUTE's q0 is then q^r(shift)."""
        self._now = -math.inf  # the last wall time we were given (arrival timing)
        self.arrival_time: float | None = None
        """Wall time (s) the bytes being fed in were read from their socket (set by the host before it feeds
        them; arrival timing places a report by it, not by when the station got round to it). None: the last
        ``now`` given to :meth:`poll` / :meth:`closable`."""
        self.frames_skipped = 0
        """Frames the station closed too late to close at all (it fell behind: real time skips them)."""
        self.final_ms: int | None = None  # the mission's last frame (time_boot_ms) once it is closed
        self._ctl_recent: dict[int, dict[int, Any]] = {}  # group -> time_boot_ms -> its newest statuses
        self._resume_frame = -1  # the last frame skipped or closed late by a stalled station: silence counts after it
        self._silence_lost = np.zeros(n, dtype=bool)  # lost for silence only (it may come back; module docstring)
        self._back_run = np.zeros(n, dtype=np.int64)  # frames such an aircraft has reported since (no long gap)
        self._back_gap = np.zeros(n, dtype=np.int64)  # frames since its last report
        self.shed = False
        """Set by the host while it is overloaded: the planner runs at half its rate (optional work first)."""
        from gcs.mission.vehicles import adsb_radius

        self.ground_start = mission.mavlink_start == "ground"
        self.up_wall = np.full(self.n_groups, np.nan)
        """[G] wall time each controller first reported every member up (ground start; NaN before)."""
        self.relay_radius = adsb_radius(mission)
        """Range (m) of the traffic relay: the vehicles' ADSB_LIST_RADIUS."""
        self.relayed = 0
        """ADSB_VEHICLE messages relayed so far."""
        # bring-up (module docstring)
        self.bringup_timeout = float(mission.mavlink_bringup_timeout)
        self.require_all = bool(mission.mavlink_require_all)
        self.names: list[str] = []
        """Each aircraft's connection string (set by the host; events name an aircraft "aircraft I (CONN)")."""
        self.not_up: dict[int, str] = {}
        """Aircraft not brought up -> the line naming it and why (module docstring)."""
        self._t_start: float | None = None
        self._texts: dict[tuple[int, int], list[bytes]] = {}  # controllers' STATUSTEXT chunks being reassembled
        self._reslot: dict[int, float] = {}  # aircraft whose FWSWARM_SLOT goes to their controller again -> until
        self._slotted_silent: set[int] = set()  # aircraft assigned to their controller before they were heard

    # ------------------------------------------------------------------ time
    def frame_ms(self, f: int) -> int:
        """time_boot_ms of frame ``f``."""
        return int(round(f * 1000.0 / self.cfg.rate))

    def ms_frame(self, ms: int) -> int:
        """Frame number of a time_boot_ms."""
        return int(round(ms * self.cfg.rate / 1000.0))

    @property
    def flying(self) -> bool:
        """Every controller is assigned and the ticks have started."""
        return self._started_ticks

    @property
    def report_loss(self) -> float:
        """Share of all per-frame position reports owed so far that did not arrive."""
        return self.reports_missing / self.reports_expected if self.reports_expected else 0.0

    @property
    def sim_time(self) -> float:
        """Simulated time of the last closed frame (s)."""
        return max(self.closed, 0) / self.cfg.rate

    # ------------------------------------------------------------------ events
    def event(self, kind: str, who: int, detail: str, t: float | None = None) -> None:
        """Record an event (time: the last closed frame, unless given)."""
        ev = EventRecord(self.sim_time if t is None else t, kind, int(who), detail)
        self.events.append(ev)
        self._new_events.append(ev)
        log.debug("t=%.2f %s %d: %s", ev.t, kind, who, detail)

    def drain_events(self) -> list[EventRecord]:
        """Events recorded since the last call (for events.jsonl)."""
        out, self._new_events = self._new_events, []
        return out

    # ------------------------------------------------------------------ bring-up
    def aircraft_name(self, i: int) -> str:
        """``aircraft I (CONN)`` (``aircraft I`` without the host's connection strings)."""
        return f"aircraft {i} ({self.names[i]})" if i < len(self.names) else f"aircraft {i}"

    def _not_brought_up(self, i: int, why: str) -> None:
        """Aircraft ``i`` was not brought up: name it (an event, :attr:`not_up`) and lose it (module docstring)."""
        line = f"{self.aircraft_name(i)}: {why}"
        if self.not_up.get(i) == line:
            return
        first = i not in self.not_up
        self.not_up[i] = line
        log.error("%s", line)
        if self.state[i] != AIRCRAFT_LOST:
            self._set_state(i, AIRCRAFT_LOST, line, kind="vehicle_lost", record=False)
        elif first or self._started_ticks:
            self.event("vehicle_lost", i, line)

    def silent_aircraft(self) -> np.ndarray:
        """Aircraft of the groups flying from the start not heard (identified) yet and not named either: [K] ids."""
        named = np.zeros(self.n, dtype=bool)
        named[list(self.not_up)] = True
        return np.flatnonzero(~self.known & ~self.late & ~named)

    def _bringup_deadline(self, now: float) -> None:
        """Name the aircraft never heard within ``bringup_timeout`` of the start; take the heard ones as they are."""
        if self._t_start is None:
            self._t_start = now
        if self._started_ticks or now - self._t_start < self.bringup_timeout:
            return
        for i in np.flatnonzero(~self.known & ~self.late).tolist():
            if self.sysid[i] > 0:  # heard, but it did not answer AUTOPILOT_VERSION: the station names it
                log.warning("%s: no AUTOPILOT_VERSION in %g s; identified as system %d", self.aircraft_name(i),
                            self.bringup_timeout, int(self.sysid[i]))
                self.identify(i, int(self.sysid[i]), 0)
            elif i not in self.not_up:
                self._not_brought_up(i, f"no heartbeat for {self.bringup_timeout:g} s")

    def _on_controller_text(self, g: int, msg: Any) -> None:
        """A STATUSTEXT chunk from group ``g``'s controller: "aircraft I: REASON" / "aircraft I: up"."""
        raw = msg.text.encode("latin-1") if isinstance(msg.text, str) else bytes(msg.text)
        raw = raw.rstrip(b"\x00")
        key = (g, int(getattr(msg, "id", 0)))
        parts = self._texts.setdefault(key, [])
        if int(getattr(msg, "chunk_seq", 0)) == 0:
            parts.clear()
        parts.append(raw)
        if len(raw) >= 50:
            return
        text = b"".join(parts).decode("utf-8", "replace")
        del self._texts[key]
        head, _, why = text.partition(": ")
        if not head.startswith("aircraft ") or not why:
            log.info("group %d says: %s", g, text)
            return
        try:
            i = int(head.split()[1])
        except ValueError:
            log.info("group %d says: %s", g, text)
            return
        if not 0 <= i < self.n or self.group[i] != g:
            log.warning("group %d named aircraft %d, not one of its members: %s", g, i, text)
        elif why == "up":
            if self.state[i] == AIRCRAFT_LOST:
                self.not_up.pop(i, None)
                self._set_state(i, AIRCRAFT_OK, f"{self.aircraft_name(i)}: brought up again; flying into its slot",
                                kind="vehicle_back")
        else:
            self._not_brought_up(i, why)

    # ------------------------------------------------------------------ vehicles
    def identify(self, i: int, sysid: int, icao: int) -> None:
        """Vehicle ``i`` has system id ``sysid`` and ICAO address ``icao`` (from its HEARTBEAT / AUTOPILOT_VERSION).

        The ICAO address names the aircraft in traffic (ADSB_VEHICLE, the relay) and to its controller, so it must
        be unique. An autopilot that gives none (0: ArduPilot sends ``uid`` 0 and its board id in ``uid2``) or one
        another vehicle already has (SITL instances on one machine share an id) gets one from the station,
        ``0xF00000 + i`` (or the next free one), with an ``info`` event."""
        self.sysid[i] = sysid
        taken = set(self.icao[self.known].tolist()) - {int(self.icao[i])} if self.known[i] else set(
            self.icao[self.known].tolist())
        if icao == 0 or icao in taken:
            own = 0xF00000 + i
            while own in taken or own == icao:
                own = (own + 0x1000) & 0xFFFFFF
            why = "no address (uid 0)" if icao == 0 else f"the address {icao:06X} of another vehicle"
            # the usual name in words, so that the events of many such vehicles (SITL instances all report uid 0)
            # read as one line in the log (gcs.dashboard.render.event_lines); the event has it, the log the rest
            name = "F00000 + its index" if own == 0xF00000 + i else f"{own:06X}"
            self.event("info", i, f"identified with {why}; the station calls it {name}")
            log.debug("vehicle %d reported %s; using ICAO %06X", i, why, own)
            icao = own
        self.icao[i] = icao
        if (i in self.not_up or i in self._slotted_silent) and not self.known[i]:
            # heard after its group was assigned without it: its controller gets its slot again, with its sysid
            self._reslot[i] = math.inf
            log.info("%s heard after all (system %d); its controller brings it up", self.aircraft_name(i), sysid)
        self.known[i] = True

    @property
    def position_msgid(self) -> int:
        """The message every vehicle's position comes from (``mavlink.position``); the host streams it at the
        frame rate and switches the other off."""
        return mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT if self.position_global else mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED

    def on_vehicle_message(self, i: int, msg: Any) -> None:
        """A message from vehicle ``i``."""
        name = msg.get_type()
        if name == "LOCAL_POSITION_NED":
            self.on_vehicle_position(i, int(msg.time_boot_ms), float(msg.x), float(msg.y), float(msg.vx),
                                     float(msg.vy))
        elif name == "GLOBAL_POSITION_INT" and self.position_global:
            e, n = frames.latlon_e7_to_enu(int(msg.lat), int(msg.lon), self.cfg.origin)[..., :2].reshape(2)
            self._position(i, int(msg.time_boot_ms), float(e), float(n), float(msg.vy) / 100.0, float(msg.vx) / 100.0)
        elif name == "HEARTBEAT":
            self._hb_status[i] = int(msg.system_status)
            self._hb_mode[i] = int(msg.custom_mode)

    def note_vehicle_seq(self, i: int, seq: int) -> None:
        """A packet numbered ``seq`` arrived from vehicle ``i``'s autopilot on its link to the station."""
        self.vlink.note(i, seq)

    def on_vehicle_position(self, i: int, ms: int, x_ned: float, y_ned: float, vx_ned: float, vy_ned: float) -> None:
        """Vehicle ``i``'s LOCAL_POSITION_NED of the frame at ``ms`` (NED metres and m/s, as sent); ignored with
        ``position: global``."""
        if not self.position_global:
            self._position(i, ms, y_ned, x_ned, vy_ned, vx_ned)

    def _position(self, i: int, ms: int, east: float, north: float, v_east: float, v_north: float) -> None:
        """Vehicle ``i``'s position (m, ENU) and velocity (m/s, ENU) reported with ``time_boot_ms`` ``ms``."""
        self.last_fix[i] = (east, north)
        if self.arrival:  # the frame it arrives in, on our clock; the latest report of a frame wins
            if self._epoch is None:
                self._ms_before[i] = max(int(self._ms_before[i]), ms)
                return
            if ms > self._ms_before[i]:
                self._fresh[i] = True
            t = self._now if self.arrival_time is None else self.arrival_time
            f = int(math.floor((t - self._epoch) * self.cfg.rate * self.cfg.speedup))
            if f <= self.closed or f < self.last_frame[i]:
                return
        else:
            f = self.ms_frame(ms)
            if f <= self.closed or f <= self.last_frame[i]:
                return
        r = f % FRAME_RING
        if self._ring_frame[r] != f:
            if self._ring_frame[r] > self.closed:
                log.warning("frame ring overrun: frame %d not closed when %d arrived", self._ring_frame[r], f)
            self._ring_frame[r] = f
            self._have[r] = False
        self._pos[r, i] = (east, north, v_east, v_north)
        self._have[r, i] = True
        self._status_at[r, i] = self._hb_status[i]
        self.last_frame[i] = f
        if self.silent[i]:
            self.silent[i] = False

    def on_reports(self, idx: np.ndarray, kind: np.ndarray, ints: np.ndarray, floats: np.ndarray,
                   arrival: np.ndarray) -> None:
        """HEARTBEATs and LOCAL_POSITION_NEDs of a receive batch (:class:`gcs.station.rxbatch.BatchScan` rows), taken
        one after another as :meth:`on_vehicle_message` takes each: ``idx`` [K] vehicles, ``kind`` [K], ``ints`` /
        ``floats`` [K, 2] / [K, 4] their fields, ``arrival`` [K] the wall s each was read (:attr:`arrival_time`).
        With frame timing in one compiled pass (:func:`gcs.station.rxbatch.take_reports`)."""
        if self.arrival:  # its frame is the one it arrives in: by the station's clock, message by message
            keep = self.arrival_time
            for k in np.flatnonzero((kind == KIND_HEARTBEAT) | (kind == KIND_POSITION)).tolist():
                i = int(idx[k])
                if kind[k] == KIND_HEARTBEAT:
                    self._hb_status[i], self._hb_mode[i] = int(ints[k, 1]), int(ints[k, 0])
                elif not self.position_global:
                    self.arrival_time = float(arrival[k])
                    self._position(i, int(ints[k, 0]), float(floats[k, 1]), float(floats[k, 0]), float(floats[k, 3]),
                                   float(floats[k, 2]))
            self.arrival_time = keep
            return
        if self.position_global:  # (LOCAL_POSITION_NED is then not the position: only heartbeats here)
            kind = np.where(kind == KIND_POSITION, KIND_COUNT, kind).astype(np.int8)
        overrun = np.zeros((idx.size, 2), dtype=np.int64)
        n_over = take_reports(idx, kind, ints, floats, float(self.cfg.rate), int(self.closed), self.last_fix,
                              self.last_frame, self._ring_frame, self._have, self._pos, self._status_at,
                              self._hb_status, self._hb_mode, self.silent, overrun)
        for old, new in overrun[:n_over].tolist():
            log.warning("frame ring overrun: frame %d not closed when %d arrived", old, new)

    def link_down(self, i: int) -> None:
        """Vehicle ``i``'s own link closed (a TCP server went away): stop waiting for its frames now. It
        counts as silent until it reports again, and is lost after ``lost_after`` simulated seconds."""
        if not self.silent[i]:
            self.silent[i] = True
            log.info("vehicle %d: link down at frame %d; not waiting for it", i, self.closed)

    def note_round_trip(self, rtt_ms: float, vehicle: int | None = None, group: int | None = None) -> None:
        """A TIMESYNC answer: ``rtt_ms`` wall milliseconds to ``vehicle`` or to ``group``'s controller."""
        arr, k = (self.rtt_ms, vehicle) if vehicle is not None else (self.ctl_rtt_ms, group)
        if k is None or not (rtt_ms >= 0.0):
            return
        arr[k] = rtt_ms if not np.isfinite(arr[k]) else 0.8 * arr[k] + 0.2 * rtt_ms

    def note_round_trips(self, vehicles: np.ndarray, rtt_ms: np.ndarray) -> None:
        """TIMESYNC answers: ``rtt_ms`` [K] wall ms to ``vehicles`` [K], as :meth:`note_round_trip` of each in turn."""
        if np.bincount(vehicles, minlength=1).max() > 1:  # one vehicle twice: one after another
            for i, rtt in zip(vehicles.tolist(), rtt_ms.tolist(), strict=True):
                self.note_round_trip(rtt, vehicle=i)
            return
        ok = rtt_ms >= 0.0
        i, rtt = vehicles[ok], rtt_ms[ok]
        old = self.rtt_ms[i]
        self.rtt_ms[i] = np.where(np.isfinite(old), 0.8 * old + 0.2 * rtt, rtt)

    def expected(self, f: int) -> np.ndarray:
        """[N] bool: vehicles that owe frame ``f``: the identified ones flying by then, and in lockstep every
        aircraft of a late group from its launch frame on (identified or not yet: the simulator holds that
        frame until they are controlled, so waiting for them makes the join take effect at a defined frame)."""
        if not self.late.any():
            return self.known
        due = f >= self.first_frame
        return (self.known & due) | (self.late & due & self.cfg.lockstep)

    def waiting_for(self, f: int) -> np.ndarray:
        """[N] bool: vehicles whose frame ``f`` has not arrived and that the station waits for."""
        r = f % FRAME_RING
        have = self._have[r] if self._ring_frame[r] == f else np.zeros(self.n, dtype=bool)
        return self.expected(f) & ~have & ~self.silent & (self.state != AIRCRAFT_LOST)

    # ------------------------------------------------------------------ controllers
    def on_controller_message(self, g: int, msg: Any, peer: Any, now: float) -> list[Any]:
        """A message from group ``g``'s controller at ``peer``; returns replies (to that controller)."""
        self.ctl_addr[g] = peer
        self.ctl_heard_wall[g] = now
        name = msg.get_type()
        if name == "FWSWARM_GROUP_STATUS":
            self.ctl_status[g] = msg
            recent = self._ctl_recent.setdefault(g, {})  # by the frame it answers: the last frame's for the summary
            recent[int(msg.time_boot_ms)] = msg
            while len(recent) > 16:
                del recent[min(recent)]
            rx, lost = int(msg.member_packets), int(msg.member_packets_lost)
            rx0, lost0 = self._ctl_pk[g]
            if rx >= rx0 and lost >= lost0:  # (a restarted controller counts from 0 again)
                self._ctl_pend[g, 0] += rx - rx0
                self._ctl_pend[g, 1] += lost - lost0
            self._ctl_pk[g] = (rx, lost)
            self.ctl_assigned[g] = bool(msg.assigned)
            if self.ground_start and np.isnan(self.up_wall[g]) and int(msg.state) in _UP_STATES:
                self.up_wall[g] = now
                log.info("group %d: every aircraft airborne and up", g)
            ms = int(msg.time_boot_ms)
            if ms > self.ctl_last_ms[g]:
                self.ctl_last_ms[g] = ms
            if self.ctl_lost[g] and not self.ctl_exited[g] and ms >= self.frame_ms(max(self.closed, 0)) - 500:
                self.ctl_lost[g] = False
                self.event("controller_back", g, "status received again")
            return []
        if name == "STATUSTEXT":
            self._on_controller_text(g, msg)
            return []
        if name.startswith("MISSION_"):  # each upload takes only the messages of its own mission type
            return [r for up in (self._fence.get(g), self._route.get(g)) if up is not None
                    for r in up.handle(msg, now)]
        return []

    def controller_exited(self, g: int, how: str) -> None:
        """The host saw group ``g``'s controller process exit."""
        if not self.ctl_exited[g]:
            self.ctl_exited[g] = True
            self._controller_lost(g, f"process exited ({how})")

    def _controller_lost(self, g: int, why: str) -> None:
        if self.ctl_lost[g]:
            return
        self.ctl_lost[g] = True
        self.event("controller_lost", g, why)
        for i in np.flatnonzero((self.group == g) & (self.state == AIRCRAFT_OK)).tolist():
            self._set_state(i, AIRCRAFT_BROKEN, "uncontrolled (its controller is lost)", kind="info")

    def assignment_messages(self, g: int, now: float) -> list[Any]:
        """FWSWARM_SLOT x members + FWSWARM_ROUTE (+ the fence and route uploads) for group ``g``, until it is
        assigned."""
        if self.ctl_assigned[g] or g not in self.ctl_addr:  # nothing to send before the controller is heard
            return []
        sysid = gcs_sysid_of_group(g)
        out: list[Any] = []
        members = np.flatnonzero(self.group == g)
        named = np.array([i in self.not_up for i in members.tolist()], dtype=bool)
        silent = ~(self.known[members] | named)
        if silent.any():
            # a group flying from the start does not wait for a silent member beyond the grace: it is assigned and
            # brought up without it (its slot with system id 0), so that it takes off with the others; the silent
            # one is named at the bring-up deadline, and re-slotted if it is heard after all
            if (self.late_group[g] or self._t_start is None or not self.known[members].any()
                    or now - self._t_start < min(ASSIGN_GRACE_S, self.bringup_timeout)):
                return []
            if not self._slotted_silent.issuperset(members[silent].tolist()):
                log.info("group %d: assigned without aircraft %s, not heard after %.0f s (named at %g s unless "
                         "heard)", g, ", ".join(str(i) for i in members[silent].tolist()), now - self._t_start,
                         self.bringup_timeout)
            self._slotted_silent.update(members[silent].tolist())
        for i in members.tolist():
            out.append(self._slot_message(i))
        o = self.cfg.origin
        out.append(self._route_message(g))
        for kind, ups, make in (
                ("fence", self._fence, lambda: fence_circles_to_items(self.obstacles)),
                ("route", self._route, lambda: route_to_items(self.m.qr0, self.m.pr, self.m.time.t_end, o))):
            up = ups.get(g)
            if up is None:
                mtype = mav.MAV_MISSION_TYPE_FENCE if kind == "fence" else mav.MAV_MISSION_TYPE_MISSION
                up = ups[g] = MissionSender(make(), sysid, CONTROLLER_COMPONENT, mtype)
                out += up.start(now)
            elif up.done and not up.ok:
                log.warning("group %d: %s upload failed (%s); retrying", g, kind, up.error)
                out += up.start(now)
        return out

    def _route_message(self, g: int) -> Any:
        """FWSWARM_ROUTE for group ``g``: q^r(t) = q0 + p^r t with q0 = :meth:`qr` (0) (the mission's q^r(0) moved
        along its line by a ground start's :attr:`route_shift_s`)."""
        o = self.cfg.origin
        q0 = self.qr(0.0)
        return fwd.MAVLink_fwswarm_route_message(gcs_sysid_of_group(g), CONTROLLER_COMPONENT, 0, float(q0[0]),
                                                 float(q0[1]), float(self.m.pr[0]), float(self.m.pr[1]),
                                                 o.lat0, o.lon0, o.alt0)

    def qr(self, t: Any) -> np.ndarray:
        """The reference q^r at formation time ``t`` (s, a number or [T]): [2] or [T, 2] m, ENU (shifted by
        :attr:`route_shift_s`)."""
        dt = np.asarray(t, dtype=float)[..., None] + self.route_shift_s
        return np.asarray(self.m.qr0, dtype=float) + np.asarray(self.m.pr, dtype=float) * dt

    def _shift_route(self) -> None:
        """Ground start, at tick 0: the formation flight starts where the take-off left the aircraft. The
        reference is moved along its own line by the median of the aircraft's along-track errors (the
        take-off runs and the course hold put them hundreds of metres ahead of q^r(0) + slot, the more the
        longer a missing aircraft was waited for); the same line, the same speed, reached earlier by
        :attr:`route_shift_s` s."""
        pr = np.asarray(self.m.pr, dtype=float)
        speed = float(np.hypot(pr[0], pr[1]))
        up = np.isfinite(self.last_fix[:, 0]) & self.known & ~self.late_group[self.group]
        up &= np.array([i not in self.not_up for i in range(self.n)], dtype=bool)
        if speed <= 0.0 or not up.any():
            return
        along = (self.last_fix[up] - np.asarray(self.m.qr0, dtype=float) - self.slot[up]) @ (pr / speed)
        self.route_shift_s = round(float(np.median(along)) / speed, 3)
        log.info("ground start: the reference starts %.0f m along its line (%.1f s; the aircraft's along-track "
                 "errors %.0f .. %.0f m)", self.route_shift_s * speed, self.route_shift_s, along.min(), along.max())

    def _slot_message(self, i: int) -> Any:
        """FWSWARM_SLOT of aircraft ``i`` (system id 0 and the station's ICAO address while it was never heard)."""
        g = int(self.group[i])
        rows, cols = (int(v) for v in self.m.structure.block_shape[g])
        size = int((self.group == g).sum())
        icao = int(self.icao[i]) if self.known[i] else 0xF00000 + i
        return fwd.MAVLink_fwswarm_slot_message(
            gcs_sysid_of_group(g), CONTROLLER_COMPONENT, g, int(self.local[i]), size, rows, cols,
            int(self.sysid[i]) if self.known[i] else 0, icao, i, float(self.slot[i, 0]), float(self.slot[i, 1]))

    def poll(self, now: float) -> dict[int, list[Any]]:
        """Periodic work: the bring-up deadline, assignment repeats, fence retries. Returns group -> messages."""
        self._now = max(self._now, now)
        self._bringup_deadline(now)
        out: dict[int, list[Any]] = {}
        if now - self._last_assign >= _ASSIGN_PERIOD:
            self._last_assign = now
            for i, until in sorted(self._reslot.items()):  # a late-heard aircraft: its slot again, with its sysid
                g = int(self.group[i])
                if self.ctl_assigned[g] and now < until:
                    out.setdefault(g, []).append(self._slot_message(i))
                    self._reslot[i] = min(until, now + 5.0)  # a few repeats (UDP)
                elif now >= until:
                    del self._reslot[i]
            for g in range(self.n_groups):
                msgs = self.assignment_messages(g, now)
                if msgs:
                    out.setdefault(g, []).extend(msgs)
        for ups in (self._fence, self._route):
            for g, up in ups.items():
                r = up.poll(now)
                if r:
                    out.setdefault(g, []).extend(r)
        return out

    def first_ticks(self) -> dict[int, list[Any]]:
        """The tick of frame 0 (sent once every controller of a group flying from the start is assigned; those
        of late groups get the ticks too, and are assigned when their aircraft appear)."""
        if self._started_ticks or not self.ctl_assigned[~self.late_group].all():
            return {}
        if self.silent_aircraft().size or (self.require_all and self.not_up):
            return {}  # an aircraft neither heard nor named yet (its deadline); or named, and the run stops for it
        if self.ground_start and np.isnan(self.up_wall[~self.late_group]).any():
            return {}  # not every aircraft has taken off yet (module docstring, "Ground start")
        self._started_ticks = True
        self._epoch = self._now
        if self.ground_start:
            self._shift_route()
            for g in np.flatnonzero(~self.late_group).tolist():
                before = float(self._now - self.up_wall[g])
                mem = np.flatnonzero(self.group == g).tolist()
                n = sum(1 for i in mem if i not in self.not_up)
                left = f" ({len(mem) - n} not brought up)" if n < len(mem) else ""
                self.event("airborne", g, f"{n} aircraft took off, reached TKOFF_ALT and are in GUIDED{left}, {before:.1f} "
                           "s before the formation flight started", t=-round(before, 3))
        return self._ticks(0)

    def relay_messages(self) -> dict[int, list[Any]]:
        """ADSB_VEHICLE per group for the traffic relay (module docstring), from the positions of the last
        closed frame: every aircraft of another group, not lost, within :attr:`relay_radius` of a member that
        is not lost, sorted by ICAO address."""
        out: dict[int, list[Any]] = {}
        pos, vel = self.estimated_positions(), self.vel
        ok = np.isfinite(pos[:, 0]) & (self.state != AIRCRAFT_LOST) & self.known
        if not ok.any():
            return out
        lat, lon = frames.enu_to_latlon_e7(np.where(ok[:, None], pos, 0.0), self.cfg.origin)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        hdg = frames.yaw_to_cdeg(frames.heading_to_yaw(np.arctan2(vel[:, 1], vel[:, 0])))
        alt = int(round((self.cfg.origin.alt0 + 100.0) * 1000.0))
        flags = (mav.ADSB_FLAGS_VALID_COORDS | mav.ADSB_FLAGS_VALID_ALTITUDE | mav.ADSB_FLAGS_VALID_HEADING
                 | mav.ADSB_FLAGS_VALID_VELOCITY)
        order = np.argsort(self.icao, kind="stable")
        r2 = self.relay_radius ** 2
        for g in range(self.n_groups):
            mem = (self.group == g) & ok
            if not mem.any():
                continue
            d2 = ((pos[:, None, :] - pos[None, mem, :]) ** 2).sum(axis=2).min(axis=1)
            near = ok & (self.group != g) & (np.where(ok, d2, np.inf) < r2)
            msgs = [mav.MAVLink_adsb_vehicle_message(
                int(self.icao[j]), int(lat[j]), int(lon[j]), mav.ADSB_ALTITUDE_TYPE_GEOMETRIC, alt, int(hdg[j]),
                int(min(round(speed[j] * 100.0), 65535)), 0, b"", mav.ADSB_EMITTER_TYPE_UAV, 0, flags, 0)
                for j in order.tolist() if near[j]]
            if msgs:
                out[g] = msgs
                self.relayed += len(msgs)
        return out

    def estimated_positions(self) -> np.ndarray:
        """[N, 2] positions (m, ENU) at the last closed frame: an aircraft's report of that frame, or, when it is
        missing (a link that drops or lags), its last report moved on by its last velocity (dead reckoning over the
        gap; NaN for one never heard). What the planner and the traffic relay work from, so that a gap of a few
        frames on one link hardly moves anybody else's plan."""
        age = np.where(self.pos_frame >= 0, (self.closed - self.pos_frame) / self.cfg.rate, 0.0)
        return self.pos + self.vel * np.maximum(age, 0.0)[:, None]

    def _ticks(self, f: int) -> dict[int, list[Any]]:
        ms = self.frame_ms(f)
        out: dict[int, list[Any]] = {}
        relay = self.relay_messages() if self.relay and f > 0 else {}
        for g in range(self.n_groups):  # lost controllers too: one that comes back must find its ticks
            sysid = gcs_sysid_of_group(g)
            msgs = list(self._pending_notices.pop(g, []))
            if self.route_shift_s and f <= 2 * self.cfg.tick_every:  # the shifted route, before frame 0's tick
                msgs.append(self._route_message(g))
            msgs += relay.get(g, [])
            off = self.offset[g]
            msgs.append(fwd.MAVLink_fwswarm_tick_message(sysid, CONTROLLER_COMPONENT, ms, g, len(self._notices[g]),
                                                         float(off[0]), float(off[1]), float(off[2]),
                                                         float(off[3])))
            out[g] = msgs
        return out

    # ------------------------------------------------------------------ aircraft states
    def _set_state(self, i: int, new: int, why: str, kind: str, record: bool = True, notify: bool = True) -> None:
        """Aircraft ``i`` is now ``new``: an event ``kind`` and, when ``notify``, a notice to every controller;
        ``record``: a loss goes into :attr:`lost_events` (the run's collisions and losses; not an aircraft that never
        came up)."""
        if self.state[i] == new:
            return
        self.state[i] = new
        if new == AIRCRAFT_LOST and record:
            self.lost_events.append({"t": round(self.sim_time, 6), "i": int(i), "kind": "lost", "detail": why})
        self.event(kind, i, why)
        if not notify:
            return
        code = {AIRCRAFT_OK: fwd.FWSWARM_AIRCRAFT_OK, AIRCRAFT_BROKEN: fwd.FWSWARM_AIRCRAFT_BROKEN,
                AIRCRAFT_LOST: fwd.FWSWARM_AIRCRAFT_LOST}[new]
        eff = self.frame_ms(self.next_tick_frame())
        for g in range(self.n_groups):
            seq = len(self._notices[g]) + 1
            msg = fwd.MAVLink_fwswarm_notice_message(gcs_sysid_of_group(g), CONTROLLER_COMPONENT, eff, seq,
                                                     int(max(self.icao[i], 0)), int(i), code)
            self._notices[g].append(msg)
            self._pending_notices.setdefault(g, []).append(msg)

    def next_tick_frame(self) -> int:
        """The first tick frame after the last closed one (where a notice sent now takes effect)."""
        k = max(1, self.cfg.tick_every)
        return (self.closed // k + 1) * k

    # ------------------------------------------------------------------ closing frames
    def closable(self, now: float) -> int:
        """The next frame to close now, or -1 (see the module docstring)."""
        self._now = max(self._now, now)
        if not self._started_ticks:  # frames are closed only once every controller has its tick 0
            return -1
        f = self.closed + 1
        r = f % FRAME_RING
        if self.arrival:  # our own frame clock: frame f closes half a frame after its end
            assert self._epoch is not None
            due = (now - self._epoch) * self.cfg.rate * self.cfg.speedup - 1.5
            if due < f:
                return -1
            if due - f > FRAME_RING // 2:  # far behind (a stalled host): skip what went by
                self.frames_skipped += int(due) - f
                self.closed = self._resume_frame = int(due) - 1
                return self.closed + 1
            if due - f >= _LATE_FRAMES:  # closed late (the host stalled): the reports of f may be unread yet,
                self._resume_frame = max(self._resume_frame, f)  # and their absence is not the vehicles' silence
            return f
        if not self.cfg.lockstep and self._ring_frame[r] != f:
            # real time: frames that went by while the station was busy are skipped, not waited for
            newer = self._ring_frame[self._ring_frame > self.closed]
            if newer.size and newer.min() > f:
                self.frames_skipped += int(newer.min()) - f
                self.closed = self._resume_frame = int(newer.min()) - 1
                f = self.closed + 1
                r = f % FRAME_RING
        if self._ring_frame[r] != f or not self.known.all():
            if self.last_frame.max(initial=-1) < f:
                self._open_since = None
                return -1
        waiting = self.waiting_for(f)
        if not waiting.any():
            return f
        if self._open_since is None:
            self._open_since = now
            return -1
        if now - self._open_since < self.cfg.frame_timeout:
            if now - self._open_since > 1.0 and not self._told:
                ids = np.flatnonzero(waiting)
                log.info("frame %d waits for %d vehicles (first %d: last frame %d, ring %s)", f, ids.size, int(ids[0]),
                         int(self.last_frame[ids[0]]), sorted(self._ring_frame.tolist()))
                self._told = True
            return -1
        self._told = False
        ids = np.flatnonzero(waiting)
        log.warning("frame %d closed without %d vehicles (first: %d)", f, ids.size, int(ids[0]))
        self.silent[ids] = True
        return f

    def close_frame(self, f: int, now: float | None = None) -> dict[int, list[Any]]:
        """Close frame ``f`` (see the module docstring); returns group -> messages (notices, tick f+1).

        ``now`` (wall s) is only used to tell a silent controller from a late status message."""
        self._open_since = None
        r = f % FRAME_RING
        valid = self._have[r] & (self._ring_frame[r] == f)
        d = self._pos[r]
        if self.closed < 0:  # the first frame: links are judged over windows of frames from here
            self.vlink.restart_window()
        self.closed = f
        if f == 1:  # frame 0 was answered by every controller and stepped: the start-up is over (bench_startup.py)
            log.info("frame 1 closed: the flight runs")
        t = f / self.cfg.rate
        new_pos = np.where(valid[:, None], d[:, :2], self.pos)
        if self._prev_pos is not None:
            step = np.hypot(*(new_pos - self._prev_pos).T)
            self.path += np.where(np.isfinite(step), step, 0.0)
        self.pos = new_pos
        self.vel = np.where(valid[:, None], d[:, 2:], self.vel)
        self.pos_frame[valid] = f
        speed = np.hypot(self.vel[:, 0], self.vel[:, 1])
        phi = np.arctan2(self.vel[:, 1], self.vel[:, 0])
        healthy = self.state == AIRCRAFT_OK
        if self._prev_phi is not None and t >= self.m.metrics.t0_curv:
            dphi = np.angle(np.exp(1j * (phi - self._prev_phi))) * self.cfg.rate
            with np.errstate(invalid="ignore", divide="ignore"):
                k = np.abs(dphi) / speed
            k = k[healthy & np.isfinite(k) & (speed > 0)]
            if k.size:
                self.k_traj_max = max(self.k_traj_max, float(k.max()))
        self._prev_pos, self._prev_phi = new_pos.copy(), phi
        # link quality: every vehicle that is not lost owes one position report per frame ...
        owed = self.expected(f) & (self.state != AIRCRAFT_LOST)
        miss = owed & ~valid
        self.reports_expected += int(owed.sum())
        self.reports_missing += int(miss.sum())
        # ... and the packets lost on its link show as sequence gaps
        # (and, as the controllers report them, the packets lost on the links between them and their members)
        recv, lost = self.vlink.take()
        lost_g = np.bincount(self.group, weights=lost, minlength=self.n_groups) + self._ctl_pend[:, 1]
        sent_g = lost_g + np.bincount(self.group, weights=recv, minlength=self.n_groups) + self._ctl_pend[:, 0]
        self._ctl_pend[:] = 0
        a = 1.0 / max(1.0, self.cfg.rate)
        busy = sent_g > 0
        self.link_loss[busy] = (1.0 - a) * self.link_loss[busy] + a * lost_g[busy] / sent_g[busy]
        if (f + 1) % self._link_every == 0:
            w = self._link_every / self.cfg.rate
            for c in self.vlink.judge(skip=self.state == AIRCRAFT_LOST):
                self.event("link_degraded" if c.degraded else "link_ok", c.link,
                           f"sequence gaps: {c.lost} of {c.total} packets lost in the last {w:g} s", t=t)
        # (1) aircraft states from what they report, as of this frame
        st = np.where(valid, self._status_at[r], -1)
        still = speed < 1e-6
        emergency = st == mav.MAV_STATE_EMERGENCY
        collided = (st == mav.MAV_STATE_FLIGHT_TERMINATION) | (emergency & still)
        # a fixed wing reporting zero ground speed is not flying any more (the heartbeat that says so comes at 1 Hz;
        # the position report comes every frame)
        down = still & self.known
        broke = emergency & (self.state == AIRCRAFT_OK)
        for i in np.flatnonzero(valid & (self.state != AIRCRAFT_LOST) & (collided | down | broke)).tolist():
            if collided[i]:  # (each one's own state only changes here: the masks hold for the ones after it)
                self._set_state(i, AIRCRAFT_LOST, "reports flight termination (collided)", kind="vehicle_lost")
            elif down[i]:
                self._set_state(i, AIRCRAFT_LOST, "reports zero ground speed (down)", kind="vehicle_lost")
            else:
                self._set_state(i, AIRCRAFT_BROKEN, "reports an emergency and no longer obeys", kind="breakdown")
        crit = valid & (st == mav.MAV_STATE_CRITICAL) & ~self._failsafe
        for i in np.flatnonzero(crit).tolist():
            self.event("failsafe", i, "reports MAV_STATE_CRITICAL (autopilot failsafe: no setpoints)")
        self._failsafe |= crit
        # silence: frames the station skipped itself (a stalled host) are not the vehicle's silence
        heard_from = np.maximum(np.maximum(self.last_frame, self.first_frame - 1), self._resume_frame)
        silent_long = (self.expected(f) & (self.state != AIRCRAFT_LOST)
                       & (f - heard_from > self.cfg.lost_after * self.cfg.rate))
        if not self._fresh.all() and f < FIRST_FRESH_GRACE_S * self.cfg.rate:
            # arrival timing: a vehicle whose clock has not moved since tick 0 is still held at its frame 0 (a
            # simulator waiting for every controller's first answer re-sends it, late on a loaded machine): its
            # silence counts once its own clock runs, or after FIRST_FRESH_GRACE_S
            silent_long &= self._fresh
        for i in np.flatnonzero(silent_long).tolist():
            # the station's own link went quiet: the controllers, on their own links, are not told (told "lost",
            # they would stop commanding it and every law would stop avoiding an aircraft that may still fly)
            self._set_state(i, AIRCRAFT_LOST, f"no telemetry for {self.cfg.lost_after:g} s", kind="vehicle_lost",
                            notify=False)
            self.lost_events[-1]["silence"] = True  # (the loss just recorded: dropped again if it comes back)
            self._silence_lost[i] = True
            self._back_run[i] = self._back_gap[i] = 0
        # ... and one lost for silence alone is back once it has reported half the frames of lost_after s again
        # (a lossy link's reports count; a silence of lost_after s starts the count again)
        quiet = self._silence_lost & (self.state == AIRCRAFT_LOST)
        if quiet.any():
            window = max(1, round(self.cfg.lost_after * self.cfg.rate))
            self._back_gap[quiet] = np.where(valid[quiet], 0, self._back_gap[quiet] + 1)
            self._back_run[quiet] = np.where(self._back_gap[quiet] >= window, 0, self._back_run[quiet] + valid[quiet])
            for i in np.flatnonzero(quiet & (self._back_run >= (window + 1) // 2)).tolist():
                self._silence_lost[i] = False
                self.lost_events[:] = [e for e in self.lost_events if not (e["i"] == i and e.get("silence"))]
                self._set_state(i, AIRCRAFT_OK, f"{self.aircraft_name(i)}: telemetry again; back in its group's "
                                f"formation", kind="vehicle_back", notify=False)
        # a late group joins at the first frame its aircraft report (lockstep: its launch frame, waited for)
        if not self.joined.all():
            for g in np.flatnonzero(~self.joined).tolist():
                mem = self.group == g
                if f >= int(self.first_frame[mem].min()) and valid[mem].any():
                    self.joined[g] = True
                    j = self._join_block.get(g)
                    where = f"block ({j.block[0]}, {j.block[1]})" if j is not None else "its block"
                    self.event("join", g, f"{int(mem.sum())} aircraft appeared; flying into {where}", t=t)
        # (2) controllers
        # a controller is lost when its process exited (the host says so) or when it has been silent both in
        # simulated time (its status lags this frame) and in wall time: status messages travel beside the
        # telemetry, so a lag alone can be a message still on its way on a loaded machine
        if self._started_ticks and now is not None:
            lag = self.frame_ms(f) - np.maximum(self.ctl_last_ms, 0)
            quiet = now - self.ctl_heard_wall
            bad = (lag > self.cfg.controller_timeout * 1000.0) & (quiet > self.cfg.controller_wall_timeout) & ~self.ctl_lost
            for g in np.flatnonzero(bad).tolist():
                self._controller_lost(g, f"no status for {lag[g] / 1000.0:.2f} s (simulated), {quiet[g]:.1f} s (wall)")
        # (3) planner, from the positions of frame f, for frame f + 1
        # (shed to half rate when the host falls behind in real time; never in lockstep, where the planner's
        # period is part of the deterministic flight)
        if self.planner_on and (f + 1) % (self._plan_every * (2 if self.shed and not self.cfg.lockstep else 1)) == 0:
            self._plan(t)
        # (5) record
        if f > 0 and f % self.log_every == 0:
            self.rec_t.append(t)
            self.rec_pos.append(np.concatenate([self.pos, self.vel], axis=1).astype(np.float32))
            self.rec_state.append(self.state.copy())
            self.rec_off.append(self.offset[:, :2].astype(np.float32))
        ok = np.isfinite(self.pos[:, 0]) & (self.state != AIRCRAFT_LOST)
        if ok.sum() > 1 and f % max(1, self.log_every) == 0:
            self.min_sep = min(self.min_sep, _min_distance(self.pos[ok]))
        # (4) ticks
        if (f + 1) % max(1, self.cfg.tick_every) == 0 and self._started_ticks:
            return self._ticks(f + 1)
        return {}

    def _plan(self, t: float) -> None:
        alive = np.isfinite(self.pos[:, 0]) & (self.state != AIRCRAFT_LOST)
        failed = self.state == AIRCRAFT_BROKEN
        qr = self.qr(t + 1.0 / self.cfg.rate)
        pr = np.asarray(self.m.pr, dtype=float)
        est = self.estimated_positions()
        pos = np.where(np.isfinite(est), est, 0.0)
        plan_detours(np.ascontiguousarray(pos), np.ascontiguousarray(self.vel), alive, failed, self.group,
                     self._centre, qr, pr, np.ascontiguousarray(self.obstacles[:, :2]),
                     np.ascontiguousarray(self.obstacles[:, 2]), self._plan_prm, self._plan_state, self.offset)
        shifted = np.hypot(self.offset[:, 0], self.offset[:, 1]) > 0.05 * self.m.scale[0]  # 5 cm at paper scale
        for g in np.flatnonzero(shifted != self._shifted).tolist():
            if shifted[g]:
                self.event("planner", g, f"slot offset ({self.offset[g, 0]:+.2f}, {self.offset[g, 1]:+.2f}) m")
            else:
                self.event("planner", g, "back on its block")
        self._shifted = shifted

    def controllers_behind(self, ms: int) -> list[int]:
        """Groups whose controller is still running (not exited, not lost) and whose last
        FWSWARM_GROUP_STATUS is of a frame before ``ms`` (time_boot_ms of the frame it last computed)."""
        heard = np.zeros(self.n_groups, dtype=bool)  # (one whose aircraft are all lost computes no frame)
        heard[self.group[self.state != AIRCRAFT_LOST]] = True
        return [g for g in range(self.n_groups)
                if heard[g] and not self.ctl_exited[g] and not self.ctl_lost[g] and self.ctl_last_ms[g] < ms]

    def controller_summary(self) -> dict[str, Any]:
        """What the controllers reported: frames computed, late frames, compute time (us), rejections, the
        member commands their safety layer changed (and those with no admissible command) -- from each one's
        status of the mission's last frame (:attr:`final_ms`) when it sent one, else from its last status."""
        per: dict[str, dict[str, float]] = {}
        for g, last in sorted(self.ctl_status.items()):
            msg = self._ctl_recent.get(g, {}).get(self.final_ms, last) if self.final_ms is not None else last
            per[str(g)] = {"frames": int(msg.frames), "late_frames": int(msg.late_frames),
                           "compute_us_last": int(msg.compute_us), "compute_us_max": int(msg.compute_us_max),
                           "rejected": int(msg.rejected), "adapter": int(msg.adapter), "traffic": int(msg.traffic),
                           "member_packets": int(msg.member_packets),
                           "member_packets_lost": int(msg.member_packets_lost),
                           "safety_modified": int(msg.safety_modified),
                           "safety_infeasible": int(msg.safety_infeasible),
                           "latency_ms": float(self.ctl_rtt_ms[g])}
        frames = [v["frames"] for v in per.values()]
        return {"groups": per, "frames_total": int(sum(frames)),
                "late_frames_total": int(sum(v["late_frames"] for v in per.values())),
                "safety_modified_total": int(sum(v["safety_modified"] for v in per.values())),
                "safety_infeasible_total": int(sum(v["safety_infeasible"] for v in per.values())),
                "compute_us_max": max((v["compute_us_max"] for v in per.values()), default=0)}

    # ------------------------------------------------------------------ monitor
    def group_statuses(self, loss: np.ndarray | None = None) -> tuple[GroupStatus, ...]:
        """One :class:`GroupStatus` per group, from the last closed frame.

        Args:
            loss: [G] link loss fraction per group; default :attr:`link_loss` (sequence gaps).
        """
        if loss is None:
            loss = self.link_loss
        t = self.sim_time
        qr = self.qr(t)
        target = qr + self.slot + self.offset[self.group, :2]
        err = np.hypot(*(self.pos - target).T)
        speed = np.hypot(self.vel[:, 0], self.vel[:, 1])
        live = np.isfinite(self.pos[:, 0]) & (self.state != AIRCRAFT_LOST)
        sep = _nearest_distances(self.pos, live)
        alive = (self.state == AIRCRAFT_OK) & live
        stats = self._group_stats(alive, err, speed, sep)
        n_broken = np.bincount(self.group[self.state == AIRCRAFT_BROKEN], minlength=self.n_groups).tolist()
        n_lost = np.bincount(self.group[self.state == AIRCRAFT_LOST], minlength=self.n_groups).tolist()
        out = []
        now_ms = self.frame_ms(max(self.closed, 0))
        ctl_ms = self.ctl_last_ms.tolist()
        for g, (n_alive, e_mean, e_max, spread, min_sep, latency) in enumerate(stats):
            # (a controller's status may already answer a frame the station has not closed yet: age 0, not < 0)
            age = max(0.0, (now_ms - ctl_ms[g]) / 1000.0) if ctl_ms[g] >= 0 else math.inf
            ll = float(loss[g]) if loss is not None else 0.0
            if self.ctl_lost[g]:
                state = "lost"
            elif not self._started_ticks or not self.joined[g]:
                state = "waiting"
            elif n_alive == 0:
                state = "broken"
            elif n_broken[g] or n_lost[g] or ll > 0.05:
                state = "degraded"
            else:
                state = "ok"
            out.append(GroupStatus(
                group=g, state=state, size=self._group_size[g], alive=n_alive, broken=n_broken[g], lost=n_lost[g],
                formation_error_mean=e_mean, formation_error_max=e_max, speed_spread=spread, min_separation=min_sep,
                controller_age=age, link_loss=ll, latency_ms=latency, controller_latency_ms=float(self.ctl_rtt_ms[g])))
        return tuple(out)

    def _group_stats(self, alive: np.ndarray, err: np.ndarray, speed: np.ndarray,
                     sep: np.ndarray) -> list[tuple[int, float, float, float, float, float]]:
        """Per group: (members alive, mean and largest formation error (m), speed spread (m/s), smallest separation
        (m), mean latency (ms)) over its ``alive`` [N] members (NaN where none; the latency over every member that
        has one). Rows of :attr:`_members` give every value at once; a group's mean formation error comes from its
        row only when all its members are alive (the row is then the array ``np.mean`` would sum, in its order, so
        the same number), else from its own members."""
        rows = self._members
        if rows is None:  # groups of different sizes: one by one
            return [self._group_stat(self.group == g, alive, err, speed, sep) for g in range(self.n_groups)]
        ok = alive[rows]
        n_alive = ok.sum(axis=1)
        some = n_alive > 0
        with np.errstate(invalid="ignore"):
            e_mean = np.where(some, np.where(ok, err[rows], 0.0).sum(axis=1) / np.maximum(n_alive, 1), np.nan)
        e_max = np.where(some, np.where(ok, err[rows], -np.inf).max(axis=1), np.nan)
        spread = np.where(some, np.where(ok, speed[rows], -np.inf).max(axis=1)
                          - np.where(ok, speed[rows], np.inf).min(axis=1), np.nan)
        min_sep = np.where(some, np.where(ok, sep[rows], np.inf).min(axis=1), np.nan)
        rtt = self.rtt_ms[rows]
        heard = np.isfinite(rtt).any(axis=1)
        with np.errstate(invalid="ignore"):  # np.nanmean: the sum over every member (NaN as 0) / those heard
            latency = np.where(heard, np.where(np.isnan(rtt), 0.0, rtt).sum(axis=1)
                               / np.maximum((~np.isnan(rtt)).sum(axis=1), 1), np.nan)
        full = n_alive == rows.shape[1]
        for g in np.flatnonzero(some & ~full).tolist():
            e_mean[g] = float(err[rows[g][ok[g]]].mean())
        return list(zip(n_alive.tolist(), e_mean.tolist(), e_max.tolist(), spread.tolist(), min_sep.tolist(),
                        latency.tolist(), strict=True))

    def _group_stat(self, mem: np.ndarray, alive: np.ndarray, err: np.ndarray, speed: np.ndarray,
                    sep: np.ndarray) -> tuple[int, float, float, float, float, float]:
        """:meth:`_group_stats` of one group (``mem``: [N] its members)."""
        live = mem & alive
        n_alive = int(live.sum())
        e = err[live]
        v = speed[live]
        return (n_alive, float(e.mean()) if e.size else math.nan, float(e.max()) if e.size else math.nan,
                float(v.max() - v.min()) if v.size else math.nan, float(sep[live].min()) if n_alive else math.nan,
                float(np.nanmean(self.rtt_ms[mem])) if np.isfinite(self.rtt_ms[mem]).any() else math.nan)

    def startup_phase(self) -> str:
        """What the run waits for before t = 0, with how far it is (empty once the first frame has closed):
        vehicles identified, controllers heard and assigned, aircraft reporting GUIDED (ArduPlane mode 15),
        then frame 0 (the simulator holds it until every aircraft's controller has answered it)."""
        if self.closed >= 0:
            return ""
        first = ~self.late
        n = int(first.sum())
        groups = ~self.late_group
        n_g = int(groups.sum())
        heard = sum(1 for g in self.ctl_addr if groups[g])
        assigned = int((self.ctl_assigned & groups).sum())
        guided = int(((self._hb_mode == _PLANE_GUIDED) & first).sum())
        known = int((self.known & first).sum())
        silent = self.silent_aircraft()
        grace = self._t_start is not None and self._now - self._t_start >= min(ASSIGN_GRACE_S, self.bringup_timeout)
        if known < n and not (grace and known):
            return f"identifying vehicles: {known} / {n}; controllers heard {heard} / {n_g}"
        wait = ""
        if silent.size:  # the mission waits for them until they are heard or named (bringup_timeout)
            ids = ", ".join(str(i) for i in silent[:5].tolist()) + (", ..." if silent.size > 5 else "")
            left = max(0.0, self.bringup_timeout - (self._now - (self._now if self._t_start is None else self._t_start)))
            wait = f"; {silent.size} not heard yet (aircraft {ids}; named in {left:.0f} s)"
        if heard < n_g:
            return (f"starting controllers: {heard} / {n_g} heard (each loads its compiled kernels first; "
                    "the first run after an install compiles them)"
                    f"; {known} / {n} vehicles identified{wait}")
        if assigned == n_g and not self._started_ticks and self.ground_start:
            up = int(np.isfinite(self.up_wall[groups]).sum())
            return f"taking off: {up} / {n_g} groups airborne and up; {guided} / {n} aircraft in GUIDED{wait}"
        if assigned < n_g or not self._started_ticks:
            return (f"assigning blocks: {assigned} / {n_g} controllers assigned; {guided} / {n} aircraft in "
                    f"GUIDED{wait}")
        return f"bringing up: {guided} / {n} aircraft in GUIDED; waiting for frame 0 (every controller answering it)"

    def guided_count(self) -> int:
        """Aircraft whose last HEARTBEAT said GUIDED (the bring-up's progress)."""
        return int((self._hb_mode == _PLANE_GUIDED).sum())

    def snapshot(self, *, wall_time: float, realtime_factor: float, msgs_in_per_s: float, msgs_out_per_s: float,
                 loss: float, group_loss: np.ndarray | None = None, clock: str = "lockstep",
                 max_events: int = 50, notes: tuple[str, ...] = ()) -> SwarmSnapshot:
        """The dashboard's view of the swarm now (``notes``: the host's, e.g. an overload, for the header)."""
        return SwarmSnapshot(
            mission=self.m.name, method=self.m.method, clock=clock, sim_time=self.sim_time, t_end=self.m.time.t_end,
            wall_time=wall_time, realtime_factor=realtime_factor, msgs_in_per_s=msgs_in_per_s,
            msgs_out_per_s=msgs_out_per_s, loss=loss, groups=self.group_statuses(group_loss), pos=self.pos.copy(),
            group=self.group, state=self.state.copy(), obstacles=self.obstacles, area_a=self.m.area_a,
            area_b=self.m.area_b, events=tuple(self.events[-max_events:]), phase=self.startup_phase(), notes=notes)


def warm_up(planner_params: np.ndarray | None = None) -> None:
    """Compile (or load from the cache) the planner's kernel on a one-aircraft input (``planner_params``: packed
    by :func:`swarm.detour.pack_planner_params`, default the defaults'), the separation check's and the receive
    batch's (:mod:`gcs.station.rxbatch`) and the network walk of its other path
    (:func:`protocol.fastpath.scan_network_datagram`), so that no frame waits for them."""
    from protocol.fastpath import scan_network_datagram

    rxbatch.warm_up()
    scan_network_datagram(b"")
    if planner_params is None:
        from swarm.params import PlannerParams

        planner_params = pack_planner_params(PlannerParams())
    plan_detours(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1, dtype=np.bool_), np.zeros(1, dtype=np.bool_),
                 np.zeros(1, dtype=np.int64), np.zeros((1, 2)), np.zeros(2), np.zeros(2), np.zeros((0, 2)),
                 np.zeros(0), planner_params, np.zeros((1, N_PLAN_STATE)), np.zeros((1, 4)))
    nearest_distances(np.zeros((2, 2)))


def _min_distance(p: np.ndarray) -> float:
    """Smallest pairwise distance of points [M, 2] (m), M >= 2."""
    return float(nearest_distances(p).min())


def _nearest_distances(pos: np.ndarray, live: np.ndarray) -> np.ndarray:
    """[N] distance from each live aircraft to the nearest other live one (inf where none)."""
    return nearest_distances(pos, live)
