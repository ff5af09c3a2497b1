"""Compiled in-process engine: airframe, sensing, controllers and collision checks coupled
by function calls (the fast transport of ``architecture.md``).

Theory of operation: :func:`run_steps` advances the whole swarm from step ``k0`` to ``k1``
inside one compiled loop, so a 7 500-step paper run costs a handful of Python calls. Each
step: (0) launches of late groups (:func:`vehicle_sim.model.apply_launches`: from its launch time an
aircraft is alive, sensed and controlled), (1) O(N) neighbour lists over the live aircraft, (2) on a
control step, the controllers
(law (41) or Olfati-Saber) for every live, healthy UAV at once -- the same sans-I/O kernels a
MAVLink group controller calls -- converted by (50) and held until the next control step either
as overloads ("accel", ``SP_ACCEL``) or as forward-speed + turn-rate setpoints tracked by the
autopilot inner loop ("setpoint", ``SP_RATE``), (3) the one vehicle model
(:func:`vehicle_sim.model.fleet_step`: setpoint tracking, breakdown, saturation, integration,
collisions -- the step the simulated autopilots run too), (4) curvature maxima and (5) a log
record every ``log_every`` steps.

Everything crosses the compiled boundary as typed bundles (NamedTuples of arrays and scalars
whose layouts are declared once, :mod:`vehicle_sim.layout`): the fleet's :class:`VehicleState`,
:class:`FleetParams`, pair work, collision log and stats, and the engine's own
:class:`EngineConfig`, :class:`Swarm`, :class:`Control`, :class:`EngineAcc` and :class:`LogBuffers`.
The log record's fields are the fields of :class:`LogIndex` (written by :func:`_write_log`).
"""

from __future__ import annotations

from typing import Annotated, NamedTuple

import numpy as np
from numba import njit

from swarm.airframe import LIM_V_MAX, LIM_V_MIN, accel_to_unicycle_cs_s, stall_turn_s
from swarm.detour import plan_detours
from swarm.law import N_DIAG, law41_kernel
from swarm.neighbors import neighbor_lists
from swarm.olfati import olfati_kernel
from swarm.safety import SAFETY_SCREENED, filter_lists, safety_reach, safety_resolve_s, safety_screen_many
from vehicle_sim.layout import Field
from vehicle_sim.model import (
    REBUILD,
    CollisionLog,
    FleetParams,
    FleetStats,
    PairWork,
    VehicleState,
    apply_breakdowns,
    apply_launches,
    fleet_step,
    pairs_from_lists,
    prepare_pairs,
)

__all__ = [
    "run_steps",
    "EngineConfig",
    "Swarm",
    "Control",
    "EngineAcc",
    "LogBuffers",
    "LogIndex",
    "LOG",
    "LOG_FIELDS",
    "N_LOG_FIELDS",
    "METHOD_LTM",
    "METHOD_OLFATI",
    "CMD_ACCEL",
    "CMD_SETPOINT",
]

METHOD_LTM = 0
METHOD_OLFATI = 1
CMD_ACCEL = 0
CMD_SETPOINT = 1


class LogIndex(NamedTuple):
    """Per-UAV fields of one log record (float32), in this order; values are their column indices."""

    x: int
    y: int
    phi: int
    v: int
    ux: int
    uy: int
    n_v_cmd: int
    n_psi_cmd: int
    n_v: int
    n_psi: int
    P: int
    C1: int
    C2: int
    inB: int
    alive: int
    failed: int


LOG = LogIndex(*range(len(LogIndex._fields)))
"""Column of every log field (compile-time constants in the kernels)."""
LOG_FIELDS: tuple[str, ...] = LogIndex._fields
"""Per-UAV fields of one log record (float32), in this order."""
N_LOG_FIELDS = len(LOG_FIELDS)

_N = "N"


class EngineConfig(NamedTuple):
    """Scalar configuration of the engine loop (the fleet's own is :class:`FleetParams`)."""

    dt: float
    """integration step (s)"""
    ctrl_every: int
    """steps per control period"""
    cmd_mode: int
    """CMD_ACCEL or CMD_SETPOINT"""
    tau_v: float
    """speed-hold time constant of the setpoint mode (s)"""
    qr0_x: float
    """reference point q^r(0), east (m)"""
    qr0_y: float
    """reference point q^r(0), north (m)"""
    pr_x: float
    """reference velocity p^r, east (m/s)"""
    pr_y: float
    """reference velocity p^r, north (m/s)"""
    method: int
    """METHOD_LTM or METHOD_OLFATI"""
    t0_curv: float
    """curvature maxima are taken for t >= t0_curv (s)"""
    oc_x: float
    """structure centre offset, east (m) (Olfati-Saber goal)"""
    oc_y: float
    """structure centre offset, north (m)"""
    search: float
    """controller neighbour search radius (m)"""
    log_every: int
    """steps per log record"""
    w_clip: float
    """turn-rate setpoint clip of the setpoint mode (rad/s)"""
    plan_every: int
    """steps between detour re-plans (0: never)"""
    stall_turn: bool
    """fly the unmet deceleration as a turn (swarm.airframe.stall_turn_s)"""


class Swarm(NamedTuple):
    """Formation structure (constant during a run)."""

    group: Annotated[np.ndarray, Field((_N,), np.int64, 0, "group id")]
    slot: Annotated[np.ndarray, Field((_N, 2), doc="slot offset (m)")]
    mem_ptr: Annotated[np.ndarray, Field(("N1",), np.int64, 0, "member lists (CSR)")]
    mem_idx: Annotated[np.ndarray, Field(("M",), np.int64, 0)]
    mem_adj: Annotated[np.ndarray, Field(("M",))]
    mem_pot: Annotated[np.ndarray, Field(("M",))]
    mem_ds: Annotated[np.ndarray, Field(("M",), doc="sigma-norm desired distances")]
    grp_centre: Annotated[np.ndarray, Field(("G", 2), doc="group slot centres (m)")]


class Control(NamedTuple):
    """Controller outputs and work arrays."""

    nv_cmd: Annotated[np.ndarray, Field((_N,), doc="(50) tangential acceleration command (m/s^2)")]
    npsi_cmd: Annotated[np.ndarray, Field((_N,), doc="(50) turn-rate command (rad/s)")]
    u_cmd: Annotated[np.ndarray, Field((_N, 2), doc="law output u (m/s^2, ENU)")]
    diag_cmd: Annotated[np.ndarray, Field((_N, N_DIAG), doc="law diagnostics per UAV")]
    u: Annotated[np.ndarray, Field((_N, 2), doc="kernel output, by controlled-UAV order")]
    diag: Annotated[np.ndarray, Field((_N, N_DIAG), doc="kernel diagnostics, by controlled-UAV order")]
    nb_ptr: Annotated[np.ndarray, Field(("N1",), np.int64, 0, "controller neighbour lists (CSR)")]
    nb_idx: Annotated[np.ndarray, Field(("C",), np.int64, 0)]
    sf_ptr: Annotated[np.ndarray, Field(("N1",), np.int64, 0, "safety layer's lists (CSR): the controller lists"
                                                                " within its reach + skin")]
    sf_idx: Annotated[np.ndarray, Field(("C",), np.int64, 0)]
    plan_state: Annotated[np.ndarray, Field(("G", "P"), doc="detour planner state")]
    grp_off: Annotated[np.ndarray, Field(("G", 4), doc="group detour offsets (m, m/s)")]
    slot_eff: Annotated[np.ndarray, Field((_N, 4), doc="slots law (41) steers to (m, m/s)")]


class EngineAcc(NamedTuple):
    """Engine accumulators."""

    k_traj_max: Annotated[np.ndarray, Field((1,), doc="max flown curvature |n_psi|/v (1/m)")]
    k_cmd_max: Annotated[np.ndarray, Field((1,), doc="max commanded curvature |n_psi_cmd|/v (1/m)")]
    n_log: Annotated[np.ndarray, Field((1,), np.int64, 0, "log records written")]
    nb_needed: Annotated[np.ndarray, Field((1,), np.int64, 0, "neighbour capacity needed after overflow")]
    safety: Annotated[np.ndarray, Field((4,), np.int64, 0, "safety layer outcomes (UAV control steps), by SAFETY_*")]


class LogBuffers(NamedTuple):
    """Log records."""

    t: Annotated[np.ndarray, Field(("R",), doc="time (s)")]
    qr: Annotated[np.ndarray, Field(("R", 2), doc="reference point (m)")]
    f: Annotated[np.ndarray, Field(("R", _N, N_LOG_FIELDS), np.float32, 0.0, "fields LOG_FIELDS")]
    off: Annotated[np.ndarray, Field(("R", "G", 2), np.float32, 0.0, "group detour offsets (m)")]


@njit(cache=True, inline="always")
def _write_log(r: int, i: int, s: VehicleState, c: Control, lg: LogBuffers) -> None:
    """Log record ``r`` of UAV ``i``: one line per field of :class:`LogIndex`."""
    f = lg.f
    f[r, i, LOG.x] = s.pos[i, 0]
    f[r, i, LOG.y] = s.pos[i, 1]
    f[r, i, LOG.phi] = s.phi[i]
    f[r, i, LOG.v] = s.v[i]
    f[r, i, LOG.ux] = c.u_cmd[i, 0]
    f[r, i, LOG.uy] = c.u_cmd[i, 1]
    f[r, i, LOG.n_v_cmd] = c.nv_cmd[i]
    f[r, i, LOG.n_psi_cmd] = c.npsi_cmd[i]
    f[r, i, LOG.n_v] = s.n_v[i]
    f[r, i, LOG.n_psi] = s.n_psi[i]
    f[r, i, LOG.P] = c.diag_cmd[i, 0]
    f[r, i, LOG.C1] = c.diag_cmd[i, 1]
    f[r, i, LOG.C2] = c.diag_cmd[i, 2]
    f[r, i, LOG.inB] = c.diag_cmd[i, 3]
    f[r, i, LOG.alive] = 1.0 if s.alive[i] else 0.0
    f[r, i, LOG.failed] = 1.0 if s.failed[i] else 0.0


@njit(cache=True, error_model="numpy")
def run_steps(k0: int, k1: int, cfg: EngineConfig, s: VehicleState, fp: FleetParams, pw: PairWork,
              ev: CollisionLog, st: FleetStats, sw: Swarm, c: Control, acc: EngineAcc, lg: LogBuffers,
              obs_c: np.ndarray, obs_r: np.ndarray, law_prm: np.ndarray, os_prm: np.ndarray,
              plan_prm: np.ndarray, safety_prm: np.ndarray) -> int:
    """Advance steps k0 .. k1 - 1 (time t = k dt at the start of step k).

    ``c.slot_eff`` [N, 4] holds the slots law (41) steers to (offset m, velocity m/s): ``sw.slot`` plus
    the group-level detour offset ``c.grp_off`` [G, 4] of :func:`swarm.detour.plan_detours`, re-planned
    every ``cfg.plan_every`` steps (0: never; ``slot_eff`` stays as the caller filled it);
    ``lg.off`` [R, G, 2] records the position part of ``grp_off`` with every log record.

    Returns:
        The next step index (k1 when done; smaller when a neighbour buffer overflowed before that
        step started: ``acc.nb_needed`` (controller lists) or ``pw.needed`` (collision pairs) holds
        the needed capacity and the caller grows it and resumes).
    """
    n = s.pos.shape[0]
    dt = cfg.dt
    ctrl_every = cfg.ctrl_every
    qr = np.empty(2)
    pr = np.empty(2)
    pr[0] = cfg.pr_x
    pr[1] = cfg.pr_y
    qg = np.empty(2)
    vel = np.empty((n, 2))
    v_min = fp.lim[0, LIM_V_MIN]
    v_max = fp.lim[0, LIM_V_MAX]
    safety_on = safety_prm.shape[0] > 0 and safety_prm[0] > 0.5
    skin = 2.0 * v_max * dt * REBUILD
    sf_reach = safety_reach(safety_prm, v_max, v_min) if safety_on else 0.0
    pairs_ok = cfg.search >= max(2.0, 5.0 * fp.d_coll)  # the controller lists cover the tracked range
    for k in range(k0, k1):
        t = k * dt
        launched = apply_launches(s, t)  # late groups: alive (sensed, controlled) from this step on
        apply_breakdowns(s, t)  # before the controllers, so they see it
        # (1) Verlet neighbour lists over live aircraft: radius + skin, rebuilt every REBUILD
        # steps (pairs cannot close more than the skin in between, and every user filters by
        # true distance, so results equal a rebuild at every step) and when aircraft were launched
        if k == k0 or (k % REBUILD) == 0 or launched > 0:
            cnt = neighbor_lists(s.pos, s.alive, cfg.search + skin, c.nb_ptr, c.nb_idx)
            if cnt < 0:
                acc.nb_needed[0] = -cnt
                return k
            if safety_on:  # the safety layer's shorter lists, filtered from these (a superset)
                filter_lists(s.pos, c.nb_ptr, c.nb_idx, sf_reach + skin, c.sf_ptr, c.sf_idx)
            if pairs_ok:  # collision pairs filtered from these lists (a superset), not searched again
                if pw.cl_idx.shape[0] < c.nb_idx.shape[0]:
                    pw.needed[0] = c.nb_idx.shape[0]
                    return k
                pairs_from_lists(s, fp, pw, c.nb_ptr, c.nb_idx)
        if prepare_pairs(s, fp, pw) < 0:
            return k
        # (2) controllers on control steps
        if k % ctrl_every == 0:
            qr[0] = cfg.qr0_x + pr[0] * t
            qr[1] = cfg.qr0_y + pr[1] * t
            m = 0
            for i in range(n):
                vel[i, 0] = s.v[i] * s.cph[i]
                vel[i, 1] = s.v[i] * s.sph[i]
                if s.alive[i] and not s.failed[i]:
                    m += 1
            ctrl = np.empty(m, dtype=np.int64)
            m = 0
            for i in range(n):
                if s.alive[i] and not s.failed[i]:
                    ctrl[m] = i
                    m += 1
            if cfg.method == METHOD_LTM:
                if cfg.plan_every > 0 and k % cfg.plan_every == 0:
                    plan_detours(s.pos, vel, s.alive, s.failed, sw.group, sw.grp_centre, qr, pr, obs_c, obs_r,
                                 plan_prm, c.plan_state, c.grp_off)
                    for i in range(n):
                        g = sw.group[i]
                        c.slot_eff[i, 0] = sw.slot[i, 0] + c.grp_off[g, 0]
                        c.slot_eff[i, 1] = sw.slot[i, 1] + c.grp_off[g, 1]
                        c.slot_eff[i, 2] = c.grp_off[g, 2]
                        c.slot_eff[i, 3] = c.grp_off[g, 3]
                law41_kernel(ctrl, s.pos, vel, s.phi, sw.group, s.failed, s.alive, c.slot_eff, sw.mem_ptr,
                             sw.mem_idx, sw.mem_adj, sw.mem_pot, sw.mem_ds, c.nb_ptr, c.nb_idx, obs_c, obs_r, qr,
                             pr, law_prm, c.u, c.diag)
            else:
                qg[0] = qr[0] + cfg.oc_x
                qg[1] = qr[1] + cfg.oc_y
                olfati_kernel(ctrl, s.pos, vel, s.alive, c.nb_ptr, c.nb_idx, obs_c, obs_r, qg, pr, os_prm, c.u)
                for t2 in range(m):
                    for q in range(N_DIAG):
                        c.diag[t2, q] = np.nan
            for t2 in range(m):
                i = ctrl[t2]
                nvc, npc = accel_to_unicycle_cs_s(c.u[t2, 0], c.u[t2, 1], s.cph[i], s.sph[i], s.v[i])
                if cfg.stall_turn:
                    npc = stall_turn_s(nvc, npc, s.v[i], dt, v_min)
                c.nv_cmd[i] = nvc
                c.npsi_cmd[i] = npc
            near = np.zeros(m, dtype=np.bool_)
            if safety_on:  # swarm.safety's filter on the final commands (packed parameters, [0] = on): one screen
                n_near = safety_screen_many(ctrl, c.nv_cmd, c.npsi_cmd, s.pos, s.phi, s.v, vel, s.alive, c.sf_ptr,
                                            c.sf_idx, obs_c, obs_r, fp.lim, safety_prm, near)
                acc.safety[SAFETY_SCREENED] += m - n_near
            for t2 in range(m):
                i = ctrl[t2]
                nvc = c.nv_cmd[i]
                npc = c.npsi_cmd[i]
                if near[t2]:  # not cleared by the screen: check, search, refine
                    lim_i = fp.lim[0 if fp.lim.shape[0] == 1 else i]
                    nvc, npc, outcome = safety_resolve_s(i, s.pos, s.phi, s.v, vel, s.alive, c.sf_ptr, c.sf_idx,
                                                         obs_c, obs_r, nvc, npc, lim_i, safety_prm)
                    acc.safety[outcome] += 1
                    c.nv_cmd[i] = nvc
                    c.npsi_cmd[i] = npc
                c.u_cmd[i, 0] = c.u[t2, 0]
                c.u_cmd[i, 1] = c.u[t2, 1]
                for q in range(N_DIAG):
                    c.diag_cmd[i, q] = c.diag[t2, q]
                if cfg.cmd_mode == CMD_ACCEL:  # SP_ACCEL: overloads held
                    s.nv_sp[i] = nvc
                    s.r_sp[i] = npc
                else:  # SP_RATE: forward speed + turn rate
                    vsp = s.v[i] + nvc * cfg.tau_v
                    if vsp < v_min:
                        vsp = v_min
                    elif vsp > v_max:
                        vsp = v_max
                    rsp = npc
                    if rsp > cfg.w_clip:
                        rsp = cfg.w_clip
                    elif rsp < -cfg.w_clip:
                        rsp = -cfg.w_clip
                    s.v_sp[i] = vsp
                    s.r_sp[i] = rsp
        # (3) the vehicle model: tracking, breakdown, saturation, integration, collisions
        fleet_step(t, s, fp, pw, ev, st)
        t_after = t + dt
        # (4) curvature maxima of the aircraft that flew their command
        if t_after >= cfg.t0_curv:
            for i in range(n):
                if s.flew_healthy[i]:
                    kt = abs(s.n_psi[i]) / s.v[i]
                    if kt > acc.k_traj_max[0]:
                        acc.k_traj_max[0] = kt
                    kc = abs(c.npsi_cmd[i]) / s.v[i]
                    if kc > acc.k_cmd_max[0]:
                        acc.k_cmd_max[0] = kc
        # (5) log record after the step
        if (k + 1) % cfg.log_every == 0:
            r = acc.n_log[0]
            if r < lg.t.shape[0]:
                lg.t[r] = t_after
                lg.qr[r, 0] = cfg.qr0_x + pr[0] * t_after
                lg.qr[r, 1] = cfg.qr0_y + pr[1] * t_after
                for g in range(c.grp_off.shape[0]):
                    lg.off[r, g, 0] = c.grp_off[g, 0]
                    lg.off[r, g, 1] = c.grp_off[g, 1]
                for i in range(n):
                    _write_log(r, i, s, c, lg)
                acc.n_log[0] = r + 1
    return k1
