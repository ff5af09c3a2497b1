"""A group controller (sans-I/O): law (41) for one group's aircraft, fed by MAVLink, answering in MAVLink.

Theory of operation
-------------------
A :class:`GroupController` is what a companion computer of one group would run. It knows what such a
computer can know, and nothing else:

* from the ground station (the ``gcs`` link, dialect :mod:`protocol.dialects.fwswarm`): its members and
  their slots (FWSWARM_SLOT), the reference q^r (FWSWARM_ROUTE: the exact doubles it flies by, and the same
  route uploaded as a mission, MAV_MISSION_TYPE_MISSION, which it checks against them and serves to any
  ground station that lists it), the obstacles (an exclusion-circle fence uploaded through the mission
  protocol, MAV_MISSION_TYPE_FENCE), and per tick frame the planner's slot offset and the aircraft states
  the ground station concluded (FWSWARM_TICK, FWSWARM_NOTICE);
* from its members (the vehicle link, common dialect): their own position and velocity
  (LOCAL_POSITION_NED, float32 metres and m/s) and the traffic each of them hears (ADSB_VEHICLE: lat/lon
  degE7, heading in cdeg, speed in cm/s; the receiver's ADSB_LIST_RADIUS / ADSB_LIST_MAX bound the list).
  Those quantisations and limits are the observation model, not errors.

Per frame k (time_boot_ms ``ms``): a member's frame is complete when its LOCAL_POSITION_NED of frame k has
arrived (the simulator sends an aircraft's traffic before its time-carrying messages, so the ADSB reports
received since the member's previous position message are its traffic of frame k). The controller computes
frame k when every member it waits for is complete and, on a tick frame, the ground station's tick for k
has arrived (lockstep: that makes every message of the ground station take effect at a defined frame). It
then builds the *view* of the law kernel -- members first (in block order), then the traffic sorted by ICAO
address --, calls the same compiled kernel as the in-process engine (:func:`swarm.law.law41_kernel`, or
:func:`swarm.olfati.olfati_kernel`), converts u by (50) and sends each member a setpoint through its
adapter (:mod:`gcs.controller.adapters`), echoing ``ms`` so that the lockstep simulator knows the frame was answered.
Broken-down and lost members are answered too (a hold setpoint the autopilot ignores), so that they never
hold the simulator's clock.

Bring-up (per member, each step checked and retried): wait for its HEARTBEAT, ask AUTOPILOT_VERSION (the adapter
is chosen from it, unless the mission names one), set the streams on the controller's own link (the autopilot's
default streams off with REQUEST_DATA_STREAM MAV_DATA_STREAM_ALL at rate 0, then SET_MESSAGE_INTERVAL: the
position message and ADSB_VEHICLE at the control rate, VFR_HUD at 1 Hz for an airspeed adapter, the rest off),
switch to GUIDED, arm, and set GUID_SP_TIMEOUT where the autopilot has it. With the mission's ``mavlink.start:
ground`` (aircraft that start on the ground, as ArduPlane SITL instances do; :data:`BRINGUP_GROUND`) the steps
that work on the ground come first (heartbeat, version, intervals, GUID_SP_TIMEOUT, GUID_CRS_TAU, TKOFF_ALT read
back), then: arm, TAKEOFF (custom mode 13: ArduPlane takes off in it, not in GUIDED), wait until the member
reports at least :data:`CLIMB_SHARE` of TKOFF_ALT (the position stream's altitude: GLOBAL_POSITION_INT
relative_alt or -LOCAL_POSITION_NED z), then GUIDED. A member is *up* when its last step is done, and the
controller is *flying* (FWSWARM_CONTROLLER_FLYING) when every member is up: the ground station starts the
formation flight (tick 0) on that.

Retries: a step that is not answered is sent again after a wait that doubles with every unanswered send (0.5 s,
1 s, 2 s, ... up to :data:`STEP_TIMEOUT_MAX`), and an answered step starts the next one's wait at twice the time
its answer took (at least 0.5 s): retries are paced by the answers, as TCP's retransmission timer is. A fixed
0.5 s pace does not survive a busy autopilot: at 1 980 aircraft the simulator's receive queues held up to 200 MB,
most of it copies of requests it had not reached yet, every copy answered in turn (the AUTOPILOT_VERSION answers
came later than the optional step waited), and the further it fell behind the more copies came. An optional step
(AUTOPILOT_VERSION, parameter reads) is skipped :data:`_OPTIONAL_WAIT` s after its first send without an answer;
a refusal is an answer (the step is retried at the first pace).

Bring-up that names what is wrong (the mission's ``mavlink.bringup_timeout`` T, :meth:`GroupController.poll`): a
member that is not up T wall seconds after its first bring-up step is *failed*, with the reason of the step it
is stuck in -- "no heartbeat for 60 s", "arming refused: PreArm: ..." (the last STATUSTEXT it sent, quoted),
"take-off reached 31.0 m of 90 % TKOFF_ALT (90 m) in 60 s", ... -- reported to the ground station as a STATUSTEXT
"aircraft I: REASON" (MAVLink 2 chunks of 50 characters, id I + 1; repeated every few seconds while it lasts).
A failed member does not hold the controller: the controller is flying once every member is up or failed, and
flies those that are up. A failed member that still (or again) sends HEARTBEAT is brought up again from the
first step with a new deadline, and so is a member that was up and reports itself disarmed on the ground (its
autopilot restarted); when it is up it is reported ("aircraft I: up") and flown into its slot as soon as the
ground station's notice says it is OK again. A member the ground station never heard (FWSWARM_SLOT with system
id 0) is failed from the start; the station named it.

Real SITL (the mission's ``mavlink`` keys; ``docs/scale.md``): ``position: global`` -- members are placed from
GLOBAL_POSITION_INT (degE7, cm/s NED) on the mission's geodetic origin (FWSWARM_ROUTE's), which also ends a
member's frame, instead of LOCAL_POSITION_NED (a SITL instance's local frame is its own EKF origin);
``traffic: relay`` -- the ADSB_VEHICLE the ground station sends before a tick are the traffic of that tick
(positions of the frame before it, dead-reckoned to the frame computed), merged after the members' own
reports (an aircraft a member hears is taken from the member); ``timing: arrival`` (real time only) -- the
controller computes on its own frame clock at the control rate (its frame 0 is when tick 0 arrived: the
earliest arrival of any tick minus its effective time) with the latest report of every member, whatever its
``time_boot_ms``, and applies the newest tick that is due. The ArduPlane adapter commands airspeed: the speed
setpoint (a ground speed) is divided by each member's VFR_HUD groundspeed / airspeed (1 Hz; 1 within 0.2 %),
which is ArduPlane's EAS2TAS in still air.

Nothing here reads a clock or a socket: ``now`` (wall seconds, for retries and timeouts only) is an
argument, and the methods return ``(destination, message)`` pairs for the host (:mod:`gcs.controller.host`)
to encode and send. Destinations are ``"gcs"``, a peer address on the ground-station socket, or a member
index.

Receiving from the members: every frame passes :func:`protocol.rxfilter.sift_frames` first (its sequence number
counts for the member's link whatever its id; only :attr:`GroupController.wanted` is decoded).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from gcs.controller.adapters import ADAPTER_NAMES, Adapter, adapter_from_identity, make_adapter
from gcs.controller.commands import command_rows
from gcs.controller.params import ParamTable
from gcs.mission.schema import MAVLINK_MAX_GROUPS, Mission
from protocol import frames
from protocol.codec import Parser
from protocol.dialects import fwswarm as fwd
from protocol.fastpath import FastDecoder, Record, scan_network_datagram, scan_records, scan_traffic_datagram
from protocol.ftp import ftp_nak
from protocol.linkloss import LinkLoss
from protocol.mission_xfer import MissionReceiver, items_to_fence_circles, items_to_route
from protocol.rxfilter import SiftStats, sift_frames
from protocol.stream import crc_extra_table
from swarm.airframe import AirframeLimits, limits_array
from swarm.law import N_DIAG, law41_kernel, pack_law_params
from swarm.olfati import olfati_kernel, pack_olfati_params
from swarm.params import sigma_norm_scalar
from swarm.safety import (
    SAFETY_INFEASIBLE,
    SAFETY_MODIFIED,
    SAFETY_OUTCOMES,
    pack_safety_params,
    safety_resolve_s,
    safety_screen_many,
)
from swarm.structure import block_edges
from vehicle_sim.logfold import index_ranges

__all__ = ["GroupController", "Member", "CONTROLLER_COMPONENT", "VEHICLE_LINK_SYSID", "gcs_sysid_of_group", "warm_up",
           "BRINGUP", "BRINGUP_GROUND", "CLIMB_SHARE", "TKOFF_ALT_DEFAULT", "statustext_chunks"]

log = logging.getLogger(__name__)

CONTROLLER_COMPONENT = mav.MAV_COMP_ID_ONBOARD_COMPUTER
"""Component id of every group controller (191)."""
VEHICLE_LINK_SYSID = 250
"""System id a controller uses on its members' network."""

_GPI_ID = mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_LPN_ID = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ADSB_ID = mav.MAVLINK_MSG_ID_ADSB_VEHICLE
_VFR_ID = mav.MAVLINK_MSG_ID_VFR_HUD
_ACK_ID = mav.MAVLINK_MSG_ID_COMMAND_ACK
_STEP_TIMEOUT = 0.5
"""Wall s before an unanswered bring-up step is first re-sent; every re-send that goes unanswered doubles the wait,
up to :data:`STEP_TIMEOUT_MAX` (module docstring, "Retries")."""
STEP_TIMEOUT_MAX = 8.0
"""The longest wait (wall s) before a bring-up step is re-sent."""
_OPTIONAL_WAIT = 10.0
"""Wall s an optional step (:data:`_OPTIONAL_STEPS`) waits for its answer, from its first send, before it is skipped."""
_HEARTBEAT_PERIOD = 1.0  # wall s
_STATUS_PERIOD = 0.2  # wall s (before flying, and as a keep-alive)
_STATUS_SIM_PERIOD = 0.25  # simulated s between two status messages while flying


def gcs_sysid_of_group(group: int) -> int:
    """System id of group ``group``'s controller on the ground-station network (1..254; missions with more groups
    are refused before they start: :func:`gcs.mission.schema.mavlink_group_problem`)."""
    if not 0 <= group < MAVLINK_MAX_GROUPS:
        raise ValueError(f"group id {group} does not fit a MAVLink system id (0..253)")
    return group + 1


@dataclass
class Member:
    """One member aircraft as the controller knows it.

    Attributes:
        index: member index inside the block (row-major).
        aircraft: global index (events name aircraft by it).
        sysid: system id on its network; icao: 24-bit address.
        slot: [2] slot offset from q^r (m, ENU).
        heard: a HEARTBEAT has arrived; autopilot, mav_type: from it.
        vendor_id, product_id: from AUTOPILOT_VERSION (None until known).
        adapter: the command adapter (None until chosen).
        up: bring-up finished.
        step: index of the bring-up step in progress.
        frame_ms: time_boot_ms of the last LOCAL_POSITION_NED (-1: none yet).
        x, y, vx, vy: last position (m, ENU) and velocity (m/s, ENU).
        traffic_rx: ADSB reports received since the last position message.
        traffic: the traffic of the member's last complete frame.
        state: FWSWARM_AIRCRAFT_* as the ground station last said (effective now).
        system_status: MAV_STATE from the last HEARTBEAT.
        sent_at, tries: the last send of the bring-up step in progress (wall s) and the sends so far; wait: how
            long its answer is waited for before the next send (wall s); asked_at: the first send of the step since
            its last answer (NaN: not sent yet).
        silent: missed a frame deadline; not waited for until it reports again.
        gs_ratio: VFR_HUD groundspeed / airspeed (the ArduPlane adapter commands airspeed = v_sp / gs_ratio).
        seen_ms, stale: arrival timing: frame_ms at the last computed frame, frames computed since it changed.
        alt: altitude above home from the position stream (m, up; NaN until reported).
        tkoff_alt: the member's TKOFF_ALT (m; ArduPlane's default until it answers).
        up_wall: wall time the member came up (NaN before).
        bring_t0: wall time its bring-up (or its last new start) began; failed: why it did not come up within
            the mission's ``bringup_timeout`` ("" while it may); reported, report_at: what was last told to the
            ground station about it, and when (wall s).
        text: the last STATUSTEXT it sent (a pre-arm reason); refused: the last result other than ACCEPTED of a
            bring-up command (-1: none); armed, custom_mode: from its last HEARTBEAT.
        safety_logged: wall time of the last log line about the safety layer changing its command.
    """

    index: int
    aircraft: int
    sysid: int
    icao: int
    slot: tuple[float, float]
    heard: bool = False
    autopilot: int = -1
    mav_type: int = -1
    vendor_id: int | None = None
    product_id: int | None = None
    adapter: Adapter | None = None
    up: bool = False
    step: int = 0
    sent_at: float = -math.inf
    tries: int = 0
    wait: float = _STEP_TIMEOUT
    asked_at: float = math.nan
    param_ok: bool = False
    crs_tau: float = 0.5
    frame_ms: int = -1
    x: float = math.nan
    y: float = math.nan
    vx: float = 0.0
    vy: float = 0.0
    traffic_rx: list[tuple[int, int, int, int, int]] = field(default_factory=list)
    traffic: list[tuple[int, int, int, int, int]] = field(default_factory=list)
    state: int = fwd.FWSWARM_AIRCRAFT_OK
    system_status: int = 0
    silent: bool = False
    gs_ratio: float = 1.0
    seen_ms: int = -1
    stale: int = 0
    alt: float = math.nan
    tkoff_alt: float = 50.0
    up_wall: float = math.nan
    bring_t0: float = math.nan
    failed: str = ""
    reported: str = ""
    report_at: float = -math.inf
    text: str = ""
    refused: int = -1
    armed: bool = False
    custom_mode: int = -1
    safety_logged: float = -math.inf


BRINGUP = ("heartbeat", "version", "interval_pos", "interval_adsb", "interval_off", "mode", "arm", "param", "crs_tau")
"""Bring-up steps of an aircraft that is flying already (``mavlink.start: air``)."""
BRINGUP_GROUND = ("heartbeat", "version", "interval_pos", "interval_adsb", "interval_off", "param", "crs_tau",
                  "tkoff_alt", "arm", "takeoff", "climb", "mode")
"""Bring-up steps of an aircraft on the ground (``mavlink.start: ground``): arm, TAKEOFF, climb, then GUIDED."""
_OPTIONAL_STEPS = ("version", "param", "crs_tau", "interval_off", "tkoff_alt")
_NOT_REPLIES = ("heartbeat", "climb")
"""Steps done by what the member reports anyway (its HEARTBEAT, its altitude), not by a reply to a request."""
CLIMB_SHARE = 0.9
"""A member taking off is switched to GUIDED once it reports this share of its TKOFF_ALT."""
_SAFETY_LOG_PERIOD = 1.0
"""Wall seconds between two log lines about the safety layer changing one member's command."""
HOLD_PERIOD = 0.5
"""Wall seconds between the course-hold commands of a ground start before t = 0 (:meth:`GroupController._hold_course`)."""
HOLD_TAU = 8.0
"""Seconds over which the course hold asks to close its course error (ArduPlane's heading loop at 22 m/s: ~7 s)."""
TKOFF_ALT_DEFAULT = 50.0
"""ArduPlane's default TKOFF_ALT (m), used when a member does not answer the read of its own."""
PLANE_MODE_TAKEOFF = 13
PLANE_MODE_GUIDED = 15
_REPORT_PERIOD = 3.0  # wall s between repeats of a member's bring-up report to the ground station
_TEXT_CHUNK = 50  # characters of STATUSTEXT.text


def statustext_chunks(text: str, ident: int, severity: int) -> list[Any]:
    """``text`` as MAVLink 2 STATUSTEXT chunks of 50 characters (``id`` ``ident``, ``chunk_seq`` 0, 1, ...); the
    last chunk is shorter than 50 characters (an empty one when the text fills the last chunk)."""
    raw = text.encode("utf-8", "replace")
    parts = [raw[k:k + _TEXT_CHUNK] for k in range(0, len(raw), _TEXT_CHUNK)] or [b""]
    if len(parts[-1]) == _TEXT_CHUNK:
        parts.append(b"")
    return [mav.MAVLink_statustext_message(severity, part, ident & 0xFFFF, k & 0xFF) for k, part in enumerate(parts)]


class GroupController:
    """The controller of group ``group``.

    Args:
        group: group id.
        mission: the mission (gains, limits, control rate, method; a companion computer's configuration).
        rate: control rate (Hz) = the simulator's telemetry frame rate.
        lockstep: wait for every member's frame and the ground station's tick before computing (True), or
            compute on every new frame with what has arrived (False, real time).
        frame_timeout: wall seconds a frame may wait for missing members or the tick before it is computed
            with what is there (and counted late).
        tick_every: frames between two ground-station ticks (the ground station's setting).
        adapter: adapter name from :data:`gcs.controller.adapters.ADAPTER_NAMES` or "auto".
    """

    def __init__(self, group: int, mission: Mission, *, rate: float, lockstep: bool = True,
                 frame_timeout: float = 2.0, tick_every: int = 1, adapter: str = "auto") -> None:
        if adapter != "auto" and adapter not in ADAPTER_NAMES:
            raise ValueError(f"adapter {adapter!r} is not 'auto' or one of {sorted(ADAPTER_NAMES)}")
        self.group = group
        self.mission = mission
        self.rate = rate
        self.lockstep = lockstep
        self.frame_timeout = frame_timeout
        self.tick_every = max(1, tick_every)
        self._end_frame = int(round(mission.time.t_end * rate))  # the ground station's last frame
        self.adapter_choice = adapter
        self.ground_start = mission.mavlink_start == "ground"
        self.steps = BRINGUP_GROUND if self.ground_start else BRINGUP
        """The bring-up steps of every member (:data:`BRINGUP` or :data:`BRINGUP_GROUND`)."""
        self.bringup_timeout = float(mission.mavlink_bringup_timeout)
        """Wall seconds a member may take to come up before it is failed (``mavlink.bringup_timeout``)."""
        self._flown = False  # flying was reached once: members brought up again later do not hold the group
        self._up_logged = False  # the group's one "members up" line was written (_log_group_up)
        self.sysid = gcs_sysid_of_group(group)
        self.params = ParamTable(mission)
        self._prm_version = -1
        self._law_prm = pack_law_params(mission.law)
        self._os_prm = pack_olfati_params(mission.baseline)
        self._safety_prm = pack_safety_params(mission.safety, mission.metrics.r_uav)
        self._lim = limits_array(mission.airframe)
        self._lim2 = self._lim.reshape(1, -1)  # the same row for every member (safety_screen_many)
        self._cands: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        """(members, view size) -> :func:`_all_candidates` (read-only arrays; the view size follows the traffic)."""
        self._no_speed = np.zeros(0)  # command_rows' speeds when the safety layer is off (not read)
        self.safety_outcomes = [0] * len(SAFETY_OUTCOMES)
        """Member control steps of the safety layer by outcome (:data:`swarm.safety.SAFETY_OUTCOMES`)."""
        self.members: list[Member | None] = []
        self._mlist: list[Member] | None = None  # the members assigned so far (cache of _members())
        self._assigned = False  # latched: every condition of assigned only becomes true
        self.member_link = LinkLoss(0)
        """Sequence-gap loss on each member's link to this controller (index: member)."""
        self.member_counts: dict[tuple[int, int, int], int] = {}
        """(sysid, compid, message id) -> frames received from the members (every frame, decoded or not)."""
        self.sift = SiftStats()
        """The members' links' receive sieve (frames, kept, dropped unread)."""
        self._crc_extra = crc_extra_table()
        self._seqs: list[int] = []
        self._decoder = FastDecoder()
        """Decodes a frame of :func:`protocol.fastpath.scan_records` that :meth:`_take_records` hands on as a message
        (the hot messages, as the host's parser decodes them)."""
        self.n_members = 0
        self.block_shape = (0, 0)
        self.route: tuple[int, float, float, float, float] | None = None
        self.origin: frames.MissionOrigin | None = None
        self.fence = MissionReceiver(self.sysid, CONTROLLER_COMPONENT)
        self.obstacles = np.zeros((0, 3))
        self._fence_version = 0
        self._route_version = 0
        self.route_mismatch = ""
        """Why the uploaded route mission disagrees with FWSWARM_ROUTE ("" when it agrees or is not checked)."""
        self.offset = np.zeros(4)
        self._ticks: dict[int, Any] = {}
        self._notices: dict[int, Any] = {}
        self._notice_seqs: set[int] = set()
        self._icao_state: dict[int, int] = {}
        self.last_ms = -1
        self._last_hold = -math.inf
        self._frame_wait_start: float | None = None
        self._last_hb = -math.inf
        self._last_status = -math.inf
        self.frames = 0
        self.late_frames = 0
        self.compute_us = 0
        self.compute_us_max = 0
        self.rejected = 0
        self.n_traffic = 0
        self.n_controlled = 0
        self._mem_lists: tuple[np.ndarray, ...] | None = None
        self._hold_ms = -1
        # real SITL (module docstring)
        self.position_global = mission.mavlink_position == "global"
        self.wanted = frozenset({mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                 mav.MAVLINK_MSG_ID_COMMAND_ACK, mav.MAVLINK_MSG_ID_PARAM_VALUE,
                                 mav.MAVLINK_MSG_ID_ADSB_VEHICLE, mav.MAVLINK_MSG_ID_VFR_HUD, self._position_ids()[0],
                                 mav.MAVLINK_MSG_ID_STATUSTEXT})
        """Message ids decoded from the members (STATUSTEXT: a refused arming's pre-arm reason, quoted when the
        bring-up names it); every other frame is counted and dropped unread."""
        self.arrival = mission.mavlink_timing == "arrival" and not lockstep
        self._epoch: float | None = None  # arrival timing: wall time of frame 0
        self._relay_rx: list[tuple[int, int, int, int, int]] = []
        self._tick_relay: dict[int, list[tuple[int, int, int, int, int]]] = {}
        self.relay: list[tuple[int, int, int, int, int]] = []
        """Traffic the ground station relayed with the tick in effect (ICAO, lat, lon, cdeg, cm/s rows)."""
        self.relay_ms = 0
        """time_boot_ms of the positions in :attr:`relay`."""

    # ------------------------------------------------------------------ state
    @property
    def assigned(self) -> bool:
        """Every member's slot, the route (FWSWARM_ROUTE and its mission) and the fence are known."""
        if not self._assigned:
            self._assigned = (self.n_members > 0 and all(m is not None for m in self.members)
                              and self.route is not None and self._fence_version > 0 and self._route_version > 0)
        return self._assigned

    @property
    def flying(self) -> bool:
        """Assigned and every member brought up or failed (module docstring), or that was so once (a member
        brought up again later flies in when it is up)."""
        if not self._flown:
            self._flown = self.assigned and all(m is not None and (m.up or m.failed) for m in self.members)
        return self._flown

    def state(self) -> int:
        """FWSWARM_CONTROLLER_STATE."""
        if not self.assigned:
            return fwd.FWSWARM_CONTROLLER_WAITING
        if not self.flying:
            return fwd.FWSWARM_CONTROLLER_BRINGUP
        if self.late_frames or any(m is not None and m.silent for m in self.members):
            return fwd.FWSWARM_CONTROLLER_DEGRADED
        return fwd.FWSWARM_CONTROLLER_FLYING

    def _members(self) -> list[Member]:
        """The members assigned so far, in block order (a list kept until the next FWSWARM_SLOT changes one)."""
        if self._mlist is None:
            self._mlist = [m for m in self.members if m is not None]
        return self._mlist

    # ------------------------------------------------------------------ ground-station link
    def on_gcs_message(self, msg: Any, peer: Hashable, now: float) -> list[tuple[Any, Any]]:
        """Handle a message received on the ground-station socket from ``peer``; returns replies."""
        name = msg.get_type()
        log.debug("group %d: %s from %s", self.group, name, peer)
        out: list[tuple[Any, Any]] = []
        if name == "FWSWARM_SLOT":
            if int(msg.target_system) == self.sysid and int(msg.group_id) == self.group:
                self._on_slot(msg)
        elif name == "FWSWARM_ROUTE":
            if int(msg.target_system) == self.sysid:
                route = (int(msg.t0_ms), float(msg.q0_x), float(msg.q0_y), float(msg.v_x), float(msg.v_y))
                if route != self.route:
                    self.route = route
                    self.origin = frames.MissionOrigin(float(msg.origin_lat), float(msg.origin_lon),
                                                       float(msg.origin_alt))
                    self._check_route()
        elif name == "FWSWARM_TICK":
            eff = int(msg.effective_ms)
            if int(msg.target_system) == self.sysid:
                if self.arrival and (self._epoch is None or now - eff / 1000.0 < self._epoch):
                    self._epoch = now - eff / 1000.0
                if self._relay_rx or eff not in self._tick_relay:  # a repeated tick keeps its traffic
                    self._tick_relay[eff], self._relay_rx = self._relay_rx, []
                if eff > self.last_ms or self.arrival:
                    self._ticks[eff] = msg
        elif name == "ADSB_VEHICLE":  # the ground station's traffic relay: belongs to the next tick
            self._relay_rx.append((int(msg.ICAO_address), int(msg.lat), int(msg.lon), int(msg.heading),
                                   int(msg.hor_velocity)))
        elif name == "FWSWARM_NOTICE":
            if int(msg.target_system) == self.sysid and int(msg.seq) not in self._notice_seqs:
                self._notices[int(msg.seq)] = msg
                self._notice_seqs.add(int(msg.seq))
        elif name.startswith("MISSION_"):
            if name in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):  # a download (e.g. MAVProxy's wp list)
                replies = self.fence.item_for(msg)
            else:
                replies = self.fence.handle(msg, now)
            out += [(peer, r) for r in replies]
            v = self.fence.version.get(mav.MAV_MISSION_TYPE_FENCE, 0)
            if v != self._fence_version:
                self._fence_version = v
                self.obstacles = items_to_fence_circles(self.fence.lists.get(mav.MAV_MISSION_TYPE_FENCE, []))
            v = self.fence.version.get(mav.MAV_MISSION_TYPE_MISSION, 0)
            if v != self._route_version:
                self._route_version = v
                self._check_route()
        elif name.startswith("PARAM_"):
            out += [(peer, r) for r in self.params.handle(msg, self.sysid, CONTROLLER_COMPONENT)]
        elif name == "TIMESYNC" and int(msg.tc1) == 0:  # a latency probe: answer with our clock (ns)
            out.append((peer, mav.MAVLink_timesync_message(int(now * 1e9), int(msg.ts1))))
        elif name == "FILE_TRANSFER_PROTOCOL" and int(msg.target_system) in (0, self.sysid):
            out.append((peer, ftp_nak(msg)))
        return out

    def _check_route(self) -> None:
        """Compare the uploaded route mission with FWSWARM_ROUTE (once both are here): its first waypoint is
        q^r(0) or, after a ground start's shift (the reference starts further along its line), a point of q^r's
        line, its last that plus p^r t_end (within the ~1 cm of degE7), its speed |p^r| (float32). The controller
        flies by FWSWARM_ROUTE's doubles; a disagreement is a configuration error, logged and reported."""
        if self.route is None or self.origin is None or self._route_version == 0:
            return
        got = items_to_route(self.fence.lists.get(mav.MAV_MISSION_TYPE_MISSION, []), self.origin)
        t0_ms, q0x, q0y, vx, vy = self.route
        t_end = self.mission.time.t_end
        speed = math.hypot(vx, vy)
        want_a = (q0x - vx * t0_ms / 1000.0, q0y - vy * t0_ms / 1000.0)
        if got is not None and speed > 0.0:  # a ground start's reference starts further along the same line
            s = ((want_a[0] - got.start[0]) * vx + (want_a[1] - got.start[1]) * vy) / (speed * speed)
            want_a = (want_a[0] - vx * s, want_a[1] - vy * s)
        want_b = (want_a[0] + vx * t_end, want_a[1] + vy * t_end)
        why = ""
        if got is None:
            why = "the route mission has no two waypoints and a speed"
        elif math.dist(got.start, want_a) > 0.05 or math.dist(got.end, want_b) > 0.05:
            why = (f"the route mission's waypoints {got.start} .. {got.end} are not q^r(0) {want_a} .. q^r(t_end) "
                   f"{want_b}")
        elif abs(got.speed - speed) > 1e-6 * max(1.0, speed):
            why = f"the route mission's speed {got.speed} m/s is not |p^r| = {speed} m/s"
        if why and why != self.route_mismatch:
            log.error("group %d: %s; flying by FWSWARM_ROUTE", self.group, why)
        self.route_mismatch = why

    def _on_slot(self, msg: Any) -> None:
        n = int(msg.n_members)
        if n != self.n_members:
            self.n_members = n
            self.members = [None] * n
            self._mlist, self._assigned = None, False
            self.member_link = LinkLoss(n)
            self.block_shape = (int(msg.block_rows), int(msg.block_cols))
            self._mem_lists = None
        k = int(msg.member)
        if not 0 <= k < n:
            log.warning("group %d: FWSWARM_SLOT member %d outside 0..%d ignored", self.group, k, n - 1)
            return
        old = self.members[k]
        slot = (float(msg.slot_x), float(msg.slot_y))
        if old is not None and old.icao == int(msg.icao) and old.slot == slot and old.sysid == int(msg.sysid):
            return
        self.members[k] = Member(index=k, aircraft=int(msg.aircraft), sysid=int(msg.sysid), icao=int(msg.icao),
                                 slot=slot)
        self._mem_lists = None
        self._mlist = None

    # ------------------------------------------------------------------ vehicle link
    def on_vehicle_message(self, k: int, msg: Any, now: float) -> list[tuple[Any, Any]]:
        """Handle a message from member ``k``'s link; returns replies (``(k, msg)`` pairs)."""
        if not 0 <= k < len(self.members):
            return []
        m = self.members[k]
        if m is None or msg.get_srcSystem() != m.sysid or msg.get_srcComponent() != 1:
            return []
        name = msg.get_type()
        if name == "GLOBAL_POSITION_INT" and self.position_global:
            self._take_global(m, int(msg.time_boot_ms), int(msg.lat), int(msg.lon), float(msg.vx), float(msg.vy),
                              float(msg.relative_alt))
            return []
        if name == "VFR_HUD":
            _take_speeds(m, float(msg.airspeed), float(msg.groundspeed))
            return []
        if name == "LOCAL_POSITION_NED" and self.position_global:
            return []
        if name == "LOCAL_POSITION_NED":
            _take_position(m, int(msg.time_boot_ms), float(msg.y), float(msg.x), float(msg.vy), float(msg.vx),
                           -float(msg.z))
            return []
        if name == "ADSB_VEHICLE":
            m.traffic_rx.append((int(msg.ICAO_address), int(msg.lat), int(msg.lon), int(msg.heading),
                                 int(msg.hor_velocity)))
            return []
        if name == "HEARTBEAT":
            m.heard = True
            m.autopilot, m.mav_type = int(msg.autopilot), int(msg.type)
            m.system_status = int(msg.system_status)
            m.armed = bool(int(msg.base_mode) & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            m.custom_mode = int(msg.custom_mode)
            if m.failed and now - m.bring_t0 >= min(self.bringup_timeout, 5.0):
                self._restart(m, now, f"heard again after: {m.failed}")
            elif m.up and self.ground_start and not m.armed and m.alt < 0.5 * CLIMB_SHARE * m.tkoff_alt:
                self._restart(m, now, "up before, now disarmed on the ground (its autopilot restarted?)")
        elif name == "STATUSTEXT":
            text = bytes(msg.text, "latin-1") if isinstance(msg.text, str) else bytes(msg.text)
            m.text = text.rstrip(b"\x00").decode("utf-8", "replace").strip()
            return []
        elif name == "AUTOPILOT_VERSION":
            m.vendor_id, m.product_id = int(msg.vendor_id), int(msg.product_id)
        elif name == "COMMAND_ACK" and m.up and int(msg.result) not in (mav.MAV_RESULT_ACCEPTED,
                                                                          mav.MAV_RESULT_IN_PROGRESS):
            self.rejected += 1
        return self._bringup(m, now, reply=msg)

    def on_member_data(self, k: int, data: bytes, parser: Parser, now: float) -> tuple[int, list[tuple[Any, Any]]]:
        """Whole MAVLink frames received from member ``k``'s link: the per-frame telemetry through the fast
        path (:func:`protocol.fastpath.scan_traffic_datagram`, no message objects), anything else through
        ``parser`` and :meth:`on_vehicle_message`.

        Returns:
            ``(frames, replies)``: MAVLink frames received (decoded or not) and the replies (``(k, msg)`` pairs) in
            order.
        """
        seqs = self._seqs
        seqs.clear()
        data = sift_frames(data, self.wanted, seqs, self.member_counts, self.sift, self._crc_extra)
        m = self.members[k] if 0 <= k < len(self.members) else None
        if m is not None:  # every frame with a valid header counts for the link, decoded or not
            self.member_link.note_frames(k, seqs, m.sysid)
        if not data:
            return len(seqs), []
        traffic, positions, rest = scan_traffic_datagram(data)
        if not rest:
            self.on_member_traffic(k, traffic, positions)
            return len(seqs), []
        out: list[tuple[Any, Any]] = []
        runs = scan_records(data)
        if runs is not None:  # the ArduPlane profile's telemetry and COMMAND_ACKs: no message objects
            for sysid, records, _, _ in runs:
                out += self._take_records(k, sysid, data, records, now)
            return len(seqs), out
        for msg in parser.feed(data):
            out += self.on_vehicle_message(k, msg, now)
        return len(seqs), out

    def on_network_frames(self, by_sysid: dict[int, int], data: bytes, now: float
                          ) -> tuple[int, list[tuple[Any, Any]]] | None:
        """A datagram from an address several members share (``by_sysid``: system id -> member) that
        :meth:`on_network_data` did not take, if it holds nothing but the messages of
        :func:`protocol.fastpath.scan_records` (ArduPlane's telemetry with ``position: global``, VFR_HUD, HEARTBEAT,
        COMMAND_ACK): counted, sifted, noted per member's link and handled as splitting it by source and handing
        each run to :meth:`on_member_data` would, in order (:meth:`_take_records`). Returns ``(frames, replies)``
        as :meth:`on_member_data`, or None: the caller splits the datagram and hands each run to
        :meth:`on_member_data`."""
        runs = scan_records(data)
        if runs is None:
            return None
        taken = 0
        out: list[tuple[Any, Any]] = []
        wanted = self.wanted
        for sysid, records, seqs, run_counts in runs:
            k = by_sysid.get(sysid)
            if k is None:
                continue
            kept = [r for r in records if r[0] in wanted]
            taken += self._note_run(k, seqs, run_counts, len(kept))
            if not kept:
                continue
            if all(r[0] == _ADSB_ID or r[0] == _LPN_ID for r in kept):  # on_member_data's scan_traffic_datagram
                self.on_member_traffic(k, [r[5] for r in kept if r[0] == _ADSB_ID],
                                       [(sysid, r[1], r[5]) for r in kept if r[0] == _LPN_ID])
                continue
            out += self._take_records(k, sysid, data, kept, now)
        return taken, out

    def _take_records(self, k: int, sysid: int, data: bytes, records: list[Record], now: float
                      ) -> list[tuple[Any, Any]]:
        """:meth:`on_vehicle_message` of each of ``records`` (frames of ``data`` from system ``sysid``, sifted and
        wanted), in order, for member ``k``: GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ADSB_VEHICLE, VFR_HUD and a
        COMMAND_ACK that no bring-up step waits for are applied from their values, as that method applies them;
        anything else (HEARTBEAT, an ACK during a bring-up) is decoded as the host's parser would and handed to
        it. Returns the replies."""
        out: list[tuple[Any, Any]] = []
        if not 0 <= k < len(self.members):
            return out
        m = self.members[k]
        if m is None or sysid != m.sysid:
            return out
        glob = self.position_global
        for msgid, compid, seq, start, plen, v in records:
            if compid != 1:
                continue
            if msgid == _GPI_ID and glob:  # (time_boot_ms, lat, lon, alt, relative_alt, vx, vy, vz, hdg)
                self._take_global(m, int(v[0]), int(v[1]), int(v[2]), float(v[5]), float(v[6]), float(v[4]))
                continue
            if msgid == _VFR_ID:  # (airspeed, groundspeed, ...)
                _take_speeds(m, float(v[0]), float(v[1]))
                continue
            if msgid == _LPN_ID:  # (time_boot_ms, x, y, z, vx, vy, vz), NED
                if not glob:
                    _take_position(m, int(v[0]), float(v[2]), float(v[1]), float(v[5]), float(v[4]), -float(v[3]))
                continue
            if msgid == _ADSB_ID:
                m.traffic_rx.append(v)
                continue
            if msgid == _ACK_ID and (m.failed or (m.up and not math.isnan(m.bring_t0))):  # _bringup does nothing
                if m.up and int(v[1]) not in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS):
                    self.rejected += 1
                continue
            msg = self._decoder.decode_verified(data, start, plen, msgid, sysid, compid, seq)
            out += self.on_vehicle_message(k, msg, now)
        return out

    def on_network_data(self, by_sysid: dict[int, int], data: bytes) -> int | None:
        """A datagram from an address several members share (``by_sysid``: system id -> member) that holds only
        the per-frame telemetry (:func:`protocol.fastpath.scan_network_datagram`): counted, noted per member's link
        and applied as :meth:`on_member_data` does for each sender's run, in one walk. Returns the frames taken
        (the runs of system ids that are no member's are dropped, as the split does), or None: the datagram holds
        something else, and the caller splits it and hands each run to :meth:`on_member_data`."""
        if self.position_global:  # LOCAL_POSITION_NED is not wanted then: the sieve drops it
            return None
        runs = scan_network_datagram(data)
        if runs is None:
            return None
        taken = 0
        for sysid, traffic, positions, seqs, run_counts in runs:
            k = by_sysid.get(sysid)
            if k is None:
                continue
            taken += self._note_run(k, seqs, run_counts, len(seqs))
            self.on_member_traffic(k, traffic, positions)
        return taken

    def _note_run(self, k: int, seqs: list[int], run_counts: dict[tuple[int, int, int], int], kept: int) -> int:
        """Account for one sender's run of a shared datagram, as :func:`protocol.rxfilter.sift_frames` and the
        link's count would for the run handed to :meth:`on_member_data`: its frames per ``(sysid, compid, msgid)``,
        the sieve's ``kept`` of its frames, its sequence numbers on member ``k``'s link. Returns its frames."""
        counts = self.member_counts
        for key, c in run_counts.items():
            counts[key] = counts.get(key, 0) + c
        n = len(seqs)
        self.sift.frames += n
        self.sift.kept += kept
        self.sift.dropped += n - kept
        m = self.members[k] if 0 <= k < len(self.members) else None
        if m is not None:
            self.member_link.note_frames(k, seqs, m.sysid)
        return n

    def _take_global(self, m: Member, ms: int, lat_e7: int, lon_e7: int, vn_cms: float, ve_cms: float,
                     rel_alt_mm: float) -> None:
        """Member ``m``'s GLOBAL_POSITION_INT of frame ``ms`` (its position from the mission's origin, in ENU):
        as :func:`_take_position`, but not before the origin is known."""
        if ms > m.frame_ms and self.origin is not None:
            e, n = frames.latlon_e7_to_enu(lat_e7, lon_e7, self.origin).reshape(2)
            _take_position(m, ms, float(e), float(n), ve_cms / 100.0, vn_cms / 100.0, rel_alt_mm / 1000.0)
        else:
            m.traffic_rx = []

    def on_member_traffic(self, k: int, traffic: list[tuple[int, int, int, int, int]],
                          positions: list[tuple[int, int, tuple[float, ...]]]) -> None:
        """The fast path of :meth:`on_vehicle_message` for a datagram of member ``k`` that held only
        ADSB_VEHICLE and LOCAL_POSITION_NED (:func:`protocol.fastpath.scan_traffic_datagram`), in order:
        the traffic rows came before the position messages in the datagram."""
        if not 0 <= k < len(self.members):
            return
        m = self.members[k]
        if m is None:
            return
        m.traffic_rx.extend(traffic)
        if self.position_global:  # LOCAL_POSITION_NED is not this member's position
            return
        for sysid, compid, (ms_f, x, y, z, vx, vy, _vz) in positions:
            if sysid == m.sysid and compid == 1:
                _take_position(m, int(ms_f), float(y), float(x), float(vy), float(vx), -float(z))

    # ------------------------------------------------------------------ bring-up
    def _bringup(self, m: Member, now: float, reply: Any = None) -> list[tuple[Any, Any]]:
        """Advance member ``m``'s bring-up with ``reply`` (or on a timer); returns messages to send."""
        out: list[tuple[Any, Any]] = []
        steps = self.steps
        if m.failed:
            return out
        if math.isnan(m.bring_t0):
            m.bring_t0 = now
            if m.sysid == 0:  # the ground station never heard it and named it; nothing to bring up here
                m.failed = m.reported = "not heard by the ground station"
                return out
        while not m.up:
            step = steps[m.step]
            if now - m.bring_t0 >= self.bringup_timeout:
                m.failed = self._why_not_up(m, step)
                log.error("group %d: aircraft %d not up: %s", self.group, m.aircraft, m.failed)
                _ = self.flying  # latch: the others fly now, whatever this one does next
                self._log_group_up(now)
                break
            if step == "climb":  # no command: done when the member reports the altitude
                done = m.alt >= CLIMB_SHARE * m.tkoff_alt
                if done:
                    log.info("group %d: member %d (aircraft %d) at %.1f m of TKOFF_ALT %.0f m: switching to GUIDED",
                             self.group, m.index, m.aircraft, m.alt, m.tkoff_alt)
            else:
                done = reply is not None and self._step_done(m, step, reply)
            if done:
                reply = None
                if self._next_step(m, len(steps), now):
                    break
                log.debug("group %d: member %d: %s done", self.group, m.index, step)
                continue
            if m.tries and step in _OPTIONAL_STEPS and now - m.asked_at >= _OPTIONAL_WAIT:
                # optional steps: the autopilot does not answer them
                log.info("group %d: member %d did not answer %s in %.1f s (%d sends); going on", self.group, m.index,
                         step, now - m.asked_at, m.tries)
                m.asked_at = math.nan  # no round trip measured: the next step starts at the wait reached
                if self._next_step(m, len(steps), now):
                    break
                continue
            if now - m.sent_at < m.wait:
                break
            if math.isnan(m.asked_at):
                m.asked_at = now
            elif m.tries and m.sent_at >= m.asked_at:  # the last send went unanswered: wait twice as long
                m.wait = min(2.0 * m.wait, STEP_TIMEOUT_MAX)
            m.tries += 1
            m.sent_at = now
            out += [(m.index, x) for x in self._step_messages(m, step)]
            break
        return out

    def _why_not_up(self, m: Member, step: str) -> str:
        """Why member ``m`` is not up after ``bringup_timeout`` in bring-up step ``step`` (one line)."""
        t = f"{self.bringup_timeout:g} s"
        said = f": {m.text}" if m.text else (f" (result {m.refused})" if m.refused >= 0 else " (no answer)")
        if step == "heartbeat" or not m.heard:
            return f"no heartbeat for {t}"
        if step == "arm":
            return f"arming refused{said}"
        if step == "takeoff":
            return f"TAKEOFF mode refused{said}"
        if step == "climb":
            alt = f"{m.alt:.1f} m" if math.isfinite(m.alt) else "no altitude"
            return (f"take-off reached {alt} of {CLIMB_SHARE * 100:.0f} % TKOFF_ALT ({CLIMB_SHARE * m.tkoff_alt:.0f} m) "
                    f"in {t}")
        if step == "mode":
            return f"GUIDED refused{said}"
        return f"no answer to bring-up step {step} in {t}"

    def _restart(self, m: Member, now: float, why: str) -> None:
        """Bring member ``m`` up again from the first step, with a new deadline."""
        log.info("group %d: aircraft %d: bringing it up again (%s)", self.group, m.aircraft, why)
        if m.up:
            m.reported = "restarted"  # so that "up" is reported when it is up again
        m.up, m.failed, m.step, m.tries, m.sent_at, m.refused = False, "", 0, 0, -math.inf, -1
        m.wait, m.asked_at = _STEP_TIMEOUT, math.nan
        m.bring_t0 = now
        m.up_wall = math.nan

    def bringup_reports(self, now: float) -> list[Any]:
        """STATUSTEXT chunks for the ground station about members that failed or came up again (module
        docstring), each repeated every few seconds while it is the news."""
        out: list[Any] = []
        for m in self._members():
            news = m.failed or ("up" if m.up and m.reported else "")
            if not news or (news == m.reported and now - m.report_at < _REPORT_PERIOD) or m.sysid == 0:
                continue
            if news == "up" and m.reported == "up" and now - m.up_wall > 4 * _REPORT_PERIOD:
                continue  # told often enough
            m.report_at = now
            m.reported = news
            sev = mav.MAV_SEVERITY_ERROR if m.failed else mav.MAV_SEVERITY_NOTICE
            out += statustext_chunks(f"aircraft {m.aircraft}: {news}", m.aircraft + 1, sev)
        return out

    def _member_up(self, m: Member, now: float) -> None:
        if m.adapter is None:  # AUTOPILOT_VERSION never came (an optional step): never left without commands
            mate = next((o for o in self._members() if o is not m and o.adapter is not None and o.vendor_id is not None
                         and (o.autopilot, o.mav_type) == (m.autopilot, m.mav_type)), None)
            if mate is not None and self.adapter_choice == "auto":  # a group-mate of the same HEARTBEAT told more
                m.adapter = make_adapter(mate.adapter.name)  # type: ignore[union-attr]
                how = f"group-mate {mate.index}'s, the same HEARTBEAT identity"
            else:
                self._choose_adapter(m)
                how = "from its HEARTBEAT alone"
            log.info("group %d: member %d (aircraft %d): no AUTOPILOT_VERSION; adapter %s (%s)", self.group, m.index,
                     m.aircraft, m.adapter.name if m.adapter else "?", how)
        m.up = True
        m.up_wall = now
        again = m.reported == "restarted"  # brought up again: one line of its own; the first time, one for the group
        (log.info if again else log.debug)("group %d: member %d (aircraft %d) up%s, adapter %s", self.group, m.index,
                                           m.aircraft, " again" if again else "", m.adapter.name if m.adapter else "?")
        self._log_group_up(now)
        if m.reported and m.reported != "up":
            m.report_at = -math.inf  # tell the ground station now

    def _log_group_up(self, now: float) -> None:
        """Once, when every member is up or failed: one line for the group ("group 3: 9 of 9 members up (aircraft
        27-35), adapter arduplane, 2.1 s after the first bring-up step"), instead of one per member."""
        if self._up_logged or not self.flying:  # (flying: assigned, and every member up or failed)
            return
        self._up_logged = True
        ms = self._members()
        ups = [m for m in ms if m.up]
        names = sorted({m.adapter.name for m in ups if m.adapter is not None})
        t0 = min((m.bring_t0 for m in ms if math.isfinite(m.bring_t0)), default=now)
        failed = [m.aircraft for m in ms if m.failed]
        log.info("group %d: %d of %d members up (aircraft %s)%s, adapter %s, %.1f s after the first bring-up step%s",
                 self.group, len(ups), self.n_members, index_ranges(m.aircraft for m in ups) or "none",
                 " and airborne" if self.ground_start else "", "/".join(names) or "?", now - t0,
                 f"; not up: aircraft {index_ranges(failed)}" if failed else "")

    def _choose_adapter(self, m: Member) -> None:
        name = self.adapter_choice
        if name == "auto":
            name = adapter_from_identity(m.autopilot, m.mav_type, m.vendor_id, m.product_id)
        m.adapter = make_adapter(name)

    def _step_messages(self, m: Member, step: str) -> list[Any]:
        ts, tc = m.sysid, 1
        conf = min(m.tries - 1, 255)
        if step == "heartbeat":
            return [self._heartbeat()]
        if step == "version":
            return [mav.MAVLink_command_long_message(ts, tc, mav.MAV_CMD_REQUEST_MESSAGE, conf,
                                                     mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)]
        pos, other = self._position_ids()
        if step in ("interval_pos", "interval_adsb"):
            msgid = pos if step == "interval_pos" else mav.MAVLINK_MSG_ID_ADSB_VEHICLE
            out: list[Any] = []
            if step == "interval_pos":  # the default streams off first: on ArduPilot this resets every interval
                out.append(mav.MAVLink_request_data_stream_message(ts, tc, mav.MAV_DATA_STREAM_ALL, 0, 0))
            return out + [mav.MAVLink_command_long_message(ts, tc, mav.MAV_CMD_SET_MESSAGE_INTERVAL, conf, msgid,
                                                           1e6 / self.rate, 0, 0, 0, 0, 0)]
        if step == "interval_off":  # VFR_HUD at 1 Hz for an airspeed adapter (its groundspeed / airspeed)
            hud = 1e6 if m.adapter is not None and m.adapter.name == "arduplane" else -1.0
            return [mav.MAVLink_command_long_message(ts, tc, mav.MAV_CMD_SET_MESSAGE_INTERVAL, conf, msgid, interval,
                                                     0, 0, 0, 0, 0)
                    for msgid, interval in ((other, -1.0), (mav.MAVLINK_MSG_ID_ATTITUDE, -1.0),
                                            (mav.MAVLINK_MSG_ID_VFR_HUD, hud))]
        if step in ("mode", "takeoff"):
            custom = PLANE_MODE_GUIDED if step == "mode" else PLANE_MODE_TAKEOFF
            return [mav.MAVLink_command_long_message(ts, tc, mav.MAV_CMD_DO_SET_MODE, conf,
                                                     mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom, 0, 0, 0, 0, 0)]
        if step == "climb":
            return []
        if step == "arm":
            return [mav.MAVLink_command_long_message(ts, tc, mav.MAV_CMD_COMPONENT_ARM_DISARM, conf, 1, 0, 0, 0, 0,
                                                     0, 0)]
        if step == "param":
            return [mav.MAVLink_param_set_message(ts, tc, b"GUID_SP_TIMEOUT", float(self.params.sp_timeout),
                                                  mav.MAV_PARAM_TYPE_REAL32)]
        if step in ("crs_tau", "tkoff_alt"):
            pid = b"GUID_CRS_TAU" if step == "crs_tau" else b"TKOFF_ALT"
            return [mav.MAVLink_param_request_read_message(ts, tc, pid, -1)]
        raise AssertionError(step)

    def _position_ids(self) -> tuple[int, int]:
        """(the members' position stream, the other one) for ``mavlink.position``."""
        if self.position_global:
            return mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
        return mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT

    def _next_step(self, m: Member, n_steps: int, now: float) -> bool:
        """Move member ``m`` to its next bring-up step (fresh tries and send time); True when that was its last
        of ``n_steps`` and it is now up."""
        if math.isfinite(m.asked_at) and self.steps[m.step] not in _NOT_REPLIES:  # answered: the next step's
            m.wait = min(max(2.0 * (now - m.asked_at), _STEP_TIMEOUT), STEP_TIMEOUT_MAX)  # first wait from it
        m.step += 1
        m.tries = 0
        m.sent_at = -math.inf
        m.asked_at = math.nan
        if m.step == n_steps:
            self._member_up(m, now)
            return True
        return False

    def _step_done(self, m: Member, step: str, reply: Any) -> bool:
        name = reply.get_type()
        if step == "heartbeat":
            return name == "HEARTBEAT"
        if step == "version":
            if name == "AUTOPILOT_VERSION" or (name == "COMMAND_ACK" and int(reply.command) == mav.MAV_CMD_REQUEST_MESSAGE
                                              and int(reply.result) != mav.MAV_RESULT_ACCEPTED):
                self._choose_adapter(m)
                return True
            return False
        if step in ("interval_pos", "interval_adsb", "interval_off", "mode", "arm", "takeoff"):
            cmd = {"mode": mav.MAV_CMD_DO_SET_MODE, "takeoff": mav.MAV_CMD_DO_SET_MODE,
                   "arm": mav.MAV_CMD_COMPONENT_ARM_DISARM}.get(step, mav.MAV_CMD_SET_MESSAGE_INTERVAL)
            if name != "COMMAND_ACK" or int(reply.command) != cmd:
                return False
            if int(reply.result) == mav.MAV_RESULT_ACCEPTED:
                return True
            if step == "interval_off":
                return True  # a stream the autopilot does not have
            log.warning("group %d: member %d answered %s with result %d; retrying", self.group, m.index, step,
                        int(reply.result))
            m.refused = int(reply.result)
            m.wait = _STEP_TIMEOUT  # an answer: the link is not what is slow; retry at the first pace
            m.asked_at = math.nan
            return False
        if step in ("param", "crs_tau", "tkoff_alt"):
            pid = {"param": "GUID_SP_TIMEOUT", "crs_tau": "GUID_CRS_TAU", "tkoff_alt": "TKOFF_ALT"}[step]
            if name == "PARAM_VALUE" and str(reply.param_id).rstrip("\x00") == pid:
                if step == "crs_tau":
                    m.crs_tau = float(reply.param_value)
                elif step == "tkoff_alt":
                    value = float(reply.param_value)
                    m.tkoff_alt = value if math.isfinite(value) and value > 0 else TKOFF_ALT_DEFAULT
                    return True
                m.param_ok = True
                return True
            return False
        return False

    # ------------------------------------------------------------------ frames
    def _apply_ground_station(self, ms: int) -> bool:
        """Apply the tick and notices effective at frame ``ms``; False if the tick is still missing."""
        frame = int(round(ms * self.rate / 1000.0))
        tick = None
        if self.arrival:  # the newest tick that is due and complete (it may come after its frame)
            due = [t for t in sorted(self._ticks) if t <= ms and self._notices_complete(int(self._ticks[t].notices))]
            if due:
                tick = self._ticks[due[-1]]
                self.offset[:] = (tick.off_x, tick.off_y, tick.off_vx, tick.off_vy)
                self._use_relay(due[-1])
                for t in due:
                    del self._ticks[t]
        elif frame % self.tick_every == 0:
            tick = self._ticks.pop(ms, None)
            if tick is None:
                return False
            if not self._notices_complete(int(tick.notices)):
                self._ticks[ms] = tick
                return False
            self.offset[:] = (tick.off_x, tick.off_y, tick.off_vx, tick.off_vy)
            self._use_relay(ms)
        for s in sorted(self._notices):
            n = self._notices[s]
            if int(n.effective_ms) <= ms:
                self._icao_state[int(n.icao)] = int(n.state)
                del self._notices[s]
        for old in [t for t in self._ticks if t < ms]:
            del self._ticks[old]
        for m in self._members():
            m.state = self._icao_state.get(m.icao, fwd.FWSWARM_AIRCRAFT_OK)
        return True

    def _use_relay(self, eff: int) -> None:
        """The relayed traffic that came with the tick effective at ``eff`` (positions of the frame before)."""
        self.relay = self._tick_relay.pop(eff, [])
        self.relay_ms = eff - int(round(1000.0 / self.rate))
        for old in [t for t in self._tick_relay if t < eff]:
            del self._tick_relay[old]

    def pending_frame(self) -> int:
        """time_boot_ms of the newest frame any member has reported and that was not computed (-1: none)."""
        ms = max((m.frame_ms for m in self._members()), default=-1)
        return ms if ms > self.last_ms else -1

    def ready(self, now: float) -> int:
        """The frame (time_boot_ms) to compute now, or -1.

        Lockstep: every awaited member has reported the newest frame and its tick is here, or the frame
        waited ``frame_timeout`` s (then it is computed with what has arrived and counted late).
        Real time: as soon as a new frame is reported by every awaited member, or half a frame period
        after the first member reported it.
        """
        if not self.flying:
            return -1
        if self.arrival:  # our own frame clock, from the ticks' arrival
            if self._epoch is None:
                return -1
            ms = int(round(math.floor((now - self._epoch) * self.rate) * 1000.0 / self.rate))
            return ms if ms > self.last_ms else -1
        ms = self.pending_frame()
        if ms < 0:
            return -1
        waiting = [m for m in self._members() if m.frame_ms < ms and not m.silent
                   and m.state != fwd.FWSWARM_AIRCRAFT_LOST]
        if self._frame_wait_start is None or self._hold_ms != ms:
            self._frame_wait_start, self._hold_ms = now, ms
        timeout = self.frame_timeout if self.lockstep else 0.5 / self.rate
        late = now - self._frame_wait_start >= timeout
        if waiting and not late:
            return -1
        if not self._tick_ready(ms) and not late:
            return -1
        if late:
            self.late_frames += 1
            for m in waiting:
                m.silent = True
            log.warning("group %d: frame %d ms computed late (waiting for %d members%s)", self.group, ms,
                        len(waiting), "" if self._tick_ready(ms) else " and the tick")
        return ms

    def _tick_ready(self, ms: int) -> bool:
        frame = int(round(ms * self.rate / 1000.0))
        if frame % self.tick_every != 0:
            return True
        tick = self._ticks.get(ms)
        return tick is not None and self._notices_complete(int(tick.notices))

    def _notices_complete(self, count: int) -> bool:
        """Every notice 1..count has been received (applied or waiting for its frame)."""
        return all(s in self._notice_seqs for s in range(1, count + 1))

    def compute(self, ms: int, now: float) -> list[tuple[Any, Any]]:
        """Evaluate the law for frame ``ms`` and return one command per member (``(k, msg)`` pairs)."""
        t0 = time.perf_counter()
        self._apply_ground_station(ms)
        self.last_ms = ms
        self._frame_wait_start = None
        if self._prm_version != self.params.version:
            self._law_prm = pack_law_params(self.params.law)
            self._os_prm = pack_olfati_params(self.params.baseline)
            self._prm_version = self.params.version
        members = self._members()
        n = len(members)
        # the view: members (block order), then traffic sorted by ICAO address
        own = {m.icao for m in members}
        traffic: dict[int, tuple[int, int, int, int, int]] = {}
        for m in members:
            for rep in m.traffic:
                if rep[0] not in own and rep[0] not in traffic:
                    traffic[rep[0]] = rep
        relayed: set[int] = set()
        for rep in self.relay:  # the ground station's relay: what no member heard
            if rep[0] not in own and rep[0] not in traffic:
                traffic[rep[0]] = rep
                relayed.add(rep[0])
        keys = sorted(k for k in traffic if self._icao_state.get(k, 0) != fwd.FWSWARM_AIRCRAFT_LOST)
        if self.arrival:  # a member that has not reported for a second is silent
            for m in members:
                m.stale = 0 if m.frame_ms != m.seen_ms else m.stale + 1
                m.seen_ms = m.frame_ms
                m.silent = m.stale >= max(1, round(self.rate))
        mv = n + len(keys)
        q = np.empty((mv, 2))
        p = np.empty((mv, 2))
        heading = np.empty(mv)
        group = np.full(mv, -1, dtype=np.int64)
        failed = np.zeros(mv, dtype=np.bool_)
        alive = np.ones(mv, dtype=np.bool_)
        slot = np.zeros((mv, 4))
        if n:
            own_rows = np.array([(m.x, m.y, m.vx, m.vy, m.slot[0], m.slot[1]) for m in members], dtype=np.float64)
            q[:n] = own_rows[:, 0:2]
            p[:n] = own_rows[:, 2:4]
            heading[:n] = np.arctan2(own_rows[:, 3], own_rows[:, 2])
            group[:n] = self.group
            states = [m.state for m in members]
            failed[:n] = [st == fwd.FWSWARM_AIRCRAFT_BROKEN for st in states]
            alive[:n] = np.isfinite(own_rows[:, 0]) & np.array([st != fwd.FWSWARM_AIRCRAFT_LOST and m.up
                                                                 for st, m in zip(states, members, strict=True)])
            slot[:n, :2] = own_rows[:, 4:6] + self.offset[:2]
            slot[:n, 2:] = self.offset[2:]
        if keys and self.origin is not None:
            rows = np.array([traffic[k] for k in keys], dtype=np.int64)
            q[n:], p[n:], heading[n:] = frames.adsb_rows_to_enu(rows, self.origin)
            if relayed:  # dead-reckoned from the relayed frame to this one
                dt_r = (ms - self.relay_ms) / 1000.0
                sel = n + np.flatnonzero([k in relayed for k in keys])
                q[sel] += p[sel] * dt_r
            if self._icao_state:
                failed[n:] = [self._icao_state.get(k, 0) == fwd.FWSWARM_AIRCRAFT_BROKEN for k in keys]
        self.n_traffic = len(keys)
        ctrl = np.flatnonzero(alive[:n] & ~failed[:n]).astype(np.int64)
        self.n_controlled = int(ctrl.size)
        u = np.zeros((max(1, ctrl.size), 2))
        cand_ptr, cand_idx = self._candidates(n, mv)
        obs_c = np.ascontiguousarray(self.obstacles[:, :2])
        obs_r = np.ascontiguousarray(self.obstacles[:, 2])
        if ctrl.size:
            assert self.route is not None
            t0_ms, q0x, q0y, vx, vy = self.route
            t = (ms - t0_ms) / 1000.0
            qr = np.array([q0x + vx * t, q0y + vy * t])
            pr = np.array([vx, vy])
            if self.mission.method == "ltm":
                mp, mi, ma, mpot, mds = self._member_lists(n)
                diag = np.zeros((ctrl.size, N_DIAG))
                law41_kernel(ctrl, q, p, heading, group, failed, alive, slot, mp, mi, ma, mpot, mds, cand_ptr,
                             cand_idx, obs_c, obs_r, qr, pr, self._law_prm, u, diag)
            else:
                cx, cy = self.mission.structure.centre
                qg = np.array([qr[0] + cx, qr[1] + cy])
                olfati_kernel(ctrl, q, p, alive, cand_ptr, cand_idx, obs_c, obs_r, qg, pr, self._os_prm, u)
        out: list[tuple[Any, Any]] = []
        lim = self.mission.airframe
        commanded = np.array([m.adapter is not None and (m.up or self.lockstep) for m in members], dtype=np.bool_)
        row_of = np.full(n, -1, dtype=np.int64)
        row_of[ctrl] = np.arange(ctrl.size, dtype=np.int64)
        v = np.array([math.hypot(m.vx, m.vy) for m in members], dtype=np.float64)  # CPython's hypot, as ever
        safety = self.mission.safety.enabled and ctrl.size > 0
        speed = np.hypot(p[:, 0], p[:, 1]) if safety else self._no_speed  # the same inputs as the engine's
        v_sp = np.zeros(n)
        r_sp = np.zeros(n)
        outcome = np.zeros(n, dtype=np.int64)
        tm = self.mission.time
        command_rows(commanded, row_of, u, heading, v, q, speed, p, alive, cand_ptr, cand_idx, obs_c, obs_r,
                     self._lim, self._lim2, self._safety_prm, safety, tm.stall_turn, lim.v_min, lim.v_max, lim.w_max,
                     tm.tau_v, tm.dt, v_sp, r_sp, outcome)
        if safety:
            counts = np.bincount(outcome[commanded & (outcome >= 0)], minlength=len(self.safety_outcomes))
            for c in np.flatnonzero(counts).tolist():
                self.safety_outcomes[c] += int(counts[c])
        hl = heading.tolist()
        vl = v_sp.tolist()
        rl = r_sp.tolist()
        ol = outcome.tolist()
        for k in np.flatnonzero(commanded).tolist():
            m = members[k]
            if safety and ol[k] >= SAFETY_MODIFIED and now - m.safety_logged >= _SAFETY_LOG_PERIOD:
                m.safety_logged = now
                self._log_safety(ms, k, m, ol[k], q, p, alive, keys, relayed, n, vl[k], rl[k])
            assert m.adapter is not None
            for msg in m.adapter.commands(ms, m.sysid, hl[k], _commanded_speed(m, vl[k], lim), rl[k], m.crs_tau):
                out.append((k, msg))
        self.frames += 1
        us = int((time.perf_counter() - t0) * 1e6)
        self.compute_us = us
        self.compute_us_max = max(self.compute_us_max, us)
        frame = int(round(ms * self.rate / 1000.0))
        if frame % max(1, round(self.rate * _STATUS_SIM_PERIOD)) == 0 or frame >= self._end_frame:
            out.append(("gcs", self.status_message()))  # (and at the mission's end: the counts metrics.json keeps)
        return out

    def _log_safety(self, ms: int, k: int, m: Member, outcome: int, q: np.ndarray, p: np.ndarray, alive: np.ndarray,
                    keys: list[int], relayed: set[int], n: int, v_sp: float, r_sp: float) -> None:
        """One INFO line when the safety layer changed member ``k``'s command (at most every
        :data:`_SAFETY_LOG_PERIOD` s per member): the speed (m/s) and turn rate (rad/s, ENU) sent, the nearest
        aircraft it observed, how it observed it (a member's own report, traffic it heard, the ground station's
        relay) and how fast they close."""
        d = np.hypot(q[:, 0] - q[k, 0], q[:, 1] - q[k, 1])
        d[k] = np.inf
        d[~alive] = np.inf
        j = int(np.argmin(d)) if d.size > 1 else k
        if j == k or not math.isfinite(float(d[j])):
            return
        rel = q[j] - q[k]
        closing = -float(np.dot(p[j] - p[k], rel)) / max(float(d[j]), 1e-9)
        if j < n:
            who = f"member {j} (aircraft {self._members()[j].aircraft})"
        else:
            icao = keys[j - n]
            who = f"traffic {icao:06X} ({'relayed' if icao in relayed else 'heard'})"
        what = "changed" if outcome == SAFETY_MODIFIED else "found no admissible command for"
        log.info("group %d: frame %d ms: the safety layer %s member %d (aircraft %d): %.1f m/s, turn %.3f rad/s "
                 "sent; nearest %s at %.1f m, closing at %.1f m/s", self.group, ms, what, k, m.aircraft, v_sp, r_sp,
                 who, float(d[j]), closing)

    def _candidates(self, n: int, mv: int) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_all_candidates` ``(n, mv)``, built once per pair (at most 256 kept: the view size follows the
        traffic heard, so the pairs seen are few)."""
        got = self._cands.get((n, mv))
        if got is None:
            if len(self._cands) >= 256:
                self._cands.clear()
            got = self._cands[(n, mv)] = _all_candidates(n, mv)
        return got

    def _member_lists(self, n: int) -> tuple[np.ndarray, ...]:
        """In-group lists of (16) and (42) over view indices 0..n-1 (as :func:`swarm.structure.member_lists`)."""
        if self._mem_lists is None:
            law = self.params.law
            members = self._members()
            rows, cols = self.block_shape
            edges = set(block_edges(rows, cols))
            ptr = np.zeros(n + 1, dtype=np.int64)
            idx: list[int] = []
            adj: list[float] = []
            pot: list[float] = []
            dd: list[float] = []
            for i, mi in enumerate(members):
                for j, mj in enumerate(members):
                    if j == i:
                        continue
                    dist = float(np.linalg.norm(np.subtract(mi.slot, mj.slot)))
                    a, b = sorted((mi.index, mj.index))
                    is_edge = (a, b) in edges
                    in_na = dist < law.r_alpha
                    if not (in_na or is_edge):
                        continue
                    idx.append(j)
                    adj.append(1.0 if is_edge else 0.0)
                    pot.append(1.0 if (is_edge if law.neighbour_set == "edges" else in_na) else 0.0)
                    dd.append(dist if law.d_mode == "pair" else float(law.d_single))
                ptr[i + 1] = len(idx)
            ds = np.array([sigma_norm_scalar(d, law.eps) for d in dd], dtype=float)
            self._mem_lists = (ptr, np.asarray(idx, dtype=np.int64), np.asarray(adj, dtype=float),
                               np.asarray(pot, dtype=float), ds)
        return self._mem_lists

    # ------------------------------------------------------------------ timers
    def poll(self, now: float) -> list[tuple[Any, Any]]:
        """Periodic work: heartbeats, status, bring-up retries, fence retries."""
        out: list[tuple[Any, Any]] = []
        if now - self._last_hb >= _HEARTBEAT_PERIOD:
            self._last_hb = now
            hb = self._heartbeat()
            out.append(("gcs", hb))
            for m in self._members():
                out.append((m.index, hb))
        if now - self._last_status >= _STATUS_PERIOD:
            self._last_status = now
            out.append(("gcs", self.status_message()))
        if self.assigned:
            for m in self._members():
                if not m.up:
                    out += self._bringup(m, now)
            out += [("gcs", r) for r in self.bringup_reports(now)]
            if self.ground_start and self.last_ms < 0:
                out += self._hold_course(now)
        out += [("gcs", r) for r in self.fence.poll(now)]
        return out

    def _hold_course(self, now: float) -> list[tuple[Any, Any]]:
        """Ground start, before the formation's t = 0: every member that is up (in GUIDED at the take-off's
        altitude) is turned onto the route's course at the route's speed, every :data:`HOLD_PERIOD` s.

        ArduPlane starts a loiter about the point where it enters GUIDED (and TAKEOFF mode loiters once it has
        flown TKOFF_DIST): aircraft 60 m apart circling on overlapping circles, each at its own phase, start the
        formation flight with scrambled headings, which no law can sort out without near misses against an
        autopilot that takes seconds to turn (``docs/scale.md``). Held on the route's course, the members fly on
        parallel lines from their parallel take-off runs until t = 0. The turn rate asked for is the course
        error over :data:`HOLD_TAU` s, at most half the airframe's: a gentle turn, through the same adapter as the
        law's commands."""
        out: list[tuple[Any, Any]] = []
        if now - self._last_hold < HOLD_PERIOD:
            return out
        self._last_hold = now
        lim = self.mission.airframe
        pr = self.mission.pr
        course = math.atan2(float(pr[1]), float(pr[0]))
        speed = min(max(math.hypot(float(pr[0]), float(pr[1])), lim.v_min), lim.v_max)
        for m in self._members():
            if not m.up or m.adapter is None:
                continue
            v = math.hypot(m.vx, m.vy)
            phi = math.atan2(m.vy, m.vx) if v > 1.0 else course
            err = math.remainder(course - phi, math.tau)
            r_sp = min(max(err / HOLD_TAU, -0.5 * lim.w_max), 0.5 * lim.w_max)
            out += [(m.index, msg) for msg in m.adapter.commands(max(m.frame_ms, 0), m.sysid, phi,
                                                                   _commanded_speed(m, speed, lim), r_sp, m.crs_tau)]
        return out

    def _heartbeat(self) -> Any:
        state = mav.MAV_STATE_ACTIVE if self.flying else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                             state, 3)

    def status_message(self) -> Any:
        """This controller's FWSWARM_GROUP_STATUS."""
        first = next((m for m in self._members() if m.adapter is not None), None)
        packets, lost = self.member_link.totals()
        return fwd.MAVLink_fwswarm_group_status_message(
            max(self.last_ms, 0), self.group, self.state(), 1 if self.assigned else 0, self.n_members,
            self.n_controlled, first.adapter.code if first and first.adapter else 0, min(self.n_traffic, 65535),
            self.frames, self.late_frames, min(self.compute_us, 2**32 - 1), min(self.compute_us_max, 2**32 - 1),
            min(self.rejected, 65535), min(packets, 2**32 - 1), min(lost, 2**32 - 1),
            min(self.safety_outcomes[SAFETY_MODIFIED], 2**32 - 1), min(self.safety_outcomes[SAFETY_INFEASIBLE], 2**32 - 1))


def _take_position(m: Member, ms: int, x: float, y: float, vx: float, vy: float, alt: float) -> None:
    """Member ``m``'s report of frame ``ms`` (x, y, vx, vy ENU in m and m/s; alt m up): a new frame is its position,
    and the traffic heard since its last report is that frame's; a frame again (a link that repeats one) leaves the
    member as it was and drops that traffic (it was the repeated frame's, not the next)."""
    if ms > m.frame_ms:
        m.frame_ms = ms
        m.x, m.y = x, y
        m.vx, m.vy = vx, vy
        m.alt = alt
        m.traffic, m.traffic_rx = m.traffic_rx, []
        m.silent = False
    else:
        m.traffic_rx = []


def _take_speeds(m: Member, airspeed: float, groundspeed: float) -> None:
    """VFR_HUD's airspeed and groundspeed (m/s): member ``m``'s groundspeed-to-airspeed ratio when both are
    plausible (1.0 within 0.2 %)."""
    if airspeed > 1.0 and groundspeed > 1.0 and 0.8 <= groundspeed / airspeed <= 1.5:
        r = groundspeed / airspeed
        m.gs_ratio = 1.0 if abs(r - 1.0) < 0.002 else r


def _commanded_speed(m: Member, v_sp: float, lim: Any) -> float:
    """The speed setpoint (m/s) member ``m``'s adapter sends for ground speed ``v_sp``: the ArduPlane adapter
    commands airspeed, so ``v_sp`` / the member's VFR_HUD groundspeed-to-airspeed ratio, within the limits."""
    if m.gs_ratio != 1.0 and m.adapter is not None and m.adapter.name == "arduplane":
        return min(max(v_sp / m.gs_ratio, lim.v_min), lim.v_max)
    return v_sp


def warm_up() -> None:
    """Compile (or load from the cache) every compiled function a controller calls per frame, so that the
    first frame is not seconds late: a lockstep simulator would mark a controller that takes longer than
    its timeout silent and fly on without it."""
    from swarm.law import N_DIAG as _nd

    m = 3
    q = np.zeros((m, 2))
    q[:, 0] = (0.0, 1.5, 3.0)
    p = np.zeros((m, 2))
    p[:, 0] = 0.4
    heading = np.zeros(m)
    group = np.array([0, 0, -1], dtype=np.int64)
    flags = np.zeros(m, dtype=np.bool_)
    alive = np.ones(m, dtype=np.bool_)
    slot = np.zeros((m, 4))
    ctrl = np.array([0, 1], dtype=np.int64)
    mp = np.array([0, 1, 2, 2], dtype=np.int64)
    mi = np.array([1, 0], dtype=np.int64)
    one = np.ones(2)
    cp, ci = _all_candidates(2, m)
    obs_c = np.array([[10.0, 10.0]])
    obs_r = np.array([1.0])
    qr = np.zeros(2)
    pr = np.array([0.4, 0.0])
    u = np.zeros((2, 2))
    from swarm.params import LawParams, OlfatiParams, SafetyParams

    lim = limits_array(AirframeLimits())
    sp = pack_safety_params(SafetyParams(enabled=True), 0.2)
    speed = np.hypot(p[:, 0], p[:, 1])
    rows = np.array([0, 1], dtype=np.int64)
    safety_screen_many(rows, np.zeros(m), np.zeros(m), q, heading, speed, p, alive, cp, ci, obs_c, obs_r,
                       lim.reshape(1, -1), sp, np.zeros(2, dtype=np.bool_))
    safety_resolve_s(0, q, heading, speed, p, alive, cp, ci, obs_c, obs_r, 0.0, 0.0, lim, sp)
    command_rows(np.ones(2, dtype=np.bool_), np.array([0, 1], dtype=np.int64), u, heading, np.ones(2), q, speed, p,
                 alive, cp, ci, obs_c, obs_r, lim, lim.reshape(1, -1), sp, True, True, 0.2, 1.0, 0.4, 0.5, 0.05,
                 np.zeros(2), np.zeros(2), np.zeros(2, dtype=np.int64))
    law41_kernel(ctrl, q, p, heading, group, flags, alive, slot, mp, mi, one, one, one, cp, ci, obs_c, obs_r, qr, pr,
                 pack_law_params(LawParams()), u, np.zeros((2, _nd)))
    olfati_kernel(ctrl, q, p, alive, cp, ci, obs_c, obs_r, qr, pr, pack_olfati_params(OlfatiParams()), u)
    frames.adsb_rows_to_enu(np.zeros((1, 5), dtype=np.int64), frames.MissionOrigin(47.0, 8.0, 0.0))
    scan_network_datagram(b"")  # its compiled walk


def _all_candidates(n: int, mv: int) -> tuple[np.ndarray, np.ndarray]:
    """Candidate CSR over a view of ``mv`` entries whose first ``n`` are the controlled members: every
    member gets every other view entry, in view order (the kernel filters by distance)."""
    idx = np.tile(np.arange(mv, dtype=np.int64), (n, 1))
    keep = idx != np.arange(n, dtype=np.int64)[:, None]
    cand_idx = idx[keep]
    ptr = np.zeros(mv + 1, dtype=np.int64)
    ptr[1:n + 1] = np.arange(1, n + 1) * (mv - 1)
    ptr[n + 1:] = n * (mv - 1)
    return ptr, cand_idx if cand_idx.size else np.zeros(1, dtype=np.int64)
