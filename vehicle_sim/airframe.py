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

Theory of operation: the compiled scalar/loop functions (suffix ``_s`` / ``_inplace``) are
what the in-process engine and the MAVLink vehicle simulator call; :func:`make_fleet`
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
]

G0 = 9.80665
"""Standard gravity (m/s^2)."""


@dataclass(frozen=True, kw_only=True)
class AirframeLimits:
    """Constraints (12)-(13) with the resolutions of ``algorithm.md`` 2.3."""

    v_min: float = 0.2
    """Minimum airspeed (m/s); a fixed wing cannot stop."""
    v_max: float = 1.0
    """Maximum airspeed (m/s)."""
    r_min: float = 0.5
    """Minimum turn radius (m) -- the binding turn constraint."""
    w_max: float = 2.0
    """Maximum heading rate (rad/s) (GUESS v_max / R_min)."""
    n_max_g: float = 10.0
    """Maximum total overload in g (never binding at these speeds)."""
    a_v_max: float = math.inf
    """Maximum tangential acceleration (m/s^2); the paper gives none."""

    def __post_init__(self) -> None:
        for name in ("v_min", "v_max", "r_min", "w_max", "n_max_g", "a_v_max"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and val > 0 and not math.isnan(val)):
                raise ValueError(f"airframe.{name} must be a positive number, got {val!r}")
        if self.v_min >= self.v_max:
            raise ValueError(f"airframe.v_min ({self.v_min}) must be below v_max ({self.v_max})")

    def turn_rate_limit(self, v: float) -> float:
        """w_lim(v) = min(w_max, v / R_min, n_max g / v) in rad/s."""
        return min(self.w_max, v / self.r_min, self.n_max_g * G0 / v)


def limits_array(lim: AirframeLimits) -> np.ndarray:
    """Pack limits for the compiled functions: [v_min, v_max, r_min, w_max, n_max (m/s^2), a_v_max]."""
    return np.array([lim.v_min, lim.v_max, lim.r_min, lim.w_max, lim.n_max_g * G0, lim.a_v_max], dtype=np.float64)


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
    if n_v > lim[5]:
        n_v = lim[5]
    elif n_v < -lim[5]:
        n_v = -lim[5]
    v2 = v + n_v * dt
    if v2 < lim[0]:
        v2 = lim[0]
    elif v2 > lim[1]:
        v2 = lim[1]
    w_lim = min(lim[3], v2 / lim[2], lim[4] / v2)
    n_psi = n_psi_cmd
    if not (n_psi == n_psi):
        n_psi = 0.0
    if n_psi > w_lim:
        n_psi = w_lim
    elif n_psi < -w_lim:
        n_psi = -w_lim
    return (v2 - v) / dt, n_psi


@njit(cache=True, inline="always")
def integrate_cs_s(x: float, y: float, phi: float, v: float, n_v: float, n_psi: float, dt: float,
                   lim: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """:func:`integrate_s` that also returns cos and sin of the new heading (for reuse)."""
    v2 = v + n_v * dt
    if v2 < lim[0]:
        v2 = lim[0]
    elif v2 > lim[1]:
        v2 = lim[1]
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
    return (lim[0] - v) / dt, -wrap_angle_s(phi) / dt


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
