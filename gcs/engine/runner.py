"""In-process runner: builds the arrays for a mission and drives the compiled engine.

:func:`run_mission` is the library entry point used by ``fwswarm sim`` / ``compare``,
benchmarks and tests. It never prints; progress goes to an optional callback.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gcs.engine.core import (
    CMD_ACCEL,
    CMD_SETPOINT,
    LOG_FIELDS,
    METHOD_LTM,
    METHOD_OLFATI,
    Control,
    EngineAcc,
    EngineConfig,
    LogBuffers,
    Swarm,
    run_steps,
)
from gcs.mission.initial import initial_state, neighbour_reach
from gcs.mission.schema import Mission, generate_obstacles
from swarm.airframe import limits_array
from swarm.detour import N_PLAN_STATE, group_centres, pack_planner_params
from swarm.law import pack_law_params
from swarm.olfati import pack_olfati_params
from swarm.params import sigma_norm_scalar
from swarm.safety import pack_safety_params
from swarm.structure import member_lists
from vehicle_sim.layout import allocate
from vehicle_sim.model import (
    SP_ACCEL,
    SP_RATE,
    CollisionEvent,
    FleetParams,
    apply_breakdowns,
    drain_collisions,
    grow_pair_work,
    new_collision_log,
    new_pair_work,
    new_state,
    new_stats,
)

__all__ = ["SimResult", "CollisionEvent", "run_mission", "initial_state", "neighbour_reach"]
"""``CollisionEvent`` is :class:`vehicle_sim.model.CollisionEvent`, re-exported."""

ProgressFn = Callable[[float, float], None]


@dataclass(frozen=True)
class SimResult:
    """Everything a run produced (``algorithm.md`` 4.0 log schema).

    Attributes:
        mission: the mission flown (with its method and seed).
        obstacles: [K, 3] circles (x, y, radius), m.
        group: [N] group ids; slot: [N, 2] slot offsets (m).
        failed_groups: ids of the groups that broke down.
        t: [R] log times (s); qr: [R, 2] reference point q^r(t) (m).
        log: [R, N, F] float32 per-UAV records, fields :data:`gcs.engine.core.LOG_FIELDS`.
        detour: [R, G, 2] float32 group slot offsets of the detour planner (m, ENU; zero when
            no detour is planned).
        path: [N] full-rate path length (m).
        collisions: collision events in time order.
        k_traj_max, k_cmd_max: full-rate curvature maxima for t >= t0 (1/m).
        min_separation: smallest UAV-UAV distance seen (m); min_obstacle_gap: smallest
            UAV-obstacle surface gap (m).
        wall_time_s: wall time of the main loop only (T_p); sim_time_s: simulated seconds.
        launch_t: [N] launch times (s, -inf: flying from the start) when the mission has joins, else None.
        safety_outcomes: UAV control steps of the safety layer by outcome (screened, nominal checked,
            modified, infeasible; :mod:`swarm.safety`), all 0 when it is off.
    """

    mission: Mission
    obstacles: np.ndarray
    group: np.ndarray
    slot: np.ndarray
    failed_groups: np.ndarray
    t: np.ndarray
    qr: np.ndarray
    log: np.ndarray
    detour: np.ndarray
    path: np.ndarray
    collisions: tuple[CollisionEvent, ...]
    k_traj_max: float
    k_cmd_max: float
    min_separation: float
    min_obstacle_gap: float
    wall_time_s: float
    sim_time_s: float
    n_steps: int
    fields: tuple[str, ...] = field(default=LOG_FIELDS)
    safety_outcomes: tuple[int, ...] = (0, 0, 0, 0)
    launch_t: np.ndarray | None = None

    def f(self, name: str) -> np.ndarray:
        """Log field ``name`` as a [R, N] array."""
        return self.log[:, :, self.fields.index(name)]

    @property
    def alive_final(self) -> np.ndarray:
        """[N] bool: UAVs that never collided."""
        lost = {e.i for e in self.collisions} | {e.j for e in self.collisions if e.kind == "aircraft"}
        out = np.ones(self.group.shape[0], dtype=bool)
        out[list(lost)] = False
        return out


def _config_vector(m: Mission) -> EngineConfig:
    t = m.time
    ctrl_every = round(t.control_period / t.dt)
    plan_every = 0
    if m.planner.enabled and m.method == "ltm":
        plan_every = ctrl_every * max(1, round(m.planner.period / t.control_period))
    return EngineConfig(
        dt=t.dt, ctrl_every=ctrl_every, cmd_mode=CMD_SETPOINT if t.command == "setpoint" else CMD_ACCEL,
        tau_v=t.tau_v, qr0_x=float(m.qr0[0]), qr0_y=float(m.qr0[1]), pr_x=float(m.pr[0]), pr_y=float(m.pr[1]),
        method=METHOD_LTM if m.method == "ltm" else METHOD_OLFATI, t0_curv=m.metrics.t0_curv,
        oc_x=float(m.structure.centre[0]), oc_y=float(m.structure.centre[1]),
        search=neighbour_reach(m), log_every=t.log_every, w_clip=m.airframe.w_max,
        plan_every=plan_every, stall_turn=bool(t.stall_turn))


def run_mission(m: Mission, progress: ProgressFn | None = None, chunk_s: float = 5.0) -> SimResult:
    """Fly a mission in-process.

    Args:
        m: the mission (method and seed included).
        progress: optional ``progress(t_sim, t_end)`` called between chunks.
        chunk_s: simulated seconds per compiled chunk (progress granularity).

    Returns:
        The :class:`SimResult`.
    """
    s = m.structure
    n = s.n_uav
    g = s.n_groups
    dt = m.time.dt
    n_steps = int(round(m.time.t_end / dt))
    ml = member_lists(s, m.law.d_mode, m.law.d_single, m.law.neighbour_set, m.law.r_alpha)
    mem_ds = np.array([sigma_norm_scalar(d, m.law.eps) for d in ml.d])
    obstacles = generate_obstacles(m)
    obs_c = np.ascontiguousarray(obstacles[:, :2])
    obs_r = np.ascontiguousarray(obstacles[:, 2])
    failed_groups = m.failed_groups() if math.isfinite(m.breakdown.t) else np.zeros(0, dtype=np.int64)
    fail_mask = np.isin(s.group, failed_groups)
    pos, phi, v = initial_state(m)
    setpoint = m.time.command == "setpoint"
    late = {"launch_t": m.launch_times()} if m.join else {}  # joining aircraft wait for their launch
    vs = new_state(n, pos=pos, phi=phi, v=v, v_sp=v, sp_kind=np.full(n, SP_RATE if setpoint else SP_ACCEL),
                   breakdown_t=np.where(fail_mask, m.breakdown.t, math.inf), **late)
    fp = allocate(FleetParams, {"N": n, "K": obs_r.shape[0]}, dt=dt, d_coll=m.metrics.d_coll, lim_uniform=True,
                  r_coll=m.metrics.r_uav, lim=np.tile(limits_array(m.airframe), (n, 1)),
                  tau_v=np.full(n, m.time.tau_v), obs_c=obs_c, obs_r=obs_r)
    pw = new_pair_work(n, 64 * n)  # filled from the controller lists (gcs.engine.core): same capacity
    ev = new_collision_log(2 * n + 16)
    st = new_stats()
    group = s.group.astype(np.int64)
    slot = np.ascontiguousarray(s.slot)
    sw = allocate(Swarm, {"N": n, "N1": n + 1, "M": ml.idx.shape[0], "G": g}, group=group, slot=slot,
                  mem_ptr=ml.ptr, mem_idx=ml.idx, mem_adj=ml.adj, mem_pot=ml.pot, mem_ds=mem_ds,
                  grp_centre=group_centres(group, slot, g))
    slot_eff = np.zeros((n, 4))
    slot_eff[:, :2] = slot
    c = allocate(Control, {"N": n, "N1": n + 1, "C": 64 * n, "G": g, "P": N_PLAN_STATE}, slot_eff=slot_eff)
    acc = allocate(EngineAcc, {})
    n_log = n_steps // m.time.log_every
    # preallocated *and touched* here (np.full), so the timed loop does not pay the first-touch page faults
    lg = allocate(LogBuffers, {"R": n_log, "N": n, "G": g})
    cfg = _config_vector(m)
    law_prm = pack_law_params(m.law)
    os_prm = pack_olfati_params(m.baseline)
    plan_prm = pack_planner_params(m.planner)
    safety_prm = pack_safety_params(m.safety, m.metrics.r_uav)
    apply_breakdowns(vs, 0.0)

    def call(k0: int, k1: int) -> int:
        return int(run_steps(k0, k1, cfg, vs, fp, pw, ev, st, sw, c, acc, lg, obs_c, obs_r, law_prm, os_prm,
                             plan_prm, safety_prm))

    call(0, 0)  # compile / load from cache outside the timed loop
    chunk = max(1, int(round(chunk_s / dt)))
    k = 0
    wall = 0.0
    evs: list[CollisionEvent] = []
    while k < n_steps:
        k_end = min(n_steps, k + chunk)
        t0 = time.perf_counter()
        k_next = call(k, k_end)
        wall += time.perf_counter() - t0
        evs += drain_collisions(ev)
        if k_next < k_end:
            if acc.nb_needed[0] > 0:
                cap = int(acc.nb_needed[0] * 1.5) + 16
                c = c._replace(nb_idx=np.zeros(cap, dtype=np.int64), sf_idx=np.zeros(cap, dtype=np.int64))
                acc.nb_needed[0] = 0
            if pw.needed[0] > 0:
                pw = grow_pair_work(pw)
        k = k_next
        if progress is not None:
            progress(k * dt, n_steps * dt)
    r = int(acc.n_log[0])
    return SimResult(
        mission=m, obstacles=obstacles, group=s.group.copy(), slot=s.slot.copy(), failed_groups=failed_groups,
        t=lg.t[:r], qr=lg.qr[:r], log=lg.f[:r], detour=lg.off[:r], path=vs.path, collisions=tuple(evs),
        k_traj_max=float(acc.k_traj_max[0]), k_cmd_max=float(acc.k_cmd_max[0]),
        min_separation=float(st.min_sep[0]), min_obstacle_gap=float(st.min_obs_gap[0]),
        wall_time_s=wall, sim_time_s=n_steps * dt, n_steps=n_steps,
        launch_t=m.launch_times() if m.join else None,
        safety_outcomes=tuple(int(x) for x in acc.safety),
    )
