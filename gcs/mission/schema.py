"""Missions: YAML files loaded into frozen dataclasses, validated on load.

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
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from swarm.params import LawParams, OlfatiParams, PlannerParams, SafetyParams, params_from_mapping
from swarm.structure import Structure, block_is_occupied, build_structure, middle_groups, reserved_blocks
from vehicle_sim.airframe import AirframeLimits

__all__ = [
    "OBSERVATIONS",
    "MissionError",
    "Mission",
    "TimeConfig",
    "ObstacleConfig",
    "BreakdownConfig",
    "MetricConfig",
    "InitialConfig",
    "JoinConfig",
    "load_mission",
    "mission_from_mapping",
    "generate_obstacles",
    "realise_breakdown",
    "resolve_join_blocks",
    "apply_scale",
]


OBSERVATIONS = ("ideal", "mavlink")
"""Values of the mission key ``observation``."""


class MissionError(ValueError):
    """An invalid mission: the message says which field and why."""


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


def _err(src: str, path: str, reason: str) -> MissionError:
    return MissionError(f"{src}: {path}: {reason}")


def _num(src: str, path: str, val: Any, *, positive: bool = False, nonneg: bool = False,
         allow_inf: bool = False) -> float:
    if isinstance(val, str) and val.strip().lower() in ("inf", "infinity", ".inf"):
        val = math.inf
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise _err(src, path, f"must be a number, got {val!r}")
    f = float(val)
    if math.isnan(f) or (math.isinf(f) and not allow_inf):
        raise _err(src, path, f"must be finite, got {val!r}")
    if positive and not f > 0:
        raise _err(src, path, f"must be a positive number, got {val!r}")
    if nonneg and not f >= 0:
        raise _err(src, path, f"must be >= 0, got {val!r}")
    return f


def _pair(src: str, path: str, val: Any, *, ordered: bool = False) -> tuple[float, float]:
    if not isinstance(val, (list, tuple)) or len(val) != 2:
        raise _err(src, path, f"must be a list of 2 numbers, got {val!r}")
    a, b = (_num(src, f"{path}[{i}]", x) for i, x in enumerate(val))
    if ordered and a > b:
        raise _err(src, path, f"lower bound {a} exceeds upper bound {b}")
    return a, b


def _section(src: str, data: dict[str, Any], key: str) -> dict[str, Any]:
    sec = data.get(key, {})
    if sec is None:
        return {}
    if not isinstance(sec, dict):
        raise _err(src, key, f"must be a mapping, got {type(sec).__name__}")
    return sec


def _check_keys(src: str, where: str, sec: dict[str, Any], allowed: set[str]) -> None:
    for k in sec:
        if k not in allowed:
            raise _err(src, f"{where}.{k}" if where else str(k), f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _simple_dc(src: str, where: str, cls: type[Any], sec: dict[str, Any], tuple_keys: tuple[str, ...] = ()) -> Any:
    names = {f.name: f for f in fields(cls)}
    _check_keys(src, where, sec, set(names))
    values: dict[str, Any] = {}
    for k, val in sec.items():
        default = names[k].default
        if k in tuple_keys:
            values[k] = _pair(src, f"{where}.{k}", val, ordered=True)
        elif isinstance(default, tuple):
            if not isinstance(val, (list, tuple)) or not val:
                raise _err(src, f"{where}.{k}", f"must be a non-empty list of numbers, got {val!r}")
            values[k] = tuple(_num(src, f"{where}.{k}[{i}]", x, nonneg=True) for i, x in enumerate(val))
        elif isinstance(default, bool):
            if not isinstance(val, bool):
                raise _err(src, f"{where}.{k}", f"must be true or false, got {val!r}")
            values[k] = val
        elif isinstance(default, int) and not isinstance(default, bool):
            if isinstance(val, bool) or not isinstance(val, int):
                raise _err(src, f"{where}.{k}", f"must be an integer, got {val!r}")
            values[k] = val
        elif isinstance(default, float):
            values[k] = _num(src, f"{where}.{k}", val, allow_inf=math.isinf(default))
        else:
            values[k] = val
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        if msg.startswith(f"{where}."):
            raise MissionError(f"{src}: {msg}") from exc
        raise _err(src, where, msg) from exc


def mission_from_mapping(data: Any, source: str = "<mapping>") -> Mission:
    """Validate a parsed YAML mapping and build a :class:`Mission`.

    Raises:
        MissionError: naming the first invalid field and the reason.
    """
    src = source
    if not isinstance(data, dict):
        raise MissionError(f"{src}: top level must be a mapping, got {type(data).__name__}")
    allowed = {"name", "description", "seed", "method", "structure", "reference", "areas", "time", "obstacles",
               "breakdown", "initial", "metrics", "airframe", "law", "planner", "baseline", "safety", "mavlink",
               "observation", "join", "scale"}
    _check_keys(src, "", data, allowed)
    if "scale" in data:
        return apply_scale(mission_from_mapping({k: v for k, v in data.items() if k != "scale"}, src),
                           data["scale"], src)
    name = data.get("name", Path(src).stem)
    if not isinstance(name, str) or not name:
        raise _err(src, "name", f"must be a non-empty string, got {name!r}")
    seed = data.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(src, "seed", f"must be a non-negative integer, got {seed!r}")
    method = data.get("method", "ltm")
    if method not in ("ltm", "olfati-saber"):
        raise _err(src, "method", f"must be 'ltm' or 'olfati-saber', got {method!r}")

    st = _section(src, data, "structure")
    _check_keys(src, "structure", st, {"block_rows", "block_cols", "spacing", "a", "b", "block_size"})
    if "block_rows" in st or "block_cols" in st:
        rows: list[int] = st.get("block_rows", [])
        cols: list[int] = st.get("block_cols", [])
        for key, val in (("block_rows", rows), ("block_cols", cols)):
            if not isinstance(val, list) or not val or not all(isinstance(x, int) and x > 0 for x in val):
                raise _err(src, f"structure.{key}", f"must be a non-empty list of positive integers, got {val!r}")
    else:
        a, b = st.get("a", 8), st.get("b", 10)
        size = st.get("block_size", [3, 3])
        for key, val in (("a", a), ("b", b)):
            if isinstance(val, bool) or not isinstance(val, int) or val < 2 or val % 2:
                raise _err(src, f"structure.{key}", f"must be an even integer >= 2 (eq 4), got {val!r}")
        if (not isinstance(size, list) or len(size) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in size)):
            raise _err(src, "structure.block_size", f"must be [n_l, m_k] positive integers, got {size!r}")
        rows, cols = [size[0]] * a, [size[1]] * b
    spacing = _pair(src, "structure.spacing", st.get("spacing", [1.5, 1.5]))
    if spacing[0] <= 0 or spacing[1] <= 0:
        raise _err(src, "structure.spacing", f"must be positive, got {list(spacing)}")
    try:
        structure = build_structure(rows, cols, spacing[0], spacing[1])
    except ValueError as exc:
        raise _err(src, "structure", str(exc)) from exc

    ref = _section(src, data, "reference")
    _check_keys(src, "reference", ref, {"start", "velocity", "start_centre"})
    pr = _pair(src, "reference.velocity", ref.get("velocity", [0.24, 0.32]))
    if "start" in ref and "start_centre" in ref:
        raise _err(src, "reference", "give either start (q^r(0)) or start_centre (formation centre), not both")
    if "start" in ref:
        qr0 = _pair(src, "reference.start", ref["start"])
    else:
        c = _pair(src, "reference.start_centre", ref.get("start_centre", [25.0, -5.0]))
        qr0 = (c[0] - float(structure.centre[0]), c[1] - float(structure.centre[1]))

    areas = _section(src, data, "areas")
    _check_keys(src, "areas", areas, {"A", "B"})
    area: dict[str, tuple[float, float, float, float]] = {}
    for key, default in (("A", (0.0, 50.0, -30.0, 20.0)), ("B", (90.0, 140.0, 90.0, 140.0))):
        val = areas.get(key, list(default))
        if not isinstance(val, list) or len(val) != 4:
            raise _err(src, f"areas.{key}", f"must be [x_min, x_max, y_min, y_max], got {val!r}")
        x0, x1, y0, y1 = (_num(src, f"areas.{key}[{i}]", x) for i, x in enumerate(val))
        xs = (x0, x1, y0, y1)
        if xs[0] >= xs[1] or xs[2] >= xs[3]:
            raise _err(src, f"areas.{key}", f"min must be below max, got {list(xs)}")
        area[key] = xs

    tcfg = _simple_dc(src, "time", TimeConfig, _section(src, data, "time"))

    osec = _section(src, data, "obstacles")
    _check_keys(src, "obstacles", osec, {"circles", "random"})
    circles = []
    for i, c in enumerate(osec.get("circles", []) or []):
        if not isinstance(c, dict):
            raise _err(src, f"obstacles.circles[{i}]", "must be a mapping with centre and radius")
        _check_keys(src, f"obstacles.circles[{i}]", c, {"centre", "radius"})
        if "centre" not in c or "radius" not in c:
            raise _err(src, f"obstacles.circles[{i}]", "needs both centre and radius")
        cx, cy = _pair(src, f"obstacles.circles[{i}].centre", c["centre"])
        r = _num(src, f"obstacles.circles[{i}].radius", c["radius"], positive=True)
        circles.append((cx, cy, r))
    rnd = osec.get("random", {}) or {}
    if not isinstance(rnd, dict):
        raise _err(src, "obstacles.random", "must be a mapping")
    _check_keys(src, "obstacles.random", rnd, {"count", "radius", "arc", "lateral", "min_gap"})
    count = rnd.get("count", 0)
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise _err(src, "obstacles.random.count", f"must be a non-negative integer, got {count!r}")
    ocfg = ObstacleConfig(
        circles=tuple(circles),
        random_count=count,
        radius=_pair(src, "obstacles.random.radius", rnd.get("radius", [1.0, 3.0]), ordered=True),
        arc=_pair(src, "obstacles.random.arc", rnd.get("arc", [45.0, 105.0]), ordered=True),
        lateral=_pair(src, "obstacles.random.lateral", rnd.get("lateral", [-15.0, 15.0]), ordered=True),
        min_gap=_num(src, "obstacles.random.min_gap", rnd.get("min_gap", 8.0), nonneg=True),
    )
    if ocfg.radius[0] <= 0:
        raise _err(src, "obstacles.random.radius", f"radii must be positive, got {list(ocfg.radius)}")

    air = _simple_dc(src, "airframe", AirframeLimits, _section(src, data, "airframe"))
    joins = _parse_join(src, data.get("join"), structure, rows, cols, spacing, qr0, pr, tcfg, air, circles)
    if joins:
        structure = build_structure(rows, cols, spacing[0], spacing[1], extra_blocks=tuple(j.block for j in joins))

    bsec = _section(src, data, "breakdown")
    _check_keys(src, "breakdown", bsec, {"t", "groups", "middle", "t_window", "middle_pool"})
    groups = bsec.get("groups", []) or []
    if not isinstance(groups, list) or not all(isinstance(g, int) and not isinstance(g, bool) for g in groups):
        raise _err(src, "breakdown.groups", f"must be a list of group ids, got {groups!r}")
    for g in groups:
        if not 0 <= g < structure.n_groups:
            raise _err(src, "breakdown.groups", f"group id {g} outside 0..{structure.n_groups - 1}")
    middle = bsec.get("middle", 0)
    if isinstance(middle, bool) or not isinstance(middle, int) or not 0 <= middle <= structure.n_groups:
        raise _err(src, "breakdown.middle", f"must be an integer in 0..{structure.n_groups}, got {middle!r}")
    pool = bsec.get("middle_pool", 0)
    if isinstance(pool, bool) or not isinstance(pool, int) or not 0 <= pool <= structure.n_groups:
        raise _err(src, "breakdown.middle_pool", f"must be an integer in 0..{structure.n_groups}, got {pool!r}")
    if 0 < pool < middle:
        raise _err(src, "breakdown.middle_pool", f"must be at least middle={middle}, got {pool}")
    t_nom = _num(src, "breakdown.t", bsec.get("t", math.inf), nonneg=True, allow_inf=True)
    t_win = _num(src, "breakdown.t_window", bsec.get("t_window", 0.0), nonneg=True)
    if math.isfinite(t_nom) and t_win > t_nom:
        raise _err(src, "breakdown.t_window", f"must not exceed t={t_nom} (no breakdown before t = 0), got {t_win}")
    bcfg = BreakdownConfig(t=t_nom, groups=tuple(groups), middle=middle, t_nominal=t_nom, t_window=t_win,
                           middle_pool=pool)

    icfg = _simple_dc(src, "initial", InitialConfig, _section(src, data, "initial"), tuple_keys=("speed",))
    mcfg = _simple_dc(src, "metrics", MetricConfig, _section(src, data, "metrics"))
    for key in ("d_coll", "window", "t_hold", "d_infl"):
        _num(src, f"metrics.{key}", getattr(mcfg, key), positive=True)
    try:
        law = params_from_mapping(LawParams, _section(src, data, "law"), "law")
        planner = params_from_mapping(PlannerParams, _section(src, data, "planner"), "planner")
        base = params_from_mapping(OlfatiParams, _section(src, data, "baseline"), "baseline")
        safety = params_from_mapping(SafetyParams, _section(src, data, "safety"), "safety")
    except ValueError as exc:
        raise MissionError(f"{src}: {exc}") from exc
    mv = _section(src, data, "mavlink")
    _check_keys(src, "mavlink", mv, {"signing_passphrase_env", "adapter", "profile", "clock", "position", "traffic",
                                     "timing", "start"})
    adapter = mv.get("adapter", "auto")
    if adapter not in ("auto", "speed_yawrate", "velocity", "arduplane"):
        raise _err(src, "mavlink.adapter", f"must be auto, speed_yawrate, velocity or arduplane, got {adapter!r}")
    profile = mv.get("profile", "fwswarm")
    if profile not in ("fwswarm", "arduplane", "arduplane-sitl"):
        raise _err(src, "mavlink.profile", f"must be fwswarm, arduplane or arduplane-sitl, got {profile!r}")
    choices: dict[str, str] = {}
    for key, options in (("position", ("local", "global")), ("traffic", ("members", "relay")),
                         ("timing", ("frames", "arrival"))):
        value = mv.get(key, options[0])
        if value not in options:
            raise _err(src, f"mavlink.{key}", f"must be {' or '.join(options)}, got {value!r}")
        choices[key] = str(value)
    clock = mv.get("clock", "lockstep")
    if clock not in ("lockstep", "realtime"):
        raise _err(src, "mavlink.clock", f"must be lockstep or realtime, got {clock!r}")
    start = mv.get("start", "air")
    if start not in ("air", "ground"):
        raise _err(src, "mavlink.start", f"must be air or ground, got {start!r}")
    if start == "ground":
        if choices["timing"] != "arrival" or clock != "realtime":
            raise _err(src, "mavlink.start", "ground needs mavlink.clock: realtime and mavlink.timing: arrival (the "
                                             "take-off runs on the autopilots' own clocks before the formation's t = 0)")
        if joins:
            raise _err(src, "mavlink.start", "ground cannot be combined with join groups (they launch in the air)")
    sign_env = mv.get("signing_passphrase_env")
    if sign_env is not None and (not isinstance(sign_env, str) or not sign_env.strip()):
        raise _err(src, "mavlink.signing_passphrase_env", f"must be an environment variable name, got {sign_env!r}")
    observation = data.get("observation", "ideal")
    if observation not in OBSERVATIONS:
        raise _err(src, "observation", f"must be one of {', '.join(OBSERVATIONS)}, got {observation!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(src, "description", "must be a string")
    return realise_breakdown(Mission(
        name=name, description=desc, seed=seed, method=method, structure=structure,
        block_rows=tuple(rows), block_cols=tuple(cols), spacing=spacing, qr0=qr0, pr=pr,
        area_a=area["A"], area_b=area["B"], time=tcfg, obstacles=ocfg, breakdown=bcfg, initial=icfg,
        metrics=mcfg, airframe=air, law=law, planner=planner, baseline=base, safety=safety,
        signing_passphrase_env=sign_env, mavlink_adapter=adapter, mavlink_profile=profile, mavlink_clock=clock,
        mavlink_position=choices["position"], mavlink_traffic=choices["traffic"], mavlink_timing=choices["timing"],
        mavlink_start=str(start), observation=observation, source=src, join=joins,
    ))


_JOIN_OVERLAP_WINDOW = 10.0
"""Launches less than this many seconds apart are checked against each other (s; the earlier one
predicted straight on at its launch velocity)."""


def _ints2(src: str, path: str, val: Any, what: str) -> tuple[int, int]:
    if (not isinstance(val, (list, tuple)) or len(val) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in val)):
        raise _err(src, path, f"must be {what} (two positive integers), got {val!r}")
    return int(val[0]), int(val[1])


def _parse_join(src: str, raw: Any, base: Structure, rows: list[int], cols: list[int],
                spacing: tuple[float, float], qr0: tuple[float, float], pr: tuple[float, float], tcfg: TimeConfig,
                air: AirframeLimits, circles: list[tuple[float, float, float]]) -> tuple[JoinConfig, ...]:
    """Validate the mission's ``join:`` list and resolve every group's block (see :class:`JoinConfig`).

    Checks, each a one-line :class:`MissionError` naming the entry and field: the keys and their types; ``t``
    inside the run (0 < t < t_end) and on the dt grid; the launch speed within the airframe's limits; a named
    block inside the structure, reserved (l + k even) and not given twice; a block size that matches the
    block; a free block left for every join; and the launch layout at least one slot spacing (the smaller of
    ``structure.spacing``) from the nominal formation at the launch time, from every explicit obstacle
    circle's surface and from every other join launched less than 10 s before or after (that one predicted
    straight on at its launch velocity).
    """
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise _err(src, "join", f"must be a list of groups to launch later, got {type(raw).__name__}")
    a, b = len(rows), len(cols)
    entries: list[dict[str, Any]] = []
    named: dict[tuple[int, int], int] = {}
    for n, e in enumerate(raw):
        w = f"join[{n}]"
        if not isinstance(e, dict):
            raise _err(src, w, "must be a mapping with t and at")
        _check_keys(src, w, e, {"t", "at", "velocity", "block", "block_size"})
        for key in ("t", "at"):
            if key not in e:
                raise _err(src, f"{w}.{key}", "is required")
        t = _num(src, f"{w}.t", e["t"])
        if not 0.0 < t < tcfg.t_end:
            raise _err(src, f"{w}.t", f"must be inside the run (0 < t < time.t_end = {tcfg.t_end:g} s), got {t:g}")
        if abs(t / tcfg.dt - round(t / tcfg.dt)) > 1e-6:
            raise _err(src, f"{w}.t", f"must be a multiple of time.dt = {tcfg.dt:g} s, got {t:g}")
        at = _pair(src, f"{w}.at", e["at"])
        vel = _pair(src, f"{w}.velocity", e.get("velocity", list(pr)))
        speed = math.hypot(*vel)
        if not air.v_min - 1e-12 <= speed <= air.v_max + 1e-12:
            raise _err(src, f"{w}.velocity", f"speed {speed:g} m/s outside the airframe's [v_min, v_max] = "
                                             f"[{air.v_min:g}, {air.v_max:g}] m/s")
        size = _ints2(src, f"{w}.block_size", e["block_size"], "[n_l, m_k]") if "block_size" in e else None
        block = None
        if "block" in e:
            l, k = _ints2(src, f"{w}.block", e["block"], "[l, k]")
            if not (l <= a and k <= b):
                raise _err(src, f"{w}.block", f"block ({l}, {k}) is outside the {a} x {b} structure")
            if block_is_occupied(l, k):
                raise _err(src, f"{w}.block", f"block ({l}, {k}) holds a group of the structure (eq. 4: l + k odd); "
                                              "a join needs a reserved block (l + k even)")
            if (l, k) in named:
                raise _err(src, f"{w}.block", f"block ({l}, {k}) is already given to join[{named[(l, k)]}]")
            shape = (rows[l - 1], cols[k - 1])
            if size is not None and size != shape:
                raise _err(src, f"{w}.block_size", f"block ({l}, {k}) holds {shape[0]} x {shape[1]} UAVs, "
                                                   f"got {list(size)}")
            named[(l, k)] = n
            block = (l, k)
        entries.append({"t": t, "at": at, "vel": vel, "size": size, "block": block})
    blocks = resolve_join_blocks(entries, base, qr0, pr)
    row0 = np.concatenate([[0], np.cumsum(rows)])
    col0 = np.concatenate([[0], np.cumsum(cols)])
    out = []
    for n, e in enumerate(entries):
        got = blocks[n]
        if got is None:
            want = f" of {e['size'][0]} x {e['size'][1]}" if e["size"] else ""
            raise _err(src, f"join[{n}].block", f"no free reserved block{want} is left for this group")
        l, k = got
        out.append(JoinConfig(group=base.n_groups + n, t=e["t"], at=e["at"], velocity=e["vel"], block=(l, k),
                              block_size=(rows[l - 1], cols[k - 1]), picked=e["block"] is None))
    # launch layouts: at + the block's slot pattern about its centre
    layouts = []
    for j in out:
        l, k = j.block
        ii, jj = np.meshgrid(np.arange(j.block_size[0]), np.arange(j.block_size[1]), indexing="ij")
        sx = (col0[k - 1] + jj.ravel()) * spacing[0]
        sy = (row0[l - 1] + ii.ravel()) * spacing[1]
        pat = np.stack([sx - sx.mean(), sy - sy.mean()], axis=1)
        layouts.append(np.asarray(j.at) + pat)
    clear = min(spacing)
    for n, j in enumerate(out):
        p = layouts[n]
        nominal = np.asarray(qr0) + np.asarray(pr) * j.t + base.slot
        d = float(np.min(np.hypot(*(p[:, None, :] - nominal[None, :, :]).transpose(2, 0, 1))))
        if d < clear:
            raise _err(src, f"join[{n}].at", f"the launch layout comes within {d:.2f} m of the formation's nominal "
                                             f"slots at t = {j.t:g} s (at least {clear:g} m); launch it farther away")
        for c, (cx, cy, r) in enumerate(circles):
            gap = float(np.min(np.hypot(p[:, 0] - cx, p[:, 1] - cy))) - r
            if gap < clear:
                raise _err(src, f"join[{n}].at", f"the launch layout comes within {gap:.2f} m of obstacles.circles[{c}] "
                                                 f"(at least {clear:g} m)")
        for m, o in enumerate(out):
            if m == n or not (o.t <= j.t and (o.t < j.t or m < n)) or j.t - o.t > _JOIN_OVERLAP_WINDOW:
                continue
            q = layouts[m] + np.asarray(o.velocity) * (j.t - o.t)
            d = float(np.min(np.hypot(*(p[:, None, :] - q[None, :, :]).transpose(2, 0, 1))))
            if d < clear:
                raise _err(src, f"join[{n}]", f"its launch overlaps join[{m}]'s: {d:.2f} m apart at t = {j.t:g} s "
                                              f"(at least {clear:g} m)")
    return tuple(out)


def resolve_join_blocks(entries: list[dict[str, Any]], base: Structure, qr0: tuple[float, float],
                        pr: tuple[float, float]) -> list[tuple[int, int] | None]:
    """The block of every join (the ground station's deterministic pick for those that name none).

    Args:
        entries: per join ``t`` (s), ``at`` (m, ENU), ``block`` ((l, k) or None) and ``size`` ((n_l, m_k) or None).
        base: the structure without the joins.
        qr0, pr: q^r(0) (m) and p^r (m/s).

    Returns:
        Per entry its (l, k), or None when no free reserved block (of the wanted size) is left. Named blocks
        are reserved first; then, in launch order (``t``, then list order), each join without one gets the
        free reserved block of its size on the edge of the structure (first or last block row or column: a
        group flies into it from outside without passing between other groups; inner blocks only when no edge
        block is left) whose nominal centre q^r(t) + B at its launch time is nearest to ``at`` (ties: the
        smallest (l, k)).
    """
    taken = {e["block"] for e in entries if e["block"] is not None}
    out: list[tuple[int, int] | None] = [e["block"] for e in entries]
    row0 = np.concatenate([[0], np.cumsum(base.n_l)])
    col0 = np.concatenate([[0], np.cumsum(base.m_k)])
    free = reserved_blocks(base)
    for n in sorted(range(len(entries)), key=lambda i: (entries[i]["t"], i)):
        e = entries[n]
        if e["block"] is not None:
            continue
        best: tuple[bool, float, tuple[int, int]] | None = None
        for l, k in free:
            if (l, k) in taken or (e["size"] is not None and e["size"] != (base.n_l[l - 1], base.m_k[k - 1])):
                continue
            cx = qr0[0] + pr[0] * e["t"] + (col0[k - 1] + 0.5 * (base.m_k[k - 1] - 1)) * base.dx
            cy = qr0[1] + pr[1] * e["t"] + (row0[l - 1] + 0.5 * (base.n_l[l - 1] - 1)) * base.dy
            inner = not (l in (1, len(base.n_l)) or k in (1, len(base.m_k)))
            key = (inner, round(math.hypot(cx - e["at"][0], cy - e["at"][1]), 9), (l, k))
            if best is None or key < best:
                best = key
        if best is not None:
            out[n] = best[2]
            taken.add(best[2])
    return out


def apply_scale(m: Mission, sec: Any, src: str) -> Mission:
    """The ``scale:`` section applied to the paper-scale mission ``m`` (``docs/scale.md``).

    ``scale: {length: L, speed: V, pinned: {...}}``: every field is multiplied by its factor
    (:func:`gcs.mission.scale.scale_mission`), then the ``pinned`` values -- a mapping laid out like the mission's
    sections ``time``, ``initial``, ``metrics``, ``airframe``, ``law``, ``planner``, ``baseline``,
    ``safety``, in SI units, not scaled -- replace the scaled ones and the sections are validated again.
    E.g. ``pinned: {time: {dt: 0.1, control_period: 0.1}}`` keeps a 10 Hz autopilot's rate at any scale.

    Raises:
        MissionError: naming ``scale.<key>`` and the reason.
    """
    from gcs.mission.scale import SECTIONS, scale_mission

    if not isinstance(sec, dict):
        raise _err(src, "scale", f"must be a mapping {{length: L, speed: V}}, got {type(sec).__name__}")
    _check_keys(src, "scale", sec, {"length", "speed", "pinned"})
    lv = []
    for key in ("length", "speed"):
        if key not in sec:
            raise _err(src, f"scale.{key}", "missing (scale needs both length and speed)")
        lv.append(_num(src, f"scale.{key}", sec[key], positive=True))
    out = realise_breakdown(scale_mission(m, lv[0], lv[1]))
    pins = sec.get("pinned") or {}
    if not isinstance(pins, dict):
        raise _err(src, "scale.pinned", f"must be a mapping of sections, got {type(pins).__name__}")
    _check_keys(src, "scale.pinned", pins, set(SECTIONS))
    for name, pin in pins.items():
        where = f"scale.pinned.{name}"
        if not isinstance(pin, dict):
            raise _err(src, where, f"must be a mapping, got {type(pin).__name__}")
        current = getattr(out, name)
        merged = {f.name: getattr(current, f.name) for f in fields(current)}
        _check_keys(src, where, pin, set(merged))
        merged.update(pin)
        if name in ("time", "initial", "metrics", "airframe"):
            new = _simple_dc(src, where, type(current), merged, tuple_keys=("speed",) if name == "initial" else ())
        else:
            try:
                new = params_from_mapping(type(current), merged, where)
            except ValueError as exc:
                raise MissionError(f"{src}: {exc}") from exc
        if name == "metrics":
            for key in ("d_coll", "window", "t_hold", "d_infl"):
                _num(src, f"{where}.{key}", getattr(new, key), positive=True)
        out = replace(out, **{name: new})
    return out


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission YAML file.

    Raises:
        MissionError: unreadable file, YAML syntax error or invalid field (one line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"{p}: cannot read mission: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise MissionError(f"{p}: not a mission YAML file: not UTF-8 text (byte {exc.start})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "?"
        if isinstance(exc, yaml.reader.ReaderError):  # binary or control characters, no line/column mark
            ch = exc.character
            code = ord(ch) if isinstance(ch, str) and len(ch) == 1 else int(ch) if isinstance(ch, int) else 0
            raise MissionError(f"{p}: not a mission YAML file: unacceptable character #x{code:04x} "
                               f"at position {exc.position}") from exc
        what = " ".join(str(getattr(exc, "problem", None) or exc).split())  # one line
        raise MissionError(f"{p}: YAML syntax error at {where}: {what}") from exc
    return mission_from_mapping(data, str(p))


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
