"""Parameter sets for the proposed law (41) and the Olfati-Saber baseline.

All lengths are metres, times seconds, angles radians. Values and their status
(PAPER / PROPOSAL / GUESS) are described in ``docs/algorithm.md``; every flag the
spec names is a field here so that a mission file can select it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

__all__ = [
    "W1_MODES",
    "LTM_MODES",
    "LTM_FRAMES",
    "NEIGHBOUR_SETS",
    "LawParams",
    "OlfatiParams",
    "PlannerParams",
    "SafetyParams",
    "sigma_norm_scalar",
    "params_from_mapping",
]

W1_MODES = ("hybrid", "plus", "literal")
LTM_MODES = ("binary", "continuous")
LTM_FRAMES = ("centred", "literal")
NEIGHBOUR_SETS = ("all", "edges")
D_MODES = ("pair", "single")


def sigma_norm_scalar(z: float, eps: float) -> float:
    """Sigma-norm of a Euclidean length ``z`` (m): (sqrt(1 + eps z^2) - 1) / eps."""
    return (math.sqrt(1.0 + eps * z * z) - 1.0) / eps


@dataclass(frozen=True, kw_only=True)
class LawParams:
    """Parameters of the proposed control law (41) with the LTM (``docs/algorithm.md`` sections 4-5).

    Defaults are the "best combination" of an earlier reference study plus the
    fixes documented in ``docs/reproducing-the-paper.md``; set the flags back to reproduce
    the literal law.
    """

    eps: float = 0.1
    """Sigma-norm parameter epsilon (GUESS, Olfati-Saber)."""
    eta: float = 0.2
    """Bump function parameter of rho_eta in psi_alpha (GUESS)."""
    r_alpha: float = 10.0
    """Neighbour interaction radius, Euclidean metres (PAPER, interpreted)."""
    r_o: float = 1.2
    """Obstacle-set radius, Euclidean metres (PAPER, interpreted)."""
    d_mode: str = "pair"
    """"pair": d_ij = slot distance ||o_i - o_j||; "single": d = d_single for all pairs."""
    d_single: float = 1.5
    """Desired distance (m) used when d_mode == "single"."""
    w1_mode: str = "plus"
    """"hybrid" (literal barrier below d, bounded attraction above), "plus" (sigma_1), "literal"."""
    kappa: float = 0.05
    """Clamp of the literal w1 denominator."""
    neighbour_set: str = "all"
    """"all": potential over all group members; "edges": only the (42) edges."""
    tau1: float = 0.4
    """C1 = 1 + tau1 P (PAPER c0)."""
    tau2: float = 0.25
    """C2 = 1 + tau2 / P (PAPER c1)."""
    delta_m: float = 0.4
    """Distance-factor exponent for middle UAVs (PAPER delta_C)."""
    delta_b: float = 0.8
    """Distance-factor exponent for boundary UAVs (PAPER delta_B)."""
    r_ltm: float = 2.5
    """LTM detection radius (m) (GUESS)."""
    r_uav: float = 0.2
    """UAV body radius (m) used as LTM occluder size (GUESS)."""
    p_min: float = 0.05
    """Floor of P in C2 = 1 + tau2 / max(P, P_min)."""
    ltm_mode: str = "binary"
    """Per-sector transmission: "binary" or "continuous"."""
    ltm_frame: str = "centred"
    """"centred": heading at the middle of the FOV [-5pi/6, 5pi/6]; "literal": FOV [-pi/3, 4pi/3] from heading."""
    lambda_normalised: bool = False
    """Use lambda = exp(-delta (R_LTM - D)) instead of exp(delta D) (tau1, tau2 rescaled to match)."""
    c4: float = 1.0
    """Velocity damping toward p^r (1/s) (GUESS)."""
    u_r_max: float = 0.5
    """Cap on the structure force magnitude (m/s^2); math.inf is the literal law (Part 6)."""
    consensus_sign: int = 1
    """+1: sum a (p_j - p_i) (corrected); -1: the printed anti-consensus sign."""
    all_aircraft_obstacles: bool = True
    """(i) every aircraft closer than r_o is in the obstacle set, group-mates included."""
    mate_radius: float = 1.2
    """Group-mates join the obstacle set only closer than this (m) when all_aircraft_obstacles;
    r_o (1.2) is Part 6's (i). Smaller values keep a compressed group out of its own obstacle set."""
    aircraft_gain: float = 1.0
    """Gain of the obstacle term for *aircraft* in the obstacle set: 0 = the UAV's own LTM
    gain C2_i (literal; non-reciprocal, since C2_i != C2_j), > 0 = this constant for every
    aircraft pair, so aircraft-aircraft repulsion is equal and opposite and a cluster in
    contact cannot propel itself. Physical obstacles always use C2_i."""
    give_way_gain: float = 0.0
    """Give-way acceleration (m/s^2): an aircraft of another group that moves through the
    formation (velocity relative to p^r above ``give_way_speed``) pushes UAVs in its path
    sideways, perpendicular to its formation-relative velocity, instead of only radially.
    0 disables (literal law)."""
    give_way_radius: float = 3.0
    """Range (m) of the give-way term (smooth bump fall-off)."""
    give_way_speed: float = 0.1
    """Formation-relative speed (m/s) above which an aircraft counts as moving through."""
    slide_gain: float = 0.0
    """Local-minimum escape (dimensionless): when a UAV farther than ``slide_error`` from its slot
    is held back by the obstacle set (obstacle push opposing the structure force), add a sideways
    acceleration of slide_gain x the opposed magnitude (at most the structure force), on the side
    the obstacle push already leans to (left on a tie), so it slides around the blocker instead of
    sitting in the equilibrium. 0 disables (literal law)."""
    slide_error: float = 1.0
    """Slot error (m) above which the slide term may act."""
    slide_side: str = "push"
    """Side of the slide: "push" (where the obstacle push leans) or "ltm" (toward the LTM-selected
    sector, the brightest flyable direction; falls back to "push" when every sector is dark)."""
    slot_gain: float = 0.2
    """Linear slot-tracking gain k_slot (1/s^2) added to the structure force of (34) near the slot,
    before the cap: -cap(||qhat||_s sigma(qhat) + k_slot f(|qhat|) qhat). The literal force is
    cubic near the slot (|qhat|^3 / 2), so the last tenths of a metre take minutes and T_o is NaN
    on every obstacle layout; 0 is the literal law (docs/reproducing-the-paper.md)."""
    slot_gain_radius: float = 1.0
    """The linear term fades out as f = (1 - (|qhat| / radius)^2)^2 and is zero beyond ``radius`` (m),
    so it only speeds up the final approach and leaves avoidance (larger errors) to the literal
    force; inf: everywhere."""
    lookahead_tau: float = 1.5
    """(ii) look-ahead horizon (s): obstacle terms are evaluated at a predicted relative
    position when that is closer; 0 disables."""
    lookahead_mode: str = "endpoint"
    """"cpa": the closest point of approach within [0, tau] (continuous in the state);
    "endpoint": Part 6's q + tau p, used when closer than now (switches discontinuously)."""
    k_app: float = 5.0
    """(iii) approach damping gain (1/s) on closing speed to obstacle-set members; 0 disables."""
    body_margin_uav: float = 0.2
    """Body size in the aircraft-aircraft obstacle term (m): the potential is shifted so that it is
    singular at this distance and still vanishes at r_o. 0 is the literal point model; 0.2 (one
    body radius) measured best over 20 layouts (docs/reproducing-the-paper.md); 0.4 (the full
    collision distance) was worse."""
    body_margin_obstacle: float = 0.1
    """Same for physical obstacles (m, from the obstacle surface; r_uav = 0.2 puts the barrier at
    contact). 0.1 (half the body radius, as the aircraft barrier sits at half the collision
    distance) measured best over 40 layouts; 0 is the literal surface barrier."""
    s_floor: float = 1e-3
    """Floor of the obstacle-term sigma distance (m^2, a sigma-norm), avoids division by zero at contact."""
    unit_length: float = 1.0
    """Length unit l (m) of the constants law (41) writes as 1: w1 = sigma_1((s - d_s) / l^2) (a sigma-norm
    is in m^2), the obstacle potential's gain l^4 / t^2, the structure force's 1 / (l^2 t^2), and the
    give-way term's 0.4 l / t and 0.5 l. 1 is the paper's law; ``scale:`` multiplies it by L
    (``docs/scale.md``)."""
    unit_time: float = 1.0
    """Time unit t (s) of the constants law (41) writes as 1: the in-group potential's gain 1 / t^2, the
    consensus gain a_ij / t and the ones under ``unit_length``. 1 is the paper's law; ``scale:``
    multiplies it by L / V."""

    def __post_init__(self) -> None:
        _check_choice("w1_mode", self.w1_mode, W1_MODES)
        _check_choice("ltm_mode", self.ltm_mode, LTM_MODES)
        _check_choice("ltm_frame", self.ltm_frame, LTM_FRAMES)
        _check_choice("neighbour_set", self.neighbour_set, NEIGHBOUR_SETS)
        _check_choice("d_mode", self.d_mode, D_MODES)
        _check_choice("lookahead_mode", self.lookahead_mode, ("cpa", "endpoint"))
        _check_choice("slide_side", self.slide_side, ("push", "ltm"))
        for name in ("eps", "eta", "r_alpha", "r_o", "r_ltm", "p_min", "d_single", "kappa", "s_floor", "unit_length",
                     "unit_time"):
            _check_positive(name, getattr(self, name))
        for name in ("tau1", "tau2", "c4", "u_r_max", "lookahead_tau", "k_app", "r_uav", "mate_radius",
                     "aircraft_gain", "give_way_gain",
                     "give_way_radius", "give_way_speed", "slide_gain", "slide_error", "slot_gain",
                     "slot_gain_radius",
                     "body_margin_uav", "body_margin_obstacle"):
            _check_nonnegative(name, getattr(self, name))
        if self.eta >= 1.0:
            raise ValueError(f"eta must be in (0, 1), got {self.eta}")
        if self.body_margin_uav >= self.r_o or self.body_margin_obstacle >= self.r_o:
            raise ValueError(f"body margins must be below r_o = {self.r_o}")
        if self.consensus_sign not in (1, -1):
            raise ValueError(f"consensus_sign must be +1 or -1, got {self.consensus_sign}")

    @property
    def r_alpha_s(self) -> float:
        """Sigma-norm of r_alpha."""
        return sigma_norm_scalar(self.r_alpha, self.eps)

    @property
    def r_o_s(self) -> float:
        """Sigma-norm of r_o."""
        return sigma_norm_scalar(self.r_o, self.eps)

    def search_radius(self, v_max: float) -> float:
        """Radius (m) within which other aircraft can influence this law in one step.

        Covers the LTM radius and the obstacle set including the look-ahead
        (relative speed at most 2 v_max over lookahead_tau) and body margins.
        """
        obs = self.r_o + 2.0 * v_max * self.lookahead_tau
        gw = self.give_way_radius if self.give_way_gain > 0 else 0.0
        return max(self.r_ltm + self.r_uav, obs, gw)


@dataclass(frozen=True, kw_only=True)
class OlfatiParams:
    """Olfati-Saber (2006) Algorithm 3 on the same airframe (``docs/algorithm.md`` section 8)."""

    eps: float = 0.1
    """Sigma-norm parameter."""
    a: float = 5.0
    """Action-function parameter a (0 < a <= b)."""
    b: float = 5.0
    """Action-function parameter b."""
    h_alpha: float = 0.2
    """Bump parameter of alpha-agent interactions."""
    h_beta: float = 0.9
    """Bump parameter of beta-agent (obstacle) interactions."""
    d: float = 1.5
    """Lattice distance (m) = slot spacing."""
    r: float = 1.8
    """Interaction range (m) = 1.2 d."""
    d_beta: float = 1.0
    """Obstacle distance d' (m) = r' / 1.2."""
    r_beta: float = 1.2
    """Obstacle range r' (m) = r_o."""
    c1_alpha: float = 30.0
    """Gradient gain of alpha interactions (swept, Part 6 item 4)."""
    c2_alpha: float | None = None
    """Consensus gain (None: 2 sqrt(c1_alpha))."""
    c1_beta: float = 300.0
    """Gradient gain of beta interactions."""
    c2_beta: float | None = None
    """Velocity gain of beta interactions (None: 2 sqrt(c1_beta))."""
    c1_gamma: float = 1.2
    """Navigation position gain."""
    c2_gamma: float | None = None
    """Navigation velocity gain (None: 2 sqrt(c1_gamma))."""
    gamma_bounded: bool = True
    """Use sigma_1 in the gamma position term (TUHH, tjards): -c1_gamma l sigma_1((q - q_gamma) / l)."""
    unit_length: float = 1.0
    """Length unit l (m) of the constants Algorithm 3 writes as 1: sigma_1 of a sigma-norm (m^2) is
    sigma_1(z / l^2) in phi_alpha and phi_beta, and the bounded gamma term is l sigma_1(z / l) (so
    c1_gamma is 1/s^2 either way and c2 = 2 sqrt(c1) stays consistent). 1 is the paper's; ``scale:``
    multiplies it by L (``docs/scale.md``)."""

    def __post_init__(self) -> None:
        for name in ("eps", "a", "b", "d", "r", "d_beta", "r_beta", "unit_length"):
            _check_positive(name, getattr(self, name))
        if self.a > self.b:
            raise ValueError(f"need 0 < a <= b, got a={self.a}, b={self.b}")
        for name in ("h_alpha", "h_beta"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {v}")

    def search_radius(self) -> float:
        """Radius (m) within which other aircraft enter Algorithm 3: the interaction range r
        (obstacles are taken from the obstacle list, not from the neighbour list)."""
        return float(self.r)

    def gain(self, name: str) -> float:
        """Return gain ``name`` with the c2 = 2 sqrt(c1) convention applied to None values."""
        value = getattr(self, name)
        if value is not None:
            return float(value)
        c1 = getattr(self, name.replace("c2_", "c1_"))
        return 2.0 * math.sqrt(c1)


@dataclass(frozen=True, kw_only=True)
class SafetyParams:
    """Safety layer on the final (n_v, n_psi) command (:mod:`swarm.safety`). Not in the paper; on by
    default, measured on the held-out layouts in ``docs/reproducing-the-paper.md``."""

    enabled: bool = True
    """True: every healthy UAV's command passes the layer (both methods, both transports)."""
    horizon: float = 1.0
    """Prediction horizon (s)."""
    substep: float = 0.05
    """Prediction step (s)."""
    d_uav: float = 0.45
    """Required predicted centre distance to other aircraft (m); the collision distance is 0.4 m."""
    d_obstacle: float = 0.1
    """Required predicted gap (m) between the body (r_uav) and an obstacle surface."""
    n_turn: int = 9
    """Turn rates sampled over [-w_lim, w_lim]."""
    speed_tau: float = 0.5
    """Time constant (s) of the sampled speed changes: n_v = (v_target - v) / speed_tau."""
    refine: int = 4
    """Bisection steps from the kept grid command back towards the nominal one (0: the grid command)."""
    escape_horizon: float = 0.0
    """Escape horizon (s; 0: off, else > ``horizon``): when the nominal command is inadmissible, the search
    prefers commands whose margin stays >= 0 over this longer prediction (room for the next steps)."""
    fine_turn: int = 0
    """Turn rates of a finer second grid (x 9 target speeds over [v_min, v_max]) searched only when no command
    of the first grid is admissible (0: off)."""
    turn_bias: float = 0.0
    """Right-hand rule (0: off, issue 18): the search adds this x (left deviation from the nominal turn rate /
    the turn-rate limit) to a command's cost, so that of two aircraft in conflict each prefers to turn right."""
    horizon_path: float = 0.0
    """Path (m) the prediction covers at least (0: off, issue 18): a UAV at speed v predicts over
    max(horizon, horizon_path / v), since at the fixed turn radius a slow aircraft needs longer to turn away."""
    shrink: int = 0
    """Fallback when no grid command is admissible over ``horizon`` (0: off, the largest margin; issue 18): of the
    commands admissible over the longest of horizon/2, horizon/4, ... (this many halvings), the one with the largest
    margin over the horizon."""

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled must be true or false, got {self.enabled!r}")
        _check_nonnegative("turn_bias", self.turn_bias)
        _check_nonnegative("horizon_path", self.horizon_path)
        if isinstance(self.shrink, bool) or not isinstance(self.shrink, int) or not 0 <= self.shrink <= 6:
            raise ValueError(f"shrink must be an integer in 0..6, got {self.shrink!r}")
        for name in ("horizon", "substep", "d_uav", "speed_tau"):
            _check_positive(name, getattr(self, name))
        _check_nonnegative("d_obstacle", self.d_obstacle)
        _check_nonnegative("escape_horizon", self.escape_horizon)
        if self.escape_horizon != 0.0 and self.escape_horizon <= self.horizon:
            raise ValueError(f"escape_horizon must be 0 (off) or > horizon={self.horizon}, got {self.escape_horizon}")
        if isinstance(self.n_turn, bool) or not isinstance(self.n_turn, int) or self.n_turn < 2:
            raise ValueError(f"n_turn must be an integer >= 2, got {self.n_turn!r}")
        if isinstance(self.fine_turn, bool) or not isinstance(self.fine_turn, int) or not (
                self.fine_turn == 0 or 2 <= self.fine_turn <= 201):
            raise ValueError(f"fine_turn must be 0 (off) or an integer in 2..201, got {self.fine_turn!r}")
        if isinstance(self.refine, bool) or not isinstance(self.refine, int) or not 0 <= self.refine <= 20:
            raise ValueError(f"refine must be an integer in 0..20, got {self.refine!r}")
        if self.substep > self.horizon:
            raise ValueError(f"substep must not exceed horizon={self.horizon}, got {self.substep}")


@dataclass(frozen=True, kw_only=True)
class PlannerParams:
    """Group-level planner of the ground station (:mod:`swarm.detour`): slot offsets for whole
    groups -- give-way lanes for broken-down groups, detours around obstacles for stuck groups.
    Not in the paper (``docs/reproducing-the-paper.md``, "The group-level planner")."""

    enabled: bool = True
    """False: slots are never shifted (the paper's law alone)."""
    period: float = 1.0
    """Planning period (s); rounded to a whole number of control periods."""
    clearance: float = 3.0
    """Distance (m) from an obstacle surface the group centre must keep on its planned path
    (group half-width 1.5 m + obstacle-set radius r_o 1.2 m + 0.3 m)."""
    min_error: float = 1.0
    """Group centre error (m) below which no detour is planned."""
    look: float = 8.0
    """Longest planned leg (m)."""
    plan_range: float = 15.0
    """Obstacles whose surface is farther than this from the group centre are ignored (m)."""
    angle_step_deg: float = 10.0
    """Rotation step (deg) of the search for a free direction."""
    release_s: float = 5.0
    """Seconds the direct path must stay clear before the chosen side is forgotten."""
    inside_gain: float = 0.8
    """A group closer than ``clearance`` to an obstacle may plan along it or away, but not deeper
    than this fraction of its current surface distance (0..1)."""
    stuck_s: float = 10.0
    """A group plans a detour only after its centre error has not shrunk by ``progress`` for this long (s)."""
    progress: float = 0.5
    """Error decrease (m) that counts as progress."""
    offset_rate: float = 0.3
    """Fastest change of a group's slot offset (m/s): the offset moves toward the plan, and back to
    zero, at most this fast."""
    avoid_failed: bool = True
    """Broken-down aircraft are obstacles for the planner (at their current positions)."""
    failed_radius: float = 0.2
    """Radius (m) of a broken-down aircraft as a planner obstacle (its body radius)."""
    give_way_clear: float = 3.5
    """Give way: lateral distance (m) between a broken-down aircraft's track and the block centre
    of a healthy group as it crosses the formation (group half-width 1.5 + r_o 1.2 + 0.8);
    0 disables giving way."""
    give_way_horizon: float = 40.0
    """Look-ahead (s) of the give-way test."""
    give_way_pitch: float = 4.5
    """Closest lateral spacing (m) of block centres in a row that opens a lane (block width 3 m + 1.5 m)."""
    let_through_error: float = 0.0
    """A group farther than this (m) from its block is let through: the groups on its way step
    aside until it has passed (:func:`swarm.detour._let_through`); 0 (default) disables. Over 40
    layouts of scenario b it did not help robustly (docs/reproducing-the-paper.md)."""
    rejoin_error: float = 5.0
    """Rejoin (m): a group that has made no progress for ``stuck_s`` with no detour active and no obstacle
    (or broken-down aircraft) within ``plan_range`` -- other groups hold it, not an obstacle -- and is
    farther than this from its block is let through: the groups on its way step aside
    (:func:`swarm.detour._let_through`) until it is back within ``min_error``; 0 disables. Chosen on
    seeds 1..100 of scenario b (3 and 5 tried), measured on 101..300 (docs/reproducing-the-paper.md)."""
    detour_velocity: bool = False
    """Also steer the damping term toward |p^r| along the planned leg."""
    pinch_gap: float = 0.0
    """Closed gaps (m; 0 off, issue 18): the gap between two obstacle circles whose surfaces are closer than this is
    closed to every group's detour (a planner-only circle fills it, :func:`swarm.detour.gap_circles`); e.g. the
    formation's turning corridor, 4.6 m (``docs/algorithm.md`` 5.1, "Pinches")."""
    gap_single: float = 0.0
    """One group per gap (m; 0 off, issue 18): a gap narrower than this (and not closed by ``pinch_gap``) is open to
    one group's detour only, the group whose centre is nearest the gap (within ``gap_single_range``); closed to
    every other group."""
    gap_single_range: float = 0.0
    """Distance (m) from a gap's midpoint within which a group can hold the gap (``gap_single``); 0: ``look``."""
    pinch_lane: float = 0.0
    """Pinch lanes (m; 0 off, issue 18): a pair of obstacle circles whose surfaces are closer than this is treated
    like a broken-down group sweeping through the formation at -p^r: the block rows it will cross within
    ``give_way_horizon`` open a lane around the pair (``give_way_clear``, ``give_way_pitch``), so that no group's
    track runs into the gap; e.g. 4.6 m, the formation's turning corridor."""

    def __post_init__(self) -> None:
        for name in ("period", "clearance", "look", "plan_range", "angle_step_deg", "offset_rate", "give_way_horizon",
                     "give_way_pitch"):
            _check_positive(name, getattr(self, name))
        for name in ("min_error", "release_s", "stuck_s", "progress", "failed_radius", "give_way_clear",
                     "let_through_error", "rejoin_error", "pinch_gap", "gap_single", "gap_single_range", "pinch_lane"):
            _check_nonnegative(name, getattr(self, name))
        for name in ("enabled", "detour_velocity", "avoid_failed"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        if not 0.0 <= self.inside_gain <= 1.0:
            raise ValueError(f"inside_gain: must be in [0, 1], got {self.inside_gain}")
        if self.angle_step_deg > 90.0:
            raise ValueError(f"angle_step_deg: must be at most 90, got {self.angle_step_deg}")


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name}: must be one of {', '.join(choices)}; got {value!r}")


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a positive finite number, got {value!r}")


def _check_nonnegative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and not math.isnan(value) and value >= 0):
        raise ValueError(f"{name}: must be >= 0, got {value!r}")


def params_from_mapping(cls: type[Any], data: dict[str, Any], where: str) -> Any:
    """Build a frozen params dataclass from a mapping, rejecting unknown keys.

    Args:
        cls: LawParams or OlfatiParams (any keyword-only dataclass).
        data: key/value pairs, e.g. from a mission file.
        where: dotted location used in error messages ("law", "baseline").

    Raises:
        ValueError: naming ``where.key`` for an unknown key or an invalid value.
    """
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            raise ValueError(f"{where}.{key}: unknown parameter (known: {', '.join(sorted(names))})")
    values = dict(data)
    for key, val in values.items():
        if isinstance(val, str) and val.lower() in ("inf", "infinity"):
            values[key] = math.inf
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        head = msg.split(":", 1)[0]
        if head in names:  # "<field>: reason" -> "law.<field>: reason"
            raise ValueError(f"{where}.{msg}") from exc
        raise ValueError(f"{where}: {msg}") from exc


