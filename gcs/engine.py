"""Compiled in-process engine: airframe, sensing, controllers and collision checks coupled
by function calls (the fast transport of ``architecture.md``).

Theory of operation: :func:`run_steps` advances the whole swarm from step ``k0`` to ``k1``
inside one compiled loop, so a 7 500-step paper run costs a handful of Python calls. Each
step: (1) breakdown injection, (2) O(N) neighbour lists over the live aircraft, (3) on a
control step, the controllers (law (41) or Olfati-Saber) for every live, healthy UAV at
once -- the same sans-I/O kernels a MAVLink group controller calls -- converted by (50)
and held until the next control step either as overloads ("accel") or as forward-speed +
turn-rate setpoints tracked by the autopilot inner loop ("setpoint"), (4) saturation and
integration by the airframe, (5) collision checks at every integration step, (6) full-rate
accumulators (path length, curvature maxima, minimum separation) and (7) a log record
every ``log_every`` steps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.detour import plan_detours
from swarm.law import N_DIAG, law41_kernel
from swarm.neighbors import neighbor_lists
from swarm.olfati import olfati_kernel
from swarm.safety import safety_filter_s
from vehicle_sim.airframe import (
    accel_to_unicycle_cs_s,
    breakdown_command_s,
    integrate_cs_s,
    saturate_s,
    stall_turn_s,
    track_setpoint_s,
)

__all__ = [
    "run_steps",
    "CFG",
    "LOG_FIELDS",
    "N_LOG_FIELDS",
    "METHOD_LTM",
    "METHOD_OLFATI",
    "CMD_ACCEL",
    "CMD_SETPOINT",
    "ACC",
]

METHOD_LTM = 0
METHOD_OLFATI = 1
CMD_ACCEL = 0
CMD_SETPOINT = 1

LOG_FIELDS = ("x", "y", "phi", "v", "ux", "uy", "n_v_cmd", "n_psi_cmd", "n_v", "n_psi",
              "P", "C1", "C2", "inB", "alive", "failed")
"""Per-UAV fields of one log record (float32), in this order."""
N_LOG_FIELDS = len(LOG_FIELDS)
(_LX, _LY, _LPHI, _LV, _LUX, _LUY, _LNVC, _LNPC, _LNV, _LNP, _LP, _LC1, _LC2, _LINB, _LALIVE,
 _LFAILED) = range(N_LOG_FIELDS)


_C_DT = 0
_C_CTRL_EVERY = 1
_C_CMD_MODE = 2
_C_TAU_V = 3
_C_QR0X = 4
_C_QR0Y = 5
_C_PRX = 6
_C_PRY = 7
_C_METHOD = 8
_C_D_COLL = 9
_C_R_COLL = 10
_C_T0_CURV = 11
_C_OCX = 12
_C_OCY = 13
_C_SEARCH = 14
_C_LOG_EVERY = 15
_C_T_FAIL = 16
_C_W_CLIP = 17
_C_PLAN_EVERY = 18
_C_STALL_TURN = 19
_A_KTRAJ_MAX = 0
_A_KCMD_MAX = 1
_A_MIN_SEP = 2
_A_MIN_OBS_GAP = 3
_A_N_EVENTS = 4
_A_N_LOG = 5
_A_FAILED_APPLIED = 6
_A_NB_NEEDED = 7


class CFG:
    """Index names of the engine configuration vector (float64)."""

    DT, CTRL_EVERY, CMD_MODE, TAU_V, QR0X, QR0Y, PRX, PRY, METHOD, D_COLL, R_COLL, T0_CURV = range(12)
    OCX, OCY, SEARCH, LOG_EVERY, T_FAIL, W_CLIP, PLAN_EVERY, STALL_TURN = range(12, 20)
    SIZE = 20


class ACC:
    """Index names of the accumulator vector (float64)."""

    KTRAJ_MAX, KCMD_MAX, MIN_SEP, MIN_OBS_GAP, N_EVENTS, N_LOG, FAILED_APPLIED, NB_NEEDED = range(8)
    SIZE = 8


@njit(cache=True, inline="always")
def _record_event(events: np.ndarray, acc: np.ndarray, t: float, i: int, other: int, kind: int,
                  distance: float) -> None:
    """Append a collision event (t, i, j or -1 - obstacle, kind 0 uav / 1 obstacle, distance)."""
    ne = int(acc[_A_N_EVENTS])
    if ne < events.shape[0]:
        events[ne, 0] = t
        events[ne, 1] = i
        events[ne, 2] = other
        events[ne, 3] = kind
        events[ne, 4] = distance
    acc[_A_N_EVENTS] = ne + 1


@njit(cache=True, error_model="numpy")
def run_steps(k0: int, k1: int, cfg: np.ndarray, lim: np.ndarray, law_prm: np.ndarray, os_prm: np.ndarray,
              pos: np.ndarray, phi: np.ndarray, v: np.ndarray, alive: np.ndarray, failed: np.ndarray,
              fail_mask: np.ndarray, cmd: np.ndarray, cmd_raw: np.ndarray, u: np.ndarray, diag: np.ndarray,
              group: np.ndarray, slot: np.ndarray, mem_ptr: np.ndarray, mem_idx: np.ndarray,
              mem_adj: np.ndarray, mem_pot: np.ndarray, mem_ds: np.ndarray,
              obs_c: np.ndarray, obs_r: np.ndarray, nb_ptr: np.ndarray, nb_idx: np.ndarray,
              path: np.ndarray, acc: np.ndarray, events: np.ndarray,
              log_t: np.ndarray, log_qr: np.ndarray, log_f: np.ndarray, plan_prm: np.ndarray,
              grp_centre: np.ndarray, plan_state: np.ndarray, grp_off: np.ndarray, slot_eff: np.ndarray,
              log_off: np.ndarray) -> int:
    """Advance steps k0 .. k1 - 1 (time t = k dt at the start of step k).

    ``slot_eff`` [N, 4] holds the slots law (41) steers to (offset m, velocity m/s): ``slot`` plus
    the group-level detour offset ``grp_off`` [G, 4] of :func:`swarm.detour.plan_detours`, re-planned every
    ``cfg[CFG.PLAN_EVERY]`` steps (0: never; ``slot_eff`` stays as the caller filled it);
    ``log_off`` [R, G, 2] records the position part of ``grp_off`` with every log record.

    Returns:
        The next step index (k1 when done; smaller when ``nb_idx`` overflowed, in which case
        ``acc[ACC.NB_NEEDED]`` holds the needed capacity and the caller grows it and resumes).
    """
    n = pos.shape[0]
    dt = cfg[_C_DT]
    ctrl_every = int(cfg[_C_CTRL_EVERY])
    log_every = int(cfg[_C_LOG_EVERY])
    method = int(cfg[_C_METHOD])
    cmd_mode = int(cfg[_C_CMD_MODE])
    tau_v = cfg[_C_TAU_V]
    d_coll = cfg[_C_D_COLL]
    r_coll = cfg[_C_R_COLL]
    qr = np.empty(2)
    pr = np.empty(2)
    pr[0] = cfg[_C_PRX]
    pr[1] = cfg[_C_PRY]
    qg = np.empty(2)
    vel = np.empty((n, 2))
    dead_now = np.zeros(n, dtype=np.bool_)
    cph = np.empty(n)  # cos / sin of the current headings, kept up to date by the integrator
    sph = np.empty(n)
    for i in range(n):
        cph[i] = math.cos(phi[i])
        sph[i] = math.sin(phi[i])
    plan_every = int(cfg[_C_PLAN_EVERY])
    stall_turn = cfg[_C_STALL_TURN] > 0.5
    safety_on = lim.shape[0] > 6 and lim[6] > 0.5
    rebuild = 5
    # pairs farther than this cannot set a new minimum separation or collide (the minimum is
    # tracked exactly below 2 m; larger values are reported as 2 m)
    near2 = max(2.0, d_coll) ** 2
    skin = 2.0 * lim[1] * dt * rebuild
    near_skin2 = (max(2.0, d_coll) + skin) ** 2
    cl_ptr = np.zeros(n + 1, dtype=np.int64)
    cl_idx = np.empty(nb_idx.shape[0], dtype=np.int64)
    for k in range(k0, k1):
        t = k * dt
        # (1) breakdown injection
        if acc[_A_FAILED_APPLIED] < 0.5 and t >= cfg[_C_T_FAIL] - 1e-9:
            for i in range(n):
                if fail_mask[i]:
                    failed[i] = True
            acc[_A_FAILED_APPLIED] = 1.0
        # (2) Verlet neighbour lists over live aircraft: radius + skin, rebuilt every
        # `rebuild` steps (pairs cannot close more than the skin in between, and every
        # user filters by true distance, so results equal a rebuild at every step)
        if k == k0 or (k % rebuild) == 0:
            cnt = neighbor_lists(pos, alive, cfg[_C_SEARCH] + skin, nb_ptr, nb_idx)
            if cnt < 0:
                acc[_A_NB_NEEDED] = -cnt
                return k
            # short pair list (j > i, within the collision-check range + skin) for step (5)
            mp = 0
            for i in range(n):
                cl_ptr[i] = mp
                for e in range(nb_ptr[i], nb_ptr[i + 1]):
                    j = nb_idx[e]
                    dx = pos[j, 0] - pos[i, 0]
                    dy = pos[j, 1] - pos[i, 1]
                    # branch-free append (mp <= e < capacity): keep j only if j > i and near
                    cl_idx[mp] = j
                    mp += int((j > i) & (dx * dx + dy * dy < near_skin2))
            cl_ptr[n] = mp
        # (3) controllers on control steps
        if k % ctrl_every == 0:
            qr[0] = cfg[_C_QR0X] + pr[0] * t
            qr[1] = cfg[_C_QR0Y] + pr[1] * t
            m = 0
            for i in range(n):
                vel[i, 0] = v[i] * cph[i]
                vel[i, 1] = v[i] * sph[i]
                if alive[i] and not failed[i]:
                    m += 1
            ctrl = np.empty(m, dtype=np.int64)
            m = 0
            for i in range(n):
                if alive[i] and not failed[i]:
                    ctrl[m] = i
                    m += 1
            if method == 0:
                if plan_every > 0 and k % plan_every == 0:
                    plan_detours(pos, vel, alive, failed, group, grp_centre, qr, pr, obs_c, obs_r, plan_prm, plan_state,
                                 grp_off)
                    for i in range(n):
                        slot_eff[i, 0] = slot[i, 0] + grp_off[group[i], 0]
                        slot_eff[i, 1] = slot[i, 1] + grp_off[group[i], 1]
                        slot_eff[i, 2] = grp_off[group[i], 2]
                        slot_eff[i, 3] = grp_off[group[i], 3]
                law41_kernel(ctrl, pos, vel, phi, group, failed, alive, slot_eff, mem_ptr, mem_idx, mem_adj,
                             mem_pot, mem_ds, nb_ptr, nb_idx, obs_c, obs_r, qr, pr, law_prm, u, diag)
            else:
                qg[0] = qr[0] + cfg[_C_OCX]
                qg[1] = qr[1] + cfg[_C_OCY]
                olfati_kernel(ctrl, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, qg, pr, os_prm, u)
                for t2 in range(m):
                    for c in range(N_DIAG):
                        diag[t2, c] = np.nan
            for t2 in range(m):
                i = ctrl[t2]
                nvc, npc = accel_to_unicycle_cs_s(u[t2, 0], u[t2, 1], cph[i], sph[i], v[i])
                if stall_turn:
                    npc = stall_turn_s(nvc, npc, v[i], dt, lim[0])
                if safety_on:  # swarm.safety: lim[6:] holds its packed parameters
                    nvc, npc = safety_filter_s(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, nvc, npc,
                                               lim, lim[6:])
                cmd_raw[i, 0] = nvc
                cmd_raw[i, 1] = npc
                cmd_raw[i, 2] = u[t2, 0]
                cmd_raw[i, 3] = u[t2, 1]
                for c in range(N_DIAG):
                    cmd_raw[i, 4 + c] = diag[t2, c]
                if cmd_mode == 0:
                    cmd[i, 0] = nvc
                    cmd[i, 1] = npc
                else:
                    vsp = v[i] + nvc * tau_v
                    if vsp < lim[0]:
                        vsp = lim[0]
                    elif vsp > lim[1]:
                        vsp = lim[1]
                    rsp = npc
                    wc = cfg[_C_W_CLIP]
                    if rsp > wc:
                        rsp = wc
                    elif rsp < -wc:
                        rsp = -wc
                    cmd[i, 0] = vsp
                    cmd[i, 1] = rsp
        # (4) saturation + integration
        for i in range(n):
            dead_now[i] = False
            if not alive[i]:
                continue
            if failed[i]:
                nvc, npc = breakdown_command_s(phi[i], v[i], dt, lim)
            elif cmd_mode == 0:
                nvc = cmd[i, 0]
                npc = cmd[i, 1]
            else:
                nvc, npc = track_setpoint_s(cmd[i, 0], cmd[i, 1], v[i], tau_v)
            nva, npa = saturate_s(nvc, npc, v[i], dt, lim)
            x0 = pos[i, 0]
            y0 = pos[i, 1]
            x1, y1, p1, v1, cph[i], sph[i] = integrate_cs_s(x0, y0, phi[i], v[i], nva, npa, dt, lim)
            pos[i, 0] = x1
            pos[i, 1] = y1
            phi[i] = p1
            v[i] = v1
            path[i] += math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
            cmd_raw[i, 12] = nva
            cmd_raw[i, 13] = npa
            if not failed[i] and t + dt >= cfg[_C_T0_CURV]:
                kt = abs(npa) / v1
                if kt > acc[_A_KTRAJ_MAX]:
                    acc[_A_KTRAJ_MAX] = kt
                kc = abs(cmd_raw[i, 1]) / v1
                if kc > acc[_A_KCMD_MAX]:
                    acc[_A_KCMD_MAX] = kc
        # (5) collisions (pairs from the pre-step short list; positions after the step)
        t_after = t + dt
        for i in range(n):
            if not alive[i]:
                continue
            for e in range(cl_ptr[i], cl_ptr[i + 1]):
                j = cl_idx[e]
                if not alive[j]:
                    continue
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                d2 = dx * dx + dy * dy
                if d2 >= near2:
                    continue
                d = math.sqrt(d2)
                if d < acc[_A_MIN_SEP]:
                    acc[_A_MIN_SEP] = d
                if d < d_coll:
                    _record_event(events, acc, t_after, i, j, 0, d)
                    dead_now[i] = True
                    dead_now[j] = True
            for o in range(obs_c.shape[0]):
                dx = pos[i, 0] - obs_c[o, 0]
                dy = pos[i, 1] - obs_c[o, 1]
                d2 = dx * dx + dy * dy
                # no new minimum gap and no collision: skip the square root (the relative
                # margin 1e-9 is far above the round-off of either side, so this is exact)
                reach = max(acc[_A_MIN_OBS_GAP], r_coll) + obs_r[o]
                if reach > 0.0 and d2 > reach * reach * (1.0 + 1e-9):
                    continue
                gap = math.sqrt(d2) - obs_r[o]
                if gap < acc[_A_MIN_OBS_GAP]:
                    acc[_A_MIN_OBS_GAP] = gap
                if gap < r_coll:
                    _record_event(events, acc, t_after, i, -1 - o, 1, gap)
                    dead_now[i] = True
        for i in range(n):
            if dead_now[i]:
                alive[i] = False
        # (7) log record after the step
        if (k + 1) % log_every == 0:
            r = int(acc[_A_N_LOG])
            if r < log_t.shape[0]:
                log_t[r] = t_after
                log_qr[r, 0] = cfg[_C_QR0X] + pr[0] * t_after
                log_qr[r, 1] = cfg[_C_QR0Y] + pr[1] * t_after
                for g in range(grp_off.shape[0]):
                    log_off[r, g, 0] = grp_off[g, 0]
                    log_off[r, g, 1] = grp_off[g, 1]
                for i in range(n):
                    log_f[r, i, _LX] = pos[i, 0]
                    log_f[r, i, _LY] = pos[i, 1]
                    log_f[r, i, _LPHI] = phi[i]
                    log_f[r, i, _LV] = v[i]
                    log_f[r, i, _LUX] = cmd_raw[i, 2]
                    log_f[r, i, _LUY] = cmd_raw[i, 3]
                    log_f[r, i, _LNVC] = cmd_raw[i, 0]
                    log_f[r, i, _LNPC] = cmd_raw[i, 1]
                    log_f[r, i, _LNV] = cmd_raw[i, 12]
                    log_f[r, i, _LNP] = cmd_raw[i, 13]
                    log_f[r, i, _LP] = cmd_raw[i, 4]
                    log_f[r, i, _LC1] = cmd_raw[i, 5]
                    log_f[r, i, _LC2] = cmd_raw[i, 6]
                    log_f[r, i, _LINB] = cmd_raw[i, 7]
                    log_f[r, i, _LALIVE] = 1.0 if alive[i] else 0.0
                    log_f[r, i, _LFAILED] = 1.0 if failed[i] else 0.0
                acc[_A_N_LOG] = r + 1
    return k1
