"""Safety filter on the final command (optional, ``safety.enabled``; off by default).

A sampled velocity-obstacle / dynamic-window filter applied after conversion (50), on the
(n_v, n_psi) overloads a UAV is about to fly. It predicts the UAV's own unicycle motion under a
constant command for ``horizon`` seconds (speed clipped to [v_min, v_max] -- a fixed wing cannot
stop -- and the turn-rate limit at the predicted speed), and every other live aircraft within
reach flying straight on at its current velocity, and every obstacle circle fixed. The
command's margin is the smallest predicted clearance over the horizon, less the required one
(``d_uav`` centre to centre, ``d_obstacle`` from the surface). A command with a non-negative
margin is left as it is. Otherwise the filter evaluates a grid of turn rates (``n_turn`` values
over [-w_lim, w_lim]) x target speeds (v_min, between, current, between, v_max) and flies the
admissible one closest to the nominal command, or, if none is admissible, the one with the
largest margin. Uses what a UAV's own sensing gives (positions and velocities of the aircraft
within reach, the obstacle circles); nothing of the formation or the planner.

Packed parameters (``pack_safety_params``), appended to the airframe limits vector the engine
passes around (``lim[6:]``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.params import SafetyParams

__all__ = ["pack_safety_params", "safety_filter_s", "command_margin_s", "N_SAFETY"]

_EN, _HOR, _SUB, _DUAV, _DOBS, _NTURN, _TSPEED, _RUAV = range(8)
N_SAFETY = 8


def pack_safety_params(p: SafetyParams, r_uav: float) -> np.ndarray:
    """[enabled, horizon s, sub-step s, d_uav m, d_obstacle m, n_turn, speed time constant s, r_uav m]."""
    return np.array([1.0 if p.enabled else 0.0, p.horizon, p.substep, p.d_uav, p.d_obstacle, float(p.n_turn),
                     p.speed_tau, r_uav], dtype=np.float64)


@njit(cache=True, error_model="numpy")
def command_margin_s(i: int, x0: float, y0: float, phi0: float, v0: float, n_v: float, n_psi: float,
                     pos: np.ndarray, vel: np.ndarray, alive: np.ndarray, nb_ptr: np.ndarray, nb_idx: np.ndarray,
                     obs_c: np.ndarray, obs_r: np.ndarray, lim: np.ndarray, sp: np.ndarray) -> float:
    """Smallest predicted clearance less the required one (m) for UAV ``i`` flying (n_v, n_psi)."""
    h = sp[_SUB]
    steps = max(1, int(round(sp[_HOR] / h)))
    d_uav = sp[_DUAV]
    d_obs = sp[_DOBS] + sp[_RUAV]
    reach = d_uav + 2.0 * lim[1] * sp[_HOR]
    x = x0
    y = y0
    ph = phi0
    v = v0
    worst = math.inf
    for k in range(1, steps + 1):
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
        t = k * h
        for e in range(nb_ptr[i], nb_ptr[i + 1]):
            j = nb_idx[e]
            if j == i or not alive[j]:
                continue
            dx0 = pos[j, 0] - x0
            dy0 = pos[j, 1] - y0
            if dx0 * dx0 + dy0 * dy0 > reach * reach:
                continue
            dx = pos[j, 0] + vel[j, 0] * t - x
            dy = pos[j, 1] + vel[j, 1] * t - y
            m = math.sqrt(dx * dx + dy * dy) - d_uav
            if m < worst:
                worst = m
        for o in range(obs_c.shape[0]):
            dx = x - obs_c[o, 0]
            dy = y - obs_c[o, 1]
            m = math.sqrt(dx * dx + dy * dy) - obs_r[o] - d_obs
            if m < worst:
                worst = m
    return worst


@njit(cache=True, error_model="numpy")
def safety_filter_s(i: int, pos: np.ndarray, phi: np.ndarray, v: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                    nb_ptr: np.ndarray, nb_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray,
                    n_v_cmd: float, n_psi_cmd: float, lim: np.ndarray, sp: np.ndarray) -> tuple[float, float]:
    """The command UAV ``i`` flies: (n_v_cmd, n_psi_cmd) if its margin is >= 0, else the closest
    admissible grid command (or the one with the largest margin). ``sp`` = :func:`pack_safety_params`."""
    x0 = pos[i, 0]
    y0 = pos[i, 1]
    m0 = command_margin_s(i, x0, y0, phi[i], v[i], n_v_cmd, n_psi_cmd, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r,
                          lim, sp)
    if m0 >= 0.0:
        return n_v_cmd, n_psi_cmd
    vi = v[i]
    w = min(lim[3], vi / lim[2], lim[4] / vi)
    nt = int(sp[_NTURN])
    tau = sp[_TSPEED]
    targets = np.array([lim[0], 0.5 * (lim[0] + vi), vi, 0.5 * (vi + lim[1]), lim[1]])
    best_v = n_v_cmd
    best_p = n_psi_cmd
    best_m = m0
    best_cost = math.inf
    found = False
    for a in range(nt):
        npsi = -w + 2.0 * w * a / (nt - 1) if nt > 1 else 0.0
        for b in range(targets.shape[0]):
            nv = (targets[b] - vi) / tau
            m = command_margin_s(i, x0, y0, phi[i], vi, nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c, obs_r,
                                 lim, sp)
            cost = ((npsi - n_psi_cmd) / w) ** 2 + ((nv - n_v_cmd) * tau / (lim[1] - lim[0])) ** 2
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
    return best_v, best_p
