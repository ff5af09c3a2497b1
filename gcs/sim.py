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

from gcs.engine import ACC, CFG, CMD_SETPOINT, LOG_FIELDS, METHOD_LTM, METHOD_OLFATI, N_LOG_FIELDS, run_steps
from gcs.mission import Mission, generate_obstacles
from swarm.detour import N_PLAN_STATE, group_centres, pack_planner_params
from swarm.law import N_DIAG, pack_law_params
from swarm.olfati import pack_olfati_params
from swarm.params import sigma_norm_scalar
from swarm.safety import pack_safety_params
from swarm.structure import member_lists
from vehicle_sim.airframe import limits_array

__all__ = ["SimResult", "CollisionEvent", "run_mission", "initial_state", "neighbour_reach"]

ProgressFn = Callable[[float, float], None]


@dataclass(frozen=True)
class CollisionEvent:
    """One collision: at time ``t`` (s) UAV ``i`` hit UAV ``j`` (kind "uav") or obstacle
    ``obstacle`` (kind "obstacle"); ``distance`` is the centre distance or surface gap (m)."""

    t: float
    i: int
    kind: str
    j: int | None = None
    obstacle: int | None = None
    distance: float = 0.0

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        d: dict[str, object] = {"t": round(self.t, 6), "i": self.i, "kind": self.kind,
                                "distance": round(self.distance, 6)}
        if self.j is not None:
            d["j"] = self.j
        if self.obstacle is not None:
            d["obstacle"] = self.obstacle
        return d


@dataclass(frozen=True)
class SimResult:
    """Everything a run produced (``algorithm.md`` 4.0 log schema).

    Attributes:
        mission: the mission flown (with its method and seed).
        obstacles: [K, 3] circles (x, y, radius), m.
        group: [N] group ids; slot: [N, 2] slot offsets (m).
        failed_groups: ids of the groups that broke down.
        t: [R] log times (s); qr: [R, 2] reference point q^r(t) (m).
        log: [R, N, F] float32 per-UAV records, fields :data:`gcs.engine.LOG_FIELDS`.
        detour: [R, G, 2] float32 group slot offsets of the detour planner (m, ENU; zero when
            no detour is planned).
        path: [N] full-rate path length (m).
        collisions: collision events in time order.
        k_traj_max, k_cmd_max: full-rate curvature maxima for t >= t0 (1/m).
        min_separation: smallest UAV-UAV distance seen (m); min_obstacle_gap: smallest
            UAV-obstacle surface gap (m).
        wall_time_s: wall time of the main loop only (T_p); sim_time_s: simulated seconds.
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

    def f(self, name: str) -> np.ndarray:
        """Log field ``name`` as a [R, N] array."""
        return self.log[:, :, self.fields.index(name)]

    @property
    def alive_final(self) -> np.ndarray:
        """[N] bool: UAVs that never collided."""
        lost = {e.i for e in self.collisions} | {e.j for e in self.collisions if e.j is not None}
        out = np.ones(self.group.shape[0], dtype=bool)
        out[list(lost)] = False
        return out


def initial_state(m: Mission) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded initial (pos [N, 2] m, phi [N] rad, v [N] m/s) around q^r(0) + slots."""
    rng = np.random.default_rng(np.random.SeedSequence([m.seed, 2]))
    n = m.n_uav
    ic = m.initial
    order = m.uav_order()  # draws in structure order, stored in the mission's (relabelled) order
    pos = np.asarray(m.qr0) + m.structure.slot + rng.uniform(-ic.position_jitter, ic.position_jitter, (n, 2))[order]
    h0 = math.atan2(m.pr[1], m.pr[0])
    jit = math.radians(ic.heading_jitter_deg)
    phi = h0 + rng.uniform(-jit, jit, n)[order]
    v = np.clip(rng.uniform(ic.speed[0], ic.speed[1], n)[order], m.airframe.v_min, m.airframe.v_max)
    return pos, phi, v


def neighbour_reach(m: Mission) -> float:
    """Reach (m) of the engine's neighbour list: the flying method's own reach, at least the
    2 m within which the minimum separation is tracked, plus ``time.neighbour_margin``."""
    own = m.law.search_radius(m.airframe.v_max) if m.method == "ltm" else m.baseline.search_radius()
    return max(own, 2.0, m.metrics.d_coll * 1.5) + m.time.neighbour_margin


def _config_vector(m: Mission) -> np.ndarray:
    t = m.time
    cfg = np.zeros(CFG.SIZE)
    cfg[CFG.DT] = t.dt
    cfg[CFG.CTRL_EVERY] = round(t.control_period / t.dt)
    cfg[CFG.CMD_MODE] = CMD_SETPOINT if t.command == "setpoint" else 0
    cfg[CFG.TAU_V] = t.tau_v
    cfg[CFG.QR0X], cfg[CFG.QR0Y] = m.qr0
    cfg[CFG.PRX], cfg[CFG.PRY] = m.pr
    cfg[CFG.METHOD] = METHOD_LTM if m.method == "ltm" else METHOD_OLFATI
    cfg[CFG.D_COLL] = m.metrics.d_coll
    cfg[CFG.R_COLL] = m.metrics.r_uav
    cfg[CFG.T0_CURV] = m.metrics.t0_curv
    cfg[CFG.OCX], cfg[CFG.OCY] = m.structure.centre
    cfg[CFG.SEARCH] = neighbour_reach(m)
    cfg[CFG.LOG_EVERY] = t.log_every
    cfg[CFG.T_FAIL] = m.breakdown.t if math.isfinite(m.breakdown.t) else 1e300
    cfg[CFG.W_CLIP] = m.airframe.w_max
    cfg[CFG.STALL_TURN] = 1.0 if t.stall_turn else 0.0
    if m.planner.enabled and m.method == "ltm":
        ctrl_every = round(t.control_period / t.dt)
        cfg[CFG.PLAN_EVERY] = ctrl_every * max(1, round(m.planner.period / t.control_period))
    return cfg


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
    alive = np.ones(n, dtype=np.bool_)
    failed = np.zeros(n, dtype=np.bool_)
    cmd = np.zeros((n, 2))
    cmd[:, 0] = v if m.time.command == "setpoint" else 0.0
    cmd_raw = np.zeros((n, 14))
    u = np.zeros((n, 2))
    diag = np.zeros((n, N_DIAG))
    nb_ptr = np.zeros(n + 1, dtype=np.int64)
    nb_idx = np.zeros(64 * n, dtype=np.int64)
    path = np.zeros(n)
    acc = np.zeros(ACC.SIZE)
    acc[ACC.MIN_SEP] = np.inf
    acc[ACC.MIN_OBS_GAP] = np.inf
    events = np.zeros((2 * n + 16, 5))
    n_log = n_steps // m.time.log_every
    log_t = np.zeros(n_log)
    log_qr = np.zeros((n_log, 2))
    # preallocated *and touched* here, so the timed loop does not pay the first-touch page faults
    log_f = np.empty((n_log, n, N_LOG_FIELDS), dtype=np.float32)
    log_f.fill(0.0)
    log_off = np.zeros((n_log, s.n_groups, 2), dtype=np.float32)
    cfg = _config_vector(m)
    lim = np.concatenate([limits_array(m.airframe), pack_safety_params(m.safety, m.metrics.r_uav)])
    law_prm = pack_law_params(m.law)
    os_prm = pack_olfati_params(m.baseline)
    group = s.group.astype(np.int64)
    slot = np.ascontiguousarray(s.slot)
    plan_prm = pack_planner_params(m.planner)
    grp_centre = group_centres(group, slot, s.n_groups)
    plan_state = np.zeros((s.n_groups, N_PLAN_STATE))
    grp_off = np.zeros((s.n_groups, 4))
    slot_eff = np.zeros((n, 4))
    slot_eff[:, :2] = slot

    def call(k0: int, k1: int) -> int:
        return int(run_steps(k0, k1, cfg, lim, law_prm, os_prm, pos, phi, v, alive, failed, fail_mask, cmd,
                             cmd_raw, u, diag, group, slot, ml.ptr, ml.idx, ml.adj, ml.pot, mem_ds, obs_c, obs_r,
                             nb_ptr, nb_idx, path, acc, events, log_t, log_qr, log_f, plan_prm, grp_centre,
                             plan_state, grp_off, slot_eff, log_off))

    call(0, 0)  # compile / load from cache outside the timed loop
    chunk = max(1, int(round(chunk_s / dt)))
    k = 0
    wall = 0.0
    while k < n_steps:
        k_end = min(n_steps, k + chunk)
        t0 = time.perf_counter()
        k_next = call(k, k_end)
        wall += time.perf_counter() - t0
        if k_next < k_end:
            nb_idx = np.zeros(int(acc[ACC.NB_NEEDED] * 1.5) + 16, dtype=np.int64)
        k = k_next
        if progress is not None:
            progress(k * dt, n_steps * dt)
    ne = min(int(acc[ACC.N_EVENTS]), events.shape[0])
    evs = []
    for row in events[:ne]:
        if int(row[3]) == 0:
            evs.append(CollisionEvent(t=float(row[0]), i=int(row[1]), kind="uav", j=int(row[2]),
                                      distance=float(row[4])))
        else:
            evs.append(CollisionEvent(t=float(row[0]), i=int(row[1]), kind="obstacle", obstacle=int(-row[2] - 1),
                                      distance=float(row[4])))
    r = int(acc[ACC.N_LOG])
    return SimResult(
        mission=m, obstacles=obstacles, group=s.group.copy(), slot=s.slot.copy(), failed_groups=failed_groups,
        t=log_t[:r], qr=log_qr[:r], log=log_f[:r], detour=log_off[:r], path=path, collisions=tuple(evs),
        k_traj_max=float(acc[ACC.KTRAJ_MAX]), k_cmd_max=float(acc[ACC.KCMD_MAX]),
        min_separation=float(acc[ACC.MIN_SEP]), min_obstacle_gap=float(acc[ACC.MIN_OBS_GAP]),
        wall_time_s=wall, sim_time_s=n_steps * dt, n_steps=n_steps,
    )
