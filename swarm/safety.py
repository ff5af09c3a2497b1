"""Safety layer on the final command (``safety.enabled``).

A sampled velocity-obstacle / dynamic-window filter applied after conversion (50), on the
(n_v, n_psi) overloads a UAV is about to fly. It predicts the UAV's own unicycle motion under a
constant command for ``horizon`` seconds (speed clipped to [v_min, v_max] -- a fixed wing cannot
stop -- and the turn-rate limit at the predicted speed), every other live aircraft within reach
flying straight on at its current velocity, and every obstacle circle fixed. The command's
margin is the smallest predicted clearance over the horizon, less the required one (``d_uav``
centre to centre, ``d_obstacle`` from the surface to the body of radius ``r_uav``).

The layer is inactive until a conflict is predicted:

1. **Screen** (every UAV, every control step, no prediction): the predicted path leaves the
   straight line by a bounded amount e (speed and heading changes of the command); an aircraft
   whose straight-line closest approach over the horizon is at least d_uav + e, and an obstacle
   farther than the UAV can fly in the horizon, cannot make the margin negative. If every one is
   like that, the nominal command is flown unchanged. In open air and in formation (parallel
   neighbours 1.5 m apart) this is the only work (:func:`safety_screen_many`).
2. **Check**: otherwise the nominal command's margin is predicted; a margin >= 0 is flown as it is.
3. **Search**: otherwise a grid of turn rates (``n_turn`` values over [-w_lim, w_lim]) x target
   speeds (v_min, between, current, between, v_max) is evaluated; the admissible command
   closest to the nominal one is kept, or, if none is admissible, the one with the largest margin.
4. **Refine**: between the nominal command (inadmissible) and the kept admissible one, a
   bisection of ``refine`` steps finds the admissible command on that segment closest to the
   nominal one, so that the layer bends the law's command no more than it must.

Two keys, off by default, change the horizon and the fallback (issue 18): ``horizon_path`` L makes a UAV at speed v
predict over max(horizon, L / v) in every step (:func:`horizon_s`: at the fixed turn radius a slow aircraft needs
longer to turn away), and ``shrink`` n replaces the largest-margin fallback of step 3 by the command admissible over
the longest of horizon / 2 .. horizon / 2^n with the largest margin over the horizon.

Uses what a UAV's own sensing gives (positions and velocities of the aircraft within reach, the
obstacle circles); nothing of the formation or the planner. The same compiled function serves
the in-process engine and the MAVLink group controller (from its members' telemetry and the
ADS-B traffic they hear). Why the clearance cannot fall below the collision distance, and where
that argument stops holding: ``docs/algorithm.md`` section 5.1.

Parameters are packed by :func:`pack_safety_params`; the airframe limits come as a
:func:`swarm.airframe.limits_array` row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.params import SafetyParams

__all__ = ["pack_safety_params", "safety_filter_s", "command_margin_s", "N_SAFETY", "SAFETY_NOMINAL",
           "SAFETY_SCREENED", "SAFETY_MODIFIED", "SAFETY_INFEASIBLE", "SAFETY_OUTCOMES", "safety_reach", "filter_lists",
           "safety_screen_s", "safety_screen_many", "safety_resolve_s", "horizon_s"]

_EN, _HOR, _SUB, _DUAV, _DOBS, _NTURN, _TSPEED, _RUAV, _REFINE, _ESC, _FINE, _TBIAS, _SHRINK, _HPATH = range(14)
N_SAFETY = 14

SAFETY_SCREENED = 0
"""Outcome: nothing within reach; the nominal command flown without a prediction."""
SAFETY_NOMINAL = 1
"""Outcome: the nominal command predicted and admissible, flown as it is."""
SAFETY_MODIFIED = 2
"""Outcome: the nominal command was inadmissible; an admissible one was flown instead."""
SAFETY_INFEASIBLE = 3
"""Outcome: no sampled command was admissible; the one with the largest margin was flown."""
SAFETY_OUTCOMES = ("screened", "nominal", "modified", "infeasible")
"""Names of the outcomes, indexed by their values."""


def pack_safety_params(p: SafetyParams, r_uav: float) -> np.ndarray:
    """[enabled, horizon s, sub-step s, d_uav m, d_obstacle m, n_turn, speed time constant s, r_uav m,
    refine steps, escape horizon s (0: off), fine turn rates (0: off), turn bias (0: off), horizon halvings of
    the fallback (0: off), horizon path m (0: off)]."""
    return np.array([1.0 if p.enabled else 0.0, p.horizon, p.substep, p.d_uav, p.d_obstacle, float(p.n_turn),
                     p.speed_tau, r_uav, float(p.refine), p.escape_horizon, float(p.fine_turn), p.turn_bias,
                     float(p.shrink), p.horizon_path], dtype=np.float64)


@njit(cache=True)
def safety_reach(sp: np.ndarray, v_max: float, v_min: float) -> float:
    """Distance (m) beyond which no aircraft can matter to the layer: d_uav + 2 v_max max(horizon, escape
    horizon), the horizon the longest a UAV at ``v_min`` (m/s) predicts over (:func:`horizon_s`)."""
    return sp[_DUAV] + 2.0 * v_max * max(horizon_s(sp, v_min), sp[_ESC])


@njit(cache=True, inline="always")
def horizon_s(sp: np.ndarray, v0: float) -> float:
    """Prediction horizon (s) of a UAV flying at ``v0`` (m/s): ``horizon``, or, with ``horizon_path`` L > 0, the
    longer of it and L / v0 (a slow aircraft turns slowly: the turn radius is the same at every speed, so the time
    to turn out of a conflict grows as the speed falls)."""
    hor = sp[_HOR]
    if sp[_HPATH] > 0.0 and v0 > 0.0 and sp[_HPATH] / v0 > hor:
        hor = sp[_HPATH] / v0
    return hor


@njit(cache=True)
def filter_lists(pos: np.ndarray, nb_ptr: np.ndarray, nb_idx: np.ndarray, reach: float, out_ptr: np.ndarray,
                 out_idx: np.ndarray) -> None:
    """Keep the entries of CSR lists (``nb_ptr``, ``nb_idx``) closer than ``reach`` (m) to their owner, in
    list order, in (``out_ptr``, ``out_idx``) (``out_idx`` at least as long as the entries kept)."""
    r2 = reach * reach
    m = 0
    for i in range(pos.shape[0]):
        out_ptr[i] = m
        for e in range(nb_ptr[i], nb_ptr[i + 1]):
            j = nb_idx[e]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            if dx * dx + dy * dy < r2:
                out_idx[m] = j
                m += 1
    out_ptr[pos.shape[0]] = m


@njit(cache=True, inline="always")
def _speed_bound(v0: float, n_v: float, horizon: float, lim: np.ndarray) -> float:
    """Largest speed (m/s) of the prediction under tangential acceleration ``n_v`` held for ``horizon``."""
    v1 = v0 + n_v * horizon
    if v1 > lim[1]:
        v1 = lim[1]
    return v0 if v0 > v1 else v1


@njit(cache=True, error_model="numpy")
def safety_screen_many(rows: np.ndarray, n_v_cmd: np.ndarray, n_psi_cmd: np.ndarray, pos: np.ndarray, phi: np.ndarray,
                       v: np.ndarray, vel: np.ndarray, alive: np.ndarray, nb_ptr: np.ndarray, nb_idx: np.ndarray,
                       obs_c: np.ndarray, obs_r: np.ndarray, lim: np.ndarray, sp: np.ndarray, near: np.ndarray) -> int:
    """Step 1 for many UAVs in one call: ``near[t]`` = True if an aircraft or obstacle could come within the
    required clearance of UAV ``i = rows[t]`` within the horizon under its command (``n_v_cmd[i]``,
    ``n_psi_cmd[i]``; [N] arrays indexed by aircraft) with every other aircraft straight on -- then
    :func:`safety_resolve_s` must look at it --, False when that is proved impossible (the command's margin is
    >= 0: it is flown unchanged, outcome ``SAFETY_SCREENED``). Returns how many are True. ``lim``: [1, 6] (every
    UAV) or [N, 6] :func:`swarm.airframe.limits_array` rows; the other arguments as for :func:`safety_filter_s`.

    The UAV's predicted path leaves the straight line x0 + t v0 (cos phi0, sin phi0) by at most
    e = |v_end - v0| H + v_bound min(|n_psi|, w_max) H (H + h) / 2 over the horizon H sampled every h (speed and
    heading changes summed over the samples);
    an aircraft j is then harmless if the straight-line relative motion's closest approach over [0, H] is at
    least d_uav + e (in formation, parallel at the same speed, it is the spacing).

    The loop over UAVs is here, in one compiled function, rather than one call per UAV: each call of a compiled
    function with array arguments pays reference counting per array, which cost more than the screen itself
    (paper b: 2.7 million screens)."""
    d_uav = sp[_DUAV]
    sub = sp[_SUB]
    hor0 = sp[_HOR]
    hpath = sp[_HPATH]
    d_obs0 = sp[_DOBS] + sp[_RUAV]
    one_lim = lim.shape[0] == 1
    count = 0
    for t in range(rows.shape[0]):
        i = rows[t]
        x0 = pos[i, 0]
        y0 = pos[i, 1]
        v0 = v[i]
        n_v = n_v_cmd[i]
        lr = 0 if one_lim else i
        hor = hor0  # horizon_s(sp, v0), written out: a call with array arguments costs more than this loop
        if hpath > 0.0 and v0 > 0.0 and hpath / v0 > hor:
            hor = hpath / v0
        v_end = v0 + n_v * hor
        if v_end > lim[lr, 1]:
            v_end = lim[lr, 1]
        elif v_end < lim[lr, 0]:
            v_end = lim[lr, 0]
        v_bound = v0 if v0 > v_end else v_end
        w = min(abs(n_psi_cmd[i]), lim[lr, 3])
        dev = abs(v_end - v0) * hor + 0.5 * v_bound * w * hor * (hor + sub)
        need = d_uav + dev + 1e-9  # 1e-9 m: round-off of the closed form against the sampled prediction
        nn = need * need
        ux = v0 * math.cos(phi[i])
        uy = v0 * math.sin(phi[i])
        reach = d_uav + v_bound * hor + 1e-9
        hit = False
        for e in range(nb_ptr[i], nb_ptr[i + 1]):
            j = nb_idx[e]
            if j == i or not alive[j]:
                continue
            dx = pos[j, 0] - x0
            dy = pos[j, 1] - y0
            far = reach + v[j] * hor
            d2 = dx * dx + dy * dy
            if d2 >= far * far:
                continue
            wx = vel[j, 0] - ux  # relative velocity of j if i flew straight on (m/s)
            wy = vel[j, 1] - uy
            dot = dx * wx + dy * wy
            if dot >= 0.0:  # moving apart: the closest approach is now (tc = 0 below, without the division)
                if d2 < nn:
                    hit = True
                    break
                continue
            if d2 + 2.0 * hor * dot >= nn * (1.0 + 1e-12):  # |d + w t|^2 >= d2 + 2 t dot for t in [0, H]
                continue
            ww = wx * wx + wy * wy
            tc = 0.0
            if ww > 0.0:
                tc = -dot / ww
                if tc < 0.0:
                    tc = 0.0
                elif tc > hor:
                    tc = hor
            cx = dx + wx * tc
            cy = dy + wy * tc
            if cx * cx + cy * cy < nn:
                hit = True
                break
        if not hit:
            d_obs = d_obs0 + v_bound * hor
            for o in range(obs_c.shape[0]):
                dx = x0 - obs_c[o, 0]
                dy = y0 - obs_c[o, 1]
                r = obs_r[o] + d_obs
                if dx * dx + dy * dy < r * r:
                    hit = True
                    break
        near[t] = hit
        if hit:
            count += 1
    return count


@njit(cache=True, error_model="numpy")
def safety_screen_s(i: int, pos: np.ndarray, phi: np.ndarray, v: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                    nb_ptr: np.ndarray, nb_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray, n_v_cmd: float,
                    n_psi_cmd: float, lim: np.ndarray, sp: np.ndarray) -> bool:
    """Step 1 alone for one UAV (:func:`safety_screen_many` with one row): False when nothing is within reach of UAV
    ``i`` under the command (n_v_cmd, n_psi_cmd) -- it is flown unchanged (outcome ``SAFETY_SCREENED``) --, True
    when :func:`safety_resolve_s` must look at it. Arguments as for :func:`safety_filter_s`."""
    n = pos.shape[0]
    nv = np.empty(n)
    npsi = np.empty(n)
    nv[i] = n_v_cmd
    npsi[i] = n_psi_cmd
    rows = np.empty(1, dtype=np.int64)
    rows[0] = i
    near = np.empty(1, dtype=np.bool_)
    return safety_screen_many(rows, nv, npsi, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r,
                              lim.reshape((1, lim.shape[0])), sp, near) > 0


@njit(cache=True, error_model="numpy")
def command_margin_s(i: int, x0: float, y0: float, phi0: float, v0: float, n_v: float, n_psi: float,
                     pos: np.ndarray, vel: np.ndarray, alive: np.ndarray, nb_ptr: np.ndarray, nb_idx: np.ndarray,
                     obs_c: np.ndarray, obs_r: np.ndarray, lim: np.ndarray, sp: np.ndarray) -> float:
    """Smallest predicted clearance less the required one (m) for UAV ``i`` flying (n_v, n_psi) from
    (x0, y0) (m, ENU) with heading ``phi0`` (rad) and speed ``v0`` (m/s). Aircraft and obstacles that
    cannot come within the required clearance over the horizon (see :func:`safety_screen_many`) are skipped:
    they would only add margins >= 0, so the sign of the result, all the filter uses, is exact."""
    hor = horizon_s(sp, v0)
    steps = max(1, int(round(hor / sp[_SUB])))
    return _margins(i, x0, y0, phi0, v0, n_v, n_psi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim, sp,
                    steps, steps, hor)[0]


@njit(cache=True, error_model="numpy")
def _margins(i: int, x0: float, y0: float, phi0: float, v0: float, n_v: float, n_psi: float,
             pos: np.ndarray, vel: np.ndarray, alive: np.ndarray, nb_ptr: np.ndarray, nb_idx: np.ndarray,
             obs_c: np.ndarray, obs_r: np.ndarray, lim: np.ndarray, sp: np.ndarray, steps1: int,
             steps: int, hor: float) -> tuple[float, float]:
    """(margin over the first ``steps1`` samples, margin over all ``steps`` samples) (m) of the command
    (n_v, n_psi), as :func:`command_margin_s` (``steps1 <= steps``; samples every ``substep`` s; ``hor`` (s)
    the horizon of the ``steps`` samples, for the reach tests)."""
    h = sp[_SUB]
    d_uav = sp[_DUAV]
    d_obs = sp[_DOBS] + sp[_RUAV]
    vmax_own = _speed_bound(v0, n_v, hor, lim)
    path = np.empty((steps, 2))
    x = x0
    y = y0
    ph = phi0
    v = v0
    for k in range(steps):
        v = v + n_v * h
        if v < lim[0]:
            v = lim[0]
        elif v > lim[1]:
            v = lim[1]
        w = min(lim[3], v / lim[2], lim[4] / v)
        r = n_psi
        if r > w:
            r = w
        elif r < -w:
            r = -w
        ph = ph + r * h
        x = x + v * math.cos(ph) * h
        y = y + v * math.sin(ph) * h
        path[k, 0] = x
        path[k, 1] = y
    worst1 = math.inf
    worst = math.inf
    for e in range(nb_ptr[i], nb_ptr[i + 1]):
        j = nb_idx[e]
        if j == i or not alive[j]:
            continue
        px = pos[j, 0]
        py = pos[j, 1]
        vx = vel[j, 0]
        vy = vel[j, 1]
        dx0 = px - x0
        dy0 = py - y0
        reach = d_uav + (vmax_own + math.sqrt(vx * vx + vy * vy)) * hor
        if dx0 * dx0 + dy0 * dy0 >= reach * reach:
            continue
        for k in range(steps):
            t = (k + 1) * h
            dx = px + vx * t - path[k, 0]
            dy = py + vy * t - path[k, 1]
            m = math.sqrt(dx * dx + dy * dy) - d_uav
            if m < worst:
                worst = m
            if k < steps1 and m < worst1:
                worst1 = m
    for o in range(obs_c.shape[0]):
        cx = obs_c[o, 0]
        cy = obs_c[o, 1]
        reach = obs_r[o] + d_obs + vmax_own * hor
        if (x0 - cx) * (x0 - cx) + (y0 - cy) * (y0 - cy) >= reach * reach:
            continue
        for k in range(steps):
            dx = path[k, 0] - cx
            dy = path[k, 1] - cy
            m = math.sqrt(dx * dx + dy * dy) - obs_r[o] - d_obs
            if m < worst:
                worst = m
            if k < steps1 and m < worst1:
                worst1 = m
    return worst1, worst


@njit(cache=True, error_model="numpy")
def safety_filter_s(i: int, pos: np.ndarray, phi: np.ndarray, v: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                    nb_ptr: np.ndarray, nb_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray,
                    n_v_cmd: float, n_psi_cmd: float, lim: np.ndarray, sp: np.ndarray) -> tuple[float, float, int]:
    """The command UAV ``i`` flies and the outcome (``SAFETY_*``): (n_v_cmd, n_psi_cmd) if nothing is
    within reach or its margin is >= 0, else the admissible command closest to it (grid search, then
    bisection towards the nominal), or, if none is admissible, the grid command with the largest margin.
    ``sp`` = :func:`pack_safety_params`; ``lim`` = :func:`swarm.airframe.limits_array` row."""
    if not safety_screen_s(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, n_v_cmd, n_psi_cmd, lim, sp):
        return n_v_cmd, n_psi_cmd, SAFETY_SCREENED
    return safety_resolve_s(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, n_v_cmd, n_psi_cmd, lim, sp)


@njit(cache=True, error_model="numpy", inline="always")
def _grid_search(i: int, x0: float, y0: float, phi0: float, vi: float, turns: np.ndarray, speeds: np.ndarray,
                 w: float, tau: float, pos: np.ndarray, vel: np.ndarray, alive: np.ndarray, nb_ptr: np.ndarray,
                 nb_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray, n_v_cmd: float, n_psi_cmd: float,
                 lim: np.ndarray, sp: np.ndarray, found: bool, best_cost: float, best_v: float, best_p: float,
                 best_m: float) -> tuple[bool, float, float, float, float]:
    """Step 3 of :func:`safety_filter_s` over the grid ``turns`` (rad/s) x ``speeds`` (target speeds, m/s, reached
    with time constant ``tau`` s; ``w`` the turn-rate limit): the admissible command closest to the nominal one,
    else the one with the largest margin, carried on from the state given (found, cost, n_v, n_psi, margin)."""
    bias = sp[_TBIAS]
    for a in range(turns.shape[0]):
        npsi = turns[a]
        for b in range(speeds.shape[0]):
            nv = (speeds[b] - vi) / tau
            m = command_margin_s(i, x0, y0, phi0, vi, nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r,
                                 lim, sp)
            cost = ((npsi - n_psi_cmd) / w) ** 2 + ((nv - n_v_cmd) * tau / (lim[1] - lim[0])) ** 2
            if bias > 0.0 and npsi > n_psi_cmd:  # a left deviation costs more: the right-hand rule
                cost += bias * (npsi - n_psi_cmd) / w
            if m >= 0.0:
                if not found or cost < best_cost:
                    found = True
                    best_cost = cost
                    best_v = nv
                    best_p = npsi
                    best_m = m
            elif not found and m > best_m:
                best_m = m
                best_v = nv
                best_p = npsi
    return found, best_cost, best_v, best_p, best_m


@njit(cache=True, error_model="numpy")
def safety_resolve_s(i: int, pos: np.ndarray, phi: np.ndarray, v: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                     nb_ptr: np.ndarray, nb_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray,
                     n_v_cmd: float, n_psi_cmd: float, lim: np.ndarray, sp: np.ndarray) -> tuple[float, float, int]:
    """Steps 2-4 of :func:`safety_filter_s` for a command the screen did not clear (a caller that ran
    :func:`safety_screen_s` itself calls this): check, search, refine. Returns the command and the outcome
    (``SAFETY_NOMINAL``, ``SAFETY_MODIFIED`` or ``SAFETY_INFEASIBLE``)."""
    x0 = pos[i, 0]
    y0 = pos[i, 1]
    vi = v[i]
    m0 = command_margin_s(i, x0, y0, phi[i], vi, n_v_cmd, n_psi_cmd, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r,
                          lim, sp)
    if m0 >= 0.0:
        return n_v_cmd, n_psi_cmd, SAFETY_NOMINAL
    if sp[_ESC] > sp[_HOR]:
        return _resolve_escape(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, n_v_cmd, n_psi_cmd, m0,
                               lim, sp)
    w = min(lim[3], vi / lim[2], lim[4] / vi)  # the turn-rate limit at the current speed
    nt = int(sp[_NTURN])
    tau = sp[_TSPEED]
    targets = np.array([lim[0], 0.5 * (lim[0] + vi), vi, 0.5 * (vi + lim[1]), lim[1]])
    turns = np.empty(nt)
    for a in range(turns.shape[0]):
        turns[a] = -w + 2.0 * w * a / (nt - 1) if nt > 1 else 0.0
    found, best_cost, best_v, best_p, best_m = _grid_search(
        i, x0, y0, phi[i], vi, turns, targets, w, tau, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, n_v_cmd,
        n_psi_cmd, lim, sp, False, math.inf, n_v_cmd, n_psi_cmd, m0)
    nf = int(sp[_FINE])
    if not found and nf > 1:  # step 3b: no grid command admissible, a finer grid (nf turn rates x 9 speeds)
        fine = np.empty(nf)
        for a in range(nf):
            fine[a] = -w + 2.0 * w * a / (nf - 1)
        speeds = np.empty(9)
        for b in range(9):
            speeds[b] = lim[0] + (lim[1] - lim[0]) * b / 8.0
        found, best_cost, best_v, best_p, best_m = _grid_search(
            i, x0, y0, phi[i], vi, fine, speeds, w, tau, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, n_v_cmd,
            n_psi_cmd, lim, sp, found, best_cost, best_v, best_p, best_m)
    if not found:
        if int(sp[_SHRINK]) > 0:
            return _shrink_fallback(i, x0, y0, phi[i], vi, turns, targets, tau, pos, vel, alive, nb_ptr, nb_idx,
                                    obs_c, obs_r, lim, sp, best_v, best_p)
        return best_v, best_p, SAFETY_INFEASIBLE
    lo = 0.0  # fraction of the way from the nominal to the kept command: lo inadmissible, hi admissible
    hi = 1.0
    for _ in range(int(sp[_REFINE])):
        mid = 0.5 * (lo + hi)
        nv = n_v_cmd + mid * (best_v - n_v_cmd)
        npsi = n_psi_cmd + mid * (best_p - n_psi_cmd)
        if command_margin_s(i, x0, y0, phi[i], vi, nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r,
                            lim, sp) >= 0.0:
            hi = mid
        else:
            lo = mid
    return n_v_cmd + hi * (best_v - n_v_cmd), n_psi_cmd + hi * (best_p - n_psi_cmd), SAFETY_MODIFIED


@njit(cache=True, error_model="numpy")
def _resolve_escape(i: int, pos: np.ndarray, phi: np.ndarray, v: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                    nb_ptr: np.ndarray, nb_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray, n_v_cmd: float,
                    n_psi_cmd: float, m0: float, lim: np.ndarray, sp: np.ndarray) -> tuple[float, float, int]:
    """Steps 3-4 with the escape horizon E = ``escape_horizon`` > H (s), for a nominal command whose margin
    ``m0`` (m) over H is < 0: every grid command is predicted over E. A command admissible over H whose
    margin stays >= 0 over E too (*viable*: it leaves room for the next steps) is preferred; the viable one
    closest to the nominal is kept and bisected towards the nominal (keeping it viable). If none is viable,
    the admissible one (over H) with the largest margin over E is flown as it is; if none is admissible,
    the one with the largest margin over H (outcome infeasible)."""
    x0 = pos[i, 0]
    y0 = pos[i, 1]
    vi = v[i]
    h = sp[_SUB]
    s1 = max(1, int(round(horizon_s(sp, vi) / h)))
    s2 = max(s1, int(round(sp[_ESC] / h)))
    e_hor = max(sp[_ESC], horizon_s(sp, vi))
    w = min(lim[3], vi / lim[2], lim[4] / vi)  # the turn-rate limit at the current speed
    nt = int(sp[_NTURN])
    tau = sp[_TSPEED]
    targets = np.array([lim[0], 0.5 * (lim[0] + vi), vi, 0.5 * (vi + lim[1]), lim[1]])
    inf_v = n_v_cmd  # largest margin over H (no admissible command)
    inf_p = n_psi_cmd
    inf_m = m0
    adm_v = n_v_cmd  # admissible over H, largest margin over E
    adm_p = n_psi_cmd
    adm_m2 = -math.inf
    adm_cost = math.inf
    found = False
    via_v = n_v_cmd  # viable (admissible over E), closest to the nominal
    via_p = n_psi_cmd
    via_cost = math.inf
    viable = False
    for a in range(nt):
        npsi = -w + 2.0 * w * a / (nt - 1) if nt > 1 else 0.0
        for b in range(targets.shape[0]):
            nv = (targets[b] - vi) / tau
            m1, m2 = _margins(i, x0, y0, phi[i], vi, nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim,
                              sp, s1, s2, e_hor)
            cost = ((npsi - n_psi_cmd) / w) ** 2 + ((nv - n_v_cmd) * tau / (lim[1] - lim[0])) ** 2
            if m2 >= 0.0:
                if cost < via_cost:
                    viable = True
                    via_cost = cost
                    via_v = nv
                    via_p = npsi
            elif m1 >= 0.0:
                if not found or m2 > adm_m2 or (m2 == adm_m2 and cost < adm_cost):
                    found = True
                    adm_m2 = m2
                    adm_cost = cost
                    adm_v = nv
                    adm_p = npsi
            elif m1 > inf_m:
                inf_m = m1
                inf_v = nv
                inf_p = npsi
    if not viable:
        if found:
            return adm_v, adm_p, SAFETY_MODIFIED
        return inf_v, inf_p, SAFETY_INFEASIBLE
    lo = 0.0  # fraction of the way from the nominal to the kept command: lo not viable, hi viable
    hi = 1.0
    for _ in range(int(sp[_REFINE])):
        mid = 0.5 * (lo + hi)
        nv = n_v_cmd + mid * (via_v - n_v_cmd)
        npsi = n_psi_cmd + mid * (via_p - n_psi_cmd)
        if _margins(i, x0, y0, phi[i], vi, nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim, sp, s1, s2,
                    e_hor)[1] >= 0.0:
            hi = mid
        else:
            lo = mid
    return n_v_cmd + hi * (via_v - n_v_cmd), n_psi_cmd + hi * (via_p - n_psi_cmd), SAFETY_MODIFIED


@njit(cache=True, error_model="numpy")
def _shrink_fallback(i: int, x0: float, y0: float, phi0: float, vi: float, turns: np.ndarray, speeds: np.ndarray,
                     tau: float, pos: np.ndarray, vel: np.ndarray, alive: np.ndarray, nb_ptr: np.ndarray,
                     nb_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray, lim: np.ndarray, sp: np.ndarray,
                     best_v: float, best_p: float) -> tuple[float, float, int]:
    """No grid command is admissible over the horizon H: of the grid commands admissible over the longest of
    H/2, H/4, ... (``shrink`` halvings: the margin over the first samples of the same prediction), the one with
    the largest margin over H -- the layer keeps clear for as long as it still can, and among those commands
    takes the best margin over the whole horizon; if none is admissible even over the shortest, the largest
    margin over H (``best_v``, ``best_p``, as without ``shrink``). Outcome ``SAFETY_INFEASIBLE``."""
    h = sp[_SUB]
    hor = horizon_s(sp, vi)
    steps = max(1, int(round(hor / h)))
    n_sh = int(sp[_SHRINK])
    best_lvl = n_sh + 1
    best_m = -math.inf
    kv = best_v
    kp = best_p
    for a in range(turns.shape[0]):
        npsi = turns[a]
        for b in range(speeds.shape[0]):
            nv = (speeds[b] - vi) / tau
            for lvl in range(1, n_sh + 1):  # the longest horizon first
                if lvl > best_lvl:
                    break
                s1 = max(1, steps >> lvl)
                m1, m_all = _margins(i, x0, y0, phi0, vi, nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r,
                                     lim, sp, s1, steps, hor)
                if m1 >= 0.0:
                    if lvl < best_lvl or m_all > best_m:
                        best_lvl = lvl
                        best_m = m_all
                        kv = nv
                        kp = npsi
                    break
    return kv, kp, SAFETY_INFEASIBLE
