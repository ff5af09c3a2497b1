"""A group's frame, from the law's accelerations to each member's speed and turn-rate setpoint, compiled (sans-I/O).

:meth:`gcs.controller.group.GroupController.compute` evaluates the law (41) for the members it controls and then,
per member it commands, turns the acceleration ``u`` (m/s^2, ENU) into the pair an adapter sends:

1. conversion (50): ``n_v = cos(phi) u_x + sin(phi) u_y`` (m/s^2 along the course) and
   ``n_psi = (-sin(phi) u_x + cos(phi) u_y) / v`` (rad/s), with the stall-turn rule when the mission asks for it
   (the part of a deceleration below ``v_min`` that the airframe cannot fly is asked of the turn instead);
2. the safety layer (:mod:`swarm.safety`) on that command, from what the controller observes: one screen for all
   members, then check, search and refine for those the screen did not clear;
3. the setpoints: ``v_sp = clip(v + n_v tau_v, v_min, v_max)`` (m/s), ``r_sp = clip(n_psi, -w_max, w_max)``
   (rad/s, ENU, counter-clockwise positive); a member without a command of the law (broken down, lost, not heard,
   at rest) holds: ``v_sp = clip(v, v_min, v_max)``, ``r_sp = 0``.

:func:`command_rows` does the three in one call per frame instead of a Python loop over the members with numpy
scalars, with the same arithmetic in the same order (the same IEEE operations; ``clip`` is Python's
``min(max(x, lo), hi)``, so a NaN passes through as it did): the setpoints are bit-identical to the loop's.
The speeds ``v`` come in from the caller (CPython's ``math.hypot``, which differs from the C library's in the last
bit for about one pair in 400), as do the observed speeds of the safety layer (``numpy.hypot``, as the engine's).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.safety import SAFETY_SCREENED, safety_resolve_s, safety_screen_many

__all__ = ["command_rows", "HOLD"]

HOLD = -1
"""``outcome`` of a member that holds (no command of the law this frame)."""


@njit(cache=True, inline="always")
def _clip(x: float, lo: float, hi: float) -> float:
    """Python's ``min(max(x, lo), hi)`` for floats (``max`` keeps its first argument unless the second is larger)."""
    y = lo if lo > x else x
    return hi if hi < y else y


@njit(cache=True, error_model="numpy")
def command_rows(commanded: np.ndarray, row_of: np.ndarray, u: np.ndarray, heading: np.ndarray, v: np.ndarray,
                 q: np.ndarray, speed: np.ndarray, p: np.ndarray, alive: np.ndarray, cand_ptr: np.ndarray,
                 cand_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray, lim: np.ndarray, lim2: np.ndarray,
                 safety_prm: np.ndarray, safety: bool, stall: bool, v_min: float, v_max: float, w_max: float,
                 tau_v: float, dt: float, v_sp: np.ndarray, r_sp: np.ndarray, outcome: np.ndarray) -> None:
    """Steps 1-3 of the module docstring for the ``n`` members of a group's view (rows 0..n-1).

    Args:
        commanded: bool [n], members a command is sent to this frame (an adapter, and brought up or lockstep).
        row_of: int64 [n], the member's row of ``u`` (-1: the law gave it none, e.g. broken down or lost).
        u: [c, 2] the law's accelerations (m/s^2, ENU).
        heading: [mv] course of every view entry (rad, ENU); the first n are the members.
        v: [n] each member's ground speed (m/s), as the caller computed it.
        q, p: [mv, 2] view positions (m) and velocities (m/s), ENU; speed: [mv] their norms (m/s; read only when
            ``safety``); alive: bool [mv]; cand_ptr, cand_idx: the candidate CSR; obs_c [k, 2], obs_r [k]:
            obstacles (m); lim: [6] and lim2: [1, 6] the airframe's limits (:func:`swarm.airframe.limits_array`);
            safety_prm: the safety layer's parameters.
        safety: run the safety layer; stall: the stall-turn rule; v_min, v_max (m/s), w_max (rad/s): the limits;
            tau_v (s): the speed setpoint's lead; dt (s): the control period.
        v_sp, r_sp: [n] out: the setpoints (m/s; rad/s ENU), written where ``commanded``.
        outcome: int64 [n] out: where ``commanded``, the safety layer's outcome for a member with the law's command
            (``SAFETY_SCREENED`` when the screen cleared it, or when the layer is off), :data:`HOLD` for one
            without.
    """
    n = commanded.shape[0]
    nv = np.zeros(n)
    npsi = np.zeros(n)
    nominal = np.zeros(n, dtype=np.bool_)
    count = 0
    for k in range(n):
        if not commanded[k] or row_of[k] < 0:
            continue
        vk = v[k]
        if vk > 0.0:
            ux = u[row_of[k], 0]
            uy = u[row_of[k], 1]
            c = math.cos(heading[k])
            s = math.sin(heading[k])
            nvc = c * ux + s * uy
            npc = (-s * ux + c * uy) / vk
            if stall:
                unmet = -nvc - (vk - v_min) / dt
                if unmet > 0.0:
                    npc = npc - unmet / vk if npc < 0.0 else npc + unmet / vk
            nv[k] = nvc
            npsi[k] = npc
            nominal[k] = True
            count += 1
    near = np.zeros(count, dtype=np.bool_)
    if safety and count > 0:
        rows = np.empty(count, dtype=np.int64)
        t = 0
        for k in range(n):
            if nominal[k]:
                rows[t] = k
                t += 1
        nv_all = np.zeros(q.shape[0])
        npsi_all = np.zeros(q.shape[0])
        nv_all[:n] = nv
        npsi_all[:n] = npsi
        safety_screen_many(rows, nv_all, npsi_all, q, heading, speed, p, alive, cand_ptr, cand_idx, obs_c, obs_r,
                           lim2, safety_prm, near)
    t = 0
    for k in range(n):
        if not commanded[k]:
            continue
        if nominal[k]:
            nvc = nv[k]
            npc = npsi[k]
            out = SAFETY_SCREENED
            if near[t]:
                nvc, npc, out = safety_resolve_s(k, q, heading, speed, p, alive, cand_ptr, cand_idx, obs_c, obs_r,
                                                 nvc, npc, lim, safety_prm)
            t += 1
            v_sp[k] = _clip(v[k] + nvc * tau_v, v_min, v_max)
            r_sp[k] = _clip(npc, -w_max, w_max)
            outcome[k] = out
        else:
            v_sp[k] = _clip(v[k], v_min, v_max)
            r_sp[k] = 0.0
            outcome[k] = HOLD
