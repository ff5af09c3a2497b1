"""Vectorized fixed-wing airframe: unicycle model (45), conversion (50), saturation (12)-(13).

State per vehicle (ENU plane, ``algorithm.md`` 2.3): position x, y (m, x east, y north),
heading phi (rad, counter-clockwise from east) and speed v (m/s). Inputs are the
"overloads" n_v (tangential acceleration, m/s^2) and n_psi (heading rate, rad/s).

Semi-implicit Euler, the same for every method and transport::

    n_v     = clip(n_v_cmd, -a_v_max, a_v_max)
    v'      = clip(v + n_v dt, v_min, v_max)
    w_lim   = min(w_max, v' / R_min, n_max g / v')     (the speed the step is flown at)
    n_psi   = clip(n_psi_cmd, -w_lim, w_lim)
    phi'    = phi + n_psi dt
    x'      = x + v' cos(phi') dt,   y' = y + v' sin(phi') dt

The controller-side part (limits, (50), saturation, stall turn, wrap) lives in
:mod:`swarm.airframe` and is re-exported here, so a controller never imports the simulator.
Theory of operation: the compiled scalar/loop functions (suffix ``_s`` / ``_inplace``) are
what the one vehicle model (:mod:`vehicle_sim.model`) calls; :func:`make_fleet`
gives the pure ``(init, step)`` API over a frozen :class:`FleetState`. The autopilot's
inner loop (:func:`track_setpoint_s`) turns a forward-speed + turn-rate setpoint into
overload commands, and :func:`breakdown_command_s` is what a broken-down aircraft flies.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from swarm.airframe import (
    G0,
    LIM_A_V_MAX,
    LIM_N_MAX,
    LIM_R_MIN,
    LIM_V_MAX,
    LIM_V_MIN,
    LIM_W_MAX,
    AirframeLimits,
    accel_to_unicycle,
    accel_to_unicycle_cs_s,
    accel_to_unicycle_s,
    limits_array,
    saturate,
    saturate_s,
    stall_turn_s,
    wrap_angle_s,
)

__all__ = [
    "AirframeLimits",
    "FleetState",
    "make_fleet",
    "limits_array",
    "accel_to_unicycle_s",
    "accel_to_unicycle_cs_s",
    "integrate_cs_s",
    "step_one_s",
    "saturate_s",
    "stall_turn_s",
    "integrate_s",
    "track_setpoint_s",
    "breakdown_command_s",
    "accel_to_unicycle",
    "saturate",
    "wrap_angle_s",
    "G0",
    "LIM_V_MIN",
    "LIM_V_MAX",
    "LIM_R_MIN",
    "LIM_W_MAX",
    "LIM_N_MAX",
    "LIM_A_V_MAX",
]


@njit(cache=True, inline="always")
def integrate_cs_s(x: float, y: float, phi: float, v: float, n_v: float, n_psi: float, dt: float,
                   lim: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """:func:`integrate_s` that also returns cos and sin of the new heading (for reuse)."""
    v2 = v + n_v * dt
    if v2 < lim[LIM_V_MIN]:
        v2 = lim[LIM_V_MIN]
    elif v2 > lim[LIM_V_MAX]:
        v2 = lim[LIM_V_MAX]
    phi2 = wrap_angle_s(phi + n_psi * dt)
    c = math.cos(phi2)
    s = math.sin(phi2)
    return x + v2 * c * dt, y + v2 * s * dt, phi2, v2, c, s


@njit(cache=True, inline="always")
def integrate_s(x: float, y: float, phi: float, v: float, n_v: float, n_psi: float, dt: float,
                lim: np.ndarray) -> tuple[float, float, float, float]:
    """One semi-implicit Euler step of (45) with applied (saturated) inputs."""
    x2, y2, phi2, v2, _, _ = integrate_cs_s(x, y, phi, v, n_v, n_psi, dt, lim)
    return x2, y2, phi2, v2


@njit(cache=True, inline="always")
def track_setpoint_s(v_sp: float, r_sp: float, v: float, tau_v: float) -> tuple[float, float]:
    """Autopilot inner loop: forward-speed setpoint v_sp (m/s) and turn-rate setpoint r_sp
    (rad/s, ENU counter-clockwise) -> overload commands (n_v_cmd, n_psi_cmd).

    n_v_cmd = (v_sp - v) / tau_v (first-order speed hold with time constant tau_v, s);
    n_psi_cmd = r_sp. With tau_v = dt and a setpoint sent every step this is exactly the
    paper's direct-overload model.
    """
    return (v_sp - v) / tau_v, r_sp


@njit(cache=True, inline="always")
def breakdown_command_s(phi: float, v: float, dt: float, lim: np.ndarray) -> tuple[float, float]:
    """What a broken-down aircraft flies: heading 0 (east) at v_min, as hard as the limits allow."""
    return (lim[LIM_V_MIN] - v) / dt, -wrap_angle_s(phi) / dt


@dataclass(frozen=True)
class FleetState:
    """State of N aircraft (ENU plane).

    Attributes:
        pos: [N, 2] position (m).
        phi: [N] heading (rad, counter-clockwise from east).
        v: [N] speed (m/s).
    """

    pos: np.ndarray
    phi: np.ndarray
    v: np.ndarray

    @property
    def vel(self) -> np.ndarray:
        """[N, 2] velocity p = v [cos phi, sin phi] (m/s)."""
        return self.v[:, None] * np.stack([np.cos(self.phi), np.sin(self.phi)], axis=1)

    def set(self, **kwargs: np.ndarray) -> FleetState:
        """Return a copy with the given fields replaced."""
        return replace(self, **kwargs)


@njit(cache=True, inline="always")
def step_one_s(pos: np.ndarray, phi: np.ndarray, v: np.ndarray, i: int, n_v_cmd: float, n_psi_cmd: float,
               dt: float, lim: np.ndarray) -> tuple[float, float]:
    """Saturate and integrate aircraft ``i`` in place (rows of pos [N,2], phi [N], v [N]).

    Returns:
        The applied (n_v, n_psi).
    """
    n_v, n_psi = saturate_s(n_v_cmd, n_psi_cmd, v[i], dt, lim)
    x, y, p2, v2 = integrate_s(pos[i, 0], pos[i, 1], phi[i], v[i], n_v, n_psi, dt, lim)
    pos[i, 0] = x
    pos[i, 1] = y
    phi[i] = p2
    v[i] = v2
    return n_v, n_psi


@njit(cache=True)
def _step_inplace(pos: np.ndarray, phi: np.ndarray, v: np.ndarray, n_v_cmd: np.ndarray, n_psi_cmd: np.ndarray,
                  dt: float, lim: np.ndarray, n_v_out: np.ndarray, n_psi_out: np.ndarray) -> None:
    for i in range(pos.shape[0]):
        n_v_out[i], n_psi_out[i] = step_one_s(pos, phi, v, i, n_v_cmd[i], n_psi_cmd[i], dt, lim)


def make_fleet(limits: AirframeLimits, dt: float) -> tuple[
        Callable[[np.ndarray, np.ndarray, np.ndarray], FleetState],
        Callable[[FleetState, np.ndarray, np.ndarray], tuple[FleetState, np.ndarray, np.ndarray]]]:
    """Factory of the pure airframe API (jax-md style).

    Args:
        limits: airframe constraints.
        dt: integration step (s), > 0.

    Returns:
        ``(init, step)``: ``init(pos [N,2], phi [N], v [N]) -> FleetState`` (v clipped into
        [v_min, v_max]) and ``step(state, n_v_cmd [N], n_psi_cmd [N]) -> (state', n_v [N],
        n_psi [N])`` returning the new state and the applied (saturated) inputs.
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    lim = limits_array(limits)

    def init(pos: np.ndarray, phi: np.ndarray, v: np.ndarray) -> FleetState:
        pos = np.array(pos, dtype=np.float64).reshape(-1, 2)
        phi = np.array(phi, dtype=np.float64).reshape(-1)
        v = np.clip(np.array(v, dtype=np.float64).reshape(-1), limits.v_min, limits.v_max)
        if not (pos.shape[0] == phi.shape[0] == v.shape[0]):
            raise ValueError(f"shape mismatch: pos {pos.shape}, phi {phi.shape}, v {v.shape}")
        return FleetState(pos=pos, phi=phi, v=v)

    def step(state: FleetState, n_v_cmd: np.ndarray, n_psi_cmd: np.ndarray
             ) -> tuple[FleetState, np.ndarray, np.ndarray]:
        pos = state.pos.copy()
        phi = state.phi.copy()
        v = state.v.copy()
        n = pos.shape[0]
        n_v = np.empty(n)
        n_psi = np.empty(n)
        _step_inplace(pos, phi, v, np.ascontiguousarray(n_v_cmd, dtype=np.float64),
                      np.ascontiguousarray(n_psi_cmd, dtype=np.float64), float(dt), lim, n_v, n_psi)
        return FleetState(pos=pos, phi=phi, v=v), n_v, n_psi

    return init, step
