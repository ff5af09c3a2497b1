"""Fleet core (sans-I/O): the state of N simulated ArduPlane-like autopilots and their physics.

Theory of operation
-------------------
All state is one :class:`vehicle_sim.model.VehicleState` bundle (arrays indexed by aircraft);
:meth:`Fleet.step` runs the one compiled vehicle model (:func:`vehicle_sim.model.fleet_step`) that
``fwswarm sim`` runs too: setpoint tracking, breakdown, saturation (12)-(13), integration (45),
collisions. Nothing here reads a clock or touches a socket: time is the ``t`` attribute advanced
by :meth:`Fleet.step` (s of simulated time since boot).

*Held setpoint.* Each aircraft holds one setpoint (``sp_kind``, :mod:`vehicle_sim.model`):

* ``SP_RATE`` -- forward speed ``v_sp`` (m/s) and turn rate ``r_sp`` (rad/s, ENU, counter-clockwise
  positive), e.g. from SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED (mask 1479);
* ``SP_COURSE`` -- forward speed and a course ``chi_sp`` (rad, ENU) tracked by the turn-rate
  controller ``r = wrap(chi_sp - phi) / GUID_CRS_TAU``, capped at ``a_lat / v`` (``a_lat``:
  the GUIDED_CHANGE_HEADING lateral-acceleration limit, m/s^2) -- from a NED velocity vector
  (mask 3527) or GUIDED_CHANGE_HEADING;
* ``SP_LOITER`` -- a clockwise circle about a point (LOITER, AUTO, RTL, the setpoint failsafe).

The airframe then saturates the turn rate to ``min(w_max, v / TURN_RADIUS_MIN, n_max g / v)`` and the
speed to [AIRSPEED_MIN, AIRSPEED_MAX] (the per-aircraft limits row is built from the parameters).

*Modes* (ArduPlane custom modes): GUIDED flies the held setpoint; LOITER circles clockwise about
where the mode was entered, RTL about home (RTL_RADIUS, 0: WP_LOITER_RAD), both at about 1.2x the
radius as ArduPlane flies it; CIRCLE turns right at a third of ROLL_LIMIT_DEG's bank; AUTO flies
the uploaded waypoints (:mod:`vehicle_sim.core`); these four fly at AIRSPEED_CRUISE. MANUAL and FBWA
have no pilot, so they hold course and speed. A disarmed aircraft holds its course at AIRSPEED_MIN in every mode.

*Default layout* (no ``SimConfig.initial_pos``, e.g. ``fwswarm vehicles --count N``): nobody may be commanding
the aircraft, so they start as ArduPlane does when it has nothing to do: GUIDED without a guided target loiters
(about the guided waypoint). Aircraft i has its own square cell (:func:`default_spawn_spacing`, a grid row by row
from the origin); it starts on the clockwise loiter circle (WP_LOITER_RAD flown, about 1.2x) about the cell centre,
which is its home, at a seeded point of the circle, and keeps circling there until it is commanded. The cells are
far enough apart that no two circles, nor a LOITER or RTL entered from the circle, come within ``d_coll``: any
``count`` flies collision-free for ever uncommanded.

*Late launch* (``SimConfig.launch``, a group that joins the formation later): before its launch time an
aircraft is not flying (not alive in the model: not integrated, not sensed, not in traffic) and its
autopilot is powered off (:meth:`Fleet.powered`: the core and the server drop what it receives and it
sends nothing); :meth:`Fleet.launch_due` (the server calls it before each frame's telemetry) and the
model's step launch it where its initial state puts it.

*Ground start* (``SimConfig.ground_start``, the mission's ``mavlink.start: ground``): every aircraft starts on
the ground at its initial position and heading, powered (it answers MAVLink and streams telemetry: altitude 0,
speed 0, MAV_STATE_STANDBY), disarmed, in MANUAL. On the ground it is ``airborne = False`` in the model: not
integrated, in no collision check, not sensed (no ADSB_VEHICLE of it) -- obstacles and traffic are in the air.
Arming on the ground is accepted (and disarming is, too); GUIDED or any other mode on the ground does nothing.
TAKEOFF (custom mode 13) when armed flies ArduPlane's ``ModeTakeoff`` (ArduPlane/mode_takeoff.cpp): a take-off
run along the heading at full throttle (:data:`GROUND_ROLL_ACCEL`, a modelling choice: no measurement of the
SITL plane's run was available) to AIRSPEED_MIN, where it rotates and is airborne; then it climbs straight on at
TECS_CLMB_MAX towards TKOFF_ALT, accelerating to AIRSPEED_CRUISE at the arduplane profile's speed slew, until it
is within 2 m of TKOFF_ALT or TKOFF_DIST from where the run started (ArduPlane ends the take-off stage on either);
from then it loiters (clockwise, WP_LOITER_RAD flown as ArduPlane flies it) about the point TKOFF_DIST ahead of the
start along the take-off course and climbs on to TKOFF_ALT; the mode stays TAKEOFF, as ArduPlane's does. TAKEOFF
entered in the air climbs to TKOFF_ALT and loiters ahead the same way ("Climbing to TKOFF alt then loitering"),
or loiters where it is when it is above TKOFF_ALT already. Leaving TAKEOFF in the air holds the altitude reached.
Every profile supports it (the take-off is the same code; only the arduplane profiles slew the speed target).

*Faults*: SETPOINT_TIMEOUT (``faults`` bit; GUIDED failsafe, recovers when setpoints resume);
breakdown (``failed``: from a scheduled time the aircraft ignores commands and flies east at
v_min, MAV_STATE_EMERGENCY); collision (``alive`` false: the aircraft is removed -- it stops,
is no longer sensed, is in nobody's traffic list, and reports MAV_STATE_FLIGHT_TERMINATION with
zero ground speed). :meth:`Fleet.fault_bits` gives all three as :class:`Fault` bits.

Message handling lives in :mod:`vehicle_sim.core`, telemetry in :mod:`vehicle_sim.telemetry`.
"""

from __future__ import annotations

import logging
import math
from enum import IntEnum, IntFlag

import numpy as np

from .airframe import G0, limits_array
from .config import Identity, SimConfig, make_identity
from .layout import allocate
from .logfold import FoldedLog
from .model import (
    SP_COURSE,
    SP_LOITER,
    SP_POINT,
    SP_RATE,
    CollisionEvent,
    FleetParams,
    VehicleState,
    apply_breakdowns,
    apply_launches,
    drain_collisions,
    fleet_step,
    grow_pair_work,
    limits_uniform,
    new_collision_log,
    new_pair_work,
    new_state,
    new_stats,
)
from .profiles import ARDUPLANE_RESPONSE
from .vparams import ParamStore, make_param_table

__all__ = ["Fault", "PlaneMode", "SP_RATE", "SP_COURSE", "SP_LOITER", "SP_POINT", "CollisionEvent", "Fleet",
           "SUPPORTED_MODES", "GROUND_ROLL_ACCEL", "TAKEOFF_ALT_MARGIN", "TKO_NONE", "TKO_RUN", "TKO_CLIMB",
           "TKO_LOITER", "default_spawn_spacing"]

log = logging.getLogger(__name__)


class PlaneMode(IntEnum):
    """ArduPlane custom mode numbers (HEARTBEAT.custom_mode) that this autopilot flies."""

    MANUAL = 0
    CIRCLE = 1
    FBWA = 5
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    GUIDED = 15


SUPPORTED_MODES = frozenset(int(m) for m in PlaneMode)

GROUND_ROLL_ACCEL = 3.0
"""Acceleration of a take-off run (m/s^2, full throttle on the ground; a modelling choice, see "Ground start")."""
TAKEOFF_ALT_MARGIN = 2.0
"""ArduPlane ends the take-off stage 2 m below TKOFF_ALT (``alt*100 - 200`` cm in mode_takeoff.cpp)."""
TKO_NONE, TKO_RUN, TKO_CLIMB, TKO_LOITER = 0, 1, 2, 3
"""Take-off stages (:attr:`Fleet.tko_stage`): none, take-off run on the ground, climb-out, loiter at the end."""


def default_spawn_spacing(loiter_radius: float, d_coll: float) -> float:
    """Cell side (m) of the default layout: ``4 R + 2 d_coll`` for the flown loiter radius R (m).

    Two aircraft each on its own cell's circle stay at least ``S - 2 R = 2 R + 2 d_coll`` apart; one that
    re-enters LOITER (a circle about a point of its circle, so a centre within R of its cell's) still keeps
    ``2 d_coll`` from a neighbour's circle. RTL loiters about the cell centre, the circle it started on."""
    return 4.0 * loiter_radius + 2.0 * d_coll


class Fault(IntFlag):
    """Per-aircraft fault/failsafe bits (:meth:`Fleet.fault_bits`; ``VehicleState.faults`` holds only
    SETPOINT_TIMEOUT, breakdown and collision are ``failed`` and ``not alive``)."""

    NONE = 0
    SETPOINT_TIMEOUT = 1
    """GUIDED setpoints stopped for longer than GUID_SP_TIMEOUT (failsafe active)."""
    BREAKDOWN = 2
    """Broken down: ignores commands, flies east at v_min."""
    COLLIDED = 4
    """Hit another aircraft or an obstacle; removed (stopped, not sensed)."""


class Fleet:
    """N autopilots' state, parameters and physics (sans-I/O).

    Args:
        config: the simulator configuration (count, limits, initial conditions, faults, obstacles).

    Attributes:
        config: the configuration.
        ident: identity arrays (network, sysid, ICAO, callsign).
        params: per-aircraft parameters.
        s: the state (:class:`vehicle_sim.model.VehicleState`).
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
            sp_timeout=config.sp_timeout, tau_v=config.tau_v, rate=config.rate, tkoff_alt=config.tkoff_alt), n)
        for name, value in config.params:
            for i in range(n):
                why = self.params.set(i, name, float(value))
                if why is not None:
                    raise ValueError(f"SimConfig.params: {why}")
        self.arduplane = config.profile in ("arduplane", "arduplane-sitl")
        """True for the arduplane profiles (:mod:`vehicle_sim.profiles`)."""
        self.quirks = config.quirks
        """The SITL behaviours emulated (:data:`vehicle_sim.profiles.SITL_QUIRKS`)."""
        self.tas_ratio = float(config.eas2tas) if "eas2tas" in self.quirks else 1.0
        """True airspeed (= ground speed, no wind) per unit of commanded / reported airspeed (EAS)."""
        self.boot_ms = np.zeros(n, dtype=np.int64)
        """[N] ms each aircraft had been up at sim time 0 (boot_clock quirk: seeded 5-65 s, own stream)."""
        if "boot_clock" in self.quirks:
            self.boot_ms = np.random.default_rng([config.seed, 7_007]).integers(5_000, 65_000, size=n)
        rng = np.random.default_rng(config.seed)
        lim = config.limits
        cells: np.ndarray | None = None  # the default layout's loiter centres (m, ENU)
        if config.initial_pos is not None:
            pos = np.array(config.initial_pos, dtype=np.float64).reshape(n, 2)
            phi = (np.array(config.initial_phi, dtype=np.float64).reshape(n) if config.initial_phi is not None
                   else rng.uniform(-math.pi, math.pi, size=n))
        else:
            cells, pos, phi = self._default_layout(config, rng)
            if config.initial_phi is not None:
                phi = np.array(config.initial_phi, dtype=np.float64).reshape(n)
        v = (np.array(config.initial_v, dtype=np.float64).reshape(n) if config.initial_v is not None
             else np.full(n, 0.5 * (lim.v_min + lim.v_max)))
        v = np.clip(v, lim.v_min, lim.v_max)
        alt = (np.array(config.initial_alt, dtype=np.float64).reshape(n) if config.initial_alt is not None
               else np.full(n, config.altitude))
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(phi)) and np.all(np.isfinite(alt))):
            raise ValueError("initial positions, headings and altitudes must be finite")
        if config.initial_mode not in SUPPORTED_MODES:
            raise ValueError(f"initial_mode {config.initial_mode} is not one of {sorted(SUPPORTED_MODES)}")
        bt = np.full(n, math.inf)
        for i, tb in config.breakdown:
            bt[i] = min(bt[i], tb)
        late: dict[str, np.ndarray] = {}
        if config.launch:  # aircraft launched later: not flying, powered off until then
            lt = np.full(n, -math.inf)
            for i, tl in config.launch:
                lt[i] = tl
            late["launch_t"] = lt
        mode0, armed0 = config.initial_mode, config.initial_armed
        if config.ground_start:  # on the ground, disarmed, in MANUAL (an ArduPlane SITL instance at boot)
            v, alt = np.zeros(n), np.zeros(n)
            mode0, armed0 = int(PlaneMode.MANUAL), False
            late["airborne"] = np.zeros(n, dtype=np.bool_)
        self.s: VehicleState = new_state(
            n, pos=pos, phi=phi, v=v, alt=alt, alt_target=alt, home=pos if cells is None else cells, breakdown_t=bt,
            chi_sp=phi, mode=np.full(n, mode0), armed=np.full(n, armed0), **late)
        self.tko_stage = np.zeros(n, dtype=np.int8)
        """[N] take-off stage (TKO_*; see "Ground start")."""
        self.tko_start = np.zeros((n, 2))
        """[N, 2] where the take-off (run or climb-out) started (m, ENU)."""
        self.airborne_t = np.where(self.s.airborne, 0.0, math.nan)
        """[N] sim time each aircraft became airborne (s; 0 for an air start, NaN while on the ground)."""
        self.t = 0.0
        self.collisions: list[CollisionEvent] = []
        ob = (np.array([[o.x, o.y, o.r] for o in config.obstacles], dtype=np.float64)
              if config.obstacles else np.zeros((0, 3)))
        self._fp = allocate(FleetParams, {"N": n, "K": ob.shape[0]}, dt=float(config.dt), d_coll=float(config.d_coll),
                            lim_uniform=True,
                            r_coll=float(config.r_uav), lim=np.tile(limits_array(lim), (n, 1)),
                            obs_c=ob[:, :2], obs_r=ob[:, 2])
        self._fp_version = -1
        self._pw = new_pair_work(n)
        self._ev = new_collision_log(2 * n + 16)
        self._st = new_stats()
        self._announced_bd = np.zeros(n, dtype=np.bool_)
        self._launched_before: np.ndarray | None = None
        self.counters: dict[str, np.ndarray] = {
            k: np.zeros(n, dtype=np.int64)
            for k in ("rejected_setpoints", "setpoints_not_guided", "wrong_target", "ignored_broken",
                      "accepted_setpoints", "unpowered_dropped")}
        self._events: list[tuple[int, int, str]] = []
        self._log = FoldedLog(log, window=1.0)  # simulated seconds
        """Per-aircraft events (announcements, take-off stages), written folded before the next step."""
        for i in range(n):
            self._enter_mode(i, int(mode0))
            if not self.s.armed[i]:
                self._disarmed_hold(i)
            elif cells is not None and mode0 == PlaneMode.GUIDED and not config.ground_start:
                # nobody has commanded it yet: ArduPlane's GUIDED loiters about its guided waypoint, here the
                # cell centre (home), on the circle the aircraft starts on
                self.loiter_about(i, (float(cells[i, 0]), float(cells[i, 1])), self.loiter_radius(i))
        apply_breakdowns(self.s, 0.0)
        self._announce_breakdowns()
        self.launch_due()

    def _default_layout(self, config: SimConfig,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The layout of a fleet without ``initial_pos`` (``fwswarm vehicles --count N``): loiter cells.

        Aircraft i has a square cell of side ``spawn_spacing`` (default :func:`default_spawn_spacing`) on a
        ceil(sqrt(N))-wide grid, row by row from the origin towards east and north; it starts on the clockwise
        circle of the flown loiter radius R about the cell centre (its home), at a seeded random point of it,
        heading along the circle. Returns ``(centres [N, 2] m ENU, positions [N, 2] m ENU, headings [N] rad
        CCW from east)``.
        """
        n = config.count
        radius = self.loiter_radius(0)
        spacing = config.spawn_spacing if config.spawn_spacing is not None else default_spawn_spacing(
            radius, config.d_coll)
        side = int(math.ceil(math.sqrt(n)))
        grid = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="xy"), -1).reshape(-1, 2)
        cells = grid[:n].astype(np.float64) * spacing
        ang = rng.uniform(-math.pi, math.pi, size=n)  # where on its circle each aircraft starts
        pos = cells + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return cells, pos, ang - 0.5 * math.pi  # clockwise: the tangent is the radius turned right

    # ------------------------------------------------------------------ events
    def announce(self, i: int, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY ``severity``, <= 50 chars) from aircraft ``i`` to all its peers (and log
        it at INFO, folded with the same text of other aircraft: :meth:`note_log`)."""
        self._log.add(logging.INFO, i, text, now=self.t)
        self._events.append((i, severity, text[:50]))

    def note_log(self, level: int, i: int, text: str, detail: str | None = None) -> None:
        """Log ``text`` about aircraft ``i`` folded: written as one line for every aircraft with the same text
        within one simulated second, by the first :meth:`step` after that second or by :meth:`flush_log`
        (:class:`vehicle_sim.logfold.FoldedLog`)."""
        self._log.add(level, i, text, detail, now=self.t)

    def flush_log(self) -> None:
        """Write the folded per-aircraft log lines gathered so far."""
        self._log.flush()

    def drain_announcements(self) -> list[tuple[int, int, str]]:
        """Return and clear the queued ``(aircraft, severity, text)`` announcements."""
        ev, self._events = self._events, []
        return ev

    # ------------------------------------------------------------------ limits / modes
    def limits_rows(self) -> np.ndarray:
        """[N, 6] per-aircraft limits for the compiled functions, from the airframe and parameters."""
        self._sync_params()
        return self._fp.lim

    def _sync_params(self) -> None:
        if self._fp_version == self.params.version:
            return
        p = self.params
        fp = self._fp
        fp.lim[:, 0] = p.col("AIRSPEED_MIN") * self.tas_ratio  # the model flies TAS (eas2tas quirk)
        fp.lim[:, 1] = p.col("AIRSPEED_MAX") * self.tas_ratio
        fp.lim[:, 2] = p.col("TURN_RADIUS_MIN")
        self._fp = fp = fp._replace(lim_uniform=limits_uniform(fp.lim))
        if self.arduplane:
            r = ARDUPLANE_RESPONSE
            fp.tau_v[:] = r.speed_tau
            fp.tau_chi[:] = r.loiter_tau
            fp.tau_r[:] = r.tau_r
            fp.bank_eff[:] = r.bank_eff
        else:
            fp.tau_v[:] = p.col("GUID_SPD_TAU")
            fp.tau_chi[:] = p.col("GUID_CRS_TAU")
        self._fp_version = p.version

    def out_of_control(self, i: int) -> bool:
        """True when aircraft ``i`` has broken down or collided (it takes no commands)."""
        return bool(self.s.failed[i] or not self.s.alive[i])

    def fault_bits(self) -> np.ndarray:
        """[N] :class:`Fault` bits: the failsafe bit plus BREAKDOWN (failed) and COLLIDED (not alive)."""
        s = self.s
        return s.faults | np.where(s.failed, int(Fault.BREAKDOWN), 0) | np.where(s.alive, 0, int(Fault.COLLIDED))

    def loiter_radius(self, i: int, radius: float | None = None) -> float:
        """Radius (m) aircraft ``i`` flies for a loiter of ``radius`` (default WP_LOITER_RAD): about 1.2x,
        like ArduPlane (96.7 m flown for WP_LOITER_RAD 80), never below TURN_RADIUS_MIN."""
        p = self.params
        r = p.get(i, "WP_LOITER_RAD") if radius is None or not radius > 0 else radius
        return max(ARDUPLANE_RESPONSE.loiter_factor * r, p.get(i, "TURN_RADIUS_MIN"))

    def loiter_about(self, i: int, centre: tuple[float, float], radius: float, clockwise: bool = True) -> None:
        """Hold a loiter about ``centre`` (m, ENU) at ``radius`` (m, flown as given)."""
        s = self.s
        s.sp_kind[i] = SP_LOITER
        s.tgt[i, 0], s.tgt[i, 1] = centre
        s.tgt_r[i] = radius if clockwise else -radius
        s.a_lat[i] = self._loiter_a_lat(i)

    def _loiter_a_lat(self, i: int) -> float:
        if not self.arduplane:
            return math.inf
        bank = math.radians(self.params.get(i, "ROLL_LIMIT_DEG"))
        return G0 * math.tan(ARDUPLANE_RESPONSE.bank_eff * bank)

    def disarm(self, i: int) -> None:
        """Disarm aircraft ``i``: throttle off; in the air it holds its course at AIRSPEED_MIN, on the ground it
        stops (a take-off run ends) (announced)."""
        s = self.s
        s.armed[i] = False
        self._disarmed_hold(i)
        if not s.airborne[i]:
            s.v[i] = 0.0
            self.tko_stage[i] = TKO_NONE
            self.announce(i, 4, "Disarmed")
            return
        self.announce(i, 4, "Disarmed: throttle off, holding course at AIRSPEED_MIN")

    def arm(self, i: int) -> None:
        """Arm aircraft ``i``; on the ground in TAKEOFF mode that starts the take-off run."""
        self.s.armed[i] = True
        if self.s.mode[i] == PlaneMode.TAKEOFF and not self.s.airborne[i]:
            self._takeoff_enter(i)

    # ------------------------------------------------------------------ take-off (see "Ground start")
    def _takeoff_enter(self, i: int) -> None:
        """TAKEOFF was entered (or armed in it): start the run, the climb-out, or loiter (ArduPlane's three cases)."""
        s = self.s
        p = self.params
        alt, dist = p.get(i, "TKOFF_ALT"), p.get(i, "TKOFF_DIST")
        hdg = (90.0 - math.degrees(float(s.phi[i]))) % 360.0
        self.tko_start[i] = s.pos[i]
        if not s.airborne[i]:
            if not s.armed[i]:
                self.tko_stage[i] = TKO_NONE  # waits for arming
                return
            self.tko_stage[i] = TKO_RUN
            s.v[i] = 0.0
            self.announce(i, 6, f"Takeoff to {alt:.0f}m for {dist:.1f}m heading {hdg:.1f} deg")
            return
        if s.alt[i] >= alt:
            self.tko_stage[i] = TKO_LOITER
            self.loiter_about(i, (float(s.pos[i, 0]), float(s.pos[i, 1])), self.loiter_radius(i))
            self.announce(i, 6, "Above TKOFF alt - loitering")
            return
        self.tko_stage[i] = TKO_CLIMB
        self._climb_out(i)
        self.announce(i, 6, "Climbing to TKOFF alt then loitering")

    def _climb_out(self, i: int) -> None:
        """Fly straight on at the heading, speed target AIRSPEED_CRUISE, climbing at TECS_CLMB_MAX to TKOFF_ALT."""
        s = self.s
        p = self.params
        s.sp_kind[i] = SP_COURSE
        s.chi_sp[i] = s.phi[i]
        s.a_lat[i] = math.inf
        s.err_sat[i] = 0.0
        s.r_act[i] = 0.0
        s.v_sp[i] = p.get(i, "AIRSPEED_CRUISE") * self.tas_ratio
        if self.arduplane:
            s.v_up[i], s.v_down[i] = ARDUPLANE_RESPONSE.speed_up, ARDUPLANE_RESPONSE.speed_down
        else:
            s.v_up[i] = s.v_down[i] = math.inf
        s.alt_target[i] = p.get(i, "TKOFF_ALT")
        s.alt_rate[i] = p.get(i, "TECS_CLMB_MAX")

    def _takeoff_run(self, dt: float) -> None:
        """Advance the take-off runs by ``dt`` s (on the ground: along the heading, :data:`GROUND_ROLL_ACCEL`);
        rotate (airborne, climb-out) at AIRSPEED_MIN."""
        s = self.s
        for i in np.flatnonzero(self.tko_stage == TKO_RUN).tolist():
            if not s.alive[i] or s.failed[i]:
                continue
            v_rot = self.params.get(i, "AIRSPEED_MIN") * self.tas_ratio
            v0 = float(s.v[i])
            v1 = min(v0 + GROUND_ROLL_ACCEL * dt, v_rot)
            d = 0.5 * (v0 + v1) * dt
            s.pos[i, 0] += d * s.cph[i]
            s.pos[i, 1] += d * s.sph[i]
            s.path[i] += d
            s.v[i] = v1
            s.v_tgt[i] = v1
            if v1 >= v_rot:
                s.airborne[i] = True
                self.airborne_t[i] = self.t + dt
                self.tko_stage[i] = TKO_CLIMB
                self._climb_out(i)
                log.debug("aircraft %d: rotated at %.1f m/s, %.0f m from the start", i, v1,
                          math.dist(s.pos[i], self.tko_start[i]))
                self._log.add(logging.INFO, i, "take-off run over: airborne, climbing out", now=self.t)

    def _takeoff_climb(self) -> None:
        """End the climb-out within TAKEOFF_ALT_MARGIN of TKOFF_ALT or TKOFF_DIST from the start: loiter about the
        point TKOFF_DIST ahead of the start along the course flown (ArduPlane: ``next_WP_loc``)."""
        s = self.s
        for i in np.flatnonzero(self.tko_stage == TKO_CLIMB).tolist():
            p = self.params
            alt, dist = p.get(i, "TKOFF_ALT"), p.get(i, "TKOFF_DIST")
            dx, dy = float(s.pos[i, 0] - self.tko_start[i, 0]), float(s.pos[i, 1] - self.tko_start[i, 1])
            gone = math.hypot(dx, dy)
            if s.alt[i] >= alt - TAKEOFF_ALT_MARGIN or gone >= dist:
                c = math.atan2(dy, dx) if gone > 1e-6 else float(s.phi[i])
                centre = (float(self.tko_start[i, 0]) + dist * math.cos(c), float(self.tko_start[i, 1]) + dist * math.sin(c))
                self.tko_stage[i] = TKO_LOITER
                self.loiter_about(i, centre, self.loiter_radius(i))
                log.debug("aircraft %d: take-off stage over at %.0f m, %.0f m out; loitering", i, s.alt[i], gone)
                self._log.add(logging.INFO, i, "take-off stage over: loitering at its end", now=self.t)

    def _disarmed_hold(self, i: int) -> None:
        s = self.s
        s.sp_kind[i] = SP_COURSE
        s.chi_sp[i] = s.phi[i]
        s.a_lat[i] = math.inf
        s.err_sat[i] = 0.0
        s.v_sp[i] = self.params.get(i, "AIRSPEED_MIN") * self.tas_ratio
        s.v_up[i] = s.v_down[i] = math.inf
        s.last_sp_t[i] = math.nan

    def hold_target(self, i: int) -> None:
        """Record that aircraft ``i`` accepted a persistent guided target (GUIDED_CHANGE_*, DO_REPOSITION):
        like ArduPlane it is held until replaced or GUIDED is re-entered, so the setpoint timer stops."""
        s = self.s
        self.counters["accepted_setpoints"][i] += 1
        s.last_sp_t[i] = math.nan
        if s.faults[i] & Fault.SETPOINT_TIMEOUT:
            s.faults[i] &= ~int(Fault.SETPOINT_TIMEOUT)
            self.announce(i, 6, "Setpoints resumed, failsafe cleared")

    def loiter_here(self, i: int, radius: float) -> None:
        """Hold a clockwise loiter of ``radius`` (m) that passes through the current position and heading."""
        s = self.s
        s.sp_kind[i] = SP_LOITER
        s.tgt[i, 0] = s.pos[i, 0] + radius * math.sin(s.phi[i])
        s.tgt[i, 1] = s.pos[i, 1] - radius * math.cos(s.phi[i])
        s.tgt_r[i] = radius
        s.a_lat[i] = self._loiter_a_lat(i)

    def _enter_mode(self, i: int, mode: int) -> None:
        s = self.s
        s.mode[i] = mode
        s.sp_kind[i] = SP_COURSE
        s.v_sp[i] = s.v[i]
        s.v_up[i] = math.inf
        s.v_down[i] = math.inf
        s.chi_sp[i] = s.phi[i]
        s.a_lat[i] = math.inf
        s.err_sat[i] = 0.0
        if mode in (PlaneMode.LOITER, PlaneMode.RTL, PlaneMode.AUTO, PlaneMode.CIRCLE):
            s.v_sp[i] = self.params.get(i, "AIRSPEED_CRUISE") * self.tas_ratio  # ArduPlane flies these at cruise speed
            if self.arduplane:
                s.v_up[i], s.v_down[i] = ARDUPLANE_RESPONSE.speed_up, ARDUPLANE_RESPONSE.speed_down
        if mode == PlaneMode.LOITER:  # about the current position, as ArduPlane
            self.loiter_about(i, (float(s.pos[i, 0]), float(s.pos[i, 1])), self.loiter_radius(i))
        elif mode == PlaneMode.CIRCLE:  # ArduPlane: a gentle turn at a third of the roll limit, no centre
            bank = math.radians(self.params.get(i, "ROLL_LIMIT_DEG")) / 3.0
            s.sp_kind[i] = SP_RATE
            s.r_sp[i] = -G0 * math.tan(bank) / max(float(s.v[i]), 1e-6)
        elif mode == PlaneMode.AUTO:
            self.loiter_here(i, self.loiter_radius(i))
        elif mode == PlaneMode.RTL:
            rtl = self.params.get(i, "RTL_RADIUS")
            self.loiter_about(i, (float(s.home[i, 0]), float(s.home[i, 1])), self.loiter_radius(i, rtl))

    def set_mode(self, i: int, mode: int) -> bool:
        """Switch aircraft ``i`` to ``mode``; re-entering a mode resets its hold. Returns False if unsupported.

        Entering any mode holds the current speed (and, in GUIDED, the current course) and clears the
        setpoint-timeout failsafe; the setpoint timer starts again with the first GUIDED setpoint.
        """
        if mode not in SUPPORTED_MODES:
            return False
        s = self.s
        if self.tko_stage[i] != TKO_NONE and mode != PlaneMode.TAKEOFF:  # leaving a take-off
            if self.tko_stage[i] == TKO_RUN:
                s.v[i] = 0.0  # throttle back on the runway: it stops
            else:
                s.alt_target[i] = s.alt[i]  # the new mode holds the altitude reached
            self.tko_stage[i] = TKO_NONE
        self._enter_mode(i, mode)
        if not s.armed[i]:
            self._disarmed_hold(i)
        s.last_sp_t[i] = math.nan
        s.faults[i] &= ~int(Fault.SETPOINT_TIMEOUT)
        if mode == PlaneMode.TAKEOFF and (s.armed[i] or not s.airborne[i]):
            self._takeoff_enter(i)
        return True

    def apply_setpoint(self, i: int, kind: int, v_sp: float, value: float, a_lat: float = math.inf) -> None:
        """Hold a validated setpoint (GUIDED only; the caller checks mode and ranges).

        Args:
            i: aircraft index.
            kind: SP_RATE (``value`` = turn rate rad/s ENU CCW) or SP_COURSE (``value`` = course rad ENU).
            v_sp: forward speed (m/s), already inside [AIRSPEED_MIN, AIRSPEED_MAX].
            value: turn rate or course.
            a_lat: course-controller lateral-acceleration cap (m/s^2): turn rate <= a_lat / v.
        """
        s = self.s
        s.sp_kind[i] = kind
        s.v_sp[i] = v_sp
        s.err_sat[i] = 0.0
        if kind == SP_RATE:
            s.r_sp[i] = value
        else:
            s.chi_sp[i] = value
            s.a_lat[i] = a_lat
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
        """Advance every aircraft by ``dt`` seconds: failsafe, then the vehicle model (breakdown,
        tracking, airframe, collisions).

        Args:
            dt: step (s), > 0.

        Raises:
            ValueError: if dt is not positive.
        """
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt}")
        self._log.flush(self.t)
        self._check_timeouts()
        self._sync_params()
        self._launched_before = self.s.launched.copy() if self.config.launch else None
        if dt != self._fp.dt:
            self._fp = self._fp._replace(dt=float(dt))
        taking_off = self.config.ground_start or bool(self.tko_stage.any())
        if taking_off:
            self._takeoff_run(dt)
        while fleet_step(self.t, self.s, self._fp, self._pw, self._ev, self._st) < 0:
            self._pw = grow_pair_work(self._pw)
        self.t += dt
        if taking_off:
            self._takeoff_climb()
        if self._launched_before is not None:  # launched inside the step (a launch time between frames)
            for i in np.flatnonzero(self.s.launched & ~self._launched_before).tolist():
                self.announce(i, 6, "Launched: flying, waiting for guided commands")
        self._announce_breakdowns()
        for ev in drain_collisions(self._ev):
            self.collisions.append(ev)
            if ev.kind == "aircraft":
                log.warning("t=%.3f collision between aircraft %d and %d (%.3f m)", ev.t, ev.i, ev.j, ev.distance)
                self.announce(ev.i, 0, "Collision with aircraft, terminated")
                self.announce(ev.j, 0, "Collision with aircraft, terminated")
            else:
                log.warning("t=%.3f aircraft %d hit obstacle %d (surface distance %.3f m)", ev.t, ev.i, ev.j,
                            ev.distance)
                self.announce(ev.i, 0, f"Collision with obstacle {ev.j}, terminated")

    def launch_due(self) -> list[int]:
        """Launch the aircraft whose launch time has come at the current time ``t`` (the vehicle model's own
        test, :func:`vehicle_sim.model.apply_launches`); returns their indices. From now on they fly, are
        sensed and answer MAVLink (:meth:`powered`)."""
        before = self.s.launched.copy()
        if apply_launches(self.s, self.t) == 0:
            return []
        new = np.flatnonzero(self.s.launched & ~before).tolist()
        for i in new:
            self.announce(i, 6, "Launched: flying, waiting for guided commands")
        return new

    def powered(self, i: int) -> bool:
        """False for an aircraft that is not launched yet (its autopilot neither sends nor answers anything)."""
        return bool(self.s.launched[i])

    def _announce_breakdowns(self) -> None:
        new = np.flatnonzero(self.s.failed & ~self._announced_bd)
        for i in new.tolist():
            self._announced_bd[i] = True
            self.announce(i, 0, "Breakdown: ignoring commands, flying east")

    def _check_timeouts(self) -> None:
        s = self.s
        t = self.t
        timeout = self.params.col("GUID_SP_TIMEOUT")
        with np.errstate(invalid="ignore"):
            late = t - s.last_sp_t > timeout
        fs = np.flatnonzero((s.mode == PlaneMode.GUIDED) & (timeout > 0) & late & (s.faults == 0) & s.alive
                            & ~s.failed)
        if fs.size:
            action = self.params.col("GUID_FS_ACTION")
            for i in fs.tolist():
                s.faults[i] |= int(Fault.SETPOINT_TIMEOUT)
                s.v_sp[i] = s.v[i]
                if action[i] == 1:
                    self.loiter_here(i, self.params.get(i, "TURN_RADIUS_MIN"))
                    what = "loitering"
                else:
                    s.sp_kind[i] = SP_COURSE
                    s.chi_sp[i] = s.phi[i]
                    s.a_lat[i] = math.inf
                    what = "holding course and speed"
                self.announce(i, 2, f"Failsafe: no setpoint {timeout[i]:g}s, {what}")

    # ------------------------------------------------------------------ derived state
    def mav_state(self) -> np.ndarray:
        """[N] MAV_STATE: FLIGHT_TERMINATION (8) if collided, EMERGENCY (6) if broken down, CRITICAL (5)
        in failsafe, ACTIVE (4) when armed, else STANDBY (3)."""
        s = self.s
        out = np.where(s.armed, 4, 3)
        out = np.where(s.faults & Fault.SETPOINT_TIMEOUT, 5, out)
        out = np.where(s.failed, 6, out)
        return np.where(s.alive, out, 8)

    def ground_velocity(self) -> np.ndarray:
        """[N, 2] ENU velocity (m/s); zero for collided aircraft (and for one standing on the ground: speed 0)."""
        s = self.s
        vel = s.v[:, None] * np.stack([s.cph, s.sph], axis=1)
        vel[~s.alive] = 0.0
        return vel

    def roll(self) -> np.ndarray:
        """[N] coordinated-turn bank angle (rad, NED/FRD: right wing down positive) = atan(v * yaw_rate / g);
        zero for collided aircraft."""
        return np.where(self.s.alive, np.arctan(self.s.v * (-self.s.n_psi) / G0), 0.0)

    @property
    def min_separation(self) -> float:
        """Smallest distance between two airborne, alive aircraft so far (m, exact, from the physics substeps); inf
        when no two came within the tracking range, max(2 m, 5 d_coll) (:data:`vehicle_sim.model._NEAR`)."""
        return float(self._st.min_sep[0])

    @property
    def min_obstacle_gap(self) -> float:
        """Smallest surface gap between an aircraft and an obstacle so far (m); inf: none came near one."""
        return float(self._st.min_obs_gap[0])

    def counter_totals(self) -> dict[str, int]:
        """Sum of every per-aircraft counter, plus the number of collisions."""
        out = {k: int(v.sum()) for k, v in self.counters.items()}
        out["collisions"] = len(self.collisions)
        return out
