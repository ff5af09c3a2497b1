"""What a controller needs to know about the fixed-wing airframe, without the simulator.

Constraints (12)-(13) (:class:`AirframeLimits`, packed for compiled code by :func:`limits_array`),
conversion (50) from a Cartesian acceleration to the unicycle inputs (:func:`accel_to_unicycle_s`),
the saturation the airframe applies to those inputs (:func:`saturate_s`), the stall-turn variant
of (50) (:func:`stall_turn_s`) and angle wrapping. Units: m, s, rad, ENU plane (x east, y north),
heading phi counter-clockwise from east.

A group controller imports this module (and never :mod:`vehicle_sim`); the simulated airframe
(:mod:`vehicle_sim.airframe`, :mod:`vehicle_sim.model`) imports it too, so both sides use the same
numbers. The compiled scalar functions (suffix ``_s``) are numba ``njit``; the vectorised forms
take and return numpy arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.limits import (  # re-exported: the airframe's constraints as data
    G0,
    LIM_A_V_MAX,
    LIM_N_MAX,
    LIM_R_MIN,
    LIM_V_MAX,
    LIM_V_MIN,
    LIM_W_MAX,
    AirframeLimits,
    limits_array,
)

__all__ = [
    "G0",
    "AirframeLimits",
    "LIM_V_MIN",
    "LIM_V_MAX",
    "LIM_R_MIN",
    "LIM_W_MAX",
    "LIM_N_MAX",
    "LIM_A_V_MAX",
    "limits_array",
    "wrap_angle_s",
    "accel_to_unicycle_s",
    "accel_to_unicycle_cs_s",
    "stall_turn_s",
    "saturate_s",
    "accel_to_unicycle",
    "saturate",
]


@njit(cache=True, inline="always")
def wrap_angle_s(a: float) -> float:
    """Wrap an angle (rad) to (-pi, pi]."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


@njit(cache=True, inline="always")
def accel_to_unicycle_cs_s(ux: float, uy: float, c: float, s: float, v: float) -> tuple[float, float]:
    """Conversion (50) with c = cos(phi), s = sin(phi) given: u (m/s^2) -> (n_v_cmd, n_psi_cmd)."""
    return c * ux + s * uy, (-s * ux + c * uy) / v


@njit(cache=True, inline="always")
def stall_turn_s(n_v_cmd: float, n_psi_cmd: float, v: float, dt: float, v_min: float) -> float:
    """Turn instead of braking below v_min: returns the adjusted turn-rate command (rad/s).

    A fixed wing cannot fly slower than v_min. When a command from (50) asks for more
    deceleration than the speed margin allows within dt, the unmet part
    ``max(0, -n_v_cmd - (v - v_min) / dt)`` (m/s^2) would be lost and an acceleration that
    points backwards (an obstacle dead ahead, a group that must fall back) would only hold the
    aircraft at v_min, never turning it. Here that unmet part is flown as a turn toward the
    side of the command's lateral part (left when it is exactly zero): |n_psi| grows by
    unmet / v. The airframe's turn-rate limit applies afterwards as usual.
    """
    unmet = -n_v_cmd - (v - v_min) / dt
    if unmet <= 0.0:
        return n_psi_cmd
    if n_psi_cmd < 0.0:
        return n_psi_cmd - unmet / v
    return n_psi_cmd + unmet / v


@njit(cache=True, inline="always")
def accel_to_unicycle_s(ux: float, uy: float, phi: float, v: float) -> tuple[float, float]:
    """Conversion (50): Cartesian acceleration u (m/s^2) -> (n_v_cmd m/s^2, n_psi_cmd rad/s)."""
    return accel_to_unicycle_cs_s(ux, uy, math.cos(phi), math.sin(phi), v)


@njit(cache=True, inline="always")
def saturate_s(n_v_cmd: float, n_psi_cmd: float, v: float, dt: float, lim: np.ndarray) -> tuple[float, float]:
    """Saturation of (12)-(13) for one step of length dt: returns the applied (n_v, n_psi).

    The speed limits are applied to the speed the step is flown at, v' = clip(v + n_v dt),
    and the turn-rate limit w_lim(v') = min(w_max, v'/R_min, n_max/v') uses that same
    speed, so the flown turn radius v'/|n_psi| never drops below R_min even when the
    speed falls within the step. The returned n_v is the effective (v' - v)/dt.
    NaN commands apply as 0.
    """
    n_v = n_v_cmd
    if not (n_v == n_v):
        n_v = 0.0
    if n_v > lim[LIM_A_V_MAX]:
        n_v = lim[LIM_A_V_MAX]
    elif n_v < -lim[LIM_A_V_MAX]:
        n_v = -lim[LIM_A_V_MAX]
    v2 = v + n_v * dt
    if v2 < lim[LIM_V_MIN]:
        v2 = lim[LIM_V_MIN]
    elif v2 > lim[LIM_V_MAX]:
        v2 = lim[LIM_V_MAX]
    w_lim = min(lim[LIM_W_MAX], v2 / lim[LIM_R_MIN], lim[LIM_N_MAX] / v2)
    n_psi = n_psi_cmd
    if not (n_psi == n_psi):
        n_psi = 0.0
    if n_psi > w_lim:
        n_psi = w_lim
    elif n_psi < -w_lim:
        n_psi = -w_lim
    return (v2 - v) / dt, n_psi


def accel_to_unicycle(u: np.ndarray, phi: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorized (50): u [N, 2] (m/s^2) -> (n_v_cmd [N], n_psi_cmd [N])."""
    u = np.asarray(u, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    return c * u[:, 0] + s * u[:, 1], (-s * u[:, 0] + c * u[:, 1]) / v


def saturate(n_v_cmd: np.ndarray, n_psi_cmd: np.ndarray, v: np.ndarray, dt: float, limits: AirframeLimits
             ) -> tuple[np.ndarray, np.ndarray]:
    """Vectorized :func:`saturate_s`; returns applied (n_v [N], n_psi [N])."""
    v = np.asarray(v, dtype=float)
    n_v = np.clip(np.nan_to_num(np.asarray(n_v_cmd, dtype=float), nan=0.0), -limits.a_v_max, limits.a_v_max)
    v2 = np.clip(v + n_v * dt, limits.v_min, limits.v_max)
    w_lim = np.minimum(np.minimum(limits.w_max, v2 / limits.r_min), limits.n_max_g * G0 / v2)
    n_psi = np.nan_to_num(np.asarray(n_psi_cmd, dtype=float), nan=0.0)
    return (v2 - v) / dt, np.clip(n_psi, -w_lim, w_lim)
