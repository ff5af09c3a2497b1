"""The one vehicle model: a compiled fleet step shared by ``fwswarm sim`` and ``fwswarm vehicles``.

Theory of operation
-------------------
:func:`fleet_step` advances N aircraft by one step ``dt`` from time ``t``. The in-process engine
(:func:`gcs.engine.core.run_steps`) calls it inside its compiled loop after the controllers have written
their setpoints into the state; the simulated autopilots (:class:`vehicle_sim.autopilot.Fleet`)
call it once per physics step after the MAVLink handlers have done the same. One step:

0. *Launch*: an aircraft with a finite ``launch_t`` (a group that joins later) is not flying before it:
   not ``alive`` (so nobody senses it, no traffic list holds it, no collision check sees it) and not
   integrated; from ``launch_t`` on (checked at the start of the step, :func:`apply_launches`; a caller
   whose controllers run first launches it before them) it flies from where it waited. The pair list
   is rebuilt at once.
1. *Collision pairs*: every ``REBUILD`` steps the pairs (i < j) closer than the collision range
   plus a skin are rebuilt (a Verlet list; pairs cannot close more than the skin in between and
   every check below uses the true distance, so this equals a rebuild at every step).
2. *Breakdown*: from ``breakdown_t`` on (checked at the start of the step; a caller whose
   controllers run before the step calls :func:`apply_breakdowns` first, so they see it) an
   aircraft is ``failed``: it ignores setpoints and flies east at v_min as hard as the limits allow.
3. *Setpoint tracking* for each live aircraft (:data:`SP_ACCEL` .. :data:`SP_POINT`, below),
   or the breakdown command for a broken-down one; the speed target ``v_tgt`` slews towards
   ``v_sp`` at most ``v_up`` / ``v_down`` m/s^2 (``inf``: at once, the fwswarm profile).
   The airframe then applies saturation (12)-(13) and the semi-implicit Euler step of (45)
   (:mod:`vehicle_sim.airframe`), altitude towards its target at ``alt_rate``.
   An aircraft on the ground (``airborne`` false: a ground start, :mod:`vehicle_sim.autopilot`) is skipped:
   its autopilot moves it on its take-off run and makes it airborne at rotation.
4. *Collisions* after the step (between airborne aircraft only): aircraft-aircraft closer than ``d_coll`` (centre distance) and
   aircraft-obstacle closer than ``r_coll`` (surface gap) are recorded as
   :class:`CollisionEvent` rows in a :class:`CollisionLog`; every aircraft involved is *removed*
   (``alive = False``): it stops, is no longer sensed, no longer in traffic lists or collision
   checks. The smallest separation (below 2 m) and obstacle gap are tracked in :class:`FleetStats`.

Setpoint kinds (``sp_kind``; units m, s, rad, ENU, turn rates counter-clockwise positive):

* ``SP_ACCEL`` -- overloads held as given: ``nv_sp`` (m/s^2) and ``r_sp`` (rad/s); the paper's
  direct-overload model (``fwswarm sim`` with ``time.command: accel``).
* ``SP_RATE`` -- forward speed ``v_sp`` + turn rate ``r_sp`` (autopilot inner loop: speed held
  with time constant ``tau_v``).
* ``SP_COURSE`` -- forward speed + course ``chi_sp``: turn rate ``wrap(chi_sp - phi) / tau_chi``
  (rate law), or with ``err_sat > 0`` the bank law of :func:`_bank_law_rate` (the arduplane profile).
* ``SP_LOITER`` -- circle about ``tgt`` at radius ``|tgt_r|`` (clockwise when ``tgt_r > 0``):
  course from a vector field (straight in from far away, the tangent on the circle) plus the
  circle's feed-forward turn rate.
* ``SP_POINT`` -- fly the course to ``tgt``.

The course-type kinds (COURSE, LOITER, POINT) cap the turn rate at ``a_lat / v`` (a lateral
acceleration limit, m/s^2; ``inf`` = none, the airframe limits still apply). Every kind but
SP_ACCEL then passes the turn rate through a first-order lag ``tau_r`` (the roll-in of a real
autopilot; 0 = none, the fwswarm profile and the engine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, NamedTuple

import numpy as np
from numba import njit

from swarm.neighbors import neighbor_lists

from .airframe import (
    G0,
    LIM_V_MAX,
    breakdown_command_s,
    integrate_cs_s,
    saturate_s,
    track_setpoint_s,
    wrap_angle_s,
)
from .layout import Field, allocate

__all__ = ["SP_ACCEL", "SP_RATE", "SP_COURSE", "SP_LOITER", "SP_POINT", "KIND_AIRCRAFT", "KIND_OBSTACLE",
           "REBUILD", "VehicleState", "FleetParams", "PairWork", "CollisionLog", "FleetStats", "CollisionEvent",
           "fleet_step", "prepare_pairs", "pairs_from_lists", "limits_uniform", "apply_breakdowns", "apply_launches",
           "new_state",
           "new_pair_work", "new_collision_log", "new_stats", "drain_collisions", "grow_pair_work"]

SP_ACCEL = 0
SP_RATE = 1
SP_COURSE = 2
SP_LOITER = 3
SP_POINT = 4
KIND_AIRCRAFT = 0
KIND_OBSTACLE = 1
REBUILD = 5
"""Steps between two rebuilds of the collision pair list."""
_NEAR = 2.0
"""Separations below max(_NEAR, _NEAR_PER_DCOLL d_coll) (m) are tracked exactly in FleetStats.min_sep
(larger ones are not seen: min_sep stays inf). 2 m = 5 collision distances at the paper's scale; the
factor keeps a scaled mission's tracking range its image (docs/scale.md)."""
_NEAR_PER_DCOLL = 5.0
_LOITER_K = 1.0
"""Vector-field gain of SP_LOITER: course offset atan(K (d - R) / R) inwards of the tangent."""

_N = "N"
F8 = np.float64


class VehicleState(NamedTuple):
    """State of N aircraft (one row per aircraft); the single definition both runners use."""

    pos: Annotated[np.ndarray, Field((_N, 2), doc="ENU position (m)")]
    phi: Annotated[np.ndarray, Field((_N,), doc="heading (rad, CCW from east)")]
    v: Annotated[np.ndarray, Field((_N,), doc="forward speed (m/s)")]
    cph: Annotated[np.ndarray, Field((_N,), fill=1.0, doc="cos(phi), kept up to date by the step")]
    sph: Annotated[np.ndarray, Field((_N,), doc="sin(phi), kept up to date by the step")]
    alt: Annotated[np.ndarray, Field((_N,), doc="altitude above the origin (m, up)")]
    alt_target: Annotated[np.ndarray, Field((_N,), doc="altitude target (m)")]
    alt_rate: Annotated[np.ndarray, Field((_N,), fill=2.0, doc="climb/sink rate towards alt_target (m/s)")]
    alive: Annotated[np.ndarray, Field((_N,), np.bool_, True, "not collided (collided aircraft are removed)")]
    failed: Annotated[np.ndarray, Field((_N,), np.bool_, False, "broken down (flies east at v_min)")]
    breakdown_t: Annotated[np.ndarray, Field((_N,), fill=math.inf, doc="time the breakdown starts (s)")]
    bd_next: Annotated[np.ndarray, Field((1,), fill=-math.inf, doc="earliest breakdown_t not yet applied (s; "
                                                               "-inf: not known yet)")]
    flew_healthy: Annotated[np.ndarray, Field((_N,), np.bool_, False,
                                              "flew its setpoint in the last step (alive, not failed)")]
    sp_kind: Annotated[np.ndarray, Field((_N,), np.int64, SP_COURSE, "setpoint kind SP_*")]
    v_sp: Annotated[np.ndarray, Field((_N,), doc="commanded forward speed (m/s)")]
    v_tgt: Annotated[np.ndarray, Field((_N,), doc="speed target after slewing towards v_sp (m/s)")]
    v_up: Annotated[np.ndarray, Field((_N,), fill=math.inf, doc="speed-target slew limit up (m/s^2)")]
    v_down: Annotated[np.ndarray, Field((_N,), fill=math.inf, doc="speed-target slew limit down (m/s^2)")]
    nv_sp: Annotated[np.ndarray, Field((_N,), doc="SP_ACCEL tangential acceleration (m/s^2)")]
    r_sp: Annotated[np.ndarray, Field((_N,), doc="SP_RATE / SP_ACCEL turn rate (rad/s, CCW)")]
    chi_sp: Annotated[np.ndarray, Field((_N,), doc="SP_COURSE course (rad, ENU)")]
    a_lat: Annotated[np.ndarray, Field((_N,), fill=math.inf, doc="lateral-acceleration cap (m/s^2)")]
    err_sat: Annotated[np.ndarray, Field((_N,), doc="SP_COURSE bank law: course error (rad) at which the bank "
                                                    "reaches its cap; 0: rate law")]
    tgt: Annotated[np.ndarray, Field((_N, 2), doc="SP_LOITER centre / SP_POINT point (m, ENU)")]
    tgt_r: Annotated[np.ndarray, Field((_N,), fill=1.0, doc="SP_LOITER radius (m; > 0 clockwise)")]
    r_act: Annotated[np.ndarray, Field((_N,), doc="turn-rate command after the roll-in lag (rad/s, CCW)")]
    n_v: Annotated[np.ndarray, Field((_N,), doc="applied tangential acceleration, last step (m/s^2)")]
    n_psi: Annotated[np.ndarray, Field((_N,), doc="applied turn rate, last step (rad/s, CCW)")]
    path: Annotated[np.ndarray, Field((_N,), doc="path length flown (m)")]
    # autopilot state (used by the MAVLink handlers; the in-process engine leaves the defaults)
    home: Annotated[np.ndarray, Field((_N, 2), doc="home position (m, ENU)")]
    mode: Annotated[np.ndarray, Field((_N,), np.int64, 15, "ArduPlane custom mode")]
    armed: Annotated[np.ndarray, Field((_N,), np.bool_, True, "armed")]
    faults: Annotated[np.ndarray, Field((_N,), np.int64, 0, "autopilot failsafe bits (vehicle_sim.autopilot.Fault)")]
    last_sp_t: Annotated[np.ndarray, Field((_N,), fill=math.nan, doc="time of the last accepted setpoint (s)")]
    # late launches (a group that joins the formation later): not flying before launch_t
    launch_t: Annotated[np.ndarray, Field((_N,), fill=-math.inf, doc="launch time (s); -inf: flying from the start")]
    launched: Annotated[np.ndarray, Field((_N,), np.bool_, True, "launched (before: not alive, not integrated, "
                                                                  "not sensed, not checked)")]
    ln_next: Annotated[np.ndarray, Field((1,), fill=-math.inf, doc="earliest launch_t not yet applied (s; "
                                                               "-inf: not known yet)")]
    # ground start (mavlink.start: ground): on the ground, powered, until the autopilot takes off
    airborne: Annotated[np.ndarray, Field((_N,), np.bool_, True, "in the air (false: on the ground -- not integrated "
                                                                  "by the step, in no collision check, not sensed)")]


class FleetParams(NamedTuple):
    """Parameters of one fleet step."""

    dt: float
    """step (s)"""
    d_coll: float
    """aircraft-aircraft collision distance (m)"""
    r_coll: float
    """aircraft radius for obstacle collisions (m)"""
    lim_uniform: bool
    """every row of ``lim`` is the same (set by :func:`limits_uniform`; lets the step use row 0)"""
    lim: Annotated[np.ndarray, Field((_N, 6), doc="limits rows (swarm.airframe.limits_array)")]
    tau_v: Annotated[np.ndarray, Field((_N,), fill=0.05, doc="speed-hold time constant (s)")]
    tau_chi: Annotated[np.ndarray, Field((_N,), fill=0.5, doc="course-hold time constant (s)")]
    tau_r: Annotated[np.ndarray, Field((_N,), doc="turn-rate lag (roll-in) time constant (s); 0: none")]
    bank_eff: Annotated[np.ndarray, Field((_N,), fill=1.0, doc="bank law: turn rate = g tan(bank_eff bank) / v")]
    obs_c: Annotated[np.ndarray, Field(("K", 2), doc="obstacle centres (m)")]
    obs_r: Annotated[np.ndarray, Field(("K",), doc="obstacle radii (m)")]


class PairWork(NamedTuple):
    """Collision pair list (Verlet) and its neighbour-search buffers."""

    nb_ptr: Annotated[np.ndarray, Field(("N1",), np.int64, 0)]
    nb_idx: Annotated[np.ndarray, Field(("C",), np.int64, 0)]
    cl_ptr: Annotated[np.ndarray, Field(("N1",), np.int64, 0)]
    cl_idx: Annotated[np.ndarray, Field(("C",), np.int64, 0)]
    since: Annotated[np.ndarray, Field((1,), np.int64, 1 << 30, "steps since the last rebuild")]
    needed: Annotated[np.ndarray, Field((1,), np.int64, 0, "capacity needed after an overflow")]


class CollisionLog(NamedTuple):
    """Collision events of one or more steps (rows beyond the capacity are counted, not kept)."""

    t: Annotated[np.ndarray, Field(("E",), doc="time after the step (s)")]
    i: Annotated[np.ndarray, Field(("E",), np.int64, 0, "aircraft")]
    j: Annotated[np.ndarray, Field(("E",), np.int64, 0, "other aircraft or obstacle index")]
    kind: Annotated[np.ndarray, Field(("E",), np.int64, 0, "KIND_AIRCRAFT or KIND_OBSTACLE")]
    distance: Annotated[np.ndarray, Field(("E",), doc="centre distance or surface gap (m)")]
    n: Annotated[np.ndarray, Field((1,), np.int64, 0, "events recorded (may exceed the capacity)")]


class FleetStats(NamedTuple):
    """Running extrema."""

    min_sep: Annotated[np.ndarray, Field((1,), fill=math.inf, doc="smallest aircraft separation (m)")]
    min_obs_gap: Annotated[np.ndarray, Field((1,), fill=math.inf, doc="smallest obstacle surface gap (m)")]


@dataclass(frozen=True)
class CollisionEvent:
    """One collision (the only collision-event type of the project).

    Attributes:
        t: time (s).
        i: aircraft index.
        j: the other aircraft's index (kind ``"aircraft"``) or the obstacle's index (``"obstacle"``).
        kind: ``"aircraft"`` or ``"obstacle"``.
        distance: centre distance (aircraft) or surface gap (obstacle) at detection (m).
    """

    t: float
    i: int
    j: int
    kind: str
    distance: float

    def as_dict(self) -> dict[str, object]:
        """JSON form: ``{"t", "i", "j", "kind", "distance"}`` (t and distance rounded to 1e-6)."""
        return {"t": round(self.t, 6), "i": self.i, "j": self.j, "kind": self.kind,
                "distance": round(self.distance, 6)}


def limits_uniform(lim: np.ndarray) -> bool:
    """True when every row of a [N, 6] limits array equals the first (FleetParams.lim_uniform)."""
    return bool((lim == lim[:1]).all())


def new_state(n: int, **given: np.ndarray) -> VehicleState:
    """A :class:`VehicleState` for ``n`` aircraft with the field defaults, ``given`` arrays copied in.

    ``cph``/``sph`` are derived from ``phi``, and ``v_tgt`` defaults to ``v_sp`` (which defaults to ``v``).
    A finite ``launch_t`` makes the aircraft wait for its launch: ``launched`` and ``alive`` are false until
    :func:`apply_launches` reaches that time (its ``pos``, ``phi``, ``v`` are where and how it is launched).
    """
    if "v" in given and "v_sp" not in given:
        given["v_sp"] = given["v"]
    if "v_sp" in given and "v_tgt" not in given:
        given["v_tgt"] = given["v_sp"]
    if "launch_t" in given and "launched" not in given:
        given["launched"] = np.asarray(given["launch_t"], dtype=np.float64) == -math.inf
    s = allocate(VehicleState, {"N": n}, **given)
    np.cos(s.phi, out=s.cph)
    np.sin(s.phi, out=s.sph)
    s.alive[~s.launched] = False
    return s


def new_pair_work(n: int, capacity: int | None = None) -> PairWork:
    """Pair-list buffers for ``n`` aircraft (grown by :func:`grow_pair_work` on overflow)."""
    return allocate(PairWork, {"N1": n + 1, "C": max(16, capacity if capacity is not None else 8 * n)})


def grow_pair_work(w: PairWork) -> PairWork:
    """Buffers large enough for the overflow ``w.needed`` reported; forces a rebuild."""
    return allocate(PairWork, {"N1": w.nb_ptr.shape[0], "C": int(w.needed[0] * 1.5) + 16})


def new_collision_log(capacity: int) -> CollisionLog:
    """An empty collision log with room for ``capacity`` events."""
    return allocate(CollisionLog, {"E": max(1, capacity)})


def new_stats() -> FleetStats:
    """Fresh extrema (infinite)."""
    return allocate(FleetStats, {})


def drain_collisions(log: CollisionLog) -> list[CollisionEvent]:
    """Return the events in ``log`` as :class:`CollisionEvent` and empty it.

    Raises:
        RuntimeError: more events happened than the log could hold since the last drain.
    """
    n = int(log.n[0])
    if n > log.t.shape[0]:
        raise RuntimeError(f"collision log overflow: {n} events, capacity {log.t.shape[0]}")
    kinds = ("aircraft", "obstacle")
    out = [CollisionEvent(float(log.t[e]), int(log.i[e]), int(log.j[e]), kinds[int(log.kind[e])],
                          float(log.distance[e])) for e in range(n)]
    log.n[0] = 0
    return out


@njit(cache=True, inline="always")
def _record(ev: CollisionLog, t: float, i: int, j: int, kind: int, distance: float) -> None:
    e = ev.n[0]
    if e < ev.t.shape[0]:
        ev.t[e] = t
        ev.i[e] = i
        ev.j[e] = j
        ev.kind[e] = kind
        ev.distance[e] = distance
    ev.n[0] = e + 1


@njit(cache=True)
def apply_breakdowns(s: VehicleState, t: float) -> int:
    """Mark aircraft whose breakdown time is reached at time ``t`` (s) as failed; returns how many.

    O(1) until the earliest pending breakdown time (``bd_next``) is reached; assign ``bd_next[0] = -inf``
    after changing ``breakdown_t``."""
    if t < s.bd_next[0] - 1e-9:
        return 0
    m = 0
    nxt = math.inf
    for i in range(s.pos.shape[0]):
        if not s.failed[i]:
            if t >= s.breakdown_t[i] - 1e-9:
                s.failed[i] = True
                m += 1
            elif s.breakdown_t[i] < nxt:
                nxt = s.breakdown_t[i]
    s.bd_next[0] = nxt
    return m


@njit(cache=True)
def apply_launches(s: VehicleState, t: float) -> int:
    """Launch aircraft whose ``launch_t`` is reached at time ``t`` (s): from then on they are ``alive`` and
    fly from where they wait (``pos``, ``phi``, ``v``). Returns how many were launched.

    O(1) until the earliest pending launch time (``ln_next``) is reached; assign ``ln_next[0] = -inf`` after
    changing ``launch_t``. An aircraft is launched once: a collided one (``launched``, not ``alive``) stays
    removed."""
    if t < s.ln_next[0] - 1e-9:
        return 0
    m = 0
    nxt = math.inf
    for i in range(s.pos.shape[0]):
        if not s.launched[i]:
            if t >= s.launch_t[i] - 1e-9:
                s.launched[i] = True
                s.alive[i] = True
                m += 1
            elif s.launch_t[i] < nxt:
                nxt = s.launch_t[i]
    s.ln_next[0] = nxt
    return m


@njit(cache=True)
def _rebuild_pairs(s: VehicleState, w: PairWork, reach: float) -> int:
    """Pairs (i, j > i) of live aircraft closer than ``reach`` (m); -needed on overflow."""
    cnt = neighbor_lists(s.pos, s.alive, reach, w.nb_ptr, w.nb_idx)
    if cnt < 0:
        return cnt
    return _filter_pairs(s, w, w.nb_ptr, w.nb_idx, reach * reach)


@njit(cache=True)
def pairs_from_lists(s: VehicleState, p: FleetParams, w: PairWork, nb_ptr: np.ndarray, nb_idx: np.ndarray) -> int:
    """Rebuild the collision pair list from neighbour lists the caller already has (a superset: every live
    pair closer than the collision range plus the skin must be in them, e.g. the engine's controller lists
    built this step over live aircraft with a larger radius). Returns the pair count (0 capacity issues:
    ``w.cl_idx`` must hold as many entries as ``nb_idx``)."""
    vmax = 0.0
    for i in range(s.pos.shape[0]):
        if p.lim[i, LIM_V_MAX] > vmax:
            vmax = p.lim[i, LIM_V_MAX]
    reach = max(_NEAR, _NEAR_PER_DCOLL * p.d_coll) + 2.0 * vmax * p.dt * REBUILD
    w.since[0] = 0
    return _filter_pairs(s, w, nb_ptr, nb_idx, reach * reach)


@njit(cache=True)
def _filter_pairs(s: VehicleState, w: PairWork, nb_ptr: np.ndarray, nb_idx: np.ndarray, reach2: float) -> int:
    """Keep the pairs j > i closer than sqrt(reach2) of CSR lists (in list order)."""
    n = s.pos.shape[0]
    mp = 0
    for i in range(n):
        w.cl_ptr[i] = mp
        for e in range(nb_ptr[i], nb_ptr[i + 1]):
            j = nb_idx[e]
            dx = s.pos[j, 0] - s.pos[i, 0]
            dy = s.pos[j, 1] - s.pos[i, 1]
            # branch-free append (mp <= e < capacity): keep j only if j > i and near
            w.cl_idx[mp] = j
            mp += int((j > i) & (dx * dx + dy * dy < reach2))
    w.cl_ptr[n] = mp
    return mp


@njit(cache=True)
def prepare_pairs(s: VehicleState, p: FleetParams, w: PairWork) -> int:
    """Rebuild the collision pair list if it is due (:func:`fleet_step` calls this first).

    A caller that must not run anything else of a step before knowing the buffers suffice
    (the engine: its controllers) calls it before :func:`fleet_step`.

    Returns:
        0, or ``-needed`` (and ``w.needed`` set) when the buffers are too small.
    """
    if w.since[0] < REBUILD:
        return 0
    n = s.pos.shape[0]
    vmax = 0.0
    for i in range(n):
        if p.lim[i, LIM_V_MAX] > vmax:
            vmax = p.lim[i, LIM_V_MAX]
    skin = 2.0 * vmax * p.dt * REBUILD
    cnt = _rebuild_pairs(s, w, max(_NEAR, _NEAR_PER_DCOLL * p.d_coll) + skin)
    if cnt < 0:
        w.needed[0] = -cnt
        return cnt
    w.since[0] = 0
    return 0


@njit(cache=True, inline="always")
def _course_rate(chi: float, phi: float, tau_chi: float, ff: float, a_lat: float, v: float) -> float:
    r = ff + wrap_angle_s(chi - phi) / tau_chi
    cap = a_lat / v
    if r > cap:
        r = cap
    elif r < -cap:
        r = -cap
    return r


@njit(cache=True, inline="always")
def _bank_law_rate(err: float, err_sat: float, bank_eff: float, a_lat: float, v: float) -> float:
    """Turn rate (rad/s) of a bank-angle course law: bank = cap clip(err / err_sat, -1, 1) with the
    cap atan(a_lat / g), flown as g tan(bank_eff bank) / v (an autopilot that achieves less turn than
    its bank implies)."""
    cap = math.atan(a_lat / G0)
    x = err / err_sat
    if x > 1.0:
        x = 1.0
    elif x < -1.0:
        x = -1.0
    b = cap * x
    return G0 * math.tan(bank_eff * b) / v


@njit(cache=True, error_model="numpy")
def fleet_step(t: float, s: VehicleState, p: FleetParams, w: PairWork, ev: CollisionLog,
               st: FleetStats) -> int:
    """Advance every aircraft by one step ``p.dt`` from time ``t`` (s); see the module docstring.

    Returns:
        0, or ``-needed`` when the pair buffers are too small (nothing was changed; grow them with
        :func:`grow_pair_work` and call again).
    """
    n = s.pos.shape[0]
    dt = p.dt
    near = max(_NEAR, _NEAR_PER_DCOLL * p.d_coll)
    near2 = near * near
    # (0) launches due at the start of the step (a caller whose controllers run first launches them before)
    if apply_launches(s, t) > 0:
        w.since[0] = 1 << 30  # the new aircraft must be in the pair list now
    # (1) collision pairs (Verlet list over live aircraft)
    cnt = prepare_pairs(s, p, w)
    if cnt < 0:
        return cnt
    w.since[0] += 1
    # (2) breakdowns due at the start of the step
    apply_breakdowns(s, t)
    # (3) setpoint tracking, saturation, integration
    lim0 = p.lim[0]
    uniform = p.lim_uniform  # one limits row for everyone (the engine): no per-aircraft row views
    for i in range(n):
        s.flew_healthy[i] = False
        if not s.alive[i]:  # removed: stays where it was hit (n_v, n_psi keep their last values)
            continue
        if not s.airborne[i]:  # on the ground: the autopilot moves it (a take-off run), not the airframe
            continue
        lim = lim0 if uniform else p.lim[i]
        vi = s.v[i]
        if s.failed[i]:
            nvc, npc = breakdown_command_s(s.phi[i], vi, dt, lim)
        else:
            s.flew_healthy[i] = True
            kind = s.sp_kind[i]
            if kind == SP_ACCEL:
                nvc = s.nv_sp[i]
                npc = s.r_sp[i]
            else:
                dv = s.v_sp[i] - s.v_tgt[i]
                if dv > s.v_up[i] * dt:
                    s.v_tgt[i] += s.v_up[i] * dt
                elif dv < -s.v_down[i] * dt:
                    s.v_tgt[i] -= s.v_down[i] * dt
                else:
                    s.v_tgt[i] = s.v_sp[i]
                if kind == SP_RATE:
                    r = s.r_sp[i]
                elif kind == SP_COURSE:
                    if s.err_sat[i] > 0.0:
                        r = _bank_law_rate(wrap_angle_s(s.chi_sp[i] - s.phi[i]), s.err_sat[i], p.bank_eff[i],
                                           s.a_lat[i], vi)
                    else:
                        r = _course_rate(s.chi_sp[i], s.phi[i], p.tau_chi[i], 0.0, s.a_lat[i], vi)
                elif kind == SP_LOITER:
                    dx = s.pos[i, 0] - s.tgt[i, 0]
                    dy = s.pos[i, 1] - s.tgt[i, 1]
                    d = math.sqrt(dx * dx + dy * dy)
                    rad = abs(s.tgt_r[i])
                    sgn = 1.0 if s.tgt_r[i] > 0 else -1.0  # +1 clockwise
                    bearing = math.atan2(dy, dx)
                    chi = bearing - sgn * (0.5 * math.pi + math.atan(_LOITER_K * (d - rad) / rad))
                    ff = -sgn * vi / max(d, rad)
                    r = _course_rate(chi, s.phi[i], p.tau_chi[i], ff, s.a_lat[i], vi)
                else:  # SP_POINT
                    chi = math.atan2(s.tgt[i, 1] - s.pos[i, 1], s.tgt[i, 0] - s.pos[i, 0])
                    r = _course_rate(chi, s.phi[i], p.tau_chi[i], 0.0, s.a_lat[i], vi)
                if p.tau_r[i] > 0.0:  # roll-in lag of the turn-rate command
                    s.r_act[i] += (r - s.r_act[i]) * min(1.0, dt / p.tau_r[i])
                    r = s.r_act[i]
                else:
                    s.r_act[i] = r
                nvc, npc = track_setpoint_s(s.v_tgt[i], r, vi, p.tau_v[i])
        nva, npa = saturate_s(nvc, npc, vi, dt, lim)
        x0 = s.pos[i, 0]
        y0 = s.pos[i, 1]
        x1, y1, p1, v1, s.cph[i], s.sph[i] = integrate_cs_s(x0, y0, s.phi[i], vi, nva, npa, dt, lim)
        s.pos[i, 0] = x1
        s.pos[i, 1] = y1
        s.phi[i] = p1
        s.v[i] = v1
        s.path[i] += math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
        s.n_v[i] = nva
        s.n_psi[i] = npa
        if s.alt_target[i] != s.alt[i]:
            da = s.alt_target[i] - s.alt[i]
            step = s.alt_rate[i] * dt
            if da > step:
                da = step
            elif da < -step:
                da = -step
            s.alt[i] += da
    # (4) collisions after the step; everyone involved is removed afterwards
    t_after = t + dt
    dead = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if not s.alive[i] or not s.airborne[i]:  # aircraft on the ground are not in the air's collisions
            continue
        for e in range(w.cl_ptr[i], w.cl_ptr[i + 1]):
            j = w.cl_idx[e]
            if not s.alive[j] or not s.airborne[j]:
                continue
            dx = s.pos[j, 0] - s.pos[i, 0]
            dy = s.pos[j, 1] - s.pos[i, 1]
            d2 = dx * dx + dy * dy
            if d2 >= near2:
                continue
            d = math.sqrt(d2)
            if d < st.min_sep[0]:
                st.min_sep[0] = d
            if d < p.d_coll:
                _record(ev, t_after, i, j, KIND_AIRCRAFT, d)
                dead[i] = True
                dead[j] = True
        for o in range(p.obs_c.shape[0]):
            dx = s.pos[i, 0] - p.obs_c[o, 0]
            dy = s.pos[i, 1] - p.obs_c[o, 1]
            d2 = dx * dx + dy * dy
            # no new minimum gap and no collision: skip the square root (the relative margin 1e-9
            # is far above the round-off of either side, so this is exact)
            reach = max(st.min_obs_gap[0], p.r_coll) + p.obs_r[o]
            if reach > 0.0 and d2 > reach * reach * (1.0 + 1e-9):
                continue
            gap = math.sqrt(d2) - p.obs_r[o]
            if gap < st.min_obs_gap[0]:
                st.min_obs_gap[0] = gap
            if gap < p.r_coll:
                _record(ev, t_after, i, o, KIND_OBSTACLE, gap)
                dead[i] = True
    for i in range(n):
        if dead[i]:
            s.alive[i] = False
    return 0
