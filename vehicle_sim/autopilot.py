"""Fleet core (sans-I/O): the state of N simulated ArduPlane-like autopilots and their physics.

Theory of operation
-------------------
All state is in arrays indexed by aircraft (:class:`FleetArrays`); :class:`Fleet` steps every
aircraft at once with the airframe's compiled functions (``track_setpoint_s`` -> ``step_one_s``
(saturation + integration), ``breakdown_command_s``). Nothing here reads a clock or touches a socket: time is
the ``t`` attribute advanced by :meth:`Fleet.step` (s of simulated time since boot).

*Held setpoint.* Each aircraft holds one setpoint of one of two kinds:

* ``SP_RATE`` -- forward speed ``v_sp`` (m/s) and turn rate ``r_sp`` (rad/s, ENU, counter-clockwise
  positive), e.g. from SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED (mask 1479);
* ``SP_COURSE`` -- forward speed and a course ``chi_sp`` (rad, ENU) tracked by the turn-rate
  controller ``r = wrap(chi_sp - phi) / GUID_CRS_TAU``, capped at ``r_cap`` (rad/s; from the
  GUIDED_CHANGE_HEADING lateral-acceleration limit) -- from a NED velocity vector (mask 3527) or
  GUIDED_CHANGE_HEADING.

The airframe then saturates the turn rate to ``min(w_max, v / TURN_RADIUS_MIN, n_max g / v)`` and the
speed to [AIRSPEED_MIN, AIRSPEED_MAX] (the per-aircraft limits row is built from the parameters).

*Modes* (ArduPlane custom modes): GUIDED flies the held setpoint; LOITER and AUTO (the mission is
always empty) circle clockwise at the minimum radius; RTL tracks the course to home (and so circles
around it); MANUAL and FBWA have no pilot, so they hold course and speed.

*Faults* (:class:`Fault`, a bitmask per aircraft): SETPOINT_TIMEOUT (GUIDED failsafe, recovers when
setpoints resume), BREAKDOWN (from a scheduled time the aircraft ignores commands and flies east at
v_min) and COLLIDED (the aircraft stops where it hit; it remains an obstacle for the others).

Message handling lives in :mod:`vehicle_sim.handlers`, telemetry in :mod:`vehicle_sim.telemetry`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag

import numpy as np
from numba import njit

from swarm.neighbors import neighbor_lists

from .airframe import (
    G0,
    breakdown_command_s,
    limits_array,
    step_one_s,
    track_setpoint_s,
    wrap_angle_s,
)
from .config import Identity, SimConfig, make_identity
from .vparams import ParamStore, make_param_table

__all__ = ["Fault", "PlaneMode", "SP_RATE", "SP_COURSE", "CollisionEvent", "FleetArrays", "Fleet",
           "SUPPORTED_MODES"]

log = logging.getLogger(__name__)

SP_RATE = 1
"""Held-setpoint kind: forward speed + turn rate."""
SP_COURSE = 2
"""Held-setpoint kind: forward speed + course."""


class PlaneMode(IntEnum):
    """ArduPlane custom mode numbers (HEARTBEAT.custom_mode) that this autopilot flies."""

    MANUAL = 0
    FBWA = 5
    AUTO = 10
    RTL = 11
    LOITER = 12
    GUIDED = 15


SUPPORTED_MODES = frozenset(int(m) for m in PlaneMode)


class Fault(IntFlag):
    """Per-aircraft fault/failsafe bits (``FleetArrays.faults``)."""

    NONE = 0
    SETPOINT_TIMEOUT = 1
    """GUIDED setpoints stopped for longer than GUID_SP_TIMEOUT (failsafe active)."""
    BREAKDOWN = 2
    """Broken down: ignores commands, flies east at v_min."""
    COLLIDED = 4
    """Hit another aircraft or an obstacle; stopped."""


@dataclass(frozen=True)
class CollisionEvent:
    """One collision.

    Attributes:
        t: sim time (s).
        i: aircraft index.
        j: the other aircraft's index (kind ``"aircraft"``) or the obstacle's index (``"obstacle"``).
        kind: ``"aircraft"`` or ``"obstacle"``.
        distance: centre distance (aircraft) or surface distance (obstacle) at detection (m).
    """

    t: float
    i: int
    j: int
    kind: str
    distance: float


@dataclass
class FleetArrays:
    """Mutable state of N aircraft (all arrays have leading dimension N).

    Attributes:
        pos: [N, 2] ENU position (m).
        phi: [N] heading (rad, CCW from east).
        v: [N] forward speed (m/s).
        alt: [N] altitude above the origin (m, ENU up).
        alt_target: [N] altitude target (m).
        alt_rate: [N] climb-rate limit towards alt_target (m/s).
        home: [N, 2] home position (m, the start position).
        mode: [N] ArduPlane custom mode.
        armed: [N] bool.
        faults: [N] :class:`Fault` bits.
        sp_kind: [N] SP_RATE or SP_COURSE.
        v_sp: [N] held forward-speed setpoint (m/s).
        r_sp: [N] held turn-rate setpoint (rad/s, ENU CCW).
        chi_sp: [N] held course (rad, ENU).
        r_cap: [N] cap on the course controller's turn rate (rad/s, inf = none).
        last_sp_t: [N] sim time of the last accepted setpoint (s), NaN if none since entering GUIDED.
        breakdown_t: [N] sim time the breakdown starts (s), inf if never.
        n_v: [N] last applied tangential acceleration (m/s^2).
        n_psi: [N] last applied heading rate (rad/s, ENU CCW).
    """

    pos: np.ndarray
    phi: np.ndarray
    v: np.ndarray
    alt: np.ndarray
    alt_target: np.ndarray
    alt_rate: np.ndarray
    home: np.ndarray
    mode: np.ndarray
    armed: np.ndarray
    faults: np.ndarray
    sp_kind: np.ndarray
    v_sp: np.ndarray
    r_sp: np.ndarray
    chi_sp: np.ndarray
    r_cap: np.ndarray
    last_sp_t: np.ndarray
    breakdown_t: np.ndarray
    n_v: np.ndarray
    n_psi: np.ndarray


@njit(cache=True)
def _advance(pos: np.ndarray, phi: np.ndarray, v: np.ndarray, alt: np.ndarray, alt_target: np.ndarray,
             alt_rate: np.ndarray, home: np.ndarray, mode: np.ndarray, faults: np.ndarray,
             sp_kind: np.ndarray, v_sp: np.ndarray, r_sp: np.ndarray, chi_sp: np.ndarray,
             r_cap: np.ndarray, lims: np.ndarray, tau_v: np.ndarray, tau_chi: np.ndarray, dt: float,
             n_v_out: np.ndarray, n_psi_out: np.ndarray) -> None:
    for i in range(pos.shape[0]):
        if faults[i] & 4:  # COLLIDED: stopped
            n_v_out[i] = 0.0
            n_psi_out[i] = 0.0
            continue
        lim = lims[i]
        if faults[i] & 2:  # BREAKDOWN
            nvc, npc = breakdown_command_s(phi[i], v[i], dt, lim)
        else:
            m = mode[i]
            vs = v_sp[i]
            if m == 15:  # GUIDED
                if sp_kind[i] == 1:
                    r = r_sp[i]
                else:
                    r = wrap_angle_s(chi_sp[i] - phi[i]) / tau_chi[i]
                    if r > r_cap[i]:
                        r = r_cap[i]
                    elif r < -r_cap[i]:
                        r = -r_cap[i]
            elif m == 12 or m == 10:  # LOITER, AUTO (empty mission): clockwise at minimum radius
                r = -v[i] / lim[2]
            elif m == 11:  # RTL: course to home
                chi = math.atan2(home[i, 1] - pos[i, 1], home[i, 0] - pos[i, 0])
                r = wrap_angle_s(chi - phi[i]) / tau_chi[i]
            else:  # MANUAL, FBWA without a pilot: hold course and speed
                r = 0.0
            nvc, npc = track_setpoint_s(vs, r, v[i], tau_v[i])
        n_v_out[i], n_psi_out[i] = step_one_s(pos, phi, v, i, nvc, npc, dt, lim)
        da = alt_target[i] - alt[i]
        step = alt_rate[i] * dt
        if da > step:
            da = step
        elif da < -step:
            da = -step
        alt[i] += da


class Fleet:
    """N autopilots' state, parameters and physics (sans-I/O).

    Args:
        config: the simulator configuration (count, limits, initial conditions, faults, obstacles).

    Attributes:
        config: the configuration.
        ident: identity arrays (network, sysid, ICAO, callsign).
        params: per-aircraft parameters.
        s: the state arrays.
        t: sim time since boot (s).
        collisions: every collision so far, in detection order.
        counters: per-aircraft int64 [N] counters by name (``rejected_setpoints``,
            ``setpoints_not_guided``, ``wrong_target``, ``ignored_broken``, ``accepted_setpoints``).
    """

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        n = config.count
        self.n = n
        self.ident: Identity = make_identity(config)
        self.callsigns = np.array(self.ident.callsign, dtype="S8")
        """[N] callsigns as a numpy bytes array (ADSB_VEHICLE batch encoding)."""
        self.params = ParamStore(make_param_table(
            config.limits, adsb_radius=config.adsb_radius, adsb_max=config.adsb_max,
            sp_timeout=config.sp_timeout, tau_v=config.tau_v, rate=config.rate), n)
        self._base_lim = limits_array(config.limits)
        self._lims = np.tile(self._base_lim, (n, 1))
        self._lims_version = -1
        rng = np.random.default_rng(config.seed)
        lim = config.limits
        if config.initial_pos is not None:
            pos = np.array(config.initial_pos, dtype=np.float64).reshape(n, 2)
        else:
            side = int(math.ceil(math.sqrt(n)))
            grid = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="xy"), -1).reshape(-1, 2)
            pos = grid[:n].astype(np.float64) * config.spawn_spacing
            pos += rng.uniform(-0.1, 0.1, size=(n, 2)) * config.spawn_spacing
        phi = (np.array(config.initial_phi, dtype=np.float64).reshape(n) if config.initial_phi is not None
               else rng.uniform(-math.pi, math.pi, size=n))
        v = (np.array(config.initial_v, dtype=np.float64).reshape(n) if config.initial_v is not None
             else np.full(n, 0.5 * (lim.v_min + lim.v_max)))
        v = np.clip(v, lim.v_min, lim.v_max)
        alt = (np.array(config.initial_alt, dtype=np.float64).reshape(n) if config.initial_alt is not None
               else np.full(n, config.altitude))
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(phi)) and np.all(np.isfinite(alt))):
            raise ValueError("initial positions, headings and altitudes must be finite")
        bt = np.full(n, math.inf)
        for i, tb in config.breakdown:
            bt[i] = min(bt[i], tb)
        self.s = FleetArrays(
            pos=pos, phi=phi.copy(), v=v, alt=alt, alt_target=alt.copy(), alt_rate=np.full(n, 2.0),
            home=pos.copy(), mode=np.full(n, config.initial_mode, dtype=np.int64),
            armed=np.full(n, config.initial_armed, dtype=np.bool_), faults=np.zeros(n, dtype=np.int64),
            sp_kind=np.full(n, SP_COURSE, dtype=np.int64), v_sp=v.copy(), r_sp=np.zeros(n),
            chi_sp=phi.copy(), r_cap=np.full(n, math.inf), last_sp_t=np.full(n, math.nan),
            breakdown_t=bt, n_v=np.zeros(n), n_psi=np.zeros(n))
        if config.initial_mode not in SUPPORTED_MODES:
            raise ValueError(f"initial_mode {config.initial_mode} is not one of {sorted(SUPPORTED_MODES)}")
        self.t = 0.0
        self.collisions: list[CollisionEvent] = []
        self._collided_pairs: set[tuple[int, int]] = set()
        self._ob = (np.array([[o.x, o.y, o.r] for o in config.obstacles], dtype=np.float64)
                    if config.obstacles else np.zeros((0, 3)))
        self._nb_ptr = np.zeros(n + 1, dtype=np.int64)
        self._nb_idx = np.empty(max(16, 4 * n), dtype=np.int64)
        self.counters: dict[str, np.ndarray] = {
            k: np.zeros(n, dtype=np.int64)
            for k in ("rejected_setpoints", "setpoints_not_guided", "wrong_target", "ignored_broken",
                      "accepted_setpoints")}
        self._events: list[tuple[int, int, str]] = []

    # ------------------------------------------------------------------ events
    def announce(self, i: int, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY ``severity``, <= 50 chars) from aircraft ``i`` to all its peers."""
        log.info("aircraft %d: %s", i, text)
        self._events.append((i, severity, text[:50]))

    def drain_announcements(self) -> list[tuple[int, int, str]]:
        """Return and clear the queued ``(aircraft, severity, text)`` announcements."""
        ev, self._events = self._events, []
        return ev

    # ------------------------------------------------------------------ limits / modes
    def limits_rows(self) -> np.ndarray:
        """[N, 6] per-aircraft limits for the compiled functions, from the airframe and parameters."""
        if self._lims_version != self.params.version:
            p = self.params
            self._lims[:, 0] = p.col("AIRSPEED_MIN")
            self._lims[:, 1] = p.col("AIRSPEED_MAX")
            self._lims[:, 2] = p.col("TURN_RADIUS_MIN")
            self._lims_version = p.version
        return self._lims

    def set_mode(self, i: int, mode: int) -> bool:
        """Switch aircraft ``i`` to ``mode``; re-entering a mode resets its hold. Returns False if unsupported.

        Entering any mode holds the current speed (and, in GUIDED, the current course) and clears the
        setpoint-timeout failsafe; the setpoint timer starts again with the first GUIDED setpoint.
        """
        if mode not in SUPPORTED_MODES:
            return False
        s = self.s
        s.mode[i] = mode
        s.sp_kind[i] = SP_COURSE
        s.v_sp[i] = s.v[i]
        s.chi_sp[i] = s.phi[i]
        s.r_cap[i] = math.inf
        s.last_sp_t[i] = math.nan
        s.faults[i] &= ~int(Fault.SETPOINT_TIMEOUT)
        return True

    def apply_setpoint(self, i: int, kind: int, v_sp: float, value: float, r_cap: float = math.inf) -> None:
        """Hold a validated setpoint (GUIDED only; the caller checks mode and ranges).

        Args:
            i: aircraft index.
            kind: SP_RATE (``value`` = turn rate rad/s ENU CCW) or SP_COURSE (``value`` = course rad ENU).
            v_sp: forward speed (m/s), already inside [AIRSPEED_MIN, AIRSPEED_MAX].
            value: turn rate or course.
            r_cap: course-controller turn-rate cap (rad/s).
        """
        s = self.s
        s.sp_kind[i] = kind
        s.v_sp[i] = v_sp
        if kind == SP_RATE:
            s.r_sp[i] = value
        else:
            s.chi_sp[i] = value
            s.r_cap[i] = r_cap
        self.touch_setpoint(i)

    def touch_setpoint(self, i: int) -> None:
        """Record that aircraft ``i`` accepted a setpoint now (re-arms the timer, ends the failsafe)."""
        s = self.s
        s.last_sp_t[i] = self.t
        self.counters["accepted_setpoints"][i] += 1
        if s.faults[i] & Fault.SETPOINT_TIMEOUT:
            s.faults[i] &= ~int(Fault.SETPOINT_TIMEOUT)
            self.announce(i, 6, "Setpoints resumed, failsafe cleared")

    # ------------------------------------------------------------------ physics
    def step(self, dt: float) -> None:
        """Advance every aircraft by ``dt`` seconds: faults, physics, collisions.

        Args:
            dt: step (s), > 0.

        Raises:
            ValueError: if dt is not positive.
        """
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt}")
        s = self.s
        self._check_faults()
        p = self.params
        _advance(s.pos, s.phi, s.v, s.alt, s.alt_target, s.alt_rate, s.home, s.mode, s.faults, s.sp_kind,
                 s.v_sp, s.r_sp, s.chi_sp, s.r_cap, self.limits_rows(), p.col("GUID_SPD_TAU").copy(),
                 p.col("GUID_CRS_TAU").copy(), float(dt), s.n_v, s.n_psi)
        self.t += dt
        self._detect_collisions()

    def _check_faults(self) -> None:
        s = self.s
        t = self.t
        new_bd = np.flatnonzero((s.breakdown_t <= t + 1e-12) & ((s.faults & Fault.BREAKDOWN) == 0))
        for i in new_bd.tolist():
            s.faults[i] |= int(Fault.BREAKDOWN)
            self.announce(i, 0, "Breakdown: ignoring commands, flying east")
        timeout = self.params.col("GUID_SP_TIMEOUT")
        with np.errstate(invalid="ignore"):
            late = t - s.last_sp_t > timeout
        fs = np.flatnonzero((s.mode == PlaneMode.GUIDED) & (timeout > 0) & late & (s.faults == 0))
        if fs.size:
            action = self.params.col("GUID_FS_ACTION")
            for i in fs.tolist():
                s.faults[i] |= int(Fault.SETPOINT_TIMEOUT)
                s.v_sp[i] = s.v[i]
                if action[i] == 1:
                    s.sp_kind[i] = SP_RATE
                    s.r_sp[i] = -s.v[i] / self.limits_rows()[i, 2]
                    what = "loitering"
                else:
                    s.sp_kind[i] = SP_COURSE
                    s.chi_sp[i] = s.phi[i]
                    s.r_cap[i] = math.inf
                    what = "holding course and speed"
                self.announce(i, 2, f"Failsafe: no setpoint {timeout[i]:g}s, {what}")

    def _detect_collisions(self) -> None:
        s = self.s
        cfg = self.config
        n = self.n
        newly: list[int] = []
        if cfg.d_coll > 0 and n > 1:
            active = np.ones(n, dtype=np.bool_)
            k = neighbor_lists(s.pos, active, float(cfg.d_coll), self._nb_ptr, self._nb_idx)
            if k < 0:
                self._nb_idx = np.empty(-k * 2, dtype=np.int64)
                k = neighbor_lists(s.pos, active, float(cfg.d_coll), self._nb_ptr, self._nb_idx)
            if k > 0:
                ptr, idx = self._nb_ptr, self._nb_idx
                for i in np.flatnonzero(np.diff(ptr)).tolist():
                    for j in idx[ptr[i]:ptr[i + 1]].tolist():
                        if j <= i or (i, j) in self._collided_pairs:
                            continue
                        if s.faults[i] & Fault.COLLIDED and s.faults[j] & Fault.COLLIDED:
                            continue
                        self._collided_pairs.add((i, j))
                        d = float(np.hypot(*(s.pos[i] - s.pos[j])))
                        self.collisions.append(CollisionEvent(self.t, i, j, "aircraft", d))
                        log.warning("t=%.3f collision between aircraft %d and %d (%.3f m)", self.t, i, j, d)
                        newly += [i, j]
        if self._ob.shape[0]:
            dist = np.hypot(s.pos[:, None, 0] - self._ob[None, :, 0], s.pos[:, None, 1] - self._ob[None, :, 1])
            surf = dist - self._ob[None, :, 2]
            hit_i, hit_k = np.nonzero((surf < cfg.r_uav) & ((s.faults & Fault.COLLIDED) == 0)[:, None])
            for i, k in zip(hit_i.tolist(), hit_k.tolist(), strict=True):
                if s.faults[i] & Fault.COLLIDED:
                    continue
                self.collisions.append(CollisionEvent(self.t, i, k, "obstacle", float(surf[i, k])))
                log.warning("t=%.3f aircraft %d hit obstacle %d (surface distance %.3f m)",
                            self.t, i, k, surf[i, k])
                s.faults[i] |= int(Fault.COLLIDED)
                self.announce(i, 0, f"Collision with obstacle {k}, stopped")
        for i in newly:
            if not s.faults[i] & Fault.COLLIDED:
                s.faults[i] |= int(Fault.COLLIDED)
                self.announce(i, 0, "Collision with aircraft, stopped")

    # ------------------------------------------------------------------ derived state
    def mav_state(self) -> np.ndarray:
        """[N] MAV_STATE: EMERGENCY (6) if collided or broken down, CRITICAL (5) in failsafe,
        ACTIVE (4) when armed, else STANDBY (3)."""
        s = self.s
        out = np.where(s.armed, 4, 3)
        out = np.where(s.faults & Fault.SETPOINT_TIMEOUT, 5, out)
        return np.where(s.faults & (Fault.BREAKDOWN | Fault.COLLIDED), 6, out)

    def ground_velocity(self) -> np.ndarray:
        """[N, 2] ENU velocity (m/s); zero for collided aircraft."""
        s = self.s
        vel = s.v[:, None] * np.stack([np.cos(s.phi), np.sin(s.phi)], axis=1)
        vel[(s.faults & Fault.COLLIDED) != 0] = 0.0
        return vel

    def roll(self) -> np.ndarray:
        """[N] coordinated-turn bank angle (rad, NED/FRD: right wing down positive) = atan(v * yaw_rate / g)."""
        return np.arctan(self.s.v * (-self.s.n_psi) / G0)

    def counter_totals(self) -> dict[str, int]:
        """Sum of every per-aircraft counter, plus the number of collisions."""
        out = {k: int(v.sum()) for k, v in self.counters.items()}
        out["collisions"] = len(self.collisions)
        return out
