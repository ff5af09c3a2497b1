"""Missions: the frozen dataclasses a mission YAML file is loaded into (:mod:`gcs.mission.load`).

A mission names the formation, the reference motion, the obstacles, the breakdown, the
timing (integration step, control period, command style), the airframe limits, the law
and baseline parameters and the metric settings. Every random choice (obstacle layout,
initial jitter) derives from ``seed``. A mission may list groups that take off later and join the
formation in flight (``join:``, :class:`JoinConfig`): each gets a free reserved block of the structure
matrix. Invalid input raises :class:`MissionError` whose
message names the field and the reason in one line, e.g.
``missions/x.yaml: time.dt: must be a positive number, got -1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from swarm.limits import AirframeLimits
from swarm.params import LawParams, OlfatiParams, PlannerParams, SafetyParams
from swarm.structure import Structure, build_structure, middle_groups

__all__ = [
    "MAVLINK_MAX_GROUPS", "mavlink_group_problem",
    "OBSERVATIONS",
    "MissionError",
    "Mission",
    "TimeConfig",
    "ObstacleConfig",
    "BreakdownConfig",
    "MetricConfig",
    "InitialConfig",
    "JoinConfig",
    "generate_obstacles",
    "realise_breakdown",
]


OBSERVATIONS = ("ideal", "mavlink")
"""Values of the mission key ``observation``."""


class MissionError(ValueError):
    """An invalid mission: the message says which field and why."""


MAVLINK_MAX_GROUPS = 254
"""Groups a mission may have over MAVLink: each group's controller has its own system id (1..254) on the ground
station's network (:func:`gcs.controller.group.gcs_sysid_of_group`)."""


def mavlink_group_problem(n_groups: int, where: str) -> str | None:
    """Why a mission of ``n_groups`` groups cannot fly over MAVLink (None: it can); ``where`` names the mission."""
    if n_groups <= MAVLINK_MAX_GROUPS:
        return None
    return (f"{where}: structure: {n_groups} groups, but over MAVLink every group's controller needs a system id of "
            f"its own on the ground station's network: at most {MAVLINK_MAX_GROUPS} groups (fewer or larger blocks; "
            "`fwswarm sim` flies it in-process)")


@dataclass(frozen=True, kw_only=True)
class TimeConfig:
    """Timing of a run (seconds)."""

    dt: float = 0.05
    """Integration step (s)."""
    t_end: float = 375.0
    """End of the run (s)."""
    control_period: float = 0.05
    """Controller update period (s), a multiple of dt; commands are held in between."""
    command: str = "accel"
    """"accel": overloads (n_v, n_psi) held; "setpoint": forward speed + turn rate tracked by the autopilot."""
    tau_v: float = 0.05
    """Autopilot speed-hold time constant (s) in "setpoint" mode."""
    log_every: int = 2
    """Log a record every this many integration steps."""
    neighbour_margin: float = 0.0
    """Extra reach (m) added to the engine's neighbour list. Every user of the list filters by
    true distance, so this changes only which zero terms are visited and the order of the
    sums: a pure round-off perturbation (used by ``fwswarm compare --perturb cell``)."""
    stall_turn: bool = False
    """Conversion (50) for a fixed wing: deceleration that v_min does not allow is flown as a turn
    (``vehicle_sim.airframe.stall_turn_s``), for both methods. False: the literal conversion."""

    def __post_init__(self) -> None:
        for key in ("dt", "t_end", "control_period", "tau_v"):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not (val > 0 and math.isfinite(val)):
                raise ValueError(f"time.{key}: must be a positive number, got {val!r}")
        if self.command not in ("accel", "setpoint"):
            raise ValueError(f"time.command: must be 'accel' or 'setpoint', got {self.command!r}")
        ratio = self.control_period / self.dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"time.control_period: must be a positive multiple of dt={self.dt}, "
                             f"got {self.control_period}")
        nm = self.neighbour_margin
        if isinstance(nm, bool) or not isinstance(nm, (int, float)) or not (nm >= 0 and math.isfinite(nm)):
            raise ValueError(f"time.neighbour_margin: must be a non-negative number, got {nm!r}")
        if not isinstance(self.stall_turn, bool):
            raise ValueError(f"time.stall_turn: must be true or false, got {self.stall_turn!r}")
        if isinstance(self.log_every, bool) or not isinstance(self.log_every, int) or self.log_every < 1:
            raise ValueError(f"time.log_every: must be an integer >= 1, got {self.log_every!r}")
        if self.t_end < self.dt:
            raise ValueError(f"time.t_end: must be at least dt={self.dt}, got {self.t_end}")


@dataclass(frozen=True, kw_only=True)
class ObstacleConfig:
    """Circular obstacles: explicit list or a seeded random layout (``docs/algorithm.md`` section 6)."""

    circles: tuple[tuple[float, float, float], ...] = ()
    """Explicit obstacles (x m, y m, radius m), ENU."""
    random_count: int = 0
    """Number of random circles to add."""
    radius: tuple[float, float] = (1.0, 3.0)
    """Uniform radius range (m)."""
    arc: tuple[float, float] = (45.0, 105.0)
    """Uniform range of the centre's arc length along the route (m)."""
    lateral: tuple[float, float] = (-15.0, 15.0)
    """Uniform range of the centre's lateral offset from the route (m)."""
    min_gap: float = 8.0
    """Minimum distance between random centres (m)."""


@dataclass(frozen=True, kw_only=True)
class BreakdownConfig:
    """Scenario c: groups that stop obeying at ``t`` and fly east at v_min."""

    t: float = math.inf
    """Breakdown time (s) of this realisation; inf = none. With ``t_window > 0`` it is drawn from
    the mission seed (:func:`realise_breakdown`) in ``t_nominal +- t_window``."""
    groups: tuple[int, ...] = ()
    """Explicit group ids."""
    middle: int = 0
    """Number of groups near the formation centre that fail (added to ``groups``)."""
    t_nominal: float = math.inf
    """Centre (s) of the breakdown-time window (the mission file's ``t``)."""
    t_window: float = 0.0
    """Half-width (s) of the seeded uniform draw of the breakdown time; 0 = exactly ``t_nominal``."""
    middle_pool: int = 0
    """If larger than ``middle``: the ``middle`` failing groups are a seeded draw among the
    ``middle_pool`` groups closest to the centre; otherwise the ``middle`` closest ones."""


@dataclass(frozen=True, kw_only=True)
class InitialConfig:
    """Seeded initial state around the slots (``docs/algorithm.md`` section 6)."""

    position_jitter: float = 0.3
    """Half-width (m) of the uniform position jitter around q^r(0) + slot."""
    heading_jitter_deg: float = 15.0
    """Half-width (deg) of the uniform heading jitter around the reference heading."""
    speed: tuple[float, float] = (0.2, 0.6)
    """Uniform initial speed range (m/s)."""


@dataclass(frozen=True, kw_only=True)
class MetricConfig:
    """Settings of the Table I indicators (``docs/algorithm.md`` section 10)."""

    d_coll: float = 0.4
    """UAV-UAV collision distance (m) = 2 r_uav."""
    r_uav: float = 0.2
    """UAV radius (m) for collisions with obstacles."""
    window: float = 5.0
    """Final-speed averaging window W (s)."""
    tol_v: float = 0.01
    """Speed tolerance of N_u (m/s)."""
    e_tol: float = 0.15
    """Position-error tolerance of T_o (m)."""
    v_tol: float = 0.01
    """Speed-error tolerance of T_o (m/s)."""
    t_hold: float = 5.0
    """Hold window of T_o (s)."""
    t0_curv: float = 10.0
    """Curvature maxima ignore t < t0 (s)."""
    d_infl: float = 2.5
    """Obstacle influence distance for t_exit (m)."""
    slot_tol: float = 0.75
    """"In formation" (reached B): within this distance (m) of the own slot; half the 1.5 m spacing."""
    sg_window: float = 2.0
    """Savitzky-Golay smoothing window (s) of the centroid path for k_u_swarm."""
    proximity_d: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5)
    """Distances (m) of the proximity report."""
    tol_v_sweep: tuple[float, ...] = (0.005, 0.01, 0.02)
    """Speed tolerances (m/s) of the N_u sensitivity report."""


@dataclass(frozen=True, kw_only=True)
class JoinConfig:
    """A group that takes off later and joins the formation in flight (one entry of the mission's ``join:``).

    Mission keys: ``t`` (launch time, s, inside the run and a multiple of ``time.dt``), ``at`` ([x, y], m,
    ENU: where the group appears -- the centre of its launch layout, its block's slot pattern), ``velocity``
    ([vx, vy], m/s, ENU, default ``reference.velocity``: every member's launch velocity; its norm within
    the airframe's speed limits), ``block`` ([l, k], 1-based, optional: a free reserved block, l + k even,
    not given to another join) and ``block_size`` ([n_l, m_k], optional: the size of the block it needs).
    Without ``block`` the ground station picks one (:func:`resolve_join_blocks`): the free reserved block of
    that size on the structure's edge (inner ones only when none is left) whose nominal centre at the launch
    time is nearest to ``at`` (ties: smallest (l, k)), the joins taken in launch order after every named block
    is reserved.
    """

    group: int
    """Group id: the structure's own groups come first, then the joins in file order."""
    t: float
    """Launch time (s)."""
    at: tuple[float, float]
    """Centre of the launch layout (m, ENU)."""
    velocity: tuple[float, float]
    """Launch velocity of every member (m/s, ENU)."""
    block: tuple[int, int]
    """1-based (l, k) of the reserved block the group flies in."""
    block_size: tuple[int, int]
    """(n_l, m_k): members = n_l * m_k."""
    picked: bool = False
    """True when the ground station picked the block (the mission named none)."""

    @property
    def size(self) -> int:
        """Number of members."""
        return self.block_size[0] * self.block_size[1]


@dataclass(frozen=True, kw_only=True)
class Mission:
    """A validated mission."""

    name: str
    description: str = ""
    seed: int = 1
    method: str = "ltm"
    structure: Structure
    block_rows: tuple[int, ...]
    block_cols: tuple[int, ...]
    spacing: tuple[float, float] = (1.5, 1.5)
    qr0: tuple[float, float] = (3.25, -22.25)
    pr: tuple[float, float] = (0.24, 0.32)
    area_a: tuple[float, float, float, float] = (0.0, 50.0, -30.0, 20.0)
    area_b: tuple[float, float, float, float] = (90.0, 140.0, 90.0, 140.0)
    time: TimeConfig = field(default_factory=TimeConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    breakdown: BreakdownConfig = field(default_factory=BreakdownConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    metrics: MetricConfig = field(default_factory=MetricConfig)
    airframe: AirframeLimits = field(default_factory=AirframeLimits)
    law: LawParams = field(default_factory=LawParams)
    planner: PlannerParams = field(default_factory=PlannerParams)
    baseline: OlfatiParams = field(default_factory=OlfatiParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    """Safety filter on the final command (:mod:`swarm.safety`), off by default."""
    join: tuple[JoinConfig, ...] = ()
    """Groups that take off later and join the formation (their aircraft are the last rows of ``structure``)."""
    signing_passphrase_env: str | None = None
    """Name of the environment variable holding the MAVLink 2 signing passphrase (the mission
    names where the secret is, never the secret); None = unsigned links."""
    mavlink_adapter: str = "auto"
    """``mavlink.adapter``: how the group controllers command the aircraft over MAVLink: ``auto`` (from
    each autopilot's HEARTBEAT / AUTOPILOT_VERSION), ``speed_yawrate``, ``velocity`` or ``arduplane``."""
    observation: str = "ideal"
    """What the in-process controllers observe (``fwswarm sim``): ``ideal`` -- the exact state of every
    aircraft, the compiled engine (:mod:`gcs.engine.core`); ``mavlink`` -- what the MAVLink fields carry, with the
    ground station's breakdown detection and planner inputs: the simulated autopilots, the ground station and
    the group controllers of ``fwswarm run`` in one process, coupled by in-memory datagrams
    (:mod:`gcs.insim.loopback`)."""
    mavlink_profile: str = "fwswarm"
    """``mavlink.profile``: the autopilot ``fwswarm run`` simulates (``fwswarm vehicles --profile``):
    ``fwswarm``, ``arduplane`` or ``arduplane-sitl`` (arduplane with the behaviours of separate SITL
    instances, :mod:`vehicle_sim.profiles`). Not used against real vehicles (``fwswarm gcs``)."""
    mavlink_position: str = "local"
    """``mavlink.position``: where the ground station and the controllers take every aircraft's position and
    velocity from: ``local`` (LOCAL_POSITION_NED, float32 m in the mission's frame: what fwswarm's autopilots
    report) or ``global`` (GLOBAL_POSITION_INT, degE7 and cm/s converted on the mission's geodetic origin:
    the only frame shared by separate ArduPilot SITL instances, whose local frame is their own EKF origin)."""
    mavlink_traffic: str = "members"
    """``mavlink.traffic``: how a controller learns about the other groups' aircraft: ``members`` (the
    ADSB_VEHICLE its members hear) or ``relay`` (also ADSB_VEHICLE the ground station relays on the controller
    link, at every tick, for the aircraft within ADSB range of the group; for autopilots that hear nobody)."""
    mavlink_timing: str = "frames"
    """``mavlink.timing``: ``frames`` (every aircraft's time_boot_ms is the simulator's frame clock) or
    ``arrival`` (real time only: reports are placed on the ground station's own frame clock by when they
    arrive, and the controllers compute on their own clock at the control rate from the latest telemetry;
    for autopilots with their own boot clocks and stream rates, as separate SITL instances)."""
    mavlink_clock: str = "lockstep"
    """``mavlink.clock``: the clock of ``fwswarm run`` / ``fwswarm gcs`` unless ``--clock`` says otherwise:
    ``lockstep`` or ``realtime`` (real autopilots run in real time)."""
    mavlink_start: str = "air"
    """``mavlink.start``: where the aircraft are when the autopilots come up: ``air`` (flying at their place in
    the initial layout, fwswarm's simulated autopilots) or ``ground`` (on the ground there, disarmed, in MANUAL,
    as an ArduPlane SITL instance starts): the controllers arm them, take off in TAKEOFF mode to TKOFF_ALT and
    switch to GUIDED, and the formation flight (t = 0) starts once every aircraft is up (``docs/protocol.md``).
    Real time with ``timing: arrival`` only, and no ``join`` groups (they launch in the air)."""
    mavlink_bringup_timeout: float = 60.0
    """``mavlink.bringup_timeout`` (wall s): how long an aircraft may take to be brought up -- heard (HEARTBEAT on
    the ground station's link), and then from its controller's first bring-up step: armed, in TAKEOFF and at 90 %
    of TKOFF_ALT, in GUIDED. One that is not is named (an event, the dashboard, the progress line: "aircraft 12
    (tcp:127.0.0.1:5880): no heartbeat for 60 s") and lost; the mission starts with the others."""
    mavlink_require_all: bool = False
    """``mavlink.require_all``: an aircraft not brought up within ``bringup_timeout`` stops the run (exit 1, the
    line naming it) instead of being left behind."""
    scale: tuple[float, float] = (1.0, 1.0)
    """(L, V) the mission's paper-scale numbers were multiplied by (``scale:``, :mod:`gcs.mission.scale`); a record,
    the fields already hold SI values."""
    source: str = "<mapping>"
    relabel: int = 0
    """0: aircraft in the structure's order; k > 0: the per-aircraft arrays are permuted by the
    seeded permutation :meth:`uav_order` (a relabelling: same layout, same initial state per
    aircraft, different order in the arrays and sums). Set with :meth:`relabelled`."""

    @property
    def n_uav(self) -> int:
        """Number of UAVs."""
        return self.structure.n_uav

    @property
    def n_base(self) -> int:
        """Number of UAVs flying from the start (the structure's own groups, without the joins)."""
        return self.n_uav - sum(j.size for j in self.join)

    def launch_times(self) -> np.ndarray:
        """[N] launch time of every aircraft (s): -inf for those flying from the start, ``t`` of its join."""
        out = np.full(self.n_uav, -math.inf)
        for j in self.join:
            out[self.structure.group == j.group] = j.t
        return out

    def join_launch_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Launch state of the joining aircraft (rows n_base..N-1): pos [M, 2] (m, ENU: ``at`` plus the member's
        offset in its block's slot pattern), phi [M] (rad, the launch velocity's direction), v [M] (m/s)."""
        s = self.structure
        pos = np.zeros((self.n_uav - self.n_base, 2))
        phi = np.zeros(pos.shape[0])
        v = np.zeros(pos.shape[0])
        for j in self.join:
            rows = np.flatnonzero(s.group == j.group)
            slot = s.slot[rows]
            pos[rows - self.n_base] = np.asarray(j.at) + slot - slot.mean(axis=0)
            phi[rows - self.n_base] = math.atan2(j.velocity[1], j.velocity[0])
            v[rows - self.n_base] = math.hypot(*j.velocity)
        return pos, phi, v

    def with_seed(self, seed: int) -> Mission:
        """Same mission with another seed (and the breakdown realisation of that seed)."""
        return realise_breakdown(replace(self, seed=int(seed)))

    def with_method(self, method: str) -> Mission:
        """Same mission flown by another method ("ltm" or "olfati-saber")."""
        if method not in ("ltm", "olfati-saber"):
            raise MissionError(f"{self.source}: method: must be 'ltm' or 'olfati-saber', got {method!r}")
        return replace(self, method=method)

    def uav_order(self) -> np.ndarray:
        """[N] structure index of the aircraft at each array position (identity when ``relabel == 0``)."""
        n = self.n_uav
        if self.relabel == 0:
            return np.arange(n)
        return np.random.default_rng(np.random.SeedSequence([self.relabel, 3])).permutation(n)

    def relabelled(self, k: int) -> Mission:
        """Same mission with the aircraft stored in the order of permutation ``k`` (0 = none).

        The structure's per-aircraft arrays (slot, group, local, row, col) are permuted; the
        initial state is drawn in structure order and permuted the same way, so aircraft
        ``order[p]`` of the plain mission is aircraft ``p`` here.
        """
        if k < 0:
            raise MissionError(f"{self.source}: relabel: must be >= 0, got {k}")
        if k and self.join:
            raise MissionError(f"{self.source}: relabel: not supported for a mission with join (its joining "
                               "aircraft are the last rows)")
        base = self if self.relabel == 0 else self._unpermuted()
        if k == 0:
            return base
        m = replace(base, relabel=int(k))
        order = m.uav_order()
        s = base.structure
        st = replace(s, slot=s.slot[order].copy(), group=s.group[order].copy(), local=s.local[order].copy(),
                     row=s.row[order].copy(), col=s.col[order].copy())
        return replace(m, structure=st)

    def _unpermuted(self) -> Mission:
        inv = np.argsort(self.uav_order())
        s = self.structure
        st = replace(s, slot=s.slot[inv].copy(), group=s.group[inv].copy(), local=s.local[inv].copy(),
                     row=s.row[inv].copy(), col=s.col[inv].copy())
        return replace(self, structure=st, relabel=0)

    def failed_groups(self) -> np.ndarray:
        """Group ids that break down (explicit plus the ``middle`` closest to the centre)."""
        b = self.breakdown
        ids = set(int(g) for g in b.groups)
        if b.middle:
            st = self.structure
            if self.join:  # the middle of the structure's own groups (joined groups never count)
                st = build_structure(self.block_rows, self.block_cols, st.dx, st.dy)
            if b.middle_pool > b.middle:
                pool = middle_groups(st, b.middle_pool)
                ids |= set(int(g) for g in _breakdown_rng(self).choice(pool, b.middle, replace=False))
            else:
                ids |= set(int(g) for g in middle_groups(st, b.middle))
        return np.array(sorted(ids), dtype=np.int64)


def _breakdown_rng(m: Mission) -> np.random.Generator:
    """The breakdown's draws: first the time offset, then the failing groups (seed stream 4)."""
    rng = np.random.default_rng(np.random.SeedSequence([m.seed, 4]))
    rng.uniform(-1.0, 1.0)  # the time draw, so the group draw does not depend on t_window
    return rng


def realise_breakdown(m: Mission) -> Mission:
    """``m`` with ``breakdown.t`` drawn for its seed: ``t_nominal + t_window * U(-1, 1)``.

    The failing groups of a ``middle_pool`` draw come from the same seeded stream
    (:meth:`Mission.failed_groups`). Without a window the time is ``t_nominal``.
    """
    b = m.breakdown
    if not math.isfinite(b.t_nominal):
        return m
    u = float(np.random.default_rng(np.random.SeedSequence([m.seed, 4])).uniform(-1.0, 1.0))
    t = b.t_nominal + b.t_window * u if b.t_window > 0 else b.t_nominal
    return m if t == b.t else replace(m, breakdown=replace(b, t=t))


def generate_obstacles(m: Mission) -> np.ndarray:
    """Obstacle circles [K, 3] (x, y, radius; m, ENU): explicit ones plus the seeded random layout.

    Random centres lie along the route from the formation centre at t = 0 in the direction
    of p^r, at arc length U(arc) and lateral offset U(lateral), at least ``min_gap`` apart
    (rejection sampling, seeded from the mission seed).
    """
    out = [list(c) for c in m.obstacles.circles]
    oc = m.obstacles
    if oc.random_count:
        rng = np.random.default_rng(np.random.SeedSequence([m.seed, 1]))
        start = np.asarray(m.qr0) + m.structure.centre
        d = np.asarray(m.pr) / np.linalg.norm(m.pr)
        perp = np.array([-d[1], d[0]])
        placed: list[np.ndarray] = []
        tries = 0
        while len(placed) < oc.random_count:
            tries += 1
            if tries > 100000:
                raise MissionError(f"{m.source}: obstacles.random: cannot place {oc.random_count} circles "
                                   f"{oc.min_gap} m apart in the given arc/lateral ranges")
            c = start + rng.uniform(*oc.arc) * d + rng.uniform(*oc.lateral) * perp
            if all(np.linalg.norm(c - o) >= oc.min_gap for o in placed):
                placed.append(c)
                out.append([float(c[0]), float(c[1]), float(rng.uniform(*oc.radius))])
    return np.asarray(out, dtype=float).reshape(-1, 3)
